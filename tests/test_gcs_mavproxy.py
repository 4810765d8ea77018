"""MAVProxy (pip package ``MAVProxy``) scripted against our SITL, as a new user would drive it.

Connect, ``link`` with 0 % loss, parameters, modes, the TradHeli start-up (``rc 8 1000`` before
``arm throttle``, then ``rc 8 2000`` for the rotor run-up, H_RSC_RUNUP_TIME 2), take-off, a mission loaded, listed and
flown in AUTO, and MAVProxy's own signing (``signing key``) against ``--signing-key``. MAVProxy
runs as a real process reading commands on stdin; its tlog is then read by ``analyze``.
The ``ftp`` module is left out (the SITL's MAVLink FTP is another branch's work; with it MAVProxy
waits for FTP before fetching parameters the classic way).
"""
from __future__ import annotations

import hashlib
import socket
import threading
import time
from pathlib import Path

import pytest

from heliflight.analysis.metrics import compute_metrics
from heliflight.bridge import Bridge, BridgeConfig
from heliflight.profile import load_profile
from heliflight.recorder import read_record
from heliflight.analysis.readers import load_log
from sitl.mission import ned_from_global
from sitl.simulator import Simulator
from mavproxy_client import MAVPROXY, MavProxy

if not Path(MAVPROXY).exists():
    pytest.skip("mavproxy.py not found: install the test extra (pip install 'heliflight[test]')",
                allow_module_level=True)
HOME = (47.397742, 8.545594, 488.0)


