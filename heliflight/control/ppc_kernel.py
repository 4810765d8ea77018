"""Compiled (numba) equation chain of the seed-003 law: the Chen NDOs and Steps 1-5 up to the specific
thrust and angular acceleration the allocation realises (``heliflight.control.allocation``); see ``heliflight.control.ppc`` for the derivation and the named approximations.

Pure: numbers in, numbers out; the law's states are arrays updated in place. The operations are
the former Python law's, in its order, without fastmath, so the outputs are the same to rounding
(tests/test_golden_outputs.py). The parts (performance function, error transformation, RBF
network, command filter) are the functions ``ppc``'s classes call too.

Packing (``PPCController`` builds these once, ``dsg`` once per step size):
- ``prm``: g, Zw, Zcol, Jx, Jy, Jz, A (3x3 row-major), B (3x4)
- ``gains``: k_p (3), k_v (3), k_zeta (2), k_psi, k_omega (3), NDO lambda_v (3), lambda_omega (3),
  tm_min_g, c_zeta_g, max_tilt_rad, max_rate_rad_s, RBF 1/b^2, gamma_v, sigma_v, gamma_omega, sigma_omega
- ``rho``: rho0 (3), rho_inf (3), rho0_yaw, rho_inf_yaw, decay (the prescribed envelope, eq. 17)
- ``dsg``: sampled rate model Phi (9), phi1(A dt)^-1 (9); command filter Phi (4), Gamma_u0 (2), Gamma_slope (2)
- ``st``: d_V_hat (3), d_O_hat (3), lumped V (3), lumped O (3), previous V (3), Omega (3), R e3 (3),
  applied input U (4, set by the caller), envelope left (1)
- filters ``fz`` (3, 2), ``fo`` (3, 3): rows y, y', previous sample
- ``s_prev`` (2, nodes): S(V), S(Omega) of the previous step (the networks share centres and width)
- ``out``: rates setpoint (3), Tm, angular acceleration request (3), non-finite input
"""
from __future__ import annotations

import math

import numpy as np
from heliflight.jit import njit

XI_MAX = 0.995  # |e/rho| is clamped here (atanh = 3.0) if the envelope is ever left
N_ST = 26
N_OUT = 8


@njit(cache=True)
def rho_derivs(rho0, rho_inf, decay_1_s, t_s):
    """(rho, rho', rho'') of rho(t) = (rho0 - rho_inf) e^(-l t) + rho_inf (seed 003 eq. 17)."""
    e = math.exp(-decay_1_s * max(t_s, 0.0))
    a = (rho0 - rho_inf) * e
    return a + rho_inf, -decay_1_s * a, decay_1_s**2 * a


@njit(cache=True)
def ppc_error(e, rho):
    """(xi, w, M) of the error transformation xi = e / rho, w = atanh(xi), M = 1 / (rho (1 - xi^2))."""
    xi = min(max(e / rho, -XI_MAX), XI_MAX)
    return xi, math.atanh(xi), 1.0 / (rho * (1.0 - xi * xi))


@njit(cache=True)
def rbf_basis(centres, inv_b2, x):
    """Gaussian basis s_j = exp(-|x - c_j|^2 / b^2)."""
    n, m = centres.shape
    s = np.empty(n)
    for j in range(n):
        acc = 0.0
        for i in range(m):
            d = centres[j, i] - x[i]
            acc += d * d
        s[j] = math.exp(-acc * inv_b2)
    return s


@njit(cache=True)
def rbf_adapt(w, s, err, k, sigma):
    """W += k (S err^T - sigma W) in place, k = dt Gamma (explicit Euler of eqs. 32/65)."""
    for j in range(w.shape[0]):
        for i in range(w.shape[1]):
            w[j, i] += k * (s[j] * err[i] - sigma * w[j, i])


@njit(cache=True)
def _rbf_out(s, w, i):
    acc = 0.0
    for j in range(s.size):
        acc += s[j] * w[j, i]
    return acc


@njit(cache=True)
def filter_step(f, u, dt, dsg, k):
    """Command filter over dt to the new sample ``u`` (first-order hold), in place; ``dsg[k:k+8]`` =
    Phi (row-major), Gamma_u0, Gamma_slope."""
    p00, p01, p10, p11 = dsg[k], dsg[k + 1], dsg[k + 2], dsg[k + 3]
    a0, a1, b0, b1 = dsg[k + 4], dsg[k + 5], dsg[k + 6], dsg[k + 7]
    for i in range(f.shape[1]):
        sl = (u[i] - f[2, i]) / dt
        y = p00 * f[0, i] + p01 * f[1, i] + a0 * f[2, i] + b0 * sl
        yd = p10 * f[0, i] + p11 * f[1, i] + a1 * f[2, i] + b1 * sl
        f[0, i], f[1, i], f[2, i] = y, yd, u[i]


