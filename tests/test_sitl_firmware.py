"""Our SITL's ArduPilot flavour against numbers measured on the real ArduCopter-heli 4.5.7 firmware
(docs/sitl.md, "Behaviour modelled on the firmware"): real sockets, pymavlink's codec."""
import select
import struct
import time

import numpy as np
import pytest
from sitl_client import (M, Ftp, Lockstep, command, connect, drain, gcs_heartbeat, position_setpoint,
                         rates_setpoint, rc_override, set_mode, set_param, sitl_factory, wait_position)  # noqa: F401

from heliflight.bridge.link import OUR_SYSID
from heliflight.mixing import ActuatorMap
from sitl.ftp import ardupilot_crc32

GUIDED, LOITER = 4, 5
# firmware, 0.5 rad/s doublets in hover (mean of two): delay to 10 %, 10-90 % rise, overshoot, ringing
FIRMWARE_RATE_STEP = {  # axis: (delay_s, rise_s, overshoot_pct, ring_hz)
    0: (0.088, 0.030, 46.0, 4.0),
    1: (0.098, 0.050, 57.0, 3.8),
    2: (0.080, 0.060, 33.0, 2.6),
}


def wait_for(m, mtype: str, pred=lambda msg: True, timeout_s: float = 5.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = m.recv_match(type=mtype, blocking=True, timeout=0.2)
        if msg is not None and pred(msg):
            return msg
    raise AssertionError(f"no matching {mtype} within {timeout_s} s")


def step_numbers(t: np.ndarray, y: np.ndarray) -> tuple[float, float, float, float]:
    """Delay to 10 %, 10-90 % rise, overshoot over the value at 0.35-0.5 s, ringing frequency."""
    fin = y[(t > 0.35) & (t < 0.5)].mean()
    t10 = t[np.argmax(y >= 0.1 * fin)]
    t90 = t[np.argmax(y >= 0.9 * fin)]
    k = int(np.argmax(y[t < 0.5]))
    after = y[k:k + 30]
    kmin = int(np.argmin(after))
    ring = 1.0 / (2.0 * (t[k + kmin] - t[k])) if kmin > 0 else float("nan")
    return t10, t90 - t10, 100.0 * (y[k] - fin) / fin, ring


def test_rate_loop_step_response_matches_firmware(sitl_factory):
    sim = sitl_factory(flavour="ardupilot", lockstep=True, noise="none", start="air", scenario="wang2019-nominal",
                       latency_s=0.0)
    m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
    thrust = ActuatorMap.from_profile(sim.profile).thrust01_from_dcol(0.0)
    assert command(m, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 10000) == 0
    lock = Lockstep(m)
    for axis, field in enumerate(("rollspeed", "pitchspeed", "yawspeed")):
        for _ in range(150):
            lock.step(lambda: position_setpoint(m, 0.0, 0.0, -5.0))
        cmd = [0.0, 0.0, 0.0]
        ys, ts = [], []
        for k in range(100):  # 0.5 s +0.5 rad/s then 0.5 s -0.5 rad/s: the firmware probe's doublet
            cmd[axis] = 0.5 if k < 50 else -0.5
            lock.step(lambda: rates_setpoint(m, *cmd, thrust))
            ys.append(getattr(lock.attitude, field) / 0.5)
            ts.append(k * 0.01)  # the setpoint of step k acts from t = k * 10 ms; the sample is 10 ms later
        t = np.array(ts) + 0.01
        delay, rise, overshoot, ring = step_numbers(t[:50], np.array(ys[:50]))
        fw = FIRMWARE_RATE_STEP[axis]
        print(f"{field}: delay {delay * 1000:.0f} ms (firmware {fw[0] * 1000:.0f}), rise {rise * 1000:.0f} ms "
              f"({fw[1] * 1000:.0f}), overshoot {overshoot:.0f} % ({fw[2]:.0f}), ringing {ring:.1f} Hz ({fw[3]:.1f})")
        assert abs(delay - fw[0]) <= 0.02
        assert abs(rise - fw[1]) <= 0.03
        assert abs(overshoot - fw[2]) <= 25.0  # roll: 24 % against 46 % (docs/sitl.md)
        assert abs(ring - fw[3]) <= 1.0


def texts(m, seconds: float) -> list:
    out, deadline = [], time.monotonic() + seconds
    while time.monotonic() < deadline:
        s = m.recv_match(type="STATUSTEXT", blocking=True, timeout=0.1)
        if s is not None:
            out.append((s.severity, s.text))
    return out


def test_interlock_refuses_arming_with_the_firmware_words(sitl_factory):
    sim = sitl_factory(flavour="ardupilot", noise="none", speedup=5.0)
    m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
    wait_position(m)
    # no radio: ch8 sits at 1800 = MIDDLE = interlock engaged -> "Arm: Motor Interlock Enabled", FAILED, CRITICAL
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_FAILED
    assert (M.MAV_SEVERITY_CRITICAL, "Arm: Motor Interlock Enabled") in texts(m, 0.3)
    set_param(m, "RC_OVERRIDE_TIME", -1)  # overrides never time out: the interlock stays low
    rc_override(m, {8: 1000})
    assert (M.MAV_SEVERITY_INFO, "RC8: MotorInterlock LOW") in texts(m, 0.5)
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    t_arm = sim.time_s
    # armed with the interlock low, GUIDED: take-off refused (Mode::do_user_takeoff), FAILED
    assert set_mode(m, GUIDED) == M.MAV_RESULT_ACCEPTED
    assert command(m, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0) == M.MAV_RESULT_FAILED
    # the rotor never starts: auto-disarm after DISARM_DELAY (10 s) as the firmware
    msg = wait_for(m, "STATUSTEXT", lambda s: s.text == "Disarming motors", timeout_s=5.0)
    assert msg.severity == M.MAV_SEVERITY_INFO
    print(f"auto-disarm {sim.time_s - t_arm:.1f} s after arming with the interlock low (DISARM_DELAY 10 s)")
    assert 9.5 <= sim.time_s - t_arm <= 11.5


def test_rotor_run_up_gates_takeoff_and_interlock_off_spools_down(sitl_factory):
    # the firmware's defaults (as measured): no GCS failsafe during the 10 s run-up with one GCS heartbeat
    sim = sitl_factory(flavour="ardupilot", noise="none", speedup=5.0, factory_params=True)
    m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}", sysid=255)  # a GCS at its default
    gcs_heartbeat(m)
    wait_position(m)
    for mid in (M.MAVLINK_MSG_ID_RPM, M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED):
        assert command(m, M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 50_000) == 0
    assert set_mode(m, GUIDED) == M.MAV_RESULT_ACCEPTED
    rc_override(m, {8: 1000})
    drain(m, max_s=0.1)
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    rc_override(m, {8: 1800})
    t_on_ms = sim.time_s * 1000
    # take-off accepted during the run-up (as the firmware), but no climb before the rotor is at speed
    assert command(m, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0) == M.MAV_RESULT_ACCEPTED
    full_ms, lift_ms = None, None
    deadline = time.monotonic() + 40.0  # wall time, generous under load (run-up + lift-off: ~2.5 s at speedup 5)
    while time.monotonic() < deadline and lift_ms is None:
        msg = m.recv_match(type=["RPM", "LOCAL_POSITION_NED", "SERVO_OUTPUT_RAW"], blocking=True, timeout=0.2)
        if msg is None:
            continue
        if msg.get_type() == "RPM" and full_ms is None and msg.rpm1 >= 1500.0:
            full_ms = sim.time_s * 1000
        if msg.get_type() == "SERVO_OUTPUT_RAW" and full_ms is not None:
            assert msg.servo8_raw == 1660  # HeliRSC: 1000 + H_RSC_SETPOINT 66 % after H_RSC_RAMP_TIME
        if msg.get_type() == "LOCAL_POSITION_NED" and msg.z < -0.3:
            lift_ms = msg.time_boot_ms
    assert full_ms is not None and lift_ms is not None
    runup_s = (full_ms - t_on_ms) / 1000
    print(f"run-up {runup_s:.2f} s (H_RSC_RUNUP_TIME 10 s; firmware ~10 s), lift-off {(lift_ms - t_on_ms) / 1000:.2f} s"
          " after the interlock (firmware 12.3 s)")
    assert 9.5 <= runup_s <= 10.6
    assert lift_ms >= full_ms - 150
    wait_for(m, "LOCAL_POSITION_NED", lambda p: p.z < -4.5, timeout_s=10.0)
    # interlock off in flight: RSC output drops at once, the rotor runs down, the helicopter sinks
    rc_override(m, {8: 1000})
    s8 = wait_for(m, "SERVO_OUTPUT_RAW", lambda s: s.servo8_raw == 1000, timeout_s=3.0)
    assert s8 is not None
    rpm = wait_for(m, "RPM", lambda r: r.rpm1 < 1100, timeout_s=5.0)
    assert rpm.rpm1 > 0
    wait_for(m, "LOCAL_POSITION_NED", lambda p: p.z > -0.5, timeout_s=10.0)


