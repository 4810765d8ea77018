"""``heliflight setup`` and the servo-level Lua path on the real ArduCopter-heli 4.5.7 firmware.

Runs only with HELIFLIGHT_ARDUPILOT_SITL set (see tests/firmware.py). Each test has its own
firmware instance and run directory, cold-booted (factory parameters), both booted in parallel.
One servo test runs on the ground: the firmware drives the swash and tail outputs while disarmed
(measured: SERVO_OUTPUT_RAW follows the script disarmed and armed alike), so it checks both
disarmed and armed with the motor interlock low (RC8 = 1000 by RC_CHANNELS_OVERRIDE, the test as
pilot). Another runs the check as the bridge will: in a GUIDED hover at 5 m after the firmware's own
take-off (EKF ~40 s, rotor run-up 10 s: about 75 s, in parallel with the others).
"""
from __future__ import annotations

import time
from pathlib import Path

import pytest

import firmware
from firmware import requires_firmware, start_firmware

pytestmark = requires_firmware

ROOT = Path(__file__).resolve().parent.parent
PROFILE = str(ROOT / "hardware_profiles" / "xcell60_wang2019.yaml")
RATE_HZ = 100.0
# the check's own limit (two setpoint cycles + one SERVO_OUTPUT_RAW period) is what ``r.ok`` asserts;
# beyond it the follow must show a live path, not a fast host (measured alone: 8 ms; loaded: 23-52 ms)
FOLLOW_MAX_S = 0.1
# over HFA_TIMEOUT_MS: a SERVO_OUTPUT_RAW period, the TCP path, and the SITL's clock: the firmware counts
# the timeout in 400 Hz loops of its own time, which lags or catches up with the wall clock on a loaded
# machine (seen: 107-116 ms alone, 43-140 ms with three firmwares and other jobs on two cores)
RELEASE_MARGIN_S = 0.1


@pytest.fixture(scope="module")
def firmwares(tmp_path_factory):
    """Three cold-booted firmwares (own instance and run directory each), booting in parallel."""
    fws = []
    pick = firmware.free_instance
    firmware.free_instance = lambda: pick(20, 29)  # this module's instance numbers
    try:
        for i in range(3):
            fws.append(start_firmware(tmp_path_factory.mktemp(f"act{i}")))
            fws[-1].booted_s = time.monotonic()
    finally:
        firmware.free_instance = pick
    try:
        yield fws
    finally:
        for fw in fws:
            fw.stop()
            print(f"--- firmware instance {fw.instance} ({fw.rundir}), last lines:\n{fw.tail()}")


def setup_cli(conn: str, *extra: str) -> tuple[int, str]:
    import contextlib
    import io

    from heliflight.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = main(["setup", "--connect", conn, "--profile", PROFILE, *extra])
    return rc, out.getvalue()


def test_setup_apply_actuators_from_factory_fresh(firmwares):
    fw = firmwares[0]
    rc, text = setup_cli(fw.conn(), "--output", "actuators")
    assert rc == 1, text  # factory parameters: not set up, nothing written without --apply
    assert "run again with --apply" in text
    t0 = time.monotonic()
    rc, text = setup_cli(fw.conn(), "--output", "actuators", "--apply", "--yes")
    took = time.monotonic() - t0
    print(text, f"apply took {took:.1f} s")
    assert rc == 0, text
    for line in ("GUID_TIMEOUT", "FS_GCS_ENABLE", "SCR_ENABLE", "scripts/heliflight_act.lua"):
        assert any(ln.startswith(line) and ("write" in ln or "upload" in ln) for ln in text.splitlines()), line
    assert "uploaded scripts/heliflight_act.lua" in text and "CRC32 verified" in text
    assert "rebooting" in text
    assert "heliflight_act running" in text  # its "heliflight_act: ready" STATUSTEXT seen after the reboot
    script = fw.rundir / "scripts" / "heliflight_act.lua"  # the run directory is the SITL's file system
    from heliflight.bridge.setup import script_bytes

    assert script.read_bytes() == script_bytes()
    rc, text = setup_cli(fw.conn(), "--output", "actuators", "--apply", "--yes")
    assert rc == 0, text
    assert "nothing to change" in text
    assert "rebooting" not in text


def _connect(conn: str):
    from heliflight.bridge.link import Heartbeat, Link

    link = Link(conn)
    end = time.monotonic() + 10
    while time.monotonic() < end:
        m = link.recv(0.2)
        if isinstance(m, Heartbeat) and not m.is_gcs:
            link.set_target(m.sysid, m.compid)
            return link
    raise AssertionError("no HEARTBEAT")


