"""Seed-000 paper scenario in closed loop: the acceptance numbers of the core issue.

Scenario (Sec. 4): climbing figure eight, psi(0) = pi/12, +-10 % parameter perturbation of the
plant (seed 0; the controller keeps nominal values), six disturbances from t = 20 s, 80 s.
"""
import math

import numpy as np
import pytest

from heliflight.metrics import sim_metrics
from heliflight.profile import load_profile
from heliflight.scenarios import make_scenario
from heliflight.sim import simulate

SEED = 0
_cache = {}


def run(controller, scenario, dt=0.02, seed=SEED, profile=None):
    key = (controller, scenario, dt, seed, id(profile))
    if key not in _cache:
        prof = profile or load_profile("xcell60_wang2019")
        res = simulate(prof, controller, make_scenario(scenario), seed=seed, control_dt_s=dt)
        _cache[key] = (res, sim_metrics(res))
    return _cache[key]


@pytest.mark.parametrize("dt", [0.02, 0.005])
@pytest.mark.parametrize("controller", ["bbs-gpio", "bbs-do"])
def test_nominal_tracking_is_asymptotic(controller, dt):
    res, m = run(controller, "wang2019-nominal", dt)
    assert not m["diverged"]
    late = res.t_s >= 30.0
    err = np.abs(res.ref_pos_ned_m[late] - res.x[late, 0:3])
    assert err.max() < 1e-4, err.max(axis=0)
    assert m["rms_error_yaw_after_30s_rad"] < 1e-6


@pytest.mark.parametrize("dt", [0.02, 0.005])
def test_paper_scenario_gpio_meets_bounds_and_beats_do(dt):
    _, g = run("bbs-gpio", "wang2019", dt)
    _, d = run("bbs-do", "wang2019", dt)
    assert not g["diverged"] and not d["diverged"]
    late_g = g["rms_error_after_30s_m"]
    assert late_g["x"] <= 0.015
    assert late_g["y"] <= 0.002
    assert late_g["z"] <= 0.002
    assert g["rms_error_yaw_after_30s_rad"] <= 0.005
    late_d = d["rms_error_after_30s_m"]
    assert late_d["y"] >= 5 * late_g["y"]
    assert late_d["z"] >= 5 * late_g["z"]
    assert d["rms_error_yaw_after_30s_rad"] >= 5 * g["rms_error_yaw_after_30s_rad"]
    for m in (g, d):
        assert m["max_abs_roll_rad"] < math.radians(30)
        assert m["max_abs_pitch_rad"] < math.radians(30)


def test_gpio_estimates_disturbances_better_than_do():
    """Seed 000 Figs. 7-9: the GPIO estimation errors are smaller than the DOs' (after 30 s)."""
    rg, _ = run("bbs-gpio", "wang2019")
    rd, _ = run("bbs-do", "wang2019")
    late = rg.t_s >= 30
    eg = np.sqrt(np.mean((rg.d_hat[late] - rg.d_true[late]) ** 2, axis=0))
    ed = np.sqrt(np.mean((rd.d_hat[late] - rd.d_true[late]) ** 2, axis=0))
    # d1 (dw), d2 (dr), d3 (du), d4 (dv): GPIO at least 2x better; d5/d6 are dominated by the
    # jumps of the ramp torque at 40 s and 70 s, which no observer can follow.
    assert np.all(eg[:4] * 2 < ed[:4]), (eg, ed)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_other_perturbation_seeds_stay_within_bounds(seed):
    _, g = run("bbs-gpio", "wang2019", seed=seed)
    assert not g["diverged"]
    assert g["rms_error_after_30s_m"]["y"] <= 0.002 and g["rms_error_after_30s_m"]["z"] <= 0.002
    assert g["rms_error_yaw_after_30s_rad"] <= 0.005


