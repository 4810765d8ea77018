"""Closed loop over real sockets in lockstep: the SITL autopilot's own position hold and rate loop,
and the ArduPilot Lua actuator path through the airframe's swashplate."""
import math

import numpy as np
import pytest
from sitl_client import (M, Lockstep, command, connect, position_setpoint, rates_setpoint, set_mode_px4,  # noqa: F401
                         set_param, sitl_factory)

from heliflight.mixing import ActuatorMap


def test_position_target_hover_at_5m_holds(sitl_factory):
    """Paper disturbances from t = 20 s and +-10 % model error; no sensor noise."""
    sim = sitl_factory(flavour="ardupilot", lockstep=True, noise="none", start="air", scenario="hover")
    m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
    lock = Lockstep(m)
    err = []
    for _ in range(2500):
        p = lock.step(lambda: position_setpoint(m, 0.0, 0.0, -5.0))
        err.append((p.x, p.y, p.z + 5.0))
    e = np.linalg.norm(np.array(err), axis=1)
    rms = math.sqrt(np.mean(e**2))
    rms_dist = math.sqrt(np.mean(e[2000:] ** 2))
    print(f"hover at 5 m: RMS {rms:.3f} m over 25 s, {rms_dist:.3f} m under disturbances (20-25 s), max {e.max():.3f} m")
    assert rms < 0.2 and rms_dist < 0.2
    assert lock.last_ms == pytest.approx(sim.time_s * 1000, abs=11)  # telemetry is stamped with sim time
    truth = sim.true_state()
    assert np.linalg.norm(truth[:3] - [0, 0, -5]) < 0.3


def step_metrics(y: np.ndarray, dt: float, step: float) -> tuple[float, float, float]:
    t = (np.arange(len(y)) + 1) * dt
    above10, above90 = np.nonzero(y >= 0.1 * step)[0], np.nonzero(y >= 0.9 * step)[0]
    assert above10.size and above90.size, "rate never reached 90 % of the step"
    return t[above90[0]] - t[above10[0]], 100.0 * (y.max() - step) / step, float(y[-10:].mean())


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_body_rate_step_tracked_by_inner_loop(sitl_factory, flavour):
    """The SITL's own fast rate loop (ArduPilot: --rate-loop fast; the firmware-like default is checked
    against the firmware's numbers in test_sitl_firmware.py)."""
    sim = sitl_factory(flavour=flavour, lockstep=True, noise="none", start="air", scenario="hover", latency_s=0.0,
                       rate_loop="fast")
    m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
    thrust = ActuatorMap.from_profile(sim.profile).thrust01_from_dcol(0.0)  # hover collective
    if flavour == "ardupilot":
        assert set_param(m, "GUID_OPTIONS", 8) == 8  # thrust = direct collective
    lock = Lockstep(m)
    hover = lambda: rates_setpoint(m, 0.0, 0.0, 0.0, thrust)  # noqa: E731
    for _ in range(20):
        lock.step(hover)
    if flavour == "px4":
        assert set_mode_px4(m, 6) == M.MAV_RESULT_ACCEPTED
    step = 0.5
    for axis, field in enumerate(("rollspeed", "pitchspeed", "yawspeed")):
        for _ in range(30):
            lock.step(hover)
        cmd = [0.0, 0.0, 0.0]
        cmd[axis] = step
        ys = []
        for _ in range(60):
            lock.step(lambda: rates_setpoint(m, *cmd, thrust))
            ys.append(getattr(lock.attitude, field))
        for _ in range(60):
            lock.step(hover)
        rise, overshoot, final = step_metrics(np.array(ys), 0.01, step)
        print(f"{flavour} {field} step {step} rad/s: rise (10-90 %) {rise:.3f} s, overshoot {overshoot:.1f} %, "
              f"value at 0.5-0.6 s {final:.3f}")
        assert rise < 0.25 and overshoot < 40.0 and abs(final - step) < 0.1 * step


