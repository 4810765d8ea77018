"""The simulated autopilot's own controllers: the baseline the bridge's laws must beat.

A cascade like ArduPilot's guided mode (AC_PosControl -> AC_AttitudeControl -> rate PIDs):
    position P -> velocity PI (+ feed-forward) -> acceleration -> lean angles + thrust
    -> attitude P (ATC_ANG_*_P 4.5) -> body-rate PI with model feed-forward -> [dcol, dlon, dlat, dped].
The rate loop inverts the profile's hover-linearised seed-000 model (Wang et al. 2019, eq. 7) via
``heliflight.control.allocation`` for feed-forward (it cancels the rotor damping A Omega and the
collective-to-yaw coupling) and closes a PI on the rate error. Thrust: az = g + r33 Tm (eq. 7),
collective from Tm by the same model. Gains are per airframe under the profile's ``sitl:`` section.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, fields

from heliflight.control.allocation import LinearAllocation

G = 9.80665


@dataclass(frozen=True)
class ApGains:
    rate_kp_rp_1_s: float = 25.0  # roll/pitch rate P: desired angular accel per rate error
    rate_ki_rp_1_s2: float = 100.0
    rate_kp_yaw_1_s: float = 12.0
    rate_ki_yaw_1_s2: float = 30.0
    ang_p_rp_1_s: float = 4.5  # ArduPilot ATC_ANG_RLL_P / ATC_ANG_PIT_P default
    ang_p_yaw_1_s: float = 4.5  # ATC_ANG_YAW_P default
    pos_xy_p_1_s: float = 1.0  # PSC_POSXY_P default
    vel_xy_p_1_s: float = 1.5  # PSC_VELXY_P (heli-typical, below the multicopter 2.0)
    vel_xy_i_1_s2: float = 0.5
    pos_z_p_1_s: float = 1.0  # PSC_POSZ_P default
    vel_z_p_1_s: float = 3.0
    vel_z_i_1_s2: float = 1.5
    max_lean_rad: float = 0.35  # ~20 deg
    max_rate_rad_s: float = 3.0
    speed_xy_m_s: float = 5.0  # WPNAV_SPEED
    speed_up_m_s: float = 2.5  # WPNAV_SPEED_UP / PILOT_SPEED_UP
    speed_dn_m_s: float = 1.5  # WPNAV_SPEED_DN
    land_speed_m_s: float = 0.5  # LAND_SPEED

    @classmethod
    def from_sitl(cls, s, envelope=None) -> "ApGains":
        kw = {f.name: float(s[f.name]) for f in fields(cls) if f.name in s}
        if envelope is not None:
            kw.setdefault("max_rate_rad_s", float(envelope.max_rate_rad_s))
            kw.setdefault("max_lean_rad", min(cls.max_lean_rad, float(envelope.max_tilt_rad)))
        return cls(**kw)


@dataclass(frozen=True)
class RateResponse:
    """Closed rate-loop response of the firmware to GUIDED body-rate input, per axis (roll, pitch, yaw):
    a pure delay, then a second-order low-pass (natural frequency, damping), unit gain.

    Fitted (least squares, 0.5 rad/s doublets in hover, 10 ms samples) to ArduCopter-heli 4.5.7 SITL:
    delay 75 / 92 / 61 ms, wn 31.1 / 22.0 / 18.6 rad/s, zeta 0.31 / 0.23 / 0.39; fit RMS error
    0.16 / 0.15 / 0.11 of the step. The values here are that fit re-tuned (Nelder-Mead on the
    SITL's xcell60 rate response, servo model and rate PI in the loop, no telemetry latency) so the
    vehicle's rate, not just the reference, matches the firmware's mean doublet response: RMS error
    0.19 / 0.13 / 0.11 of the step over 1.2 s.
    """

    delay_s: tuple = (0.051, 0.072, 0.049)
    wn_rad_s: tuple = (29.7, 22.4, 20.0)
    zeta: tuple = (0.20, 0.23, 0.49)


FIRMWARE_RATE_RESPONSE = RateResponse()


class RateReference:
    """The firmware-like rate response as a reference model: delayed command -> second order."""

    def __init__(self, resp: RateResponse, dt_s: float):
        self.r = resp
        self.dt = dt_s
        self.active = False
        self._buf: list[deque] = []
        self._y = [0.0, 0.0, 0.0]
        self._yd = [0.0, 0.0, 0.0]

    def start(self, rates_now) -> None:
        self.active = True
        self._y = [float(v) for v in rates_now]
        self._yd = [0.0, 0.0, 0.0]
        self._buf = [deque([self._y[i]] * max(int(round(self.r.delay_s[i] / self.dt)), 1),
                           maxlen=max(int(round(self.r.delay_s[i] / self.dt)), 1)) for i in range(3)]

    def step(self, cmd) -> tuple[list[float], list[float]]:
        """One step: (reference rate, its derivative) per axis."""
        for i in range(3):
            u = self._buf[i][0]
            self._buf[i].append(float(cmd[i]))
            wn, z = self.r.wn_rad_s[i], self.r.zeta[i]
            ydd = wn * wn * (u - self._y[i]) - 2.0 * z * wn * self._yd[i]
            self._yd[i] += ydd * self.dt
            self._y[i] += self._yd[i] * self.dt
        return list(self._y), list(self._yd)


def _clip(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


class ApController:
    """Cascaded controllers on the autopilot's own estimate; pure apart from integrator state."""

    def __init__(self, alloc: LinearAllocation, gains: ApGains, dt_s: float):
        self.alloc = alloc
        self.g = gains
        self.dt = dt_s
        self.gravity = alloc.params.g_m_s2
        self.rate_ref = RateReference(FIRMWARE_RATE_RESPONSE, dt_s)
        self.reset()

    def firmware_rates(self, est, rates_cmd, dcol_rad: float) -> list[float]:
        """ArduPilot GUIDED body-rate input: the firmware's closed-loop rate response
        (``RateResponse``) as reference, tracked by the rate loop with its derivative as feed-forward."""
        if not self.rate_ref.active:
            self.rate_ref.start(est.rates_frd_rad_s)
        mr = self.g.max_rate_rad_s
        ref, ref_dot = self.rate_ref.step([_clip(float(v), -mr, mr) for v in rates_cmd])
        return self.rates(est, ref, dcol_rad, ref_dot)

    def reset(self) -> None:
        self._rate_i = [0.0, 0.0, 0.0]
        self._vel_i = [0.0, 0.0, 0.0]
        self._sat = (False, False, False, False)
        self.rate_ref.active = False

    def feedback_saturation(self, saturated) -> None:
        """Mixer limit flags (col, lon, lat, ped): integrators on those axes freeze."""
        self._sat = tuple(bool(s) for s in saturated)

    # -- rate loop ---------------------------------------------------------------------------

    def rates(self, est, rates_cmd, dcol_rad: float, rate_dot_ff=(0.0, 0.0, 0.0)) -> list[float]:
        """Body-rate PI with model feed-forward (+ an angular-acceleration feed-forward);
        ``dcol_rad`` is passed through."""
        g = self.g
        om = est.rates_frd_rad_s
        mr = g.max_rate_rad_s
        cmd = [_clip(float(v), -mr, mr) for v in rates_cmd]
        err = [c - o for c, o in zip(cmd, om)]
        kp = (g.rate_kp_rp_1_s, g.rate_kp_rp_1_s, g.rate_kp_yaw_1_s)
        ki = (g.rate_ki_rp_1_s2, g.rate_ki_rp_1_s2, g.rate_ki_yaw_1_s2)
        sat_axis = (self._sat[2], self._sat[1], self._sat[3])  # roll<-lat, pitch<-lon, yaw<-ped
        for i in range(3):
            if not sat_axis[i]:
                self._rate_i[i] = _clip(self._rate_i[i] + ki[i] * err[i] * self.dt, -50.0, 50.0)
        omega_dot = [kp[i] * err[i] + self._rate_i[i] + float(rate_dot_ff[i]) for i in range(3)]
        p = self.alloc.params
        w = est.vel_ned_m_s[2]
        tm = -p.g_m_s2 + p.z_w_1_s * w + p.z_col_m_rad_s2 * dcol_rad
        u_unsat, _ = self.alloc.inputs(tm, omega_dot, w, om)
        return [float(dcol_rad)] + [float(v) for v in u_unsat[1:]]

    # -- attitude loop -----------------------------------------------------------------------

    def attitude_rates(self, est, roll_rad: float, pitch_rad: float, yaw_rad: float, yaw_rate_ff: float = 0.0):
        """Euler-angle P -> body-rate command (inverse of H(Theta), seed 000 Sec. 2.3)."""
        g = self.g
        phi, th, psi = est.euler_rad
        e_phi = roll_rad - phi
        e_th = pitch_rad - th
        e_psi = math.remainder(yaw_rad - psi, 2.0 * math.pi)
        d_phi = g.ang_p_rp_1_s * e_phi
        d_th = g.ang_p_rp_1_s * e_th
        d_psi = g.ang_p_yaw_1_s * e_psi + yaw_rate_ff
        sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(th), math.cos(th)
        # Omega = H^-1 Theta':  p = phi' - s_theta psi', q = c_phi theta' + s_phi c_theta psi',
        # r = -s_phi theta' + c_phi c_theta psi'
        return [d_phi - st * d_psi, cf * d_th + sf * ct * d_psi, -sf * d_th + cf * ct * d_psi]

    def dcol_for_accel_z(self, est, acc_z_ned_m_s2: float) -> float:
        """Collective for a vertical NED acceleration at the current tilt (angle boost)."""
        phi, th, _ = est.euler_rad
        r33 = max(math.cos(phi) * math.cos(th), 0.5)
        tm = min((acc_z_ned_m_s2 - self.gravity) / r33, -0.2 * self.gravity)
        return float(self.alloc.dcol_for_thrust(tm, est.vel_ned_m_s[2]))

    # -- position / velocity loops -----------------------------------------------------------

    def velocity_z(self, est, vel_z_cmd: float, acc_ff: float = 0.0, limits_m_s: tuple | None = None) -> float:
        """Vertical velocity PI (NED, down positive) -> dcol; ``limits_m_s`` (up, down) replace
        WPNAV_SPEED_UP/DN (the pilot's PILOT_SPEED_UP/DN)."""
        g = self.g
        up, dn = limits_m_s if limits_m_s is not None else (g.speed_up_m_s, g.speed_dn_m_s)
        vz_cmd = _clip(vel_z_cmd, -up, dn)
        err = vz_cmd - est.vel_ned_m_s[2]
        if not self._sat[0]:
            self._vel_i[2] = _clip(self._vel_i[2] + g.vel_z_i_1_s2 * err * self.dt, -4.0, 4.0)
        acc = g.vel_z_p_1_s * err + self._vel_i[2] + acc_ff
        return self.dcol_for_accel_z(est, _clip(acc, -0.8 * self.gravity, 0.8 * self.gravity))

    def position(self, est, pos_ned_m, vel_ff=(0.0, 0.0, 0.0), acc_ff=(0.0, 0.0, 0.0),
                 yaw_rad: float | None = None, yaw_rate_ff: float = 0.0, vel_only: bool = False,
                 vz_limits_m_s: tuple | None = None) -> list[float]:
        """Full cascade to [dcol, dlon, dlat, dped]; ``vel_only`` skips the position P."""
        g = self.g
        p, v = est.pos_ned_m, est.vel_ned_m_s
        if vel_only:
            vcmd = [float(vel_ff[i]) for i in range(3)]
        else:
            vcmd = [g.pos_xy_p_1_s * (pos_ned_m[0] - p[0]) + vel_ff[0],
                    g.pos_xy_p_1_s * (pos_ned_m[1] - p[1]) + vel_ff[1],
                    g.pos_z_p_1_s * (pos_ned_m[2] - p[2]) + vel_ff[2]]
        sxy = math.hypot(vcmd[0], vcmd[1])
        if sxy > g.speed_xy_m_s:
            vcmd[0] *= g.speed_xy_m_s / sxy
            vcmd[1] *= g.speed_xy_m_s / sxy
        acc = [0.0, 0.0]
        for i in range(2):
            err = vcmd[i] - v[i]
            self._vel_i[i] = _clip(self._vel_i[i] + g.vel_xy_i_1_s2 * err * self.dt, -3.0, 3.0)
            acc[i] = g.vel_xy_p_1_s * err + self._vel_i[i] + acc_ff[i]
        dcol = self.velocity_z(est, vcmd[2], acc_ff[2], vz_limits_m_s)
        # lean angles for the horizontal acceleration (thrust vector tilt, yaw frame)
        amax = self.gravity * math.tan(g.max_lean_rad)
        an = math.hypot(acc[0], acc[1])
        if an > amax:
            acc = [a * amax / an for a in acc]
        psi = est.euler_rad[2]
        yaw_t = psi if yaw_rad is None else yaw_rad
        c, s = math.cos(psi), math.sin(psi)
        a_fwd = c * acc[0] + s * acc[1]
        a_right = -s * acc[0] + c * acc[1]
        pitch = math.atan2(-a_fwd, self.gravity)
        roll = math.atan2(a_right * math.cos(pitch), self.gravity)
        rates = self.attitude_rates(est, roll, pitch, yaw_t, yaw_rate_ff)
        return self.rates(est, rates, dcol)
