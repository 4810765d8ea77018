"""Failsafe triggers injected into real-time flights against the SITL over real sockets.

Each trigger must end our setpoint stream within 2 loop periods plus its configured limit, and
(except a pilot mode change, where the pilot wins) the fallback mode must be confirmed.
"""
from __future__ import annotations

import _thread
import math
import socket
import sys
import threading
import time

import numpy as np
import pytest

from bridge_helpers import BlackholeRelay, profile_with
from heliflight.bridge import Bridge, BridgeConfig
from heliflight.bridge.link import mavutil
from heliflight.profile import load_profile
from heliflight.recorder import read_record
from heliflight.bridge.safety import Cause, State
from sitl.simulator import Simulator

RATE_HZ = 100.0
PERIOD_S = 1.0 / RATE_HZ
PROFILE = load_profile("xcell60_wang2019")


def make_bridge(port, **kw):
    cfg = BridgeConfig(connect=f"tcp:127.0.0.1:{port}", mission="hover", output=kw.pop("output", "actuators"),
                       rate_hz=RATE_HZ, duration_s=kw.pop("duration_s", 20.0), rate_check_s=0.5, source="sitl", **kw)
    return cfg


def fly_with_injection(inject, restore=None, after_s=0.5, sim_kwargs=None, bridge_kwargs=None, connect_port=None):
    """Fly a hover in real time; ``after_s`` after take-over call ``inject(sim)``; returns
    (result, t_inject_wall, sim facts). ``restore(sim)`` runs once the bridge tripped."""
    sys.setswitchinterval(0.0005)
    kw = dict(flavour="ardupilot", scenario="hover", start="air", noise="default", latency_s=0.02)
    kw.update(sim_kwargs or {})
    facts = {}
    with Simulator(PROFILE, **kw) as sim:
        port = connect_port(sim) if connect_port else sim.tcp_port
        bridge = Bridge(PROFILE, make_bridge(port, **(bridge_kwargs or {})), log=lambda s: None)
        t_inj = {}

        def watcher():
            while bridge.monitor.state is not State.ACTIVE:
                time.sleep(0.002)
            time.sleep(after_s)
            t_inj["wall"] = time.monotonic()
            inject(sim)
            while bridge.monitor.state is not State.TRIPPED:
                time.sleep(0.002)
            if restore:
                restore(sim)

        th = threading.Thread(target=watcher, daemon=True)
        th.start()
        res = bridge.run()
        sp_seen = list(sim.autopilot._sp_times)
        time.sleep(0.3)  # nothing may arrive after the hand-back
        facts["setpoints_after_handback"] = list(sim.autopilot._sp_times) != sp_seen
        facts["mode"] = sim.autopilot.mode_name
        th.join(timeout=2)
    return res, t_inj["wall"], facts


def handback_delay(res, t_inj):
    return res.last_setpoint_wall_s - t_inj


def test_telemetry_loss_hands_back_within_limit():
    res, t_inj, facts = fly_with_injection(lambda sim: sim.inject("drop_telemetry", True),
                                           restore=lambda sim: sim.inject("drop_telemetry", False))
    assert "telemetry stale" in res.failsafe
    assert handback_delay(res, t_inj) <= 0.1 + 2 * PERIOD_S
    assert res.fallback_confirmed and facts["mode"] == "LAND"
    assert not facts["setpoints_after_handback"]


def test_heartbeat_loss_hands_back_within_limit():
    res, t_inj, facts = fly_with_injection(lambda sim: sim.inject("stop_heartbeats", True),
                                           restore=lambda sim: sim.inject("stop_heartbeats", False))
    assert "heartbeat lost" in res.failsafe
    delay = handback_delay(res, t_inj)
    assert 1.5 - 1.0 <= delay <= 1.5 + 2 * PERIOD_S  # last heartbeat at most 1 s before the injection
    assert res.fallback_confirmed and facts["mode"] == "LAND"
    assert not facts["setpoints_after_handback"]


def test_pilot_mode_change_stops_commanding_and_requests_nothing():
    res, t_inj, facts = fly_with_injection(lambda sim: sim.inject("mode", "ALT_HOLD"))
    assert res.action == "stop" and "ALT_HOLD" in res.failsafe
    assert handback_delay(res, t_inj) <= 1.0 + 2 * PERIOD_S  # seen with the next 1 Hz HEARTBEAT
    assert res.fallback_mode is None and facts["mode"] == "ALT_HOLD"  # the pilot's choice stands
    assert not facts["setpoints_after_handback"]


