"""The bridge against the real ArduCopter-heli 4.5.7 firmware (SITL), as a user runs it: the CLI.

Each test has its own firmware instance and run directory, booted cold (factory parameters plus the
SITL-only ARMING_CHECK 0). The instances boot together at the start of the module so their ~40 s EKF
warm-ups overlap; every wait is bounded. A second client (another GCS) uses the firmware's SERIAL1.
"""
from __future__ import annotations

import json
import math
import os
import signal
import socket
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from heliflight.recorder import read_record
from firmware import heliflight, requires_firmware, spawn_heliflight, start_firmware, wait_for_text
from mavproxy_client import MavProxy, requires_mavproxy

pytestmark = requires_firmware
FLY = ["fly", "--profile", "xcell60_wang2019", "--mission", "hover", "--output", "position"]
TAKEOFF = ["--arm", "--takeoff-alt", "5", "--virtual-rc"]
NAMES = ("done", "link", "mode", "disarm", "bridge_killed", "checks")


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    """One cold-booted firmware per test, booted in parallel."""
    root = tmp_path_factory.mktemp("firmware")
    with ThreadPoolExecutor(len(NAMES)) as pool:
        fws = dict(zip(NAMES, pool.map(lambda n: start_firmware(root / n), NAMES)))
    yield fws
    for fw in fws.values():
        fw.stop()


def _stream(m, name: str, hz: float) -> None:
    from pymavlink import mavutil

    m.mav.command_long_send(1, 1, 511, 0, getattr(mavutil.mavlink, f"MAVLINK_MSG_ID_{name}"), 1e6 / hz, 0, 0, 0, 0, 0)


def _heartbeat(m, timeout_s: float = 3.0):
    return m.recv_match(type="HEARTBEAT", blocking=True, timeout=timeout_s)


def _set_mode(m, custom_mode: int) -> None:
    m.mav.command_long_send(1, 1, 176, 0, 1, custom_mode, 0, 0, 0, 0, 0)


def _setup(fw, output: str = "position") -> None:
    res = heliflight("setup", "--connect", fw.conn(), "--profile", "xcell60_wang2019", "--output", output, "--apply",
                     timeout_s=120)
    assert res.returncode == 0, res.stdout + res.stderr


def _fly_until_takeover(fw, tmp_path, *extra: str, duration_s: float = 60.0):
    _setup(fw)
    log = tmp_path / "fly.log"
    proc = spawn_heliflight(*FLY, "--connect", fw.conn(), "--duration", str(duration_s), *TAKEOFF,
                            "--record", str(tmp_path / "r.hfr"), *extra, log_path=log)
    try:
        wait_for_text(log, "GUIDED confirmed: flying", 150, proc)
    except AssertionError:
        proc.kill()
        raise
    return proc, log


def test_cold_boot_setup_then_hover_and_hand_back(fleet, tmp_path):
    """setup --apply, then the bridge alone: EKF wait, interlock, run-up, take-off, hover, LAND, disarmed."""
    fw = fleet["done"]
    setup = heliflight("setup", "--connect", fw.conn(), "--profile", "xcell60_wang2019", "--output", "rates",
                       "--apply", timeout_s=120)
    assert setup.returncode == 0, setup.stdout + setup.stderr
    rec, out_json = tmp_path / "r.hfr", tmp_path / "out.json"
    t0 = time.monotonic()
    res = heliflight(*FLY, "--connect", fw.conn(), "--duration", "20", *TAKEOFF, "--record", str(rec),
                     "--json", str(out_json), timeout_s=300)
    out = res.stdout + res.stderr
    assert res.returncode == 0, out[-4000:]
    assert "Traceback" not in out
    for step in ("position estimate usable", "virtual RC active", "fallback (failsafe and mission end): LAND",
                 "rotor run-up complete", "take-off done", "GUIDED confirmed", "LAND confirmed", "vehicle disarmed",
                 "virtual RC released", "outcome: complete; fallback LAND confirmed"):
        assert step in out, f"missing '{step}':\n{out[-4000:]}"
    summary = json.loads(out_json.read_text())
    assert summary["outcome"] == "complete" and summary["failsafe"] is None
    r = read_record(rec)
    z = r.column("est.pos_ned_m.z")
    assert abs(-z[0] - 5.0) <= 0.3  # take-off done means within 0.3 m of the height
    # ... and a settled hover: the firmware's take-off sways sideways at 0.2-0.27 m/s for ~5 s after
    # it reaches the height; the law takes over below 0.1 m/s (the first sample within noise of it)
    assert math.hypot(r.column("est.vel_ned_m_s.x")[0], r.column("est.vel_ned_m_s.y")[0]) < 0.15
    err = np.stack([r.column(f"est.pos_ned_m.{a}") - r.column(f"ref.pos_ned_m.{a}") for a in "xyz"], axis=1)
    rms_3d = float(np.sqrt(np.mean(np.sum(err ** 2, axis=1))))
    assert rms_3d < 0.3, rms_3d  # the firmware's own position controller holding the hover
    assert any(e["kind"] == "info" and "run-up" in e["message"] for e in r.events)
    ana = heliflight("analyze", str(rec), "--json", str(tmp_path / "a.json"), timeout_s=120)
    assert ana.returncode == 0, ana.stderr
    assert time.monotonic() - t0 < 240


