"""Compiled (numba) equation chain of the composite BBS law, seed 000 eqs. (22), (26)-(27), (30),
(33), (36); see ``heliflight.control.bbs`` for the derivation and the named approximations.

Pure: numbers in, numbers out. The operations are the former Python law's, in its order, without
fastmath, so the outputs are the same to rounding (tests/test_golden_outputs.py).

Packing (``BBSController`` builds these once):
- ``prm``: g, Zw, Zcol, Jx, Jy, Jz, A (3x3 row-major), B (3x4), B1^-1 (2x2 row-major)
- ``gains``: k_z, k_w, k_psi, k_r, k_p1 (2), k_v1 (2), k_r1 (2), k_omega1 (2)
- ``dh``: d1, d1', d1'', d3, d3', d3'', d4, d4', d4'', d2, d5, d6
- ``out``: u (4), u_unsat (4), rates setpoint p*, q*, r* (3), Tm, saturated (4), next observer
  model terms h1..h6 (6), R1* (2), R1*' (2), Omega1* (2), Omega1*' (2)
"""
from __future__ import annotations

import math

from heliflight.jit import njit

N_OUT = 30


@njit(cache=True)
def law(xs, P, psr, dh, prm, gains, umin, umax, out):  # noqa: C901 (one equation chain)
    g, zw, zcol, jx, jy, jz = prm[0], prm[1], prm[2], prm[3], prm[4], prm[5]
    A00, A01, A02, A10, A11, A12, A20, A21, A22 = prm[6], prm[7], prm[8], prm[9], prm[10], prm[11], prm[12], prm[13], prm[14]
    B00, B01, B02 = prm[15], prm[16], prm[17]
    B10, B11, B12 = prm[19], prm[20], prm[21]
    B20, B21, B22, B23 = prm[23], prm[24], prm[25], prm[26]
    bi00, bi01, bi10, bi11 = prm[27], prm[28], prm[29], prm[30]
    k_z, k_w, k_psi, k_r = gains[0], gains[1], gains[2], gains[3]
    x, y, z, u, v, w = xs[0], xs[1], xs[2], xs[3], xs[4], xs[5]
    phi, th, psi, p, q, r = xs[6], xs[7], xs[8], xs[9], xs[10], xs[11]
    d1, d1d, d1dd = dh[0], dh[1], dh[2]
    d2, d5, d6 = dh[9], dh[10], dh[11]

    sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(th), math.cos(th)
    sp, cp = math.sin(psi), math.cos(psi)
    r11, r12, r13 = ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp
    r21, r22, r23 = ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp
    r31, r32, r33 = -st, sf * ct, cf * ct
    # R' = R S(Omega) (seed 000, after eq. 7)
    r11d, r12d, r13d = r12 * r - r13 * q, -r11 * r + r13 * p, r11 * q - r12 * p
    r21d, r22d, r23d = r22 * r - r23 * q, -r21 * r + r23 * p, r21 * q - r22 * p
    r31d, r32d, r33d = r32 * r - r33 * q, -r31 * r + r33 * p, r31 * q - r32 * p

    # ---- altitude, eq. (22) ----
    ez, ew = P[0, 2] - z, P[1, 2] - w
    Q = P[2, 2] - g - d1 + k_z * ez + k_w * ew
    dcol_u = Q / (zcol * r33) + (g - zw * w) / zcol
    dcol = min(max(dcol_u, umin[0]), umax[0])
    col_free = dcol == dcol_u
    tm = -g + zw * w + zcol * dcol
    wd = g + r33 * tm + d1
    ewd = P[2, 2] - wd
    if col_free:  # Tm = Q / r33
        Qd = P[3, 2] - d1d + k_z * ew + k_w * ewd
        tmd = (Qd - tm * r33d) / r33
    else:
        tmd = zw * wd
    wdd = r33d * tm + r33 * tmd + d1d
    ewdd = P[3, 2] - wdd
    r33dd0 = r31d * q - r32d * p  # r33'' = r33dd0 + (r31 q' - r32 p')
    if col_free:
        Qdd = P[4, 2] - d1dd + k_z * ewd + k_w * ewdd
        tmdd0 = (Qdd - 2.0 * tmd * r33d - tm * r33dd0) / r33
        c_tm = -tm / r33  # Tm'' = tmdd0 + c_tm (r31 q' - r32 p')
    else:
        tmdd0, c_tm = zw * wdd, 0.0

    # ---- horizontal, eqs. (30), (33), (36), axis i = 0 (x), 1 (y) ----
    S0 = S1 = Sd00 = Sd01 = cS0 = cS1 = eR0 = eR1 = 0.0
    for i in range(2):
        pos = x if i == 0 else y
        vel = u if i == 0 else v
        R1 = r13 if i == 0 else r23
        R1d = r13d if i == 0 else r23d
        dV, dVd, dVdd = dh[3 + 3 * i], dh[4 + 3 * i], dh[5 + 3 * i]
        kp, kv, kR = gains[4 + i], gains[6 + i], gains[8 + i]
        eP = P[0, i] - pos
        eV = P[1, i] - vel
        v1d = R1 * tm + dV  # model V1'
        eVd = P[2, i] - v1d
        N = P[2, i] - dV + kv * eV + kp * eP
        Nd = P[3, i] - dVd + kv * eVd + kp * eV
        rs = N / tm
        rsd = (Nd - rs * tmd) / tm
        v1dd = R1d * tm + R1 * tmd + dVd
        eVdd = P[3, i] - v1dd
        Ndd = P[4, i] - dVdd + kv * eVdd + kp * eVd
        rsdd0 = (Ndd - 2.0 * rsd * tmd - rs * tmdd0) / tm
        crs = -rs * c_tm / tm  # R1*'' = rsdd0 + crs (r31 q' - r32 p')
        er = rs - R1
        erd = rsd - R1d
        s_ = rsd + kR * er + (eV + eP) * tm / 5.0
        sd0 = rsdd0 + kR * erd + (eVd + eV) * tm / 5.0 + (eV + eP) * tmd / 5.0
        out[22 + i] = rs
        out[24 + i] = rsd
        if i == 0:
            S0, Sd00, cS0, eR0 = s_, sd0, crs, er
        else:
            S1, Sd01, cS1, eR1 = s_, sd0, crs, er
    # H1 = [[-r12, r11], [-r22, r21]], det H1 = r33
    det = -r12 * r21 + r11 * r22
    h00, h01, h10, h11 = r21 / det, -r11 / det, r22 / det, -r12 / det
    oms0, oms1 = h00 * S0 + h01 * S1, h10 * S0 + h11 * S1
    # H1' Omega1*
    hdo0, hdo1 = -r12d * oms0 + r11d * oms1, -r22d * oms0 + r21d * oms1
    t0, t1 = Sd00 - hdo0, Sd01 - hdo1
    a0, a1 = h00 * t0 + h01 * t1, h10 * t0 + h11 * t1
    m0, m1 = h00 * cS0 + h01 * cS1, h10 * cS0 + h11 * cS1
    eO0, eO1 = oms0 - p, oms1 - q
    # (36): desired Omega1' = Omega1*' + kOmega eOmega + H1^T eR1
    b0 = a0 + gains[10] * eO0 + (-r12 * eR0 - r22 * eR1)
    b1 = a1 + gains[11] * eO1 + (r11 * eR0 + r21 * eR1)
    # Omega1' = b + m s with s = r31 q' - r32 p' (exact solve of the U1 self-dependence)
    gb = -r32 * b0 + r31 * b1
    gm = -r32 * m0 + r31 * m1
    s_impl = gb / (1.0 - gm)
    omd0, omd1 = b0 + m0 * s_impl, b1 + m1 * s_impl
    f10, f11 = (jy - jz) / jx * q * r, (jz - jx) / jy * p * r
    rhs0 = omd0 - f10 - (A00 * p + A01 * q + A02 * r) - B00 * dcol - d5
    rhs1 = omd1 - f11 - (A10 * p + A11 * q + A12 * r) - B10 * dcol - d6
    dlon_u = bi00 * rhs0 + bi01 * rhs1
    dlat_u = bi10 * rhs0 + bi11 * rhs1
    dlon = min(max(dlon_u, umin[1]), umax[1])
    dlat = min(max(dlat_u, umin[2]), umax[2])

    # ---- yaw, eqs. (26)-(27) ----
    tt = st / ct
    phid = p + sf * tt * q + cf * tt * r
    thd = cf * q - sf * r
    psid = (sf * q + cf * r) / ct
    eps = (psr[0] - psi + math.pi) % (2.0 * math.pi) - math.pi
    epsd = psr[1] - psid
    ka, kb = ct / cf, sf / cf
    kad = (-st * thd * cf + ct * sf * phid) / (cf * cf)
    kbd = phid / (cf * cf)
    # q' from the model with the applied cyclic
    qd = f11 + A10 * p + A11 * q + A12 * r + B10 * dcol + B11 * dlon + B12 * dlat + d6
    base = psr[1] + k_psi * eps
    r_star = ka * base - kb * q
    r_star_d = kad * base + ka * (psr[2] + k_psi * epsd) - kbd * q - kb * qd
    e_r = r_star - r
    nr_terms = A20 * p + A21 * q + A22 * r + B20 * dcol + B21 * dlon + B22 * dlat
    dped_u = (r_star_d + (jy - jx) / jz * p * q - nr_terms - d2 + (cf / ct) * eps + k_r * e_r) / B23
    dped = min(max(dped_u, umin[3]), umax[3])

    # known model terms h_i with the applied input, for the next observer prediction
    pd_model = f10 + A00 * p + A01 * q + A02 * r + B00 * dcol + B01 * dlon + B02 * dlat
    qd_model = qd - d6
    rd_model = (jx - jy) / jz * p * q + nr_terms + B23 * dped
    out[0], out[1], out[2], out[3] = dcol, dlon, dlat, dped
    out[4], out[5], out[6], out[7] = dcol_u, dlon_u, dlat_u, dped_u
    out[8], out[9], out[10], out[11] = oms0, oms1, r_star, tm
    out[12] = 0.0 if col_free else 1.0
    out[13] = 1.0 if dlon != dlon_u else 0.0
    out[14] = 1.0 if dlat != dlat_u else 0.0
    out[15] = 1.0 if dped != dped_u else 0.0
    out[16], out[17], out[18] = g + r33 * tm, rd_model, r13 * tm
    out[19], out[20], out[21] = r23 * tm, pd_model, qd_model
    out[26], out[27] = oms0, oms1
    out[28], out[29] = a0 + m0 * s_impl, a1 + m1 * s_impl