def test_rc_defaults_override_release_ignore_and_expiry(sitl_factory):
    sim = sitl_factory(flavour="ardupilot", noise="none", speedup=2.0)
    m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
    assert command(m, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_RC_CHANNELS, 20_000) == 0
    assert command(m, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_RC_CHANNELS_RAW, 20_000) == 0

    def chans():
        drain(m, max_s=0.05)
        rc = wait_for(m, "RC_CHANNELS")
        return [getattr(rc, f"chan{i}_raw") for i in range(1, 9)], rc

    ch, rc = chans()
    assert ch == [1500, 1500, 1000, 1500, 1800, 1000, 1000, 1800]  # the firmware SITL without a radio
    assert rc.chancount == 16 and rc.rssi == 255
    assert m.recv_match(type="RC_CHANNELS_RAW", blocking=True, timeout=0.3) is None  # not on MAVLink 2
    rc_override(m, {3: 1300})
    assert chans()[0][2] == 1300
    rc_override(m, {3: 0})  # 0 on ch1-8: release at once
    assert chans()[0][2] == 1000
    rc_override(m, {3: 1300})
    t_set = sim.time_s
    rc_override(m, {3: 65535})  # UINT16_MAX: ignore, the previous override stays until it expires
    assert chans()[0][2] == 1300
    from sitl_client import mavutil

    other = mavutil.mavlink_connection(f"tcp:127.0.0.1:{sim.tcp_port}", source_system=42, dialect="ardupilotmega")
    rc_override(other, {3: 1700})  # not SYSID_MYGCS: ignored
    assert chans()[0][2] == 1300
    while chans()[0][2] == 1300:
        pass
    expiry_s = sim.time_s - t_set
    print(f"override expired after {expiry_s:.2f} s (RC_OVERRIDE_TIME 3 s; firmware 3.1 s)")
    assert 2.9 <= expiry_s <= 3.3


