"""Compiled (numba) seed-000 dynamics and RK4 over a zero-order-hold interval, for offline speed.

The arithmetic is ``sitl.plants.wang2019.Wang2019Plant.__call__`` and ``sitl.integrate`` operation
for operation (no fastmath), so results equal the Python path to rounding (tests compare them).
External force: ``f_ext`` (body FRD, N; wind drag) is added to Fd at every stage when ``has_f``;
without it the arithmetic is unchanged (bit-identical outputs).
Disturbances: seed 000's profile (``sitl.disturbances.Wang2019Disturbance``, optionally scaled by
``sitl.disturbance_scaling.ScaledDisturbance``) is evaluated in the kernel from its parameters
(``DIST_WANG2019``); any other disturbance function is tabulated in Python at the kernel's stage
times and passed in (``DIST_TABLE``); ``DIST_NONE`` adds nothing.

Parameter vector ``prm`` (``pack_params``): g, m, Jx, Jy, Jz, Zw, Zcol, A (3x3 row-major), B (3x4).
"""
from __future__ import annotations

import math

import numpy as np
from heliflight.jit import njit

DIST_NONE, DIST_WANG2019, DIST_TABLE = 0, 1, 2
N_PARAMS = 28


def pack_params(p) -> np.ndarray:
    """``Wang2019Params`` -> the kernel's parameter vector."""
    return np.array([p.g_m_s2, p.mass_kg, *p.inertia_kg_m2, p.z_w_1_s, p.z_col_m_rad_s2,
                     *(v for row in p.a_1_s for v in row), *(v for row in p.b_1_s2 for v in row)], dtype=float)


@njit(cache=True)
def wang2019_disturbance(t, dp, out):
    """seed 000's six disturbances at t (sitl.disturbances.Wang2019Disturbance, same operations).

    dp = [t_start, T1, T2, T3, scale, force_scale, torque_scale, scaled (0/1)]."""
    ts = dp[0]
    if t < ts:
        for i in range(6):
            out[i] = 0.0
        return
    s = dp[4]
    out[0] = s * (5.0 * math.sin(math.pi * (t - ts) / 20.0))
    out[1] = s * (-2.0 * math.sin(math.pi * (t - ts) / 15.0))
    t1 = dp[1]
    tau = (t - ts) % t1
    if tau < 0.5 * t1:
        f3 = -(0.02 * (tau - 0.25 * t1) ** 2 - 4.5)
    else:
        f3 = 0.02 * (tau - 0.75 * t1) ** 2 - 4.5
    out[2] = s * f3
    T = dp[2]
    tau = (t - ts) % T
    if tau < T / 6:
        l1 = 0.1 * tau
    elif tau < T / 3:
        l1 = 1.0
    elif tau < 2 * T / 3:
        l1 = -0.1 * (tau - T / 2)
    elif tau < 5 * T / 6:
        l1 = -1.0
    else:
        l1 = 0.1 * (tau - T)
    out[3] = s * l1
    t3 = dp[3]
    tau = (t - ts) % t3
    out[4] = s * (0.2 * tau if tau < 2.0 * t3 / 3.0 else 0.0)
    out[5] = s * math.sin(math.pi * (t - ts) / 10.0)
    if dp[7] != 0.0:
        for i in range(3):
            out[i] = dp[5] * out[i]
            out[3 + i] = dp[6] * out[3 + i]