def wait(cond, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < deadline, f"timed out: {what}"
        time.sleep(0.05)


def write_wpl(path: Path, points) -> None:
    """QGC WPL 110: home, take-off to 5 m, waypoints (relative altitude)."""
    lines = ["QGC WPL 110", f"0\t1\t0\t16\t0\t0\t0\t0\t{HOME[0]:.7f}\t{HOME[1]:.7f}\t{HOME[2]:.2f}\t1",
             f"1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t5.0\t1"]
    for i, (lat, lon) in enumerate(points, start=2):
        lines.append(f"{i}\t0\t3\t16\t0\t1\t0\t0\t{lat:.7f}\t{lon:.7f}\t5.0\t1")
    path.write_text("\n".join(lines) + "\n")


def test_mavproxy_session(tmp_path: Path):
    with Simulator(flavour="ardupilot", noise="none", speedup=1.0) as sim:
        mp = MavProxy(sim.tcp_port, tmp_path)
        try:
            mp.expect(r"Received \d+ parameters", 20)
            assert "fence breach" not in mp.out.lower()
            mp.send("link")
            m = mp.expect(r"link 1 OK \((\d+) packets.*?(\d+) lost, ([\d.]+)% loss")
            assert int(m.group(1)) > 50 and int(m.group(2)) == 0 and float(m.group(3)) == 0.0
            mp.send("param show SYSID_MYGCS")
            mp.expect(r"SYSID_MYGCS\s+254")  # set up for the bridge: MAVProxy's RC overrides are ignored
            mp.send("param set SYSID_MYGCS 255")  # to fly from MAVProxy (docs/field.md)
            wait(lambda: sim.get_param("SYSID_MYGCS") == 255, 5, "SYSID_MYGCS set")
            mp.send("param set GUID_OPTIONS 8")
            wait(lambda: sim.get_param("GUID_OPTIONS") == 8, 5, "GUID_OPTIONS set")
            assert sim.get_param("GUID_TIMEOUT") == 0.5  # as set up by heliflight setup
            k = mp.mark()
            mp.send("param set GUID_TIMEOUT 99")  # out of range: refused with a STATUSTEXT
            mp.expect(r"Param denied GUID_TIMEOUT", since=k)
            assert sim.get_param("GUID_TIMEOUT") == 0.5
            mp.send("param set H_RSC_RUNUP_TIME 2")  # a short rotor run-up for the test
            wait(lambda: sim.get_param("H_RSC_RUNUP_TIME") == 2, 5, "H_RSC_RUNUP_TIME set")
            # a mission: load, list back, fly in AUTO
            lat1, lon1 = HOME[0] + 10.0 / 111319.5, HOME[1]
            write_wpl(tmp_path / "m.txt", [(lat1, lon1)])
            mp.send(f"wp load {tmp_path / 'm.txt'}")
            mp.expect(r"Sent all 3 waypoints|Loaded 3 waypoints", 10)
            k = mp.mark()
            mp.send("wp list")
            mp.expect(r"Requesting 3 waypoints", since=k)
            mp.send("mode GUIDED")
            mp.expect(r"GUIDED>")
            # TradHeli start-up: EKF position, motor interlock (RC8) low, arm, interlock high
            wait(lambda: sim.autopilot.ekf.position_ok(sim.autopilot.t_us), 10, "EKF position")
            k = mp.mark()
            mp.send("rc 8 1000")
            mp.expect(r"RC8: MotorInterlock LOW", since=k)
            mp.send("arm throttle")
            mp.expect(r"ARMED")
            k = mp.mark()
            mp.send("rc 8 2000")
            mp.expect(r"RC8: MotorInterlock HIGH", since=k)
            mp.send("takeoff 3")  # accepted during the run-up; climbs once the rotor is at speed
            wait(lambda: -sim.true_state()[2] > 2.5, 15, "take-off")
            mp.send("mode AUTO")
            mp.expect(r"AUTO>")
            want = ned_from_global(HOME, lat1, lon1, HOME[2] + 5.0)
            wait(lambda: abs(sim.true_state()[0] - want[0]) < 1.0 and abs(sim.true_state()[2] - want[2]) < 1.0,
                 30, "AUTO flies to the waypoint")
            mp.expect(r"[Rr]eached waypoint #?2|waypoint 2", 10)
            mp.send("link")
            k = mp.mark()
            mp.send("link")
            m = mp.expect(r"link 1 OK \((\d+) packets.*?(\d+) lost, ([\d.]+)% loss", since=k)
            assert int(m.group(2)) == 0
        finally:
            mp.close()
    # MAVProxy's tlog: analyze sees the vehicle's packets without loss
    log = load_log(str(tmp_path / "mav.tlog"))
    pl = compute_metrics(log)["packet_loss"]
    assert pl["source"] == "1/1" and pl["lost"] == 0 and pl["received"] > 100


def test_mavproxy_signing(tmp_path: Path):
    """MAVProxy's ``signing key PASS`` (key = SHA-256 of the passphrase) against --signing-key."""
    key = hashlib.sha256(b"heliflight").digest()
    with Simulator(flavour="ardupilot", noise="none", speedup=1.0, signing_key=key) as sim:
        mp = MavProxy(sim.tcp_port, tmp_path)
        try:
            mp.expect(r"Detected vehicle 1:1", 20)  # the SITL's signed heartbeats are decoded
            mp.send("mode GUIDED")  # unsigned: ignored
            time.sleep(1.5)
            assert sim.autopilot.mode_name == "STABILIZE"
            mp.send("signing key heliflight")
            mp.expect(r"Setup signing key|signing", 5)
            mp.send("mode GUIDED")
            wait(lambda: sim.autopilot.mode_name == "GUIDED", 5, "signed mode change")
            assert sim.server.signing.rejected["unsigned"] >= 1
        finally:
            mp.close()


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sk:
        sk.bind(("127.0.0.1", 0))
        return sk.getsockname()[1]


def _fly_through(mp_out_port: int, record: Path, duration_s: float, on_takeover=None):
    """The bridge on MAVProxy's --out (udpin), rates output, hover; ``on_takeover()`` once flying."""
    lines: list[str] = []

    def log(line: str) -> None:
        lines.append(line)
        if on_takeover is not None and "confirmed: flying" in line:
            threading.Timer(1.0, on_takeover).start()

    cfg = BridgeConfig(connect=f"udpin:127.0.0.1:{mp_out_port}", mission="hover", output="rates", rate_hz=50.0,
                       duration_s=duration_s, source="sitl", record_path=str(record))
    return Bridge(load_profile("xcell60_wang2019"), cfg, log=log).run(), lines


def test_bridge_through_mavproxy(tmp_path: Path):
    """A companion-computer set-up: MAVProxy on the autopilot, the bridge on its UDP output. With
    ``--streamrate -1`` (MAVProxy leaves the stream rates alone) the bridge's 100 Hz telemetry holds (50 Hz loop)
    and the flight completes."""
    for attempt in range(2):  # a host stall (2 shared cores, MAVProxy is Python too) can starve a run once
        port = _free_udp_port()
        with Simulator(flavour="ardupilot", noise="none", start="air", rate_loop="fast") as sim:
            mp = MavProxy(sim.tcp_port, tmp_path, streamrate=-1, out=f"udp:127.0.0.1:{port}")
            try:
                mp.expect(r"Detected vehicle 1:1", 20)
                res, lines = _fly_through(port, tmp_path / "r.hfr", 4.0)
            finally:
                mp.close()
        if res.completed or "stale" not in (res.failsafe or ""):
            break
        print(f"repeating after a host stall: {res.failsafe}")
    assert res.completed, "\n".join(lines[-20:])
    assert res.loop["achieved_rate_hz"] > 45.0


def test_mavproxy_stream_reset_in_flight_fails_safe_and_says_why(tmp_path: Path):
    """MAVProxy's ``set streamrate 4`` (what it sends every 15 s by default) resets every stream on the
    channel with REQUEST_DATA_STREAM. ArduPilot applies our asked-again rate only after the 4 Hz send
    it has scheduled, so the telemetry gap outlasts the staleness limit: the bridge hands back in
    LAND, and the record and log say which streams fell behind and what to do."""
    port = _free_udp_port()
    with Simulator(flavour="ardupilot", noise="none", start="air", rate_loop="fast") as sim:
        mp = MavProxy(sim.tcp_port, tmp_path, streamrate=-1, out=f"udp:127.0.0.1:{port}")
        try:
            mp.expect(r"Detected vehicle 1:1", 20)
            # a hover long enough for MAVProxy to act on its console command on a loaded host; the
            # failsafe ends it when the reset lands
            res, lines = _fly_through(port, tmp_path / "r.hfr", 30.0, on_takeover=lambda: mp.send("set streamrate 4"))
        finally:
            mp.close()
    assert not res.completed and "telemetry stale" in (res.failsafe or ""), "\n".join(lines[-20:])
    assert "fell behind and were asked again" in res.failsafe and "--streamrate -1" in res.failsafe
    assert any("LAND confirmed" in ln for ln in lines)
    said = [ln for ln in lines if "telemetry fell behind" in ln]
    assert said and "ATTITUDE" in said[0] and "--streamrate -1" in said[0]
    events = [e["message"] for e in read_record(str(tmp_path / "r.hfr")).events]
    assert any(m.startswith("telemetry fell behind") for m in events)