def test_ardupilot_lua_actuator_path(sitl_factory):
    """heliflight_act.lua emulated: SET_ACTUATOR_CONTROL_TARGET controls[i] = PWM of channel i+1 holds
    the servo for HFA_TIMEOUT_MS, then the SITL's own mixer has it back; RC override 1-4 is no servo path."""
    sim = sitl_factory(flavour="ardupilot", lockstep=True, noise="none", start="air", scenario="hover")
    m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
    amap = ActuatorMap.from_profile(sim.profile)
    u = np.radians([1.0, 0.5, -0.5, 2.0])
    pwm = amap.mix(u).pwm_us
    controls = [float("nan")] * 8
    for c, v in pwm.items():
        controls[c - 1] = float(v)
    assert command(m, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 10000) == 0
    lock = Lockstep(m, collect={"SERVO_OUTPUT_RAW"})
    hold = lambda: position_setpoint(m, 0.0, 0.0, -5.0)  # noqa: E731
    for _ in range(60):  # the 2 Hz stream takes the new rate after the send it had scheduled
        lock.step(hold)
        if lock.seen:
            break
    for _ in range(3):
        lock.step(hold)
    # RC override on 1-4 is stick input (ignored in GUIDED), never servo output
    lock.step(lambda: m.mav.rc_channels_override_send(1, 1, *[pwm.get(c, 1500) for c in range(1, 9)]))
    lock.step(hold)
    out = lock.seen[-1]
    assert [getattr(out, f"servo{c}_raw") for c in amap.channels] != [pwm[c] for c in amap.channels]
    t_cmd = None
    for _ in range(5):
        lock.step(lambda: m.mav.set_actuator_control_target_send(0, 0, 1, 1, controls))
        t_cmd = lock.last_ms
    out = lock.seen[-1]  # within one telemetry period (10 ms) of the command
    assert out.time_usec // 1000 >= t_cmd - 10
    assert [getattr(out, f"servo{c}_raw") for c in amap.channels] == [pwm[c] for c in amap.channels]
    assert out.servo8_raw == 1660  # RSC output (H_RSC_SETPOINT 66 %) stays the firmware's
    np.testing.assert_allclose(sim.engine.amap.unmix_pwm(sim.engine.pwm_us), u, atol=math.radians(0.1))
    # silence: each channel returns to the SITL's own control HFA_TIMEOUT_MS (100 ms) after its last PWM
    back_ms = None
    for _ in range(30):
        lock.step(hold)
        out = lock.seen[-1]
        if back_ms is None and [getattr(out, f"servo{c}_raw") for c in amap.channels] != [pwm[c] for c in amap.channels]:
            back_ms = out.time_usec // 1000 - t_cmd
    print(f"Lua path: servos back to the SITL's mixer {back_ms} ms after the last PWM (HFA_TIMEOUT_MS 100)")
    assert back_ms is not None and 90 <= back_ms <= 120


def test_px4_actuator_setpoints(sitl_factory):
    sim = sitl_factory(flavour="px4", lockstep=True, noise="none", start="air", scenario="hover")
    m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
    amap = ActuatorMap.from_profile(sim.profile)
    u = np.radians([-1.0, 0.4, 0.3, -2.0])
    norms = amap.mix(u).servo_norm
    lock = Lockstep(m, collect={"COMMAND_ACK", "SERVO_OUTPUT_RAW"})
    do_set = lambda: m.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_ACTUATOR, 0, *norms, 0, 0, 0)  # noqa: E731
    for _ in range(10):
        lock.step(do_set)
    assert set_mode_px4(m, 6) == M.MAV_RESULT_ACCEPTED
    for _ in range(5):
        lock.step(do_set)
    acks = [a for a in lock.seen if a.get_type() == "COMMAND_ACK" and a.command == M.MAV_CMD_DO_SET_ACTUATOR]
    assert acks and all(a.result == M.MAV_RESULT_ACCEPTED for a in acks)
    np.testing.assert_allclose(sim.autopilot.setpoint.u_rad, u, atol=1e-9)
    # the older SET_ACTUATOR_CONTROL_TARGET: [roll, pitch, yaw, thrust] normalised controls
    controls = list(amap.u_to_controls(u)) + [0.0] * 4
    for _ in range(5):
        lock.step(lambda: m.mav.set_actuator_control_target_send(0, 0, 1, 1, controls))
    np.testing.assert_allclose(sim.autopilot.setpoint.u_rad, u, atol=1e-6)
