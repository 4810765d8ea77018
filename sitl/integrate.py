"""Fixed-step integration. Plants never integrate themselves.

``rk4_step`` is the classical 4th-order Runge-Kutta step on plain Python lists (the plant states
are small, and list arithmetic is several times faster than numpy for 12 states). A plant with
``advance(t, x, u, n, h)`` takes the n equal steps of ``integrate_zoh`` itself in compiled code
(the same RK4 operations; ``sitl.plants.wang2019_kernel``).
"""
from __future__ import annotations

from typing import Callable, Sequence

Deriv = Callable[[float, list, Sequence[float]], list]


def rk4_step(f: Deriv, t: float, x: list, u: Sequence[float], h: float) -> list:
    """One RK4 step of x' = f(t, x, u) with u held constant (zero-order hold)."""
    k1 = f(t, x, u)
    h2 = 0.5 * h
    k2 = f(t + h2, [xi + h2 * ki for xi, ki in zip(x, k1)], u)
    k3 = f(t + h2, [xi + h2 * ki for xi, ki in zip(x, k2)], u)
    k4 = f(t + h, [xi + h * ki for xi, ki in zip(x, k3)], u)
    h6 = h / 6.0
    return [xi + h6 * (a + 2.0 * (b + c) + d) for xi, a, b, c, d in zip(x, k1, k2, k3, k4)]


def integrate_zoh(f: Deriv, t: float, x: list, u: Sequence[float], duration: float, h_max: float) -> list:
    """Advance x over ``duration`` with u held, in equal RK4 steps no longer than ``h_max``."""
    n = max(1, int(round(duration / h_max + 0.4999999)))
    h = duration / n
    advance = getattr(f, "advance", None)
    if advance is not None:
        return advance(t, x, u, n, h)
    for i in range(n):
        x = rk4_step(f, t + i * h, x, u, h)
    return x