class CorruptingProxy:
    """TCP man-in-the-middle: after ``corrupt`` is set, LOCAL_POSITION_NED carries NaN; every
    setpoint going up is decoded and checked for finiteness."""

    def __init__(self, upstream_port):
        self.lsock = socket.socket()
        self.lsock.bind(("127.0.0.1", 0))
        self.lsock.listen(1)
        self.port = self.lsock.getsockname()[1]
        self.upstream_port = upstream_port
        self.corrupt = False
        self.nonfinite_setpoints = 0
        self.law_started = False
        self.setpoints = 0
        self.running = True
        threading.Thread(target=self._run, daemon=True).start()

    def _run(self):
        down, _ = self.lsock.accept()
        up = socket.create_connection(("127.0.0.1", self.upstream_port))
        dec_up = mavutil.mavlink.MAVLink(None)
        dec_dn = mavutil.mavlink.MAVLink(None)
        dec_dn.robust_parsing = dec_up.robust_parsing = True
        enc = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        try:
            self._pump(down, up, dec_up, dec_dn, enc)
        except OSError:  # the bridge or the SITL closed its end
            pass
        finally:
            down.close()
            up.close()
            self.lsock.close()

    def _pump(self, down, up, dec_up, dec_dn, enc):
        import select
        while self.running:
            r, _, _ = select.select([down, up], [], [], 0.05)
            if up in r:
                data = up.recv(65536)
                if not data:
                    break
                out = b""
                for m in dec_dn.parse_buffer(data) or []:
                    if self.corrupt and m.get_type() == "LOCAL_POSITION_NED":
                        out += enc.local_position_ned_encode(m.time_boot_ms, math.nan, m.y, m.z, m.vx, m.vy, m.vz).pack(enc)
                    else:
                        out += m.get_msgbuf()
                down.sendall(out)
            if down in r:
                data = down.recv(65536)
                if not data:
                    break
                for m in dec_up.parse_buffer(data) or []:
                    if m.get_type() == "SET_ACTUATOR_CONTROL_TARGET":  # servo PWM for heliflight_act.lua
                        vals = list(m.controls[:4])  # the profile's channels 1..4
                        if all(800 <= v <= 2200 for v in vals):
                            self.law_started = True
                            self.setpoints += 1
                        elif self.law_started or sum(800 <= v <= 2200 for v in vals) != 1:
                            # the law's setpoints carry all four (NaN fails too); before take-over only the
                            # actuator-path check's single channel (NaN = leave the others to the mixer)
                            self.nonfinite_setpoints += 1
                up.sendall(data)


def test_nan_telemetry_never_reaches_an_output():
    proxies = []

    def via_proxy(sim):
        proxies.append(CorruptingProxy(sim.tcp_port))
        return proxies[0].port

    def inject(sim):
        proxies[0].corrupt = True

    def restore(sim):
        proxies[0].corrupt = False

    res, t_inj, facts = fly_with_injection(inject, restore=restore, connect_port=via_proxy)
    px = proxies[0]
    px.running = False
    assert "telemetry stale" in res.failsafe  # the NaN samples were dropped, the good ones aged
    assert handback_delay(res, t_inj) <= 0.1 + 2 * PERIOD_S
    assert px.setpoints > 20 and px.nonfinite_setpoints == 0
    assert np.all(np.isfinite(res.u_rad)) and np.all(np.isfinite(res.x))
    assert res.fallback_confirmed and facts["mode"] == "LAND"


def test_envelope_violation_in_flight(tmp_path):
    """Tilt limit 0.2 rad: the figure eight's reference needs < 0.1 rad (the pre-check passes), but
    the initial yaw and climb transient roll the vehicle by ~0.3 rad (lockstep, deterministic)."""
    from heliflight.commands.demo import fly_against_sitl

    prof = profile_with(tmp_path, envelope={"max_tilt_rad": 0.2})
    res, _ = fly_against_sitl(prof, output="actuators", lockstep=True, duration_s=30.0, log=lambda s: None)
    assert res.failsafe.startswith("envelope: tilt") and res.fallback_confirmed
    assert res.t_s[-1] < 10.0


def test_mission_outside_the_envelope_is_refused_before_take_over(tmp_path):
    from heliflight.bridge import BridgeError
    from heliflight.commands.demo import fly_against_sitl

    prof = profile_with(tmp_path, envelope={"geofence_north_m": [-3.0, 3.0]})
    with pytest.raises(BridgeError, match="does not fit the envelope.*north"):  # a circle is not fitted to it
        fly_against_sitl(prof, output="actuators", lockstep=True, duration_s=30.0, mission="circle",
                         log=lambda s: None)
    tiny = profile_with(tmp_path, envelope={"geofence_north_m": [-1.0, 1.0]})
    with pytest.raises(BridgeError, match="no room for a figure eight"):  # too small to fit a figure eight to
        fly_against_sitl(tiny, output="actuators", lockstep=True, duration_s=30.0, log=lambda s: None)


