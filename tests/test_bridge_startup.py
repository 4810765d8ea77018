"""Start-up sequence against the SITL: serial (pseudo-terminal), arming and take-off, PX4 OFFBOARD,
refusals and timeouts with clear messages, the ``heliflight fly`` command."""
from __future__ import annotations

import json
import math
import socket
import sys

import numpy as np
import pytest

from heliflight.bridge import Bridge, BridgeConfig, BridgeError
from heliflight.cli import main
from heliflight.profile import load_profile
from heliflight.recorder import read_record
from sitl.simulator import Simulator

PROFILE = load_profile("xcell60_wang2019")


def cfg(conn, **kw):
    base = dict(connect=conn, mission="hover", output="actuators", rate_hz=100.0, duration_s=3.0, rate_check_s=0.5,
                source="sitl", connect_timeout_s=3.0)
    base.update(kw)
    return BridgeConfig(**base)


def test_serial_path_through_the_sitl_pseudo_terminal():
    sys.setswitchinterval(0.0005)
    with Simulator(PROFILE, scenario="hover", start="air", noise="none", latency_s=0.0, serial_pty=True,
                   lockstep=True) as sim:
        assert sim.pty_path
        # MAVProxy's DEVICE,BAUD form (the baud in the connection string wins over --baud)
        res = Bridge(PROFILE, cfg(f"{sim.pty_path},921600", baud=57600, lockstep=True), log=lambda s: None).run()
    assert res.completed and res.fallback_confirmed
    assert res.t_s.size == pytest.approx(300, abs=2)
    assert np.max(np.abs(res.ref_pos_ned_m - res.x[:, :3])) < 0.05


def test_a_serial_link_too_slow_for_the_loop_is_refused_before_anything_is_touched():
    """TELEM2's default 57600 baud cannot carry 2 x 200 Hz of ATTITUDE and LOCAL_POSITION_NED: refused
    before a stream is asked for, naming the baud, what it carries and the fix."""
    with Simulator(PROFILE, scenario="hover", start="air", noise="none", serial_pty=True, lockstep=True) as sim:
        with pytest.raises(BridgeError, match=r"57600 baud carries 5760 bytes/s.*>= 320000 baud.*SERIALn_BAUD"):
            Bridge(PROFILE, cfg(f"{sim.pty_path},57600", lockstep=False), log=lambda s: None).run()


def test_arm_and_take_off_from_the_ground_then_fly():
    """As on the firmware: EKF warm-up, virtual RC, interlock off to arm, on for the run-up, take-off,
    the mission, LAND (no live pilot), disarmed, RC released."""
    with Simulator(PROFILE, scenario="hover", start="ground", noise="none", latency_s=0.0, ekf_warmup_s=12.0) as sim:
        sim.set_param("H_RSC_RUNUP_TIME", 3)
        log = []
        res = Bridge(PROFILE, cfg(f"tcp:127.0.0.1:{sim.tcp_port}", output="position", arm=True, takeoff_alt_m=3.0,
                                  virtual_rc=True), log=log.append).run()
        assert not sim.autopilot.armed
    assert res.completed and res.fallback_mode == "LAND" and res.fallback_confirmed, log
    assert abs(-res.x[0, 2] - 3.0) <= 0.3  # take-off done: within 0.3 m and not climbing
    assert math.hypot(res.x[0, 3], res.x[0, 4]) <= 0.1  # ... and not drifting sideways
    text = "\n".join(log)
    for step in ("autopilot: ArduPilot", "waiting for a usable position estimate", "ATTITUDE:", "virtual RC active",
                 "arming", "rotor run-up complete", "taking off", "take-off done", "GUIDED confirmed",
                 "LAND confirmed", "vehicle disarmed", "virtual RC released"):
        assert step in text, f"missing {step!r}:\n{text}"


def test_px4_offboard_after_streaming(tmp_path):
    rec = tmp_path / "px4.hfr"
    with Simulator(PROFILE, flavour="px4", scenario="hover", start="air", noise="none", latency_s=0.0) as sim:
        log = []
        res = Bridge(PROFILE, cfg(f"tcp:127.0.0.1:{sim.tcp_port}", fallback_mode="HOLD", record_path=str(rec)),
                     log=log.append).run()
        mode = sim.autopilot.mode_name
    assert res.completed and res.flavour == "px4", log
    assert res.fallback_mode == "HOLD" and res.fallback_confirmed and mode == "AUTO.LOITER"
    r = read_record(rec)
    assert r.meta["flavour"] == "px4" and r.complete


