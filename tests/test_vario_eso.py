"""Han's nonlinear ESO (seed 002 eqs. 16-23) on known signals, at the control steps 0.005-0.02 s."""
import math

import numpy as np
import pytest

from heliflight.control.eso import NonlinearESO, fal
from heliflight.control.observers import _gpio_design


def test_fal():
    assert fal(0.04, 0.5, 0.1) == pytest.approx(0.04 / 0.1**0.5)  # linear inside delta
    assert fal(-0.4, 0.5, 0.1) == pytest.approx(-(0.4**0.5))
    assert fal(0.1, 0.5, 0.1) == pytest.approx(0.1**0.5)  # continuous at delta


def chain_run(dt, n=5, bw=50.0, f=lambda t: 2.0 * math.sin(t), u=lambda t: math.cos(3 * t), T=8.0, x0_err=0.0, delta=0.1):
    """Plant y^(n-1) = f + u integrated finely (u held per step); returns (t, eso.x, true states)."""
    eso = NonlinearESO(n, bw, 0.5, delta)
    x = np.zeros(n - 1)
    eso.reset([x0_err] + [0.0] * (n - 1))
    sub = 20
    out = []
    t = 0.0
    for _ in range(int(round(T / dt))):
        uk = u(t)
        for _ in range(sub):
            h = dt / sub
            a = f(t + 0.5 * h) + uk
            m = n - 1  # exact propagation of the chain with y^(m) = a held over h
            x = np.array([sum(x[i + k] * h**k / math.factorial(k) for k in range(m - i)) + a * h ** (m - i) / math.factorial(m - i) for i in range(m)])
            t += h
        eso.update(x[0], uk, dt)
        out.append((t, eso.x.copy(), np.append(x, f(t))))
    return out


@pytest.mark.parametrize("dt", [0.005, 0.01, 0.02])
def test_position_eso_estimates_derivatives_and_disturbance(dt):
    out = chain_run(dt)
    late = [(xe, xt) for t, xe, xt in out if t > 2.0]
    err = np.max([np.abs(xe - xt) for xe, xt in late], axis=0)
    # derivatives y', y'', y''' and f = 2 sin t; f lags by ~ n f' / w0 = 5 * 2 / 50 = 0.2
    assert err[0] < 1e-4 and err[1] < 1e-3 and err[2] < 0.02 and err[3] < 0.1
    assert err[4] < 0.25


@pytest.mark.parametrize("dt", [0.005, 0.02])
def test_constant_disturbance_is_recovered_exactly(dt):
    out = chain_run(dt, f=lambda t: 0.7, T=3.0)
    assert out[-1][1][-1] == pytest.approx(0.7, abs=1e-3)


def test_yaw_eso_from_large_initial_error():
    # 3-state ESO at 25 rad/s, delta 0.02: starts 0.5 rad off (deep in fal's nonlinear region)
    out = chain_run(0.02, n=3, bw=25.0, f=lambda t: 0.3, u=lambda t: 0.0, T=4.0, x0_err=0.5, delta=0.02)
    t, xe, xt = out[-1]
    np.testing.assert_allclose(xe, xt, atol=2e-3)
    assert max(abs(xe[0] - xt[0]) for _, xe, xt in out) < 0.6  # no peaking beyond the initial error


@pytest.mark.parametrize("dt", [0.005, 0.01, 0.02])
def test_linear_region_poles_are_the_bandwidth_mapped_exactly(dt):
    eso = NonlinearESO(5, 50.0)
    phi, _, ell = _gpio_design(5, 3, eso.gains, dt)
    c = np.zeros(5)
    c[0] = 1.0
    err_dyn = (np.eye(5) - np.outer(ell, c)) @ phi
    z = np.linalg.eigvals(err_dyn)
    assert np.max(np.abs(z)) == pytest.approx(math.exp(-50.0 * dt), rel=0.05)
