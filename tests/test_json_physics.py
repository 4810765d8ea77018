"""The physics backend of the real firmware (sitl.ardupilot_json): its wire format, the vehicle it
simulates and the lockstep server over a real UDP socket on loopback, driven as the firmware does."""
import math
import re
import socket
import subprocess
import sys
import threading

import numpy as np
import pytest

from heliflight.bridge.ardupilot_parm import parameters
from heliflight.mixing import ActuatorMap
from heliflight.profile import load_profile
from sitl.ardupilot_json.protocol import (FrameError, SensorReply, ServoFrame, decode_servo_frame, encode_sensors,
                                          encode_servo_frame)
from sitl.ardupilot_json.server import PhysicsServer
from sitl.ardupilot_json.vehicle import JsonVehicle, VehicleConfig

DISARMED = (1459, 1459, 1459, 1497, 0, 0, 0, 1000) + (0,) * 8  # the firmware at rest (measured, README)


def firmware_pwm(profile, u_rad) -> dict[int, int]:
    """What the firmware's mixer writes for u with the generated parameters (AP_MotorsHeli_Swash)."""
    amap = ActuatorMap.from_profile(profile)
    prm = {v.name: v.value for v in parameters(profile)}
    roll, pitch, yaw, c = amap.u_to_controls(u_rad)
    cs = (prm["H_COL_MIN"] - 1000 + c * (prm["H_COL_MAX"] - prm["H_COL_MIN"])) / 1000.0
    factors = ((0.866025, 0.5), (-0.866025, 0.5), (0.0, -1.0))  # H3-120
    out = {}
    for ch, (r, p) in zip(amap.channels[:3], factors):
        s = 2 * (0.45 * (r * roll + p * pitch) + cs) - 1
        out[ch] = int(prm[f"SERVO{ch}_TRIM"] + 500 * s)
    out[amap.channels[3]] = amap.mix(u_rad).pwm_us[amap.channels[3]]
    return out


def frame(pwm: dict[int, int], count: int = 0, rsc_us: int = 1700) -> ServoFrame:
    v = [0] * 16
    for ch, us in pwm.items():
        v[ch - 1] = us
    v[7] = rsc_us
    return ServoFrame(400, count, tuple(v))


def test_servo_frame_round_trip_and_bad_datagrams():
    f = ServoFrame(1200, 77, tuple(range(1000, 1016)))
    assert decode_servo_frame(encode_servo_frame(f)) == f
    f32 = ServoFrame(400, 3, tuple(range(1000, 1032)))
    assert decode_servo_frame(encode_servo_frame(f32)) == f32
    with pytest.raises(FrameError, match="magic 1"):
        decode_servo_frame(b"\x01\x00" + bytes(38))
    with pytest.raises(FrameError, match="shorter"):
        decode_servo_frame(b"\x1a")


def test_sensor_line_is_what_the_firmware_reader_parses():
    r = SensorReply(1.25, (0.1, -0.2, 0.3), (0.0, 0.0, -9.81), (1.0, 2.0, -3.0), (0.5, 0.0, -0.1), (0.01, -0.02, 1.5))
    line = encode_sensors(r).decode()
    assert line.endswith("\n") and line.count("\n") == 1
    assert ": " not in line  # SIM_JSON.cpp reads the value right after '"key":'
    for key, vec in (("gyro", r.gyro_frd_rad_s), ("accel_body", r.accel_frd_m_s2), ("position", r.position_ned_m),
                     ("velocity", r.velocity_ned_m_s), ("attitude", r.euler_rad)):
        m = re.search(rf'"{key}":\[([^\]]*)\]', line)
        assert m and np.allclose([float(t) for t in m.group(1).split(",")], vec)
    with pytest.raises(ValueError, match="non-finite"):
        encode_sensors(SensorReply(0.0, (math.nan, 0, 0), (0, 0, -9.81), (0, 0, 0), (0, 0, 0), (0, 0, 0)))


@pytest.mark.parametrize("name", ["xcell60_wang2019", "trex250_ppc", "raptor90_zouhuo2016", "vario_martini2010"])
def test_firmware_pwm_decodes_to_the_blade_pitch_it_was_mixed_from(name):
    """The physics' inverse of the firmware's mixer with the generated parameters is exact inside limits."""
    p = load_profile(name)
    amap = ActuatorMap.from_profile(p)
    for u in ([0.0, 0.0, 0.0, 0.0], [0.03, -0.05, 0.04, 0.1], [-0.06, 0.08, -0.07, -0.2]):
        norms = amap.servo_norms_from_firmware_pwm(firmware_pwm(p, u))
        assert np.allclose(amap.servo_norm_to_u(norms), u, atol=2e-3), name  # 1 us of PWM rounding