def test_autopilot_killed_mid_flight_reports_link_lost(fleet, tmp_path):
    fw = fleet["link"]
    proc, log = _fly_until_takeover(fw, tmp_path)
    time.sleep(2.0)
    fw.kill()
    t_kill = time.monotonic()
    rc = proc.wait(timeout=15)
    out = log.read_text()
    assert rc != 0 and "Traceback" not in out, out[-3000:]
    assert "link lost" in out
    assert time.monotonic() - t_kill < 10
    r = read_record(tmp_path / "r.hfr")  # closed and readable
    assert any(e["kind"] == "failsafe" and "link lost" in e["message"] for e in r.events)


def test_mode_change_by_another_gcs_stops_and_virtual_rc_holds_until_landed(fleet, tmp_path):
    fw = fleet["mode"]
    proc, log = _fly_until_takeover(fw, tmp_path)
    gcs = fw.client()
    _stream(gcs, "LOCAL_POSITION_NED", 10)
    _set_mode(gcs, 5)  # LOITER
    t_set = time.monotonic()
    wait_for_text(log, "mode changed to LOITER", 5, proc)
    assert time.monotonic() - t_set < 2.5  # detected on the next HEARTBEAT (1 Hz) plus a cycle
    # LOITER reads the collective stick as a climb rate: the virtual RC keeps it centred, so height holds
    z = []
    t_end = time.monotonic() + 4.0
    while time.monotonic() < t_end:
        msg = gcs.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=1)
        if msg is not None:
            z.append(msg.z)
    assert z and max(z) - min(z) < 0.6, (min(z), max(z))
    assert proc.poll() is None  # still the pilot's sticks while armed
    _set_mode(gcs, 9)  # LAND: lands and disarms
    rc = proc.wait(timeout=60)
    out = log.read_text()
    assert rc == 1 and "vehicle disarmed" in out and "virtual RC released" in out, out[-3000:]
    assert "Traceback" not in out


def test_disarm_by_another_gcs_in_flight_is_its_own_failsafe(fleet, tmp_path):
    fw = fleet["disarm"]
    proc, log = _fly_until_takeover(fw, tmp_path)
    gcs = fw.client()
    gcs.mav.command_long_send(1, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0)  # force disarm in flight
    t_cmd = time.monotonic()
    wait_for_text(log, "vehicle disarmed in flight", 5, proc)
    assert time.monotonic() - t_cmd < 2.0
    rc = proc.wait(timeout=20)
    out = log.read_text()
    assert rc == 1 and "Traceback" not in out, out[-3000:]