def test_input_saturation_is_respected_and_observers_do_not_wind_up(tmp_path):
    """With tight cyclic limits the law saturates; the applied input is what the observers see."""
    import yaml

    from heliflight.profile import PROFILE_DIR

    raw = yaml.safe_load((PROFILE_DIR / "xcell60_wang2019.yaml").read_text())
    raw["limits"]["input_min_rad"] = [-0.14, -0.14, -0.02, -0.35]
    raw["limits"]["input_max_rad"] = [0.12, 0.14, 0.02, 0.35]
    path = tmp_path / "tight.yaml"
    path.write_text(yaml.safe_dump(raw))
    prof = load_profile(path)
    res, m = run("bbs-gpio", "wang2019", profile=prof)
    assert m["saturation_time_fraction"]["lat"] > 0.0
    assert np.all(np.abs(res.u_rad[:, 2]) <= 0.02 + 1e-12)
    assert not m["diverged"]
    late = res.t_s >= 30
    # estimates stay those of the true lumped disturbance (computed with the applied input)
    assert np.sqrt(np.mean((res.d_hat[late, 4] - res.d_true[late, 4]) ** 2)) < 1.0
    assert m["rms_error_after_30s_m"]["y"] < 0.01


def test_observer_model_terms_match_applied_input():
    """h_i used for the next prediction equals the model terms with the input the actuators got."""
    from heliflight.control.registry import make_controller
    from heliflight.sim import estimate_from_state

    prof = load_profile("xcell60_wang2019")
    ctrl = make_controller("bbs-gpio", prof)
    ctrl.reset()
    ref = make_scenario("wang2019").trajectory(12.0)
    est = estimate_from_state(12.0, [0.1, 0.2, -3, 0.3, 0.1, -0.2, 0.05, -0.04, 0.3, 0.1, -0.2, 0.15])
    ctrl.update(est, ref, 0.02)
    ctrl.update(est, ref, 0.02)
    np.testing.assert_allclose(ctrl._h_prev, ctrl._model_terms(ctrl._x_prev, ctrl._u_prev), rtol=1e-12)
    ctrl.feedback_applied([0.0, 0.01, -0.01, 0.0])  # a mixer clipped the command
    np.testing.assert_allclose(ctrl._h_prev, ctrl._model_terms(ctrl._x_prev, [0.0, 0.01, -0.01, 0.0]))


def test_measurement_delay_pairs_measurements_with_the_input_acting_then():
    """With a known input-to-measurement delay the observers' model term h uses the input that
    acted at the measured instant (ZOH), not the newest command (the bridge sets the delay:
    telemetry latency + servo delay and lag)."""
    from heliflight.control.registry import make_controller
    from heliflight.sim import estimate_from_state

    prof = load_profile("xcell60_wang2019")
    ctrl = make_controller("bbs-gpio", prof)
    ctrl.reset()
    ctrl.set_measurement_delay(0.04)
    seen = []
    bank_update = ctrl._bank.update
    ctrl._bank.update = lambda meas, h, dt: (seen.append(list(h)), bank_update(meas, h, dt))[1]
    ref = make_scenario("wang2019").trajectory(12.0)
    dt = 0.01
    xs = [0.1, 0.2, -3, 0.3, 0.1, -0.2, 0.05, -0.04, 0.3, 0.1, -0.2, 0.15]
    applied = []
    for k in range(9):
        ctrl.update(estimate_from_state(k * dt, xs), ref, dt)
        u = [0.001 * k, 0.002 * k, -0.001 * k, 0.0005 * k]
        ctrl.feedback_applied(u)  # what the servos did from t = k dt
        applied.append(u)
    # update k (t = k dt) predicts over the previous interval, whose measurement is the state at
    # (k - 1) dt - 40 ms: the input applied at step k - 5 (zero before the history starts)
    for k in range(1, 9):
        u_then = applied[k - 5] if k >= 5 else [0.0, 0.0, 0.0, 0.0]
        np.testing.assert_allclose(seen[k - 1], ctrl._model_terms(xs, u_then), rtol=1e-12, atol=1e-15)
    ctrl.set_measurement_delay(0.0)
    ctrl.update(estimate_from_state(0.09, xs), ref, dt)
    np.testing.assert_allclose(seen[-1], ctrl._model_terms(xs, applied[-1]), rtol=1e-12)
    with pytest.raises(ValueError):
        ctrl.set_measurement_delay(-0.1)
