"""GPIO (12)/(14) and DO (46) on known signals: exactness, poles, continuous-time agreement."""
import math

import numpy as np
import pytest

from heliflight.control.observers import GPIO, NonlinearDO, _gpio_design

D1_GAINS = [10, 49, 118, 159, 114, 34]
D5_GAINS = [11, 40, 48]


def _run_type12(gains, d_coef, dt, t_end=40.0):
    """X'' = h + d with h = sin t and d a polynomial (coefficients low to high); exact samples."""
    d = np.polynomial.Polynomial(d_coef)
    # X = -sin t + t + P2(t) where P2'' = d   (X(0)=0, X'(0)=0 since -cos 0 + 1 = 0)
    p2 = d.integ(2)
    obs = GPIO(12, gains)
    obs.reset([0.0, 0.0])
    n = int(round(t_end / dt))
    for k in range(1, n + 1):
        t = k * dt
        h_prev = math.sin((k - 1) * dt)  # ZOH input over the step (the plant sees the same)
        obs.update(_x_zoh_cache(t, dt, p2), h_prev, dt)
    return obs, d, t_end


_cache = {}


def _x_zoh_cache(t, dt, p2):
    """Position at t for X'' = h_zoh + d, h_zoh = sin(t_k) held on [t_k, t_k+1): closed form."""
    key = (id(p2), dt)
    st = _cache.setdefault(key, {"k": 0, "x": 0.0, "v": 0.0})
    k = int(round(t / dt))
    while st["k"] < k:
        tk = st["k"] * dt
        h = math.sin(tk)
        st["x"] += st["v"] * dt + 0.5 * h * dt * dt
        st["v"] += h * dt
        st["k"] += 1
    return st["x"] + p2(t) - p2(0.0) - p2.deriv()(0.0) * t


@pytest.mark.parametrize("dt", [0.02, 0.005])
@pytest.mark.parametrize("coef", [[0.7], [0.5, 0.3], [0.5, 0.3, 0.1]], ids=["constant", "ramp", "parabola"])
def test_gpio12_converges_on_polynomials(coef, dt):
    _cache.clear()
    obs, d, t = _run_type12(D1_GAINS, coef, dt)
    truth = [d(t), d.deriv(1)(t), d.deriv(2)(t), d.deriv(3)(t)]
    for k, true in enumerate(truth):
        est = obs.d_hat_derivative(k)
        assert abs(est - true) <= 1e-3 * max(1.0, abs(true)), (k, est, true)


@pytest.mark.parametrize("dt", [0.02, 0.005])
@pytest.mark.parametrize("coef", [[0.4], [0.4, -0.2]], ids=["constant", "ramp"])
def test_gpio14_order3_converges(coef, dt):
    """X' = h + d, h = cos t (held), order 3 models d up to a ramp (l = 2)."""
    d = np.polynomial.Polynomial(coef)
    obs = GPIO(14, D5_GAINS)
    obs.reset([0.0])
    x = 0.0
    p1 = d.integ(1)
    n = int(round(30.0 / dt))
    for k in range(1, n + 1):
        h = math.cos((k - 1) * dt)
        x += h * dt
        obs.update(x + p1(k * dt), h, dt)
    t = n * dt
    assert obs.d_hat == pytest.approx(d(t), abs=1e-3 * max(1, abs(d(t))))
    assert obs.d_hat_derivative(1) == pytest.approx(d.deriv()(t), abs=1e-3)


def test_gpio14_order6_tracks_parabola():
    d = np.polynomial.Polynomial([0.1, 0.2, -0.05])
    obs = GPIO(14, [10, 48, 115, 154, 110, 32])
    obs.reset([0.0])
    dt = 0.02
    for k in range(1, 1501):
        obs.update(d.integ(1)(k * dt), 0.0, dt)
    t = 1500 * dt
    for k in range(3):
        assert obs.d_hat_derivative(k) == pytest.approx(d.deriv(k)(t), rel=1e-3, abs=1e-6)