def test_vehicle_rests_on_the_ground_then_lifts_off_with_the_rotor_run_up():
    p = load_profile("xcell60_wang2019")
    v = JsonVehicle(p, VehicleConfig())
    rest = frame(dict(zip((1, 2, 3, 4), DISARMED[:4])), rsc_us=1000)
    for _ in range(400):
        r = v.step(rest)
    assert r.position_ned_m == (0.0, 0.0, 0.0) and np.allclose(r.accel_frd_m_s2, [0, 0, -9.81])
    assert v.rotor_speed == 0.0
    climb = firmware_pwm(p, [0.05, 0.0, 0.0, 0.0])
    for _ in range(int(1.0 / v.dt_s)):  # governor target reached only after the spool-up
        r = v.step(frame(climb, rsc_us=1700))
    assert 0.55 < v.rotor_speed < 0.7 and r.position_ned_m[2] == 0.0  # 1 - e^-1: not yet lifting
    for _ in range(int(4.0 / v.dt_s)):
        r = v.step(frame(climb, rsc_us=1700))
    assert v.rotor_speed > 0.98 and r.position_ned_m[2] < -1.0 and r.velocity_ned_m_s[2] < 0
    assert r.accel_frd_m_s2[2] < -9.81  # climbing: the accelerometer reads more than gravity
    w0 = r.velocity_ned_m_s[2]
    hover = firmware_pwm(p, [0.0, 0.0, 0.0, 0.0])
    for _ in range(int(6.0 / v.dt_s)):
        r = v.step(frame(hover, rsc_us=1700))
    assert abs(r.velocity_ned_m_s[2]) < 0.05 * abs(w0)  # trim collective: thrust = weight, Zw damps the climb


def test_server_answers_in_lockstep_sees_a_restart_and_ends_when_frames_stop():
    p = load_profile("xcell60_wang2019")
    logs: list[str] = []
    server = PhysicsServer(JsonVehicle(p, VehicleConfig()), port=0, log=logs.append)
    result = {}
    t = threading.Thread(target=lambda: result.update(r=server.serve(first_frame_timeout_s=5, frame_timeout_s=1.0)))
    t.start()
    fw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fw.bind(("127.0.0.1", 0))
    fw.settimeout(5)
    stamps = []
    try:
        for count in [*range(0, 50), *range(0, 10)]:  # the firmware restarts after frame 49
            fw.sendto(encode_servo_frame(ServoFrame(400, count, DISARMED)), server.address)
            line = fw.recv(4096).decode()
            stamps.append(float(re.search(r'"timestamp":([0-9.]+)', line).group(1)))
        fw.sendto(b"junk", server.address)  # logged and ignored, no reply
    finally:
        fw.close()
    t.join(10)
    server.close()
    assert not t.is_alive()
    r = result["r"]
    assert r.frames == 60 and r.restarts == 1
    assert "stopped sending servo frames for 1 s" in r.reason
    assert np.allclose(np.diff(stamps), 0.0025)  # physics time stays monotonic across the restart
    assert any("firmware restarted" in m for m in logs) and any("ignored a datagram" in m for m in logs)


def test_physics_command_bad_input_is_one_line_exit_2(tmp_path):
    cases = [
        ["--airframe", "xcell60_wang2019", "--ardupilot-json", "192.0.2.1:9002"],
        ["--airframe", "xcell60_wang2019", "--wind-m-s", "-1"],
        ["--airframe", "no_such_profile"],
    ]
    for argv in cases:
        r = subprocess.run([sys.executable, "-m", "heliflight", "physics", *argv, "--check-params", "off"],
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, (argv, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr, r.stderr


def test_physics_command_ends_when_no_firmware_sends_frames():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    r = subprocess.run([sys.executable, "-m", "heliflight", "physics", "--airframe", "xcell60_wang2019",
                        "--ardupilot-json", f"127.0.0.1:{port}", "--check-params", "off",
                        "--first-frame-timeout-s", "1"], capture_output=True, text=True, timeout=120, input="")
    assert r.returncode == 1
    assert "no servo frame for 1 s" in r.stdout and "Traceback" not in r.stderr