def test_ctrl_c_hands_back(tmp_path):
    rec = tmp_path / "ctrlc.hfr"
    sys.setswitchinterval(0.0005)
    with Simulator(PROFILE, scenario="hover", start="air", noise="none", latency_s=0.0) as sim:
        bridge = Bridge(PROFILE, make_bridge(sim.tcp_port, record_path=str(rec)), log=lambda s: None)

        def interrupter():
            while bridge.monitor.state is not State.ACTIVE:
                time.sleep(0.002)
            time.sleep(0.3)
            _thread.interrupt_main()

        threading.Thread(target=interrupter, daemon=True).start()
        with pytest.raises(KeyboardInterrupt):
            bridge.run()
        assert sim.autopilot.mode_name == "LAND"
    r = read_record(rec)
    msgs = [e["message"] for e in r.events]
    assert any("interrupted" in m for m in msgs) and any("fallback LAND confirmed" in m for m in msgs)
    assert r.complete


def test_crash_hands_back():
    with Simulator(PROFILE, scenario="hover", start="air", noise="none", latency_s=0.0) as sim:
        calls = {"n": 0}

        def truth():
            calls["n"] += 1
            if calls["n"] > 30:
                raise RuntimeError("sensor driver exploded")
            return sim.engine.rigid(), sim.engine.true_disturbances()

        bridge = Bridge(PROFILE, make_bridge(sim.tcp_port), log=lambda s: None, truth=truth)
        with pytest.raises(RuntimeError, match="exploded"):
            bridge.run()
        assert sim.autopilot.mode_name == "LAND"
        assert any("bridge crashed" in e[2] for e in bridge.events)


def test_a_stalled_bridge_hands_back_without_sending_what_it_computed_before_the_stall(tmp_path):
    """The process stops for 0.3 s between the law and the send (SIGSTOP, a frozen companion computer):
    the setpoint computed before it is not sent, the bridge hands back (LAND confirmed), and the
    record holds the stall."""
    rec = tmp_path / "stall.hfr"
    with Simulator(PROFILE, scenario="hover", start="air", noise="none", latency_s=0.0) as sim:
        calls = {"n": 0, "sent_before": None}

        def truth():
            calls["n"] += 1
            if calls["n"] == 50:
                calls["sent_before"] = len(sim.autopilot._sp_times)
                time.sleep(0.3)
            return sim.engine.rigid(), sim.engine.true_disturbances()

        bridge = Bridge(PROFILE, make_bridge(sim.tcp_port, record_path=str(rec)), log=lambda s: None, truth=truth)
        res = bridge.run()
        time.sleep(0.1)
        assert res.cause is Cause.LOOP_STALLED and "not sent" in res.failsafe
        assert res.fallback_mode == "LAND" and res.fallback_confirmed and sim.autopilot.mode_name == "LAND"
        assert len(sim.autopilot._sp_times) == calls["sent_before"]  # nothing after the stall
    r = read_record(rec)
    assert r.complete and any("stalled" in e["message"] for e in r.events)


def test_link_black_holed_for_a_second_then_back_the_fallback_is_confirmed():
    """The radio goes silent both ways for 1 s mid-hover: stale telemetry trips at once, the LAND request
    is lost in the silence and sent again until the autopilot confirms it once the link is back."""
    relay = {}

    def through_relay(sim):
        relay["r"] = BlackholeRelay(sim.tcp_port)
        return relay["r"].port

    res, t_inj, facts = fly_with_injection(lambda sim: relay["r"].blackhole(1.0), connect_port=through_relay,
                                           bridge_kwargs={"mode_timeout_s": 5.0})
    assert res.cause is Cause.TELEMETRY_STALE
    assert res.fallback_mode == "LAND" and res.fallback_confirmed, res.events[-3:]
    assert facts["mode"] == "LAND" and not facts["setpoints_after_handback"]


def test_autopilot_link_dies():
    """The SITL goes away mid-flight (socket closed): "link lost" at once, nothing more can be sent
    (the autopilot's own offboard-loss failsafe applies), the record is closed, no exception."""
    sys.setswitchinterval(0.0005)
    sim = Simulator(PROFILE, scenario="hover", start="air", noise="none", latency_s=0.0).start()
    bridge = Bridge(PROFILE, make_bridge(sim.tcp_port, mode_timeout_s=0.5), log=lambda s: None)

    def killer():
        while bridge.monitor.state is not State.ACTIVE:
            time.sleep(0.002)
        time.sleep(0.3)
        sim.stop()

    threading.Thread(target=killer, daemon=True).start()
    res = bridge.run()
    assert res.action == "failsafe" and res.failsafe.startswith("link lost") and res.fallback_confirmed is None
    assert "connection closed by the autopilot" in res.failsafe
