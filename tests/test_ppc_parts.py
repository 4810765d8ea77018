"""Parts of the seed-003 law on known signals: performance function, error transformation, RBF
sigma-modification, command filter, sampled-data rate model, disturbance observers, bad input."""
import math
from pathlib import Path

import numpy as np
import pytest

from heliflight.control import ppc
from heliflight.control.registry import FACTORIES, make_controller
from heliflight.profile import ProfileError, load_profile
from heliflight.scenarios import Scenario
from heliflight.sim import simulate
from heliflight.trajectory import Hover
from heliflight.types import StateEstimate


def test_performance_function_values_and_derivatives():
    f = ppc.PerformanceFunction(np.array([1.0, 2.0]), np.array([0.2, 0.5]), 0.4)
    rho, rho_d, rho_dd = f.derivs(0.0)
    assert rho == pytest.approx([1.0, 2.0])
    assert f.derivs(1e3)[0] == pytest.approx([0.2, 0.5])
    h = 1e-5
    for t in (0.3, 2.0, 9.0):
        r, rd, rdd = f.derivs(t)
        assert rd == pytest.approx((f.derivs(t + h)[0] - f.derivs(t - h)[0]) / (2 * h), rel=1e-6)
        assert rdd == pytest.approx((f.derivs(t + h)[1] - f.derivs(t - h)[1]) / (2 * h), rel=1e-6)
        assert np.all(np.diff([f.derivs(s)[0] for s in (t, t + 1)], axis=0) < 0)  # decreasing


def test_error_transformation_is_atanh_and_clamped():
    rho = np.array([0.5, 0.5, 0.5])
    xi, w, m = ppc._ppc_error(np.array([0.0, 0.25, -2.0]), rho)
    assert xi[:2] == pytest.approx([0.0, 0.5])
    assert w[1] == pytest.approx(math.atanh(0.5))
    assert m[1] == pytest.approx(1.0 / (0.5 * 0.75))
    assert xi[2] == -ppc._XI_MAX and math.isfinite(w[2])  # outside the envelope: finite, saturated


def test_rbf_sigma_modification_converges_to_bounded_weights():
    net = ppc.RBFNetwork(3, 3, nodes=5, span=2.0, width=2.0, gamma=2.0, sigma=0.5)
    x = np.array([0.3, -0.2, 0.1])
    err = np.array([0.1, -0.2, 0.05])
    for _ in range(4000):
        net.update(x, err, 0.01)
    # fixed point of W' = Gamma (S err^T - sigma W): W = S err^T / sigma
    assert net.w == pytest.approx(np.outer(net.basis(x), err) / 0.5, rel=1e-6)
    assert np.all(net.basis(x) <= 1.0) and net(x).shape == (3,)


def test_command_filter_differentiates_a_ramp():
    f = ppc.CommandFilter(2, 30.0)
    f.reset(np.zeros(2))
    dt = 0.02
    for k in range(1, 100):
        d = f.update(np.array([0.5, -1.0]) * k * dt, dt)
    assert d == pytest.approx([0.5, -1.0], rel=1e-6)


def test_sampled_rate_model_matches_the_exact_solution():
    a = ((-87.86, 0.0, 0.0), (0.0, -46.51, 0.0), (0.0, 0.0, -1.79))
    phi, phi1_inv = ppc._zoh_rate_model(a, 0.02)
    for i in range(3):
        ad = a[i][i] * 0.02
        assert phi[i, i] == pytest.approx(math.exp(ad))
        assert phi1_inv[i, i] == pytest.approx(ad / (math.exp(ad) - 1.0))
    assert ppc._zoh_rate_model(a, 1e-7)[1] == pytest.approx(np.eye(3), abs=1e-4)


def test_observers_estimate_constant_force_and_torque_exactly():
    """Hover of the nominal T-REX under constant body force and torques: the lumped estimates
    (RBF + NDO, in seed-000 names) converge to the plant's true lumped disturbances."""
    prof = load_profile("trex250_ppc")
    dist = lambda t: (0.1, -0.05, 0.2, 2e-3, -1e-3, 5e-4)  # noqa: E731  N, N m
    sc = Scenario("const", Hover((0.0, 0.0, -2.0)), (0.0, 0.0, -2.0) + (0.0,) * 9, dist, 0.0, 20.0)
    res = simulate(prof, "ppc", sc)
    assert not res.diverged
    assert res.d_hat[-1] == pytest.approx(res.d_true[-1], rel=0.02, abs=1e-3)
    assert np.abs(res.x[-1, 0:3] - res.ref_pos_ned_m[-1]).max() < 2e-3


def test_non_finite_estimate_is_refused():
    ctrl = make_controller("ppc", load_profile("trex250_ppc"))
    ref = Hover()(0.0)
    bad = StateEstimate(0.0, np.array([0.0, math.nan, 0.0]), np.zeros(3), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="non-finite"):
        ctrl.update(bad, ref, 0.02)


def test_registered_and_gains_validated(tmp_path):
    assert "ppc" in FACTORIES
    assert isinstance(make_controller("ppc", load_profile("trex250_ppc")), ppc.PPCController)
    text = Path(load_profile("trex250_ppc").source_path).read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("k_v_1_s: [2.0, 2.0, 3.0]", "k_v_1_s: [2.0, 3.0]"))
    with pytest.raises(ProfileError, match=r"controllers\.ppc\.k_v_1_s"):
        load_profile(bad)