@requires_mavproxy
def test_gcs_failsafe_fires_with_mavproxy_attached_when_the_bridge_is_killed(fleet, tmp_path):
    """kill -9 of the bridge with MAVProxy on SERIAL1 at its defaults (system id 255, heartbeat 1 Hz;
    --streamrate -1 as docs/field.md asks): the firmware's GCS failsafe (heliflight setup: FS_GCS_ENABLE 5,
    SYSID_MYGCS = the bridge's 254) still leaves GUIDED by itself. With the bridge at 255, MAVProxy's
    heartbeats would reset it (GCS_Common.cpp handle_heartbeat) and GUIDED would hold."""
    from pymavlink import mavutil

    fw = fleet["bridge_killed"]
    proc, log = _fly_until_takeover(fw, tmp_path)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        watch_port = s.getsockname()[1]
    watcher = mavutil.mavlink_connection(f"udpin:127.0.0.1:{watch_port}", source_system=251)
    mp = MavProxy(fw.port + 2, tmp_path, streamrate=-1, out=f"udpout:127.0.0.1:{watch_port}")
    try:
        deadline = time.monotonic() + 30
        while True:  # MAVProxy is connected and passes the vehicle's heartbeats on
            hb = _heartbeat(watcher, 1.0)
            if hb is not None and (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1):
                break
            assert time.monotonic() < deadline, f"MAVProxy passed on no heartbeat in 30 s:\n{mp.out[-2000:]}"
        time.sleep(3.0)  # several of MAVProxy's own heartbeats have reached the firmware
        assert proc.poll() is None, log.read_text()[-3000:]
        os.killpg(proc.pid, signal.SIGKILL)
        t_kill = time.monotonic()
        mode = None
        while time.monotonic() - t_kill < 15:
            hb = _heartbeat(watcher)
            if hb is not None and (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1) and hb.custom_mode != 4:
                mode = hb.custom_mode
                break
        assert mode is not None, "still GUIDED 15 s after the bridge died, MAVProxy attached"
        assert time.monotonic() - t_kill < 5.0 + 3.0  # FS_GCS_TIMEOUT 5 s + heartbeat period + margin
        assert mode == 9  # LAND (FS_GCS_ENABLE 5)
    finally:
        mp.close()
        watcher.close()


def test_checks_before_arming_and_refusals(fleet, tmp_path):
    fw = fleet["checks"]
    # a factory-fresh autopilot: refused before arming, with what to run
    res = heliflight(*FLY, "--connect", fw.conn(), "--arm", "--takeoff-alt", "5", "--virtual-rc", timeout_s=60)
    out = res.stdout + res.stderr
    assert res.returncode == 2 and "FS_GCS_ENABLE = 0" in out and "heliflight setup --connect" in out, out[-3000:]
    assert "[bridge] arming" not in out
    _setup(fw)
    # an unwritable record path: refused before anything is sent
    res = heliflight(*FLY, "--connect", fw.conn(), "--arm", "--record", "/nonexistent/dir/r.hfr", timeout_s=30)
    assert res.returncode == 2 and "--record" in res.stderr and "Traceback" not in res.stderr + res.stdout
    # no transmitter, no --virtual-rc: the pilot is told to switch the interlock off; it stays disarmed
    res = heliflight(*FLY, "--connect", fw.conn(), "--arm", "--takeoff-alt", "5", "--pilot-timeout", "3",
                     timeout_s=200)
    out = res.stdout + res.stderr
    assert res.returncode == 2 and "PILOT: switch the motor interlock (RC8) OFF" in out, out[-3000:]
    assert "[bridge] arming" not in out
    # the mission from the take-off point must fit the envelope (altitude <= 40 m), checked before arming
    res = heliflight(*FLY, "--connect", fw.conn(), "--arm", "--takeoff-alt", "45", "--virtual-rc", timeout_s=60)
    out = res.stdout + res.stderr
    assert res.returncode == 2 and "does not fit the envelope" in out and "np.float64" not in out, out[-3000:]
    assert "[bridge] arming" not in out
    # a refusal shows the autopilot's own words
    gcs = fw.client()
    _set_mode(gcs, 9)  # LAND is not armable
    time.sleep(1.0)
    res = heliflight(*FLY, "--connect", fw.conn(), "--arm", "--virtual-rc", timeout_s=60)
    out = res.stdout + res.stderr
    assert res.returncode == 2 and "Arm: LAND mode not armable" in out and "MAV_RESULT_FAILED" in out, out[-3000:]
    # an abort after the bridge armed (Ctrl-C during the run-up): disarmed on the ground
    _set_mode(gcs, 0)
    log = tmp_path / "abort.log"
    proc = spawn_heliflight(*FLY, "--connect", fw.conn(), *TAKEOFF, log_path=log)
    wait_for_text(log, "rotor run-up: H_RSC_RUNUP_TIME", 60, proc)
    os.killpg(proc.pid, signal.SIGINT)
    proc.wait(timeout=20)
    out = log.read_text()
    assert "abort after arming, on the ground: disarming" in out and "autopilot disarmed" in out, out[-3000:]
    hb = None
    for _ in range(5):
        hb = _heartbeat(gcs)
        if hb is not None and hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1:
            break
    assert hb is not None and not hb.base_mode & 128