@pytest.mark.parametrize("dt", [0.02, 0.005, 0.001])
def test_gpio_discrete_poles_are_mapped_continuous_poles(dt):
    n = len(D1_GAINS)
    phi, _, ell = _gpio_design(n, 1, tuple(float(g) for g in D1_GAINS), dt)
    c = np.zeros(n)
    c[0] = 1.0
    z = np.linalg.eigvals((np.eye(n) - np.outer(ell, c)) @ phi)
    s = np.sort_complex(np.log(z) / dt)
    expected = np.sort_complex(np.roots([1.0] + D1_GAINS))
    np.testing.assert_allclose(s, expected, rtol=1e-6, atol=1e-6)


def test_gpio_matches_continuous_gpio_on_a_sine():
    """Discrete GPIO at the paper's 0.02 s step against the continuous eq. (12) integrated finely."""
    gains = np.array(D1_GAINS, dtype=float)
    n = len(gains)

    def d(t):
        return 0.5 * math.sin(0.4 * t)

    def x_true(t):  # X'' = d, X(0) = X'(0) = 0
        return 0.5 * (t / 0.4 - math.sin(0.4 * t) / 0.16)

    def cont_rhs(t, xi):
        e = x_true(t) - xi[0]
        dx = np.zeros(n)
        dx[:-1] = xi[1:]
        return dx + gains * e

    xi = np.zeros(n)
    h = 1e-3
    dt = 0.02
    disc = GPIO(12, D1_GAINS)
    disc.reset([0.0, 0.0])
    errs = []
    for k in range(1, 1501):
        t0 = (k - 1) * dt
        for j in range(20):
            t = t0 + j * h
            k1 = cont_rhs(t, xi)
            k2 = cont_rhs(t + h / 2, xi + h / 2 * k1)
            k3 = cont_rhs(t + h / 2, xi + h / 2 * k2)
            k4 = cont_rhs(t + h, xi + h * k3)
            xi = xi + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        disc.update(x_true(k * dt), 0.0, dt)
        if k * dt > 15:
            errs.append(disc.d_hat - xi[2])
    # discrete and continuous GPIO agree to 2 % of the sine's 0.5 amplitude ...
    assert max(abs(e) for e in errs) < 0.01
    # ... and both estimate a sine (not a polynomial: Remark 4, bounded error) to a few percent
    assert abs(disc.d_hat - d(1500 * dt)) < 0.03


def test_do_lags_a_ramp_by_slope_over_lambda():
    """Remark 7: the first-order DO tracks a ramp d = c t with a constant lag c / lambda."""
    lam, c, dt = 2.0, 0.3, 0.02
    do = NonlinearDO(lam)
    v = 0.0
    do.update(v, 0.0, dt)
    for k in range(1, 1501):
        t = k * dt
        v = 0.5 * c * t * t  # X2' = d = c t, h = 0
        do.update(v, 0.0, dt)
    lag = c * t - do.d_hat
    assert lag == pytest.approx(c / lam, rel=0.01)
    assert do.d_hat_derivative(1) == 0.0


def test_do_converges_on_constant():
    do = NonlinearDO(4.0)
    for k in range(0, 500):
        do.update(1.5 * k * 0.02 + 0.1 * k * 0.02, 0.1, 0.02)  # X2' = h + d, h = 0.1, d = 1.5
    assert do.d_hat == pytest.approx(1.5, rel=1e-6)


def test_gpio_rejects_unstable_gains_and_bad_dt():
    with pytest.raises(ValueError, match="Hurwitz"):
        GPIO(12, [1, -2, 3])
    obs = GPIO(14, D5_GAINS)
    obs.update(0.0, 0.0, 0.02)
    with pytest.raises(ValueError, match="positive"):
        obs.update(0.0, 0.0, 0.0)