@njit(cache=True)
def deriv(x, u, prm, have_d, d, out):
    """x' of seed 000 eq. (7) into ``out``; ``d`` = (Fd[3], tau_d[3]) when ``have_d``."""
    g = prm[0]
    jx, jy, jz = prm[2], prm[3], prm[4]
    a11, a12, a13, a21, a22, a23, a31, a32, a33 = prm[7], prm[8], prm[9], prm[10], prm[11], prm[12], prm[13], prm[14], prm[15]
    vx, vy, vz = x[3], x[4], x[5]
    phi, th, psi = x[6], x[7], x[8]
    p, q, r = x[9], x[10], x[11]
    ucol, ulon, ulat, uped = u[0], u[1], u[2], u[3]
    sf, cf = math.sin(phi), math.cos(phi)
    st, ct = math.sin(th), math.cos(th)
    sp, cp = math.sin(psi), math.cos(psi)
    r13 = cf * st * cp + sf * sp
    r23 = cf * st * sp - sf * cp
    r33 = cf * ct
    tm = -g + prm[5] * vz + prm[6] * ucol
    ax = r13 * tm
    ay = r23 * tm
    az = g + r33 * tm
    pd = (jy - jz) / jx * q * r + a11 * p + a12 * q + a13 * r
    qd = (jz - jx) / jy * p * r + a21 * p + a22 * q + a23 * r
    rd = (jx - jy) / jz * p * q + a31 * p + a32 * q + a33 * r
    pd += prm[16] * ucol + prm[17] * ulon + prm[18] * ulat + prm[19] * uped
    qd += prm[20] * ucol + prm[21] * ulon + prm[22] * ulat + prm[23] * uped
    rd += prm[24] * ucol + prm[25] * ulon + prm[26] * ulat + prm[27] * uped
    if have_d:
        fx, fy, fz, lx, my, nz = d[0], d[1], d[2], d[3], d[4], d[5]
        m = prm[1]
        r11, r21, r31 = ct * cp, ct * sp, -st
        r12 = sf * st * cp - cf * sp
        r22 = sf * st * sp + cf * cp
        r32 = sf * ct
        ax += (r11 * fx + r12 * fy + r13 * fz) / m
        ay += (r21 * fx + r22 * fy + r23 * fz) / m
        az += (r31 * fx + r32 * fy + r33 * fz) / m
        pd += lx / jx
        qd += my / jy
        rd += nz / jz
    tt = st / ct
    out[0] = vx
    out[1] = vy
    out[2] = vz
    out[3] = ax
    out[4] = ay
    out[5] = az
    out[6] = p + sf * tt * q + cf * tt * r
    out[7] = cf * q - sf * r
    out[8] = (sf * q + cf * r) / ct
    out[9] = pd
    out[10] = qd
    out[11] = rd


@njit(cache=True)
def _stage_d(mode, t, dp, table, i, j, has_f, f_ext, d):
    if mode == DIST_WANG2019:
        wang2019_disturbance(t, dp, d)
    elif mode == DIST_TABLE:
        for c in range(6):
            d[c] = table[i, j, c]
    if has_f:
        for c in range(3):
            d[c] = f_ext[c] if mode == DIST_NONE else d[c] + f_ext[c]


@njit(cache=True)
def advance(t, x0, u, n, h, prm, mode, dp, table, has_f, f_ext):
    """n RK4 steps of length h from (t, x0) with u held (sitl.integrate.integrate_zoh's steps).

    ``table[i, j]``: the disturbance at stage time j (t_i, t_i + h/2, t_i + h) of step i (DIST_TABLE);
    ``f_ext``: a body force held over the interval (when ``has_f``)."""
    x = x0.copy()
    k1 = np.empty(12)
    k2 = np.empty(12)
    k3 = np.empty(12)
    k4 = np.empty(12)
    xt = np.empty(12)
    d = np.zeros(6)
    have_d = mode != DIST_NONE or has_f
    h2 = 0.5 * h
    h6 = h / 6.0
    for i in range(n):
        ti = t + i * h
        _stage_d(mode, ti, dp, table, i, 0, has_f, f_ext, d)
        deriv(x, u, prm, have_d, d, k1)
        for c in range(12):
            xt[c] = x[c] + h2 * k1[c]
        _stage_d(mode, ti + h2, dp, table, i, 1, has_f, f_ext, d)
        deriv(xt, u, prm, have_d, d, k2)
        for c in range(12):
            xt[c] = x[c] + h2 * k2[c]
        deriv(xt, u, prm, have_d, d, k3)
        for c in range(12):
            xt[c] = x[c] + h * k3[c]
        _stage_d(mode, ti + h, dp, table, i, 2, has_f, f_ext, d)
        deriv(xt, u, prm, have_d, d, k4)
        for c in range(12):
            x[c] = x[c] + h6 * (k1[c] + 2.0 * (k2[c] + k3[c]) + k4[c])
    return x


@njit(cache=True)
def lumped_disturbances(t, x, u, prm, nominal, mode, dp, d_now, has_f, f_ext):
    """seed 000's d1..d6 seen with the nominal model: (true x') - (nominal x' without disturbance)."""
    d = np.zeros(6)
    if mode == DIST_WANG2019:
        wang2019_disturbance(t, dp, d)
    elif mode == DIST_TABLE:
        for c in range(6):
            d[c] = d_now[c]
    if has_f:
        for c in range(3):
            d[c] += f_ext[c]
    xd = np.empty(12)
    hn = np.empty(12)
    deriv(x, u, prm, mode != DIST_NONE or has_f, d, xd)
    deriv(x, u, nominal, False, d, hn)
    out = np.empty(6)
    for c, k in enumerate((5, 11, 3, 4, 9, 10)):
        out[c] = xd[k] - hn[k]
    return out