def test_sticks_ignored_in_guided_collective_is_climb_rate_in_loiter(sitl_factory):
    sim = sitl_factory(flavour="ardupilot", noise="none", speedup=2.0, start="air", scenario="hover")
    m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
    assert command(m, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20_000) == 0

    def mean_vz(seconds: float) -> float:
        vz, deadline = [], time.monotonic() + seconds
        while time.monotonic() < deadline:
            rc_override(m, keep)
            p = m.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.1)
            if p is not None:
                vz.append(p.vz)
        return float(np.mean(vz[len(vz) // 3:]))

    keep = {3: 1000, 1: 1800}  # full descent, roll right: GUIDED ignores both
    vz = mean_vz(0.6)
    assert abs(vz) < 0.1 and abs(sim.true_state()[1]) < 0.2
    keep = {3: 1500, 1: 1500}
    rc_override(m, keep)
    assert set_mode(m, LOITER) == M.MAV_RESULT_ACCEPTED
    assert abs(mean_vz(0.4)) < 0.15  # mid stick: hold
    keep = {3: 1600}  # inside THR_DZ around mid: hold
    assert abs(mean_vz(0.4)) < 0.15
    keep = {3: 2000}
    vz_up = mean_vz(1.0)
    keep = {3: 1500}
    mean_vz(0.5)
    keep = {3: 1000}
    vz_dn = mean_vz(1.0)
    print(f"LOITER collective stick: 1000 -> {vz_dn:.2f} m/s down, 2000 -> {-vz_up:.2f} m/s up "
          "(PILOT_SPEED_UP 2.5; firmware 2.40 / 2.39 mean over 2 s)")
    assert vz_dn == pytest.approx(2.5, abs=0.35) and -vz_up == pytest.approx(2.5, abs=0.35)


def test_ekf_warmup_sequence(sitl_factory):
    sim = sitl_factory(flavour="ardupilot", noise="none", speedup=1.0, ekf_warmup_s=4.0)
    m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
    for mid in (M.MAVLINK_MSG_ID_EKF_STATUS_REPORT, M.MAVLINK_MSG_ID_GPS_RAW_INT, M.MAVLINK_MSG_ID_HOME_POSITION,
                M.MAVLINK_MSG_ID_LOCAL_POSITION_NED):
        assert command(m, M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 100_000) == 0
    rc_override(m, {8: 1000})
    # armed in STABILIZE (needs no position), GUIDED is refused until the EKF has a position
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert set_mode(m, GUIDED) == M.MAV_RESULT_FAILED
    assert (M.MAV_SEVERITY_WARNING, "Mode change to GUIDED failed: requires position") in texts(m, 0.2)
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == M.MAV_RESULT_ACCEPTED
    assert set_mode(m, GUIDED) == M.MAV_RESULT_ACCEPTED  # disarmed: any mode
    first: dict = {}
    flags_seen: list = []
    refused = False
    deadline = time.monotonic() + 7.0
    while time.monotonic() < deadline and "LOCAL_POSITION_NED" not in first:
        msg = m.recv_match(blocking=True, timeout=0.2)
        if msg is None:
            continue
        t = msg.get_type()
        if t == "EKF_STATUS_REPORT" and (not flags_seen or flags_seen[-1] != msg.flags):
            flags_seen.append(msg.flags)
        if t == "GPS_RAW_INT" and msg.fix_type >= 3:
            first.setdefault("GPS", sim.time_s)
        if t in ("HOME_POSITION", "LOCAL_POSITION_NED"):
            first.setdefault(t, sim.time_s)
        if not refused and sim.time_s > 1.0:
            refused = True
            assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_FAILED
            assert (M.MAV_SEVERITY_CRITICAL, "Arm: Need Position Estimate") in texts(m, 0.2)
    last = wait_for(m, "EKF_STATUS_REPORT", lambda e: e.flags == 0x33F, timeout_s=1.0).flags
    if flags_seen[-1] != last:
        flags_seen.append(last)
    print(f"EKF flags {[hex(f) for f in flags_seen]}, first GPS fix / HOME_POSITION / LOCAL_POSITION_NED at "
          f"{first.get('GPS', 0):.2f} / {first.get('HOME_POSITION', 0):.2f} / {first.get('LOCAL_POSITION_NED', 0):.2f} s")
    assert flags_seen[-3:] == [0x400, 0xA7, 0x33F][-len(flags_seen[-3:]):] and flags_seen[-1] == 0x33F
    assert 0.8 < first["GPS"] < first["HOME_POSITION"] < first["LOCAL_POSITION_NED"]
    assert 3.9 <= first["LOCAL_POSITION_NED"] <= 4.4
    rc_override(m, {8: 1000})
    assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED


def test_ftp_round_trip_and_errors(sitl_factory, tmp_path):
    sim = sitl_factory(flavour="ardupilot", noise="none", fs_dir=tmp_path)
    m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
    ftp = Ftp(m)
    body = b"-- test\n" + b"x" * 500 + b"\nreturn\n"  # the firmware probe's file: CRC 0x1f294fe3 there
    assert ardupilot_crc32(body) == 0x1F294FE3
    assert ftp.request(2)["op"] == 128  # ResetSessions
    ftp.upload("scripts/t1.lua", body)
    assert (tmp_path / "scripts" / "t1.lua").read_bytes() == body
    for path in (b"scripts/t1.lua", b"/scripts/t1.lua"):  # both spellings, as the firmware
        r = ftp.request(14, path)
        assert r["op"] == 128 and struct.unpack("<I", r["data"])[0] == 0x1F294FE3
    r = ftp.request(3, b"scripts")
    assert r["op"] == 128 and b"Ft1.lua\t516\0\0" in r["data"] and r["data"].startswith(b"D.\0\0D..\0\0")
    assert r["target"] == (OUR_SYSID, 191)
    assert ftp.request(3, b"scripts", offset=9)["data"] == b"\x06"  # past the entries: EndOfFile
    r = ftp.request(4, b"/scripts/t1.lua")  # OpenFileRO: size
    assert r["op"] == 128 and struct.unpack("<I", r["data"])[0] == len(body)
    assert ftp.request(4, b"scripts/t1.lua")["data"] == b"\x01"  # second session: Fail
    got = b""
    while True:
        r = ftp.request(5, size=239, offset=len(got))
        if r["op"] == 129:
            assert r["data"] == b"\x06"  # EndOfFile
            break
        got += r["data"]
    assert got == body
    assert ftp.request(1)["op"] == 128
    nak = lambda *a, **k: ftp.request(*a, **k)["data"]  # noqa: E731
    assert nak(4, b"scripts/nope.lua") == b"\x0a"  # FileNotFound
    assert nak(7, b"abc") == b"\x0a"  # WriteFile without a session
    assert nak(6, b"nodir/x.lua") == b"\x0a"
    assert nak(9, b"scripts") == b"\x08"  # FileExists
    assert nak(14, b"", size=0) == b"\x03"  # InvalidDataSize
    assert nak(12, b"x") == b"\x01" and nak(99) == b"\x01"  # unsupported: Fail
    assert ftp.request(8, b"scripts/t1.lua")["op"] == 128  # RemoveFile
    assert nak(8, b"scripts/t1.lua") == b"\x0a"
    assert not (tmp_path / "scripts" / "t1.lua").exists()


def test_factory_params_setup_and_reboot(sitl_factory):
    sim = sitl_factory(flavour="ardupilot", noise="none", speedup=1.0, factory_params=True)
    m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}", sysid=255)  # a GCS at its default
    gcs_heartbeat(m)
    from sitl_client import param

    assert param(m, "GUID_OPTIONS") == 0 and param(m, "SCR_ENABLE") == 0
    m.mav.param_request_read_send(1, 1, b"HFA_TIMEOUT_MS", -1)
    assert m.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5) is None  # no script, no parameter
    assert Ftp(m).request(3, b"scripts")["data"] == b"\x0a"  # no scripts/ directory yet
    # what `heliflight setup` does: parameters, the script over FTP, a reboot
    set_param(m, "GUID_OPTIONS", 8)
    set_param(m, "SCR_ENABLE", 1)
    ftp = Ftp(m)
    assert ftp.request(9, b"scripts")["op"] == 128
    ftp.upload("scripts/heliflight_act.lua", b"-- the real script\n")
    assert command(m, M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1) == M.MAV_RESULT_ACCEPTED
    closed, t0 = False, time.monotonic()
    while not closed and time.monotonic() - t0 < 2.0:  # the firmware SITL drops its TCP clients on reboot
        if select.select([m.port], [], [], 0.1)[0]:
            try:
                closed = m.port.recv(65536) == b""
            except (ConnectionResetError, BlockingIOError):
                closed = True
    assert closed
    m2, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}", sysid=255)
    assert (M.MAV_SEVERITY_INFO, "heliflight_act: ready, timeout 100 ms") in texts(m2, 3.0)
    assert param(m2, "GUID_OPTIONS") == 8 and param(m2, "SCR_ENABLE") == 1  # parameters kept
    assert param(m2, "HFA_TIMEOUT_MS") == 100  # the script runs and made its parameter
    # armed: reboot refused (the firmware answers FAILED)
    rc_override(m2, {8: 1000})
    wait_position(m2)
    assert command(m2, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert command(m2, M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1) == M.MAV_RESULT_FAILED