def test_rates_output_refused_without_guid_options_bit_3():
    with Simulator(PROFILE, scenario="hover", start="air", noise="none") as sim:
        sim.set_param("GUID_OPTIONS", 0)
        with pytest.raises(BridgeError, match=r"GUID_OPTIONS = 0: needed bit 3 \(8\).*heliflight setup"):
            Bridge(PROFILE, cfg(f"tcp:127.0.0.1:{sim.tcp_port}", output="rates"), log=lambda s: None).run()
        assert sim.autopilot.mode_name == "GUIDED" and not sim.autopilot._sp_times  # nothing was sent


def test_not_armed_is_refused():
    with Simulator(PROFILE, scenario="hover", start="ground", noise="none") as sim:
        with pytest.raises(BridgeError, match="not armed"):
            Bridge(PROFILE, cfg(f"tcp:127.0.0.1:{sim.tcp_port}"), log=lambda s: None).run()


def test_no_heartbeat_times_out_cleanly():
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)  # a silent peer: accepts, never speaks
    try:
        with pytest.raises(BridgeError, match=r"timed out after 1.0 s waiting for the autopilot HEARTBEAT"):
            Bridge(PROFILE, cfg(f"tcp:127.0.0.1:{srv.getsockname()[1]}", connect_timeout_s=1.0), log=lambda s: None).run()
    finally:
        srv.close()


def test_fly_command_end_to_end(tmp_path, capsys):
    rec = tmp_path / "fly.hfr"
    with Simulator(PROFILE, scenario="hover", start="air", noise="none", latency_s=0.0) as sim:
        rc = main(["fly", "--profile", "xcell60_wang2019", "--connect", f"tcp:127.0.0.1:{sim.tcp_port}",
                   "--mission", "hover", "--duration", "2", "--output", "actuators", "--record", str(rec)])
    cap = capsys.readouterr()
    assert rc == 0 and "outcome: complete" in cap.out and "fallback LAND confirmed" in cap.out, cap.out + cap.err
    assert read_record(rec).complete


def test_fly_refused_by_an_autopilot_not_set_up_says_why_in_its_json(tmp_path, capsys):
    """Factory parameters (SYSID_MYGCS 255, GUID_OPTIONS 0): refused before arming, exit 2, and --json
    holds the refusal with the autopilot's parameters named."""
    js = tmp_path / "fly.json"
    with Simulator(PROFILE, scenario="hover", start="ground", noise="none", latency_s=0.0, factory_params=True) as sim:
        rc = main(["fly", "--profile", "xcell60_wang2019", "--connect", f"tcp:127.0.0.1:{sim.tcp_port}",
                   "--mission", "hover", "--output", "rates", "--arm", "--json", str(js)])
        assert not sim.autopilot.armed
    cap = capsys.readouterr()
    out = json.loads(js.read_text())
    assert rc == 2 and (out["outcome"], out["exit_code"]) == ("refused", 2), cap.out + cap.err
    assert "SYSID_MYGCS = 255: needed 254" in out["failsafe"] and "GUID_OPTIONS = 0" in out["failsafe"]
    assert "heliflight setup" in out["failsafe"]


@pytest.mark.parametrize("argv, msg", [
    (["--rate", "1000"], "--rate must be in"),
    (["--controller", "pid"], "unknown controller"),
    (["--connect", "carrier-pigeon"], "not understood"),
    (["--mission", "nowhere.csv"], "cannot read waypoint file"),
])
def test_fly_command_bad_input_is_one_line(argv, msg, capsys):
    base = {"--profile": "xcell60_wang2019", "--connect": "tcp:127.0.0.1:9"}
    args = ["fly"]
    for k, v in base.items():
        if k not in argv:
            args += [k, v]
    args += argv
    rc = main(args)  # all refused before any connection is made
    err = capsys.readouterr().err
    assert rc == 2 and msg in err and "Traceback" not in err


def test_px4_refuses_offboard_without_a_stream_and_the_abort_is_clean():
    """Asking for OFFBOARD at once (no pre-stream) is refused by PX4; the bridge gives up after its
    timeout, stops streaming and requests nothing (it never had control)."""
    with Simulator(PROFILE, flavour="px4", scenario="hover", start="air", noise="none") as sim:
        with pytest.raises(BridgeError, match="did not switch to OFFBOARD within 1.0 s"):
            Bridge(PROFILE, cfg(f"tcp:127.0.0.1:{sim.tcp_port}", px4_prestream_s=0.0, mode_timeout_s=1.0),
                   log=lambda s: None).run()
        assert sim.autopilot.mode_name == "AUTO.LOITER"