@njit(cache=True)
def _filter_reset(f, u):
    for i in range(f.shape[1]):
        f[0, i], f[1, i], f[2, i] = u[i], 0.0, u[i]


@njit(cache=True)
def _observers(vel, rates, gam, s_v, dt, prm, gains, dsg, st, w_v, w_o, s_prev):
    """Chen NDOs with the applied input in the model: first-order filters of the model residuals."""
    g, zw, zcol, jx, jy, jz = prm[0], prm[1], prm[2], prm[3], prm[4], prm[5]
    u0, u1, u2, u3 = st[21], st[22], st[23], st[24]
    # V' model g e3 + gamma Tm + W_V^T S(V) at the previous and the current state, input held
    tm0 = -g + zw * st[14] + zcol * u0
    tm1 = -g + zw * vel[2] + zcol * u0
    for i in range(3):
        h0 = st[18 + i] * tm0 + (g if i == 2 else 0.0) + _rbf_out(s_prev[0], w_v, i)
        h1 = gam[i] * tm1 + (g if i == 2 else 0.0) + _rbf_out(s_v, w_v, i)
        raw = (vel[i] - st[12 + i]) / dt - 0.5 * (h0 + h1)
        a = math.exp(-gains[12 + i] * dt)
        st[i] = a * st[i] + (1.0 - a) * raw
    p, q, r = st[15], st[16], st[17]
    gyro = ((jy - jz) / jx * q * r, (jz - jx) / jy * p * r, (jx - jy) / jz * p * q)  # -J^-1 (O x J O)
    tmp = np.empty(3)
    for i in range(3):
        po = dsg[3 * i] * p + dsg[3 * i + 1] * q + dsg[3 * i + 2] * r
        tmp[i] = (rates[i] - po) / dt
    for i in range(3):
        b = 15 + 4 * i
        forced = prm[b] * u0 + prm[b + 1] * u1 + prm[b + 2] * u2 + prm[b + 3] * u3 + gyro[i] + _rbf_out(s_prev[1], w_o, i)
        raw_o = dsg[9 + 3 * i] * tmp[0] + dsg[10 + 3 * i] * tmp[1] + dsg[11 + 3 * i] * tmp[2]
        a = math.exp(-gains[15 + i] * dt)
        st[3 + i] = a * st[3 + i] + (1.0 - a) * (raw_o - forced)


