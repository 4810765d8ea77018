"""Rate-loop-aware wrapper for rates output: a law flies the autopilot's identified rate loop.

In rates output the law's virtual rate controls (p*, q*, r*; seed 000 eqs. 26, 33) go to the
autopilot's closed rate loop, which the law assumes instantaneous. On ArduCopter-heli 4.5.7 the
identified loop (``heliflight identify``, docs/identify.md) is y = K wn^2/(s^2 + 2 zeta wn s + wn^2)
e^(-sT) u with T = 70-95 ms and zeta = 0.23-0.25 at wn = 22-30 rad/s: around the law's attitude gain
(k_r1 ~ 10 1/s) the delay costs ~45 deg of phase and the resonance peak 1/(2 zeta) ~ 2 brings the
angle loop to its stability limit (the oscillation and tilt trip of the issue).

Design, from the identified model (``controllers.rateloop`` of the profile; parts 1-2 act on what
the law sends and sees of the rate loop, 3-6 on the state and reference it is handed):
1. Damping prefilter (model inversion of the resonance): the sent command is
   u = C(s) u* with C(s) = (s^2 + 2 zeta wn s + wn^2) / (K (s^2 + 2 zeta_d wn s + wn^2)), so the
   autopilot's loop seen by the law becomes wn^2 / (s^2 + 2 zeta_d wn s + wn^2) e^(-sT), zeta_d = 0.7
   (a notch at the resonance; Tischler & Remple ch. 11 equivalent systems; the standard
   "command shaping" around a lightly damped mode).
2. Smith predictor for the delay (Smith 1957; Astrom & Hagglund, *Advanced PID Control*, sec. 7.5):
   the model of 1. runs without delay on the law's commands (y0); the law is handed the state
   predicted T ahead: body rates Omega + y0(t) - y0(t - T), attitude + H(Theta) int_{t-T}^{t} y0
   (the rotation already commanded but not yet seen), velocity and position advanced over T by
   the thrust commands of the last T, each over its own cycle (``_thrust_effect``). The law's observers then see no input-to-output lag, so they do not
   read it as a disturbance (the GPIO's d-hat-dot terms in p*, q* are what diverged).
3. Bias-free velocity (complementary filter, e.g. Higgins 1975): the law's velocity is the
   telemetry's with its low-frequency disagreement with the position's derivative removed,
   p_hat' = v - b + k1 (p - p_hat), b' = -k2 (p - p_hat), k1 = 2 zeta_b w_b, k2 = w_b^2
   (``vel_bias_bw_rad_s`` = w_b, zeta_b = 0.7). Measured on the firmware: LOCAL_POSITION_NED's
   velocity holds a steady (-0.013, +0.013) m/s while the position stands still, and the BBS
   law's steady state turns a velocity bias b into a position offset of ~0.8 b.
4. Acceleration bias of the prediction: its model g e3 + R(Theta) T e3 gets the low-pass
   (``acc_bias_tau_s``) of its disagreement with the measured acceleration added; in hover the tail
   rotor's side force (the firmware hovers at 3.3 deg roll) is not in it and read as 0.046 m/s of
   predicted lateral velocity.
5. The reference advanced by the same horizon T, to go with the state predicted T ahead
   (otherwise a lag of T on every moving reference): with the smoother of 6., the smoother run on
   over T; without it, the Taylor series on the reference's derivatives 0..4.
6. A limit of the law's rate command (``rate_max_rad_s``), applied before 1. and 2. so the model
   integrates what is sent, an optional slope limit (``accel_max_rad_s2``), and a reference
   smoother (``ref_smooth_rad_s``): a 4th-order filter with full feed-forward whose error decays
   as (s + a)^4, so the figure eight's velocity steps become a smooth catch-up instead of a
   saturating rate-command spike (the roll limit cycle and tilt trip measured on the firmware).
   On ArduCopter-heli the limit must leave room for what the firmware adds: GUIDED body rates are
   integrated into an attitude target that its angle P chases, so a vehicle lagging the command
   gets up to +1.2 rad/s more (measured), and the swashplate limits the roll-pitch vector
   (H_CYC_MAX 2500: |(roll, pitch) out| <= 0.556, AP_MotorsHeli_Single; the rate loop's
   feed-forward ATC_RAT_*_FF is ~0.2 per rad/s). With 1.5 rad/s per axis the figure eight in wind
   went into a 1 Hz roll-pitch limit cycle at the swash limit (tilt failsafe, four boots); 1.0
   flies it. A lower limit is itself a hazard: a position loop whose demand stays above a rate
   limit for long builds up a rate-limited limit cycle (measured on our SITL's firmware-like loop).
   The smoother keeps the demand near it: a velocity step dV gives a feed-forward tilt rate of
   ~0.73 dV a^2 / g (1.94 rad/s for the figure eight's 1.05 m/s at a = 5, 1.24 at 4), so the
   bandwidth is 4 rad/s. The slope limit is left off: set to the firmware's ATC_ACCEL_*_MAX
   (10.5 rad/s^2) with the 1.0 limit it tripped the tilt failsafe on our SITL's loop.
7. Servo level (``servo_gain_rad_s_per_rad`` set; ``--output actuators``): the helicopter's own
   servo -> rate response is the loop. ArduPilot's SIM_Helicopter.cpp rotor (flapping b1s' = -p
   - b1s / tf + Lflt ctrl / tf, p' = Lb1s b1s) is a rate command by itself: p -> (Lflt / tf) ctrl
   through a 2nd order (wn = sqrt(Lb1s) 60 rad/s roll, 25 pitch), the tail rotor a first order
   (2.96 1/s), all behind its 50 ms servo buffer. ``heliflight identify --output actuators`` fits
   exactly that per axis (K rad/s per rad of blade pitch, wn, zeta, delay, bias; ``gain`` 1 then).
   The sent rate becomes the servo U_j = (sent_i - bias_i) / K_i (p <- dlat, q <- dlon, r <-
   dped); the collective stays the law's. No rate feedback at servo level: the rotor's own
   damping is not cancelled, so the delay only costs what 1.-2. already handle.
8. The wrapped law's own rate-loop model: a law that leads its rate setpoint for a first-order
   loop (AFLC and AADRC, ``rate_loop_tau_s``: the identified raw loop's delay + 2 zeta / wn) is
   told the loop it drives inside the wrapper, the shaped one of 1. with its delay removed by 2.:
   tau = 2 zeta_d / wn (the first-order equivalent of wn^2 / (s^2 + 2 zeta_d wn s + wn^2)), plus
   the delay without the predictor. Otherwise the delay is compensated twice (measured on our
   SITL's firmware-like loop: AADRC's x error 0.019 m against 0.0003 m, a lead of 1.8x on pitch).
9. Bandwidth separation of an extended state observer (AADRC's ``eso_bandwidth_pos_rad_s`` and
   ``eso_bandwidth_yaw_rad_s``): the ESO reads whatever its law's model lacks as disturbance, and
   the law models the shaped loop as the first-order lag of 8., which is wrong near wn. So the
   ESO must stay below it: bandwidth <= ``ESO_SEPARATION`` wn (the slower of roll and pitch for
   the position chains), checked at construction. Measured: on our SITL's firmware-like loop
   (pitch wn 22.4 rad/s, no noise) 10-15 rad/s hover within 1.5 mm, 20-30 rad/s oscillate, 40 and
   the paper's 50 diverge; on the firmware 50 trips the tilt failsafe at 0.9 s and 10 hovers
   (docs/identify.md).
10. Bumpless take-over: a law with disturbance observers (``set_initial_disturbance``, the BBS laws)
   starts them at the disturbances that make the attitude at take-over a hover (``trim_disturbance``)
   instead of zero (seed 000 Remark 8's zeros): otherwise the vehicle's trim tilt (3.3 deg of roll
   for the tail rotor, 6 deg into a 3 m/s wind) reads as an attitude error and the first request
   is -0.7 rad/s of roll at 0.09 rad of roll trim (the firmware profile, offline; -0.2 with it).
The wrapped law's control law is unchanged (composition). Bandwidth separation is checked at construction,
conservatively, against the *raw* identified loop with its delay (no credit for 1. and 2.): the
law's attitude loop k / s around K wn^2 / (s^2 + 2 zeta wn s + wn^2) e^(-sT) must keep a phase
margin of at least ``MIN_PHASE_MARGIN_DEG`` (``angle_loop_phase_margin_deg``). The firmware's loop
is not linear (GUIDED body rates are integrated into an attitude target that its angle P then
chases, behind ATC_ACCEL_*_MAX slew limits: AC_AttitudeControl::input_rate_bf_roll_pitch_yaw),
so the predictor's nominal gain in margin is not relied on: measured, k_r1 = 10 diverged with
the prefilter and predictor, k_r1 = 4 held (docs/identify.md). ``heliflight identify`` lowers the
BBS laws' k_r1 to ``max_attitude_gain`` (60 deg) when writing a profile.
"""
from __future__ import annotations

