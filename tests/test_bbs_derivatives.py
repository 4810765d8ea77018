"""The analytic R1*' and Omega1*' of the BBS law against numerical derivatives along closed-loop runs.

1. Chain rule (exact part): with the disturbance estimates held at zero and the nominal plant
   without disturbances, R1*' and Omega1*' must equal the central difference of R1*, Omega1*
   along the plant's motion under the held input (including the implicit p', q' solve).
2. Named approximation: the GPIO derivative state xi_4 used for d_hat' against the numerical
   derivative of the estimate xi_3 along the paper's disturbed run.
"""
import numpy as np
import pytest

from heliflight.control.registry import make_controller
from heliflight.profile import load_profile
from heliflight.scenarios import make_scenario
from heliflight.sim import estimate_from_state
from sitl.integrate import integrate_zoh
from sitl.plants import make_plant


def _zero_estimates(ctrl):
    for ob in ctrl.observers.values():
        ob.x[ob.d_index:] = 0.0


@pytest.mark.parametrize("t_check", [3.0, 7.5, 12.0, 31.0, 55.0])
def test_virtual_control_derivatives_are_exact(t_check):
    prof = load_profile("xcell60_wang2019")
    sc = make_scenario("wang2019-nominal")
    plant = make_plant(prof)
    ctrl = make_controller("bbs-gpio", prof)
    ctrl.reset()
    dt = 0.02
    xs = plant.initial_state(sc.x0)
    t = 0.0
    while t < t_check - 1e-9:
        cmd = ctrl.update(estimate_from_state(t, xs), sc.trajectory(t), dt)
        xs = integrate_zoh(plant, t, xs, cmd.u_rad.tolist(), dt, 0.002)
        t += dt
    ctrl.update(estimate_from_state(t, xs), sc.trajectory(t), dt)
    _zero_estimates(ctrl)
    cmd = ctrl._law(xs, sc.trajectory(t))
    assert not any(cmd.saturated)
    rs, rsd, oms, omsd = (np.array(v) for v in ctrl.internals)
    h = 1e-4
    vals = []
    for sgn in (+1, -1):
        x_h = integrate_zoh(plant, t, xs, cmd.u_rad.tolist(), sgn * h, h) if sgn > 0 else _backward(plant, t, xs, cmd, h)
        ctrl._law(x_h, sc.trajectory(t + sgn * h))
        vals.append([np.array(v) for v in ctrl.internals])
    num_rsd = (vals[0][0] - vals[1][0]) / (2 * h)
    num_omsd = (vals[0][2] - vals[1][2]) / (2 * h)
    np.testing.assert_allclose(rsd, num_rsd, rtol=1e-5, atol=1e-8)
    np.testing.assert_allclose(omsd, num_omsd, rtol=1e-5, atol=1e-7)
    assert np.abs(omsd).max() > 0 or t_check < 7  # a non-trivial check once the eight begins


def _backward(plant, t, xs, cmd, h):
    """Integrate the plant backwards by h with the input held (RK4 with a negative step)."""
    from sitl.integrate import rk4_step

    return rk4_step(plant, t, xs, cmd.u_rad.tolist(), -h)


def test_gpio_derivative_state_matches_derivative_of_estimate():
    """xi_4 (used as d_hat') against d/dt of xi_3 on the disturbed paper run, after settling."""
    prof = load_profile("xcell60_wang2019")
    sc = make_scenario("wang2019")
    plant = make_plant(prof, np.random.default_rng(1), sc.perturb_fraction, sc.disturbance)
    ctrl = make_controller("bbs-gpio", prof)
    ctrl.reset()
    dt = 0.005
    xs = plant.initial_state(sc.x0)
    rec = []
    for k in range(int(60 / dt)):
        t = k * dt
        cmd = ctrl.update(estimate_from_state(t, xs), sc.trajectory(t), dt)
        rec.append([t] + [ctrl.observers[n].d_hat_derivative(j) for n in ("d1", "d3", "d4") for j in (0, 1)])
        xs = integrate_zoh(plant, t, xs, cmd.u_rad.tolist(), dt, 0.0025)
    a = np.array(rec)
    t = a[1:-1, 0]
    mask = ((t > 30) & (t < 39.5)) | ((t > 47) & (t < 59.5))  # settled, away from the taud2 reset at 40 s
    for c in (1, 3, 5):
        num = (a[2:, c] - a[:-2, c]) / (2 * dt)
        est = a[1:-1, c + 1]
        scale = np.abs(num[mask]).max()
        # measured: 2-9 % of the derivative's peak (the GPIO's own estimation error of d', the same size)
        assert np.abs(num[mask] - est[mask]).max() < 0.12 * scale, c
