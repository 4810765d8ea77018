"""The autopilot's GUIDED body-rate loop predicted before the first flight. PURE.

A helicopter nobody has identified yet still needs a rate-loop model for the identification flight
(``controllers.rateloop``, flown by ``--controller rateloop``). This predicts it from what is known
before flying: the profile's linear model (seed 000 eq. 6, Omega' = A Omega + B U), its servo model
(``sitl`` servo delay and lag) and the autopilot's own parameters (ATC_RAT_*, ATC_ANG_*_P,
ATC_ACCEL_*_MAX, ATC_RAT_*_FLTT/FLTE, H_CYC_MAX, read by ``heliflight setup`` or taken from the
parameter file). ArduPilot's path (AC_AttitudeControl::input_rate_bf_roll_pitch_yaw and
attitude_controller_run_quat; AC_AttitudeControl_Heli::rate_bf_to_motor_roll_pitch; one 400 Hz loop):

    body-rate command c -> attitude target += c dt (slew-limited by ATC_ACCEL_*_MAX)
    rate target = c + ATC_ANG_*_P (attitude target - attitude)
    output = FF lpf_T(target) + P lpf_E(e) + I int(e),  e = lpf_T(target) - rate
    -> swashplate servo (delay + first-order lag) -> rate' = A_ii rate + b output
    (or, where the profile has a servo-level loop identified from servo data, that loop: its delay
    and second order from servo to rate, ``identify --output actuators``)

is simulated on the identification mission's own excitation (``heliflight.bridge.excitation``) and
fitted with the same second-order-plus-delay model ``heliflight identify`` fits to flight data
(``fit_rate_loop``), plus one loop period of telemetry and one period of the bridge's setpoint
stream (a setpoint waits up to that long for its send). The prediction is a starting point only:
the identification flight measures the loop, and ``identify`` replaces it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from heliflight.identify.fit import RateLoopFit, fit_rate_loop

LOOP_DT_S = 0.0025  # ArduCopter's 400 Hz main loop
AXIS_NAMES = {"roll": "RLL", "pitch": "PIT", "yaw": "YAW"}
ACCEL_NAMES = {"roll": "R", "pitch": "P", "yaw": "Y"}
ANG_P_DEFAULT = 4.5  # AC_AttitudeControl AC_ATTITUDE_CONTROL_ANGLE_P
ACCEL_MAX_DEFAULT_CDEG_S2 = 110000.0  # AC_AttitudeControl_Heli default ATC_ACCEL_*_MAX
FILT_DEFAULT_HZ = 20.0


@dataclass(frozen=True)
class AxisLoop:
    """One axis of the predicted loop: plant (a 1/s damping, b rad/s^2 per unit output) and PID."""

    a_1_s: float
    b_rad_s2: float
    ff: float
    kp: float
    ki: float
    kd: float
    ang_p_1_s: float
    accel_max_rad_s2: float
    fltt_hz: float
    flte_hz: float
    servo_delay_s: float
    servo_lag_s: float
    servo_level: tuple[float, float] | None = None  # (wn rad/s, zeta) of an identified servo -> rate loop


SERVO_OF_AXIS = {"roll": 0, "pitch": 1, "yaw": 2}


def axis_loop(profile, params: dict[str, float], axis: str) -> AxisLoop:
    """The loop of ``axis`` from the profile's model and the autopilot's parameters (firmware
    defaults where one is missing)."""
    from heliflight.models.wang2019 import Wang2019Params

    m = Wang2019Params.from_profile(profile)
    a = profile.actuators
    row, col = {"roll": (0, 2), "pitch": (1, 1), "yaw": (2, 3)}[axis]
    if axis == "yaw":
        travel = math.radians(0.5 * (a.tail_deg.max - a.tail_deg.min))
    else:
        travel = math.radians(a.cyclic_max_deg)  # roll = 1 at the full cyclic (H_CYC_MAX 4500)
    n = AXIS_NAMES[axis]
    g = lambda k, d: float(params.get(k, d))  # noqa: E731
    s = profile.sitl
    servo = _servo_level_loop(profile, axis)
    if servo is not None:  # identified from servo-level data: its delay and dynamics are the airframe's
        k_rad_s_per_rad, wn, zeta, delay = servo
        return AxisLoop(
            a_1_s=0.0, b_rad_s2=k_rad_s_per_rad * travel,
            ff=g(f"ATC_RAT_{n}_FF", 0.0), kp=g(f"ATC_RAT_{n}_P", 0.0), ki=g(f"ATC_RAT_{n}_I", 0.0),
            kd=g(f"ATC_RAT_{n}_D", 0.0), ang_p_1_s=g(f"ATC_ANG_{n}_P", ANG_P_DEFAULT),
            accel_max_rad_s2=math.radians(g(f"ATC_ACCEL_{ACCEL_NAMES[axis]}_MAX", ACCEL_MAX_DEFAULT_CDEG_S2) / 100.0),
            fltt_hz=g(f"ATC_RAT_{n}_FLTT", FILT_DEFAULT_HZ), flte_hz=g(f"ATC_RAT_{n}_FLTE", FILT_DEFAULT_HZ),
            servo_delay_s=delay, servo_lag_s=0.0, servo_level=(wn, zeta))
    return AxisLoop(
        a_1_s=max(-m.a_1_s[row][row], 0.0), b_rad_s2=abs(m.b_1_s2[row][col]) * travel,
        ff=g(f"ATC_RAT_{n}_FF", 0.0), kp=g(f"ATC_RAT_{n}_P", 0.0), ki=g(f"ATC_RAT_{n}_I", 0.0),
        kd=g(f"ATC_RAT_{n}_D", 0.0), ang_p_1_s=g(f"ATC_ANG_{n}_P", ANG_P_DEFAULT),
        accel_max_rad_s2=math.radians(g(f"ATC_ACCEL_{ACCEL_NAMES[axis]}_MAX", ACCEL_MAX_DEFAULT_CDEG_S2) / 100.0),
        fltt_hz=g(f"ATC_RAT_{n}_FLTT", FILT_DEFAULT_HZ), flte_hz=g(f"ATC_RAT_{n}_FLTE", FILT_DEFAULT_HZ),
        servo_delay_s=float(s.get("servo_delay_s", 0.005)), servo_lag_s=float(s.get("servo_lag_s", 0.015)))


def _servo_level_loop(profile, axis: str):
    """(static gain rad/s per rad, wn, zeta, delay) of the profile's servo-level rate loop, if it has one
    (``identify --output actuators``: controllers.rateloop.servo_gain_rad_s_per_rad)."""
    if "rateloop" not in profile.controllers:
        return None
    rl = profile.gains("rateloop")
    if rl.servo_gain_rad_s_per_rad is None:
        return None
    i = SERVO_OF_AXIS[axis]
    return abs(float(rl.servo_gain_rad_s_per_rad[i])), float(rl.wn_rad_s[i]), float(rl.zeta[i]), float(rl.delay_s[i])


def _lpf_alpha(hz: float, dt_s: float) -> float:
    return 1.0 if hz <= 0 else dt_s / (dt_s + 1.0 / (2 * math.pi * hz))


def simulate_axis(loop: AxisLoop, cmd_rad_s: np.ndarray, dt_s: float = LOOP_DT_S) -> np.ndarray:
    """Body rate (rad/s) of the loop for a command sampled every ``dt_s``."""
    at, ae = _lpf_alpha(loop.fltt_hz, dt_s), _lpf_alpha(loop.flte_hz, dt_s)
    n_delay = int(round(loop.servo_delay_s / dt_s))
    k_lag = 1.0 if loop.servo_lag_s <= 0 else 1.0 - math.exp(-dt_s / loop.servo_lag_s)
    queue = [0.0] * n_delay
    ang_t = ang = rate = tgt_f = err_f = integ = servo = prev_err = 0.0
    rate_dot = 0.0
    ff_rate = 0.0
    out = np.empty(len(cmd_rad_s))
    for i, c in enumerate(cmd_rad_s):
        dv = loop.accel_max_rad_s2 * dt_s
        ff_rate += min(max(float(c) - ff_rate, -dv), dv)  # ATC_ACCEL_*_MAX on the feed-forward
        ang_t += ff_rate * dt_s
        target = ff_rate + loop.ang_p_1_s * (ang_t - ang)
        tgt_f += at * (target - tgt_f)
        e = tgt_f - rate
        err_f += ae * (e - err_f)
        integ += loop.ki * err_f * dt_s
        u = loop.ff * tgt_f + loop.kp * err_f + integ + loop.kd * (err_f - prev_err) / dt_s
        prev_err = err_f
        queue.append(min(max(u, -1.0), 1.0))
        servo += k_lag * (queue.pop(0) - servo)
        if loop.servo_level is None:
            rate += dt_s * (-loop.a_1_s * rate + loop.b_rad_s2 * servo)
        else:  # rate = b wn^2 / (s^2 + 2 zeta wn s + wn^2) servo, semi-implicit
            wn, zeta = loop.servo_level
            rate_dot += dt_s * (wn * wn * (loop.b_rad_s2 * servo - rate) - 2.0 * zeta * wn * rate_dot)
            rate += dt_s * rate_dot
        ang += rate * dt_s
        out[i] = rate
    return out


def param_names() -> list[str]:
    """The autopilot parameters the prediction reads."""
    out = []
    for axis, n in AXIS_NAMES.items():
        out += [f"ATC_RAT_{n}_{k}" for k in ("FF", "P", "I", "D", "FLTT", "FLTE")]
        out += [f"ATC_ANG_{n}_P", f"ATC_ACCEL_{ACCEL_NAMES[axis]}_MAX"]
    return out


def predict(profile, params: dict[str, float], axis: str, setpoint_rate_hz: float = 100.0) -> RateLoopFit:
    """The second-order-plus-delay fit of the predicted loop on the identification excitation."""
    from heliflight.bridge.excitation import AMPLITUDE, make_excitation

    exc = make_excitation((axis,))
    t = np.arange(0.0, exc.duration_s, LOOP_DT_S)
    idx = ("roll", "pitch", "yaw").index(axis)
    cmd = np.array([exc.value(ti)[0][idx] for ti in t])
    rate = simulate_axis(axis_loop(profile, params, axis), cmd)
    transport_s = LOOP_DT_S + 1.0 / setpoint_rate_hz  # telemetry, and the setpoint's wait for its send
    fit = fit_rate_loop(t, cmd, t + transport_s, rate, axis=axis, bias_bound=0.1 * AMPLITUDE[axis],
                        grid_dt_s=LOOP_DT_S)  # the simulation's own step: nothing finer to fit
    # the fit may trade a delay for damping (yaw's slow loop); the transport is there regardless
    floor_s = transport_s + axis_loop(profile, params, axis).servo_delay_s
    return replace(fit, delay_s=max(fit.delay_s, floor_s))


def first_flight(profile, params: dict[str, float], source: str, setpoint_rate_hz: float = 100.0):
    """An ``Identification`` holding the predicted loops (``build_profile`` writes it as a profile)."""
    from heliflight.identify.run import AxisResult, Identification

    axes = {ax: AxisResult(ax, fit=predict(profile, params, ax, setpoint_rate_hz), source=f"predicted from {source}")
            for ax in AXIS_NAMES}
    return Identification(output="rates", axes=axes, logs=[f"prediction ({source})"])