def test_fly_over_udp_from_the_sitl_out_endpoint(capsys):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    with Simulator(PROFILE, scenario="hover", start="air", noise="none", out=(f"udp:127.0.0.1:{port}",)):
        rc = main(["fly", "--profile", "xcell60_wang2019", "--connect", f"udpin:127.0.0.1:{port}", "--mission", "hover",
                   "--duration", "2", "--output", "actuators"])
    assert rc == 0 and "outcome: complete" in capsys.readouterr().out


def test_virtual_rc_only_on_an_autopilot_that_says_it_is_a_simulator():
    """The autopilot decides, not the link: an ArduPilot without SIM_SPEEDUP (a real aircraft, here our
    SITL with the parameter removed) refuses the virtual RC over loopback too, unless confirmed; the
    SITL (it has SIM_SPEEDUP, as the firmware's) takes it."""
    with Simulator(PROFILE, scenario="hover", start="air", noise="none", lockstep=True) as sim:
        sim.call(lambda: sim.engine.autopilot.params.pop("SIM_SPEEDUP"))
        with pytest.raises(BridgeError, match="--virtual-rc refused: the autopilot does not say it is a simulator "
                                              ".*--confirm-virtual-rc"):
            Bridge(PROFILE, cfg(f"tcp:127.0.0.1:{sim.tcp_port}", virtual_rc=True, lockstep=True),
                   log=lambda s: None).run()
        assert sim.autopilot.rc.channels_us(sim.autopilot.t_us, 3.0)[7] == 1800  # nothing was overridden
    with Simulator(PROFILE, scenario="hover", start="air", noise="none", latency_s=0.0) as sim:
        log: list[str] = []
        res = Bridge(PROFILE, cfg(f"tcp:127.0.0.1:{sim.tcp_port}", virtual_rc=True, duration_s=1.0),
                     log=log.append).run()
        assert res.completed and any("the autopilot is a simulator: it has SIM_SPEEDUP" in m for m in log)


def test_px4_take_off_height_is_sent_as_amsl():
    """PX4 reads NAV_TAKEOFF param7 as AMSL: the bridge sends home AMSL + the height (a relative height
    would be refused as below ground)."""
    with Simulator(PROFILE, flavour="px4", scenario="hover", start="ground", noise="none", latency_s=0.0) as sim:
        log = []
        res = Bridge(PROFILE, cfg(f"tcp:127.0.0.1:{sim.tcp_port}", output="position", arm=True, takeoff_alt_m=3.0,
                                  telemetry_timeout_s=0.5),  # the take-off is under test, not staleness
                     log=log.append).run()
    assert res.completed and res.fallback_mode == "HOLD" and res.fallback_confirmed, log
    assert abs(-res.x[0, 2] - 3.0) <= 0.3


def test_take_off_settles_on_means_in_turbulence_but_not_in_a_sway():
    """Take-off done (heliflight.bridge.startup.TakeoffSettle), sampled at 200 Hz like the firmware's
    LOCAL_POSITION_NED. In SIM_WIND turbulence 2 the firmware's climb rate swings +-1 m/s about zero
    (measured: the instantaneous |climb| < 0.3 m/s never held for 1.2 s in 79 s): the 1 s means
    settle. The take-off's sideways sway (0.25 m/s, ~5 s period) is slow, so its mean passes zero:
    every sample's horizontal speed must be below 0.1 m/s. Still climbing at 0.5 m/s: not done."""
    from heliflight.bridge.startup import TakeoffSettle

    def first_done(height, vel):
        st = TakeoffSettle(5.0)
        for k in range(2000):
            t = k * 0.005
            if st.add(t, height(t), vel(t)):
                return t
        return None

    turbulent = first_done(lambda t: 5.0 + 0.1 * math.sin(2 * math.pi * 2 * t),
                           lambda t: (0.02, 0.0, -1.0 * math.cos(2 * math.pi * 2 * t)))
    assert turbulent is not None and turbulent <= 1.05
    sway = first_done(lambda t: 5.0, lambda t: (0.0, 0.25 * math.sin(2 * math.pi * t / 5.0) * (t < 6.0), 0.0))
    assert sway is not None and 6.0 < sway <= 7.05
    assert first_done(lambda t: 4.9 + 0.5 * t / 10, lambda t: (0.0, 0.0, -0.5)) is None