def test_servo_path_follows_within_two_cycles_and_hands_back(firmwares):
    from heliflight.bridge.actuator_check import ops_from_link, verify_actuator_path
    from heliflight.bridge.link import Heartbeat

    fw = firmwares[1]
    rc, text = setup_cli(fw.conn(), "--output", "actuators", "--apply", "--yes")
    assert rc == 0 and "heliflight_act running" in text, text
    time.sleep(3.2)  # no GCS for > 3 s: the next GCS heartbeat is a new connection to the script
    link = _connect(fw.conn())
    try:
        armed = {"v": False}

        def on_message(m):
            if isinstance(m, Heartbeat) and not m.is_gcs:
                armed["v"] = m.armed

        ops = ops_from_link(link, on_message=on_message, ready_seen=False)
        link.send_heartbeat()  # a GCS after a silence: the script says "ready" again (it missed the boot line)
        end = time.monotonic() + 4.0
        while not ops.ready_seen() and time.monotonic() < end:
            ops.pump(0.1)
        assert ops.ready_seen(), "no 'heliflight_act: ready' on a new connection"
        link.request_message_interval("SERVO_OUTPUT_RAW", 2 * RATE_HZ)  # a 100 Hz request gives ~67 Hz here
        results = {}
        for ch in (4, 1):
            link.send_heartbeat()
            results[f"disarmed ch{ch}"] = verify_actuator_path(ops, channel=ch, rate_hz=RATE_HZ, timeout_ms=100,
                                                               margin_s=RELEASE_MARGIN_S)
        # armed on the ground, interlock low (rotor off): the pilot's RC8 at 1000
        end = time.monotonic() + 10.0
        while not armed["v"] and time.monotonic() < end:
            link.send_rc_override({8: 1000, 3: 1000})
            link.send_heartbeat()
            if time.monotonic() + 8.5 < end:  # the interlock switch needs a moment to be seen low
                ops.pump(0.1)
                continue
            link.arm(True)
            ops.pump(0.2)
        assert armed["v"], f"could not arm with the interlock low:\n{fw.tail()}"
        link.send_rc_override({8: 1000, 3: 1000})
        results["armed ch4"] = verify_actuator_path(ops, channel=4, rate_hz=RATE_HZ, timeout_ms=100,
                                                    margin_s=RELEASE_MARGIN_S)
        link.arm(False)
        ops.pump(0.2)
    finally:
        link.close()
    for name, r in results.items():
        print(f"{name}: follow {r.follow_delay_s * 1e3 if r.follow_delay_s is not None else float('nan'):.1f} ms, "
              f"release {r.release_delay_s * 1e3 if r.release_delay_s is not None else float('nan'):.1f} ms, "
              f"{r.base_pwm_us} -> {r.commanded_pwm_us} us, held {r.samples_held} samples")
    for name, r in results.items():
        assert r.ok, f"{name}: {r.reason}"
        assert r.follow_delay_s <= FOLLOW_MAX_S, name
        assert r.release_delay_s <= 0.1 + RELEASE_MARGIN_S, name
        assert r.samples_held >= 15, name  # held for most of the 0.3 s at 100 Hz


def test_servo_path_in_guided_hover_as_before_take_over(firmwares):
    from heliflight.bridge.actuator_check import ops_from_link, verify_actuator_path
    from heliflight.bridge.link import Heartbeat, LocalPosition

    fw = firmwares[2]
    rc, text = setup_cli(fw.conn(), "--output", "actuators", "--apply", "--yes")
    assert rc == 0, text
    link = _connect(fw.conn())
    st = {"hb": None, "pos": None}

    def on_message(m):
        if isinstance(m, Heartbeat) and not m.is_gcs:
            st["hb"] = m
        elif isinstance(m, LocalPosition):
            st["pos"] = m

    ops = ops_from_link(link, on_message=on_message, ready_seen=None)
    interlock = {"us": 1000}

    def wait(sec, cond=lambda: False):
        end = time.monotonic() + sec
        while time.monotonic() < end and not cond():
            if link.heartbeat_due(0.5):
                link.send_heartbeat()
                link.send_rc_override({8: interlock["us"], 3: 1500})
            ops.pump(0.05)
        return cond()

    def height_m():
        return -st["pos"].pos_ned_m[2] if st["pos"] is not None else float("nan")

    try:
        link.request_message_interval("LOCAL_POSITION_NED", 10)
        link.request_message_interval("SERVO_OUTPUT_RAW", 2 * RATE_HZ)
        # the EKF needs ~40 s from boot for a position the firmware takes off with
        assert wait(70, lambda: st["pos"] is not None and time.monotonic() - fw.booted_s > 48), fw.tail()
        link.set_mode("ardupilot", "GUIDED")
        assert wait(5, lambda: st["hb"] is not None and st["hb"].mode == "GUIDED"), fw.tail()
        for _ in range(10):  # arm with the interlock low (ARMING_CHECK 0 in the overlay)
            link.arm(True)
            if wait(0.5, lambda: st["hb"].armed):
                break
        assert st["hb"].armed, fw.tail()
        interlock["us"] = 2000  # rotor on: run-up ~10 s
        wait(11)
        link.takeoff(5.0)
        assert wait(30, lambda: height_m() > 4.5), f"take-off stalled at {height_m():.1f} m\n{fw.tail()}"
        wait(2)
        results = {}
        for ch in (4, 1):
            link.send_rc_override({8: 2000, 3: 1500})
            link.send_heartbeat()
            results[f"hover ch{ch}"] = verify_actuator_path(ops, channel=ch, rate_hz=RATE_HZ, timeout_ms=100,
                                                            margin_s=RELEASE_MARGIN_S)
            wait(1)
        h_end = height_m()
        link.set_mode("ardupilot", "LAND")
        wait(0.5)
    finally:
        link.close()
    for name, r in results.items():
        print(f"{name}: {r.reason}; {r.base_pwm_us} -> {r.commanded_pwm_us} us, held {r.samples_held}")
    for name, r in results.items():
        assert r.ok, f"{name}: {r.reason}"
        assert r.follow_delay_s <= FOLLOW_MAX_S and r.release_delay_s <= 0.1 + RELEASE_MARGIN_S, name
        assert r.samples_held >= 15, name
    assert h_end > 3.5, f"the helicopter sank to {h_end:.1f} m during the check"