@njit(cache=True)
def law(pos, vel, euler, rates, P, yaw_ref, t, dt, first, prm, gains, rho, dsg, st, fz, fo,  # noqa: C901
        centres, w_v, w_o, s_prev, out):
    """One step: observers (not on the first), Steps 1-5, adaptation (not on the first)."""
    for a in (pos, vel, euler, rates):
        for v in a:
            if not math.isfinite(v):
                out[7] = 1.0
                return
    out[7] = 0.0
    g = prm[0]
    phi, th, psi = euler[0], euler[1], euler[2]
    sf, cf, st_, ct, sp, cp = math.sin(phi), math.cos(phi), math.sin(th), math.cos(th), math.sin(psi), math.cos(psi)
    r11, r12, r13 = ct * cp, sf * st_ * cp - cf * sp, cf * st_ * cp + sf * sp
    r21, r22, r23 = ct * sp, sf * st_ * sp + cf * cp, cf * st_ * sp - sf * cp
    r33 = cf * ct
    gam = (r13, r23, r33)
    inv_b2 = gains[22]
    s_v = rbf_basis(centres, inv_b2, vel)
    s_o = rbf_basis(centres, inv_b2, rates)
    if not first:
        _observers(vel, rates, gam, s_v, dt, prm, gains, dsg, st, w_v, w_o, s_prev)

    # Step 1: position, prescribed performance
    xi, w, M, dv = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    a_d = np.empty(3)
    for i in range(3):
        rho_i, rho_d, rho_dd = rho_derivs(rho[i], rho[3 + i], rho[8], t)
        e = pos[i] - P[0, i]
        if abs(e) >= rho_i:
            st[25] = 1.0
        xi[i], w[i], M[i] = ppc_error(e, rho_i)
        kp = gains[i] * rho[3 + i]
        v_d = P[1, i] + rho_d * xi[i] - kp * w[i]
        xi_d = (vel[i] - P[1, i] - rho_d * xi[i]) / rho_i
        w_d = xi_d / (1.0 - xi[i] * xi[i])
        v_d_dot = P[2, i] + rho_dd * xi[i] + rho_d * xi_d - kp * w_d
        # Step 2: desired specific force
        dv[i] = vel[i] - v_d
        st[6 + i] = _rbf_out(s_v, w_v, i) + st[i]  # lumped V uncertainty W_V^T S(V) + d_V_hat
        a_d[i] = v_d_dot - gains[3 + i] * dv[i] - rho[3 + i] ** 2 * M[i] * w[i] - st[6 + i]
    a_d[2] -= g
    tm = min(a_d[2] / r33, -gains[18] * g)
    zd0, zd1 = a_d[0] / tm, a_d[1] / tm
    n = math.hypot(zd0, zd1)
    s_max = math.sin(gains[20])
    if n > s_max:
        zd0, zd1 = zd0 * (s_max / n), zd1 * (s_max / n)
    # Step 3: reduced attitude zeta = [r13, r23], zeta' = Z [p, q]
    dz0, dz1 = r13 - zd0, r23 - zd1
    zeta_d = np.array([zd0, zd1])
    if first:
        _filter_reset(fz, zeta_d)
    else:
        filter_step(fz, zeta_d, dt, dsg, 18)
    z00, z01, z10, z11 = -r12, r11, -r22, r21
    c_z = gains[19] * g
    b0 = fz[1, 0] - gains[6] * dz0 - tm * dv[0] / c_z
    b1 = fz[1, 1] - gains[7] * dz1 - tm * dv[1] / c_z
    det = z00 * z11 - z01 * z10
    p_d, q_d = (z11 * b0 - z01 * b1) / det, (z00 * b1 - z10 * b0) / det  # Z^-1 b
    # Step 4: yaw, prescribed performance
    rho_y, rho_y_d, _ = rho_derivs(rho[6], rho[7], rho[8], t)
    e_y = (psi - yaw_ref[0] + math.pi) % (2 * math.pi) - math.pi
    if abs(e_y) >= rho_y:
        st[25] = 1.0
    xi_y, w_y, M_y = ppc_error(e_y, rho_y)
    c_y = rho[7] ** 2
    psi_dot_d = yaw_ref[1] + rho_y_d * xi_y - gains[8] * rho[7] * w_y
    r_d = (ct * psi_dot_d - sf * rates[1]) / cf
    # Step 5: angular rates -> angular acceleration
    lim = gains[21]
    om_d = np.array([min(max(p_d, -lim), lim), min(max(q_d, -lim), lim), min(max(r_d, -lim), lim)])
    if first:
        _filter_reset(fo, om_d)
    else:
        filter_step(fo, om_d, dt, dsg, 18)
    cross = (c_z * z00 * dz0 + c_z * z10 * dz1, c_z * z01 * dz0 + c_z * z11 * dz1,  # c_zeta Z^T dzeta
             c_y * M_y * (cf / ct) * w_y)
    d_om, alpha = np.empty(3), np.empty(3)
    for i in range(3):
        d_om[i] = rates[i] - om_d[i]
        alpha[i] = fo[1, i] - gains[9 + i] * d_om[i] - cross[i]
        st[9 + i] = _rbf_out(s_o, w_o, i) + st[3 + i]  # lumped Omega uncertainty W_O^T S(Omega) + d_O_hat
    for i in range(3):  # the angular acceleration asked of the allocation: phi1(A dt)^-1 alpha - lumped
        out[4 + i] = dsg[9 + 3 * i] * alpha[0] + dsg[10 + 3 * i] * alpha[1] + dsg[11 + 3 * i] * alpha[2] - st[9 + i]
    out[0], out[1], out[2] = om_d[0], om_d[1], om_d[2]
    out[3] = tm
    # adaptation (sigma-modification), driven by the velocity and rate errors
    if not first:
        rbf_adapt(w_v, s_v, dv, dt * gains[23], gains[24])
        rbf_adapt(w_o, s_o, d_om, dt * gains[25], gains[26])
    for i in range(3):
        st[12 + i], st[15 + i], st[18 + i] = vel[i], rates[i], gam[i]
    s_prev[0, :] = s_v
    s_prev[1, :] = s_o