import cmath
import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.linalg import expm  # at import, not in the first cycle (a cold import takes ~0.7 s)

from heliflight.control.registry import WRAPPABLE
from heliflight.frames import rotation_body_to_ned
from heliflight.types import ControlCommand, Reference, StateEstimate

MIN_PHASE_MARGIN_DEG = 45.0
SERVO_OF_AXIS = (2, 1, 3)  # servo level: p <- dlat, q <- dlon, r <- dped (seed 000 eq. 6)
PROFILE_PHASE_MARGIN_DEG = 60.0  # what `heliflight identify` designs k_r1 for
ESO_SEPARATION = 0.5  # an ESO's bandwidth / the natural frequency of the loop its law takes as first order


def zoh_second_order(gain: float, wn: float, zeta: float, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH step of x' = [[0, 1], [-wn^2, -2 zeta wn]] x + [0, gain wn^2] u: (Ad 2x2, Bd 2)."""
    if abs(zeta - 1.0) < 1e-6:
        zeta = 1.0 + 1e-6
    root = cmath.sqrt(zeta * zeta - 1.0)
    l1, l2 = wn * (-zeta + root), wn * (-zeta - root)
    e1, e2 = cmath.exp(l1 * dt_s), cmath.exp(l2 * dt_s)
    c0 = ((l1 * e2 - l2 * e1) / (l1 - l2)).real
    c1 = ((e1 - e2) / (l1 - l2)).real
    ad = np.array([[c0, c1], [-wn * wn * c1, c0 - 2.0 * zeta * wn * c1]])
    g = gain * wn * wn
    bd = np.array([(-2.0 * zeta / wn * c1 - (ad[1, 1] - 1.0) / (wn * wn)) * g, c1 * g])
    return ad, bd


def angle_loop_phase_margin_deg(k_1_s: float, wn: float, zeta: float, delay_s: float = 0.0) -> float:
    """Phase margin of L(s) = k/s * wn^2/(s^2 + 2 zeta wn s + wn^2) * e^(-s delay)."""
    w = np.logspace(-2, 3, 4000)
    s = 1j * w
    L = k_1_s / s * wn * wn / (s * s + 2 * zeta * wn * s + wn * wn) * np.exp(-s * delay_s)
    mag = np.abs(L)
    i = int(np.argmax(mag < 1.0))
    if mag[i] >= 1.0:
        return -180.0
    return float(180.0 + np.degrees(np.unwrap(np.angle(L))[i]))


def max_eso_bandwidth(wn_rad_s) -> tuple[float, float]:
    """Largest (position, yaw) ESO bandwidth (rad/s) for a law flying the shaped loop of natural
    frequencies ``wn_rad_s`` (roll, pitch, yaw): ``ESO_SEPARATION`` times the slowest axis each chain
    goes through (9. above)."""
    return ESO_SEPARATION * min(float(wn_rad_s[0]), float(wn_rad_s[1])), ESO_SEPARATION * float(wn_rad_s[2])


def max_attitude_gain(wn: float, zeta: float, delay_s: float, pm_deg: float = PROFILE_PHASE_MARGIN_DEG) -> float:
    """Largest k (1/s) with ``angle_loop_phase_margin_deg(k, wn, zeta, delay_s) >= pm_deg`` (bisection)."""
    lo, hi = 0.01, 200.0
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        if angle_loop_phase_margin_deg(mid, wn, zeta, delay_s) >= pm_deg:
            lo = mid
        else:
            hi = mid
    return lo


@dataclass
class _Axis:
    """Per-axis prefilter (notch) and delay-free model states."""

    notch_x: np.ndarray
    model_x: np.ndarray


def _taylor_shift(d: np.ndarray, tau) -> np.ndarray:
    """Derivatives 0..m-1 per row of ``d`` (axes x derivatives) moved ``tau`` ahead (per axis) on
    their Taylor series: out_k = sum_{j >= k} d_j tau^(j-k) / (j-k)!."""
    tau = np.broadcast_to(np.asarray(tau, float), d.shape[:1])
    out = np.array(d, float, copy=True)
    m = d.shape[1]
    for k in range(m):
        acc, f = np.zeros(d.shape[0]), np.ones(d.shape[0])
        for j in range(k, m):
            acc = acc + d[:, j] * f
            f = f * tau / (j - k + 1)
        out[:, k] = acc
    return out


def _smoother_transition(a: float, tau_s: float) -> np.ndarray:
    """expm(M tau) of the smoother's chain x0..x3 (x3' = r4 + sum_k c_k (r_k - x_k), c from (s + a)^4)
    driven by a reference on its Taylor series r0..r4 (r_k' = r_k+1, r4 constant): 9 x 9."""
    c = (a ** 4, 4 * a ** 3, 6 * a * a, 4 * a)
    m = np.zeros((9, 9))
    for k in range(3):
        m[k, k + 1] = 1.0
        m[4 + k, 5 + k] = 1.0
    m[7, 8] = 1.0
    m[3, 8] = 1.0
    for k in range(4):
        m[3, k] -= c[k]
        m[3, 4 + k] += c[k]
    return expm(m * tau_s)


class RateLoopController:
    """Wraps a rates-output law with the damping prefilter and Smith predictor described above."""

    def __init__(self, inner, gain, wn_rad_s, zeta, delay_s, zeta_target: float = 0.7, predict: str = "smith",
                 g_m_s2: float = 9.81, name: str = "rateloop", accel_max_rad_s2=(math.inf, math.inf, math.inf),
                 vel_bias_bw_rad_s: float = 0.0, acc_bias_tau_s: float = 0.0,
                 rate_max_rad_s=(math.inf, math.inf, math.inf), ref_smooth_rad_s: float = 0.0,
                 ref_smooth_z_rad_s: float | None = None,
                 servo_gain_rad_s_per_rad=None, servo_bias_rad_s=(0.0, 0.0, 0.0), warm_start: bool = True):
        self.inner = inner
        self.name = name
        self.k = np.asarray(gain, float)
        self.wn = np.asarray(wn_rad_s, float)
        self.zeta = np.asarray(zeta, float)
        self.delay_s = np.asarray(delay_s, float)
        self.zeta_d = float(zeta_target)
        self.predict = predict
        self.accel_max = np.asarray(accel_max_rad_s2, float)
        self.rate_max = np.asarray(rate_max_rad_s, float)
        self.ref_smooth = float(ref_smooth_rad_s)
        a_z = self.ref_smooth if ref_smooth_z_rad_s is None or self.ref_smooth <= 0 else float(ref_smooth_z_rad_s)
        self._smooth_a = np.array([self.ref_smooth, self.ref_smooth, a_z, self.ref_smooth])  # x, y, z, yaw
        self.g = float(g_m_s2)
        self.vel_bias_bw = float(vel_bias_bw_rad_s)
        self.acc_bias_tau_s = float(acc_bias_tau_s)
        self.measurement_delay_s = 0.0
        self.servo_k = None if servo_gain_rad_s_per_rad is None else np.asarray(servo_gain_rad_s_per_rad, float)
        self.servo_bias = np.asarray(servo_bias_rad_s, float)
        self.warm_start = bool(warm_start)
        self._ahead_key: tuple | None = None  # horizon of the cached transition matrices (_smoother_ahead)
        self._ahead = np.zeros((4, 9, 9))
        self._prepare_ahead()
        if hasattr(inner, "set_rate_loop_tau"):  # 8. above: the law's lead is for the loop it now drives
            inner.set_rate_loop_tau(2.0 * self.zeta_d / self.wn + (0.0 if predict == "smith" else self.delay_s))
        self.reset()

    @classmethod
    def from_profile(cls, profile, name: str = "rateloop") -> "RateLoopController":
        from heliflight.control.registry import make_controller

        s = profile.gains(name)
        inner = make_controller(s.law, profile)
        ctrl = cls(inner, s.gain, s.wn_rad_s, s.zeta, s.delay_s, s.zeta_target, s.predict,
                   g_m_s2=getattr(profile.physics, "gravity_m_s2", 9.81), name=name,
                   accel_max_rad_s2=s.accel_max_rad_s2, vel_bias_bw_rad_s=s.vel_bias_bw_rad_s,
                   acc_bias_tau_s=s.acc_bias_tau_s, rate_max_rad_s=s.rate_max_rad_s,
                   ref_smooth_rad_s=s.ref_smooth_rad_s, ref_smooth_z_rad_s=s.ref_smooth_z_rad_s,
                   servo_gain_rad_s_per_rad=s.servo_gain_rad_s_per_rad,
                   servo_bias_rad_s=(0.0, 0.0, 0.0) if s.servo_bias_rad_s is None else s.servo_bias_rad_s)
        _check_eso_bandwidth(profile, s.law, ctrl.wn)
        k_att = _attitude_gains(profile, s.law)
        for i, ax in enumerate(("roll", "pitch")):
            if k_att is None:
                break
            pm = angle_loop_phase_margin_deg(k_att[i], float(ctrl.wn[i]), float(ctrl.zeta[i]), float(ctrl.delay_s[i]))
            if pm < MIN_PHASE_MARGIN_DEG:
                from heliflight.profile import ProfileError
                raise ProfileError(
                    f"{profile.source_path}: controllers.{s.law} attitude gain {k_att[i]:g} 1/s ({ax}) leaves "
                    f"{pm:.0f} deg phase margin around the identified {ax} rate loop (wn {ctrl.wn[i]:g} rad/s, "
                    f"zeta {ctrl.zeta[i]:g}, delay {ctrl.delay_s[i]:g} s); need >= {MIN_PHASE_MARGIN_DEG:g} deg: "
                    f"lower it to <= {max_attitude_gain(ctrl.wn[i], ctrl.zeta[i], ctrl.delay_s[i], MIN_PHASE_MARGIN_DEG):.1f}")
        return ctrl

    # -- controller interface --------------------------------------------------------------

    def reset(self) -> None:
        self.inner.reset()
        self.axes = [_Axis(np.zeros(2), np.zeros(2)) for _ in range(3)]
        self._hist: list[tuple[float, np.ndarray]] = []  # (t_s, delay-free model output y0)
        self._thrust_hist: list[tuple[float, float]] = []  # (t_s, thrust command m/s^2) of the cycles sent
        self._t_prev: float | None = None
        self._thrust = -self.g
        self._started = False
        self._u_prev = np.zeros(3)
        self._p_hat: np.ndarray | None = None  # complementary filter: position, velocity bias
        self.vel_bias_ned_m_s = np.zeros(3)
        self.acc_bias_ned_m_s2 = np.zeros(3)
        self._v_prev: tuple[float, np.ndarray] | None = None
        self._ref_x: np.ndarray | None = None  # smoothed reference: 4 derivatives x 4 axes (n, e, d, yaw)
        self._ref_t: float | None = None
        self._inner_u: np.ndarray | None = None

    def set_measurement_delay(self, delay_s: float) -> None:
        self.measurement_delay_s = float(delay_s)
        self._prepare_ahead()
        if hasattr(self.inner, "set_measurement_delay"):
            self.inner.set_measurement_delay(delay_s)

    def feedback_applied(self, u_applied_rad) -> None:
        if not hasattr(self.inner, "feedback_applied"):
            return
        if self.servo_k is not None and self._inner_u is not None:
            # servo level: the law applied its collective; its cyclic and pedal are its own (as in
            # rates output), not the servos that realise its rate command
            u = np.array(self._inner_u, float)
            u[0] = float(u_applied_rad[0])
            u_applied_rad = u
        self.inner.feedback_applied(u_applied_rad)

    def observer_status(self):
        return self.inner.observer_status()

    def __getattr__(self, k):  # diagnostics of the wrapped law (internals, observers)
        if k == "inner":
            raise AttributeError(k)
        return getattr(self.inner, k)

    # -- internals -----------------------------------------------------------------------

    def _y0_at(self, t_s: float) -> np.ndarray:
        """Delay-free model output at t_s (held; zero before the history)."""
        h = self._hist
        if not h or t_s < h[0][0]:
            return np.zeros(3) if not h else h[0][1]
        lo, hi = 0, len(h) - 1
        while lo < hi:
            mid = (lo + hi + 1) // 2
            if h[mid][0] <= t_s:
                lo = mid
            else:
                hi = mid - 1
        return h[lo][1]

    def _acc_model_ned(self, euler_rad: np.ndarray) -> np.ndarray:
        """Specific force of the last thrust command in NED plus gravity (the prediction's model)."""
        return np.array([0.0, 0.0, self.g]) + rotation_body_to_ned(*euler_rad) @ np.array([0.0, 0.0, self._thrust])

    def _thrust_effect(self, euler_rad: np.ndarray, t: float, horizon_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Velocity and position the thrust commands of the last ``horizon_s`` add before the
        telemetry shows them: int a ds and int a (t - s) ds over [t - T, t], each command held
        from its cycle to the next (a = the model of ``_acc_model_ned`` + its bias). The newest
        command counts for its one cycle, not for the whole horizon: held over T, its weight in
        the predicted velocity makes the heave loop's gain per cycle (k_w + DO) T, above 1 for the
        VARIO (17.5 + 8.7 1/s, T 45 ms), which then alternated cycle by cycle (on the firmware)."""
        rot = rotation_body_to_ned(*euler_rad)
        start = t - horizon_s

        def acc(thrust: float) -> np.ndarray:
            return np.array([0.0, 0.0, self.g]) + rot @ np.array([0.0, 0.0, thrust]) + self.acc_bias_ned_m_s2

        dv, dp = np.zeros(3), np.zeros(3)
        t_end = t
        for t_j, thrust in reversed(self._thrust_hist):
            s0 = max(t_j, start)
            if t_end > s0:
                a = acc(thrust)
                dv += a * (t_end - s0)
                dp += a * ((t - s0) ** 2 - (t - t_end) ** 2) / 2.0
            t_end = min(t_end, t_j)
            if t_j <= start:
                break
        if t_end > start:  # before the first command: the thrust the wrapper started with
            a = acc(self._thrust_hist[0][1] if self._thrust_hist else self._thrust)
            dv += a * (t_end - start)
            dp += a * ((t - start) ** 2 - (t - t_end) ** 2) / 2.0
        return dv, dp

    def _debiased(self, est: StateEstimate) -> StateEstimate:
        """Velocity without its low-frequency disagreement with the position (3. above); the
        acceleration model's bias updated from the measured velocity's change."""
        t, p, v = est.t_s, est.pos_ned_m, est.vel_ned_m_s
        if self._v_prev is not None and self.acc_bias_tau_s > 0.0:
            h = t - self._v_prev[0]
            if 1e-4 <= h <= 0.1:
                a_meas = (v - self._v_prev[1]) / h
                w = h / (self.acc_bias_tau_s + h)
                self.acc_bias_ned_m_s2 += w * (a_meas - self._acc_model_ned(est.euler_rad) - self.acc_bias_ned_m_s2)
        self._v_prev = (t, v.copy())
        if self.vel_bias_bw <= 0.0:
            return est
        if self._p_hat is None:
            self._p_hat, self._t_bias = p.copy(), t
            return est
        h = min(max(t - self._t_bias, 0.0), 0.1)
        self._t_bias = t
        wb = self.vel_bias_bw
        innov = p - self._p_hat
        self._p_hat = self._p_hat + h * (v - self.vel_bias_ned_m_s + 2.0 * 0.7 * wb * innov)
        self.vel_bias_ned_m_s = self.vel_bias_ned_m_s - h * wb * wb * innov
        return replace(est, vel_ned_m_s=v - self.vel_bias_ned_m_s)

    def _predicted(self, est: StateEstimate) -> StateEstimate:
        t = est.t_s
        horizon = self.delay_s + self.measurement_delay_s
        y_now = self._hist[-1][1] if self._hist else np.zeros(3)
        d_rates = np.array([y_now[i] - self._y0_at(t - horizon[i])[i] for i in range(3)])
        d_body = np.zeros(3)
        for i in range(3):  # int_{t-T}^{t} y0 (rectangles on the stored steps)
            acc, t_end = 0.0, t
            for th, yh in reversed(self._hist):
                t_start = max(th, t - horizon[i])
                if t_end > t_start:
                    acc += yh[i] * (t_end - t_start)
                t_end = th
                if th <= t - horizon[i]:
                    break
            d_body[i] = acc
        phi, th_, _ = est.euler_rad
        tt, sf, cf = math.tan(th_), math.sin(phi), math.cos(phi)
        H = np.array([[1.0, sf * tt, cf * tt], [0.0, cf, -sf], [0.0, sf / math.cos(th_), cf / math.cos(th_)]])
        euler = est.euler_rad + H @ d_body
        T = float(np.mean(horizon[:2]))
        dv, dp = self._thrust_effect(est.euler_rad, t, T)
        vel = est.vel_ned_m_s + dv
        pos = est.pos_ned_m + est.vel_ned_m_s * T + dp
        return replace(est, pos_ned_m=pos, vel_ned_m_s=vel, euler_rad=euler,
                       rates_frd_rad_s=est.rates_frd_rad_s + d_rates)

    def _smoothed(self, est: StateEstimate, ref: Reference, horizon_s: np.ndarray | None = None) -> Reference:
        """The reference through x = r + sum_k c_k (r^(k) - x^(k)), c from (s + a)^4: the
        error r - x decays without overshoot (a = ``ref_smooth_rad_s``; the vertical axis at
        ``ref_smooth_z_rad_s``, the heave loop's own), and a jump in a derivative
        of r (the figure eight's lateral velocity step at 7 s, the climb's at 0 s) becomes a smooth
        catch-up instead of a rate-command spike. Starts at the vehicle's position, velocity, yaw.

        ``horizon_s`` (per axis n, e, d, yaw): the smoothed reference that far ahead, the smoother
        run on over it with the reference on its Taylor series (5. above). Not a Taylor series of
        the smoothed reference: its 4th derivative is the filter's input, which a velocity step
        makes jump by 4 a^3 dV (25000 m/s^4 for the climb's 1.2 m/s at a = 17 rad/s); its term
        x^(4) T^2 / 2 alone asked 1.7 g of climb at the take-over (measured on the firmware)."""
        r = np.vstack([ref.pos_ned_m.T, ref.yaw_rad[None, :]])  # (4 axes, 5 derivatives)
        if self._ref_x is None:
            self._ref_x = np.zeros((4, 4))
            self._ref_x[:3, 0], self._ref_x[:3, 1] = est.pos_ned_m, est.vel_ned_m_s
            self._ref_x[3, 0] = r[3, 0] - _wrap(r[3, 0] - est.euler_rad[2])
            self._ref_t = ref.t_s
        h_total = min(max(ref.t_s - self._ref_t, 0.0), 0.1)
        self._ref_t = ref.t_s
        self._smoother_run(self._ref_x, r, np.full(4, h_total))
        x = self._ref_x
        if horizon_s is not None:
            x, r = self._smoother_ahead(x, r, np.asarray(horizon_s, float))
        out = np.hstack([x, self._smoother_input(x, r)[:, None]])
        return replace(ref, pos_ned_m=out[:3].T.copy(), yaw_rad=out[3].copy())

    def _smoother_input(self, x: np.ndarray, r: np.ndarray) -> np.ndarray:
        """The chain's 4th derivative r^(4) + sum_k c_k (r^(k) - x^(k)) per axis, c from (s + a)^4."""
        a = self._smooth_a
        c = np.column_stack([a ** 4, 4 * a ** 3, 6 * a * a, 4 * a])
        e = r[:, :4] - x
        e[3, 0] = _wrap(e[3, 0])
        return r[:, 4] + (e * c).sum(axis=1)

    def _smoother_run(self, x: np.ndarray, r: np.ndarray, span_s: np.ndarray) -> None:
        """Integrate the smoother's chain ``x`` in place over ``span_s`` (per axis) with the
        reference held at ``r`` (semi-implicit Euler, a h <= 0.05)."""
        n = max(1, int(math.ceil(float(np.max(span_s * self._smooth_a)) / 0.05)))
        h = span_s / n
        for _ in range(n):
            x4 = self._smoother_input(x, r)
            x[:, 3] += h * x4
            x[:, 2] += h * x[:, 3]
            x[:, 1] += h * x[:, 2]
            x[:, 0] += h * x[:, 1]

    def _smoother_ahead(self, x: np.ndarray, r: np.ndarray, tau_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The smoother's chain and the reference ``tau_s`` ahead (per axis), exactly: the chain and
        the reference's Taylor series are one linear system z' = M z (z = x0..x3, r0..r4), so
        z(t + tau) = expm(M tau) z(t) (computed once per horizon)."""
        self._prepare_ahead(tau_s)
        rr = np.array(r, float, copy=True)
        rr[3, 0] = x[3, 0] + _wrap(rr[3, 0] - x[3, 0])  # yaw: the reference on the chain's side of +-pi
        z = np.einsum("aij,aj->ai", self._ahead, np.hstack([x, rr]))
        return z[:, :4], z[:, 4:]

    def _prepare_ahead(self, tau_s: np.ndarray | None = None) -> None:
        """The transition matrices of ``_smoother_ahead`` for the horizon (computed when it changes:
        at construction and when the measurement delay is set, not in a cycle)."""
        if self.ref_smooth <= 0.0 or self.predict != "smith":
            return
        if tau_s is None:
            T, Ty = self._horizon_s()
            tau_s = np.array([T, T, T, Ty])
        key = tuple(np.round(tau_s, 6))
        if self._ahead_key != key:
            self._ahead = np.stack([_smoother_transition(float(a), float(t)) for a, t in zip(self._smooth_a, tau_s)])
            self._ahead_key = key

    def _horizon_s(self) -> tuple[float, float]:
        """The prediction horizon (delay + measurement delay): roll/pitch mean, yaw."""
        horizon = self.delay_s + self.measurement_delay_s
        return float(np.mean(horizon[:2])), float(horizon[2])

    def _advanced(self, ref: Reference) -> Reference:
        """The reference T ahead (Taylor series on its derivatives 0..4), to go with the state
        predicted T ahead: otherwise the law steers the state at t + T to the reference at t, a
        lag of T on every moving reference (measured: 5-8 cm on the figure eight's 1 m/s)."""
        T, Ty = self._horizon_s()
        r = _taylor_shift(np.vstack([ref.pos_ned_m.T, ref.yaw_rad[None, :]]), np.array([T, T, T, Ty]))
        return replace(ref, pos_ned_m=r[:3].T.copy(), yaw_rad=r[3].copy())

    def update(self, est: StateEstimate, ref: Reference, dt_s: float) -> ControlCommand:
        est = self._debiased(est)
        if self.ref_smooth > 0.0:  # smoothed, and advanced by the smoother itself (see _smoothed)
            T, Ty = self._horizon_s()
            ref = self._smoothed(est, ref, np.array([T, T, T, Ty]) if self.predict == "smith" else None)
        elif self.predict == "smith":
            ref = self._advanced(ref)
        # predicted from the first step on (empty history: no rotation in flight yet), so the law's
        # measurement does not jump by v T at its second step (a step an ESO differentiates)
        seen = self._predicted(est) if self.predict == "smith" else est
        if not self._started and self.warm_start and hasattr(self.inner, "set_initial_disturbance"):
            self.inner.set_initial_disturbance(trim_disturbance(seen.euler_rad, self.g))
        cmd = self.inner.update(seen, ref, dt_s)
        u_star = np.asarray(cmd.rates_sp_frd_rad_s, float)
        if not np.all(np.isfinite(u_star)):
            return cmd
        u_star = np.clip(u_star, -self.rate_max, self.rate_max)  # what the model sees is what is sent
        h = min(max(float(dt_s), 1e-4), 0.1)
        if self._started:  # slope limit (what the firmware's ATC_ACCEL_*_MAX would do, seen by the model)
            step = self.accel_max * h
            u_star = self._u_prev + np.clip(u_star - self._u_prev, -step, step)
        self._u_prev = u_star.copy()
        if not self._started:  # start the filters in steady state at the first command
            for i, a in enumerate(self.axes):
                a.notch_x[:] = (u_star[i] / self.wn[i] ** 2, 0.0)
                a.model_x[:] = (u_star[i], 0.0)
            self._started = True
        sent = np.zeros(3)
        y0 = np.zeros(3)
        for i, a in enumerate(self.axes):
            wn, z, zd = self.wn[i], self.zeta[i], self.zeta_d
            # C(s) = 1/K (1 + 2 (zeta - zeta_d) wn s / (s^2 + 2 zeta_d wn s + wn^2)); band-pass state
            ad, bd = zoh_second_order(1.0 / (wn * wn), wn, zd, h)
            a.notch_x = ad @ a.notch_x + bd * u_star[i]
            sent[i] = (u_star[i] + 2.0 * (z - zd) * wn * a.notch_x[1]) / self.k[i]
            # delay-free model of the shaped loop: wn^2 / (s^2 + 2 zeta_d wn s + wn^2)
            ad2, bd2 = zoh_second_order(1.0, wn, zd, h)
            a.model_x = ad2 @ a.model_x + bd2 * u_star[i]
            y0[i] = a.model_x[0]
        self._hist.append((est.t_s, y0))
        keep = est.t_s - float(np.max(self.delay_s + self.measurement_delay_s)) - 0.2
        while len(self._hist) > 2 and self._hist[1][0] < keep:
            self._hist.pop(0)
        if math.isfinite(cmd.thrust_per_mass_m_s2):
            self._thrust = float(cmd.thrust_per_mass_m_s2)
        self._thrust_hist.append((est.t_s, self._thrust))
        while len(self._thrust_hist) > 2 and self._thrust_hist[1][0] < keep:
            self._thrust_hist.pop(0)
        if self.servo_k is None:
            return replace(cmd, rates_sp_frd_rad_s=sent)
        self._inner_u = np.array(cmd.u_rad, float)
        u = self._inner_u.copy()
        u[list(SERVO_OF_AXIS)] = (sent - self.servo_bias) / self.servo_k
        return replace(cmd, rates_sp_frd_rad_s=sent, u_rad=u, u_unsat_rad=u.copy())


def trim_disturbance(euler_rad, g_m_s2: float) -> np.ndarray:
    """10. above: the disturbances (``DISTURBANCE_NAMES``) that make the vehicle's attitude at take-over
    a hover: thrust -g / r33 along the body z axis and no acceleration, so the horizontal ones
    (d3, d4) are g (r13, r23) / r33 (seed 000 eq. 7: V1' = R1 Tm + d); the others zero."""
    r = rotation_body_to_ned(*euler_rad)
    d = np.zeros(6)
    d[2], d[3] = g_m_s2 * r[0, 2] / r[2, 2], g_m_s2 * r[1, 2] / r[2, 2]
    return d


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _check_eso_bandwidth(profile, law: str, wn_rad_s) -> None:
    """9. above: the wrapped law's ESO bandwidths against ``max_eso_bandwidth`` (ProfileError)."""
    try:
        s = profile.gains(law)
    except Exception:  # noqa: BLE001 - a law without gains of its own: nothing to check
        return
    limits = max_eso_bandwidth(wn_rad_s)
    for key, lim in zip(("eso_bandwidth_pos_rad_s", "eso_bandwidth_yaw_rad_s"), limits):
        bw = s.get(key) if hasattr(s, "get") else None
        if bw is not None and float(bw) > lim:
            from heliflight.profile import ProfileError
            raise ProfileError(
                f"{profile.source_path}: controllers.{law}.{key} {float(bw):g} rad/s is above {ESO_SEPARATION:g} x the "
                f"identified rate loop's natural frequency (controllers.rateloop.wn_rad_s); lower it to <= {lim:.1f}")


def _attitude_gains(profile, law: str):
    """The wrapped law's roll/pitch attitude gain (1/s) when it has one (BBS k_r1)."""
    try:
        s = profile.gains(law)
    except Exception:  # noqa: BLE001 - a law without the gain: nothing to check
        return None
    k = s.get("k_r1") if hasattr(s, "get") else None
    return None if k is None else [float(k[0]), float(k[1])]
