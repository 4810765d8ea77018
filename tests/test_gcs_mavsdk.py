"""MAVSDK (the native binding, pip package ``mavsdk`` 4.x) as an independent client of our SITL.

Telemetry and health (is_armable, home), int and float parameters round trip, arm, take-off,
the canonical offboard start (one setpoint, then start: PX4), a mission uploaded and flown in
AUTO, land. ArduPilot (TradHeli): MAVSDK sends no RC overrides, so a small pymavlink "pilot" at
SYSID_MYGCS 255 holds the motor interlock (RC8) low for arming, then high for the rotor run-up
(H_RSC_RUNUP_TIME 2), and ch3 at mid stick. Skipped with the reason if ``mavsdk`` is not installed
or its library cannot load.
"""
from __future__ import annotations

import math
import threading
import time

import pytest

from sitl.simulator import Simulator
from sitl_client import connect, gcs_heartbeat, rc_override, wait_position

try:
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.mission import Mission, MissionItem, MissionPlan
    from mavsdk.plugins.mission_raw import MissionItem as MissionRawItem
    from mavsdk.plugins.mission_raw import MissionRaw
    from mavsdk.plugins.offboard import Offboard, PositionNedYaw
    from mavsdk.plugins.param import Param, ParamResult
    from mavsdk.plugins.telemetry import Telemetry
except (ImportError, OSError) as exc:  # the wheel ships libcmavsdk.so: an unsupported platform fails here
    pytest.skip(f"MAVSDK not usable ({exc}); install the test extra: pip install 'heliflight[test]'",
                allow_module_level=True)

HOME = (47.397742, 8.545594, 488.0)


def offset(n_m: float, e_m: float) -> tuple[float, float]:
    return (HOME[0] + math.degrees(n_m / 6378137.0),
            HOME[1] + math.degrees(e_m / (6378137.0 * math.cos(math.radians(HOME[0])))))


class Client:
    def __init__(self, port: int):
        self.ms = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        assert int(self.ms.add_any_connection(f"tcpout://127.0.0.1:{port}")) == 0
        self.system = self.ms.first_autopilot(5.0)
        assert self.system is not None, "MAVSDK found no autopilot"
        self.tel, self.param, self.action = Telemetry(self.system), Param(self.system), Action(self.system)
        self.mission, self.offboard = Mission(self.system), Offboard(self.system)

    def close(self) -> None:
        self.ms.destroy()


class Pilot:
    """The pilot's radio for ArduCopter-heli (MAVSDK sends no RC overrides): a pymavlink link at
    SYSID_MYGCS 255 sending RC_CHANNELS_OVERRIDE (ch3 collective, ch8 motor interlock) and a GCS
    HEARTBEAT at 5 Hz from a background thread (RC_OVERRIDE_TIME 3 s), reading and discarding
    what the vehicle sends."""

    def __init__(self, port: int):
        self.m, _ = connect(f"tcp:127.0.0.1:{port}")
        self.ch8, self.ch3 = 1000, 1500
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> "Pilot":
        self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.is_set():
            gcs_heartbeat(self.m)
            rc_override(self.m, {3: self.ch3, 8: self.ch8})
            while self.m.recv_match(blocking=False) is not None:
                pass
            self._stop.wait(0.2)

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self.m.close()


def heli_arm(flavour: str, sim, c: Client) -> Pilot | None:
    """Arm as a TradHeli user does (ArduPilot): rotor run-up 2 s, EKF position, interlock low,
    arm, interlock high (the rotor runs up; take-off climbs once it is at speed). PX4: just arm."""
    if flavour == "px4":
        c.action.arm()
        return None
    assert c.param.set_param_int("H_RSC_RUNUP_TIME", 2) == ParamResult.SUCCESS
    pilot = Pilot(sim.tcp_port)
    try:
        # EKF warm-up: MAVSDK's health flags come early; the first LOCAL_POSITION_NED does not
        wait_position(pilot.m)
        pilot.start()
        wait(lambda: not sim.autopilot.interlock, 5, "interlock low (RC8 1000)")
        c.action.arm()
        pilot.ch8 = 2000
        wait(lambda: sim.autopilot.interlock, 5, "interlock high (RC8 2000)")
    except BaseException:
        pilot.stop()
        raise
    return pilot


def wait(cond, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < deadline, f"timed out: {what}"
        time.sleep(0.05)


@pytest.fixture(params=["px4", "ardupilot"])
def flight(request):
    sim = Simulator(flavour=request.param, noise="none", speedup=4.0).start()
    client = Client(sim.tcp_port)
    pilots: list = []
    yield request.param, sim, client, pilots
    for pilot in pilots:
        if pilot is not None:
            pilot.stop()
    client.close()
    sim.stop()


def test_mavsdk_telemetry_and_params(flight):
    flavour, sim, c, pilots = flight
    wait(lambda: c.tel.health().is_armable and c.tel.health().is_home_position_ok, 5, "health")
    home = c.tel.home()
    assert home.latitude_deg == pytest.approx(HOME[0]) and home.absolute_altitude_m == pytest.approx(HOME[2], abs=0.01)
    sysid = "MAV_SYS_ID" if flavour == "px4" else "SYSID_THISMAV"
    assert c.param.get_param_int(sysid) == 1
    ints = ("NAV_DLL_ACT", "COM_OBL_RC_ACT", "SYSID_MYGCS") if flavour == "px4" else ("FS_GCS_ENABLE", "SYSID_MYGCS")
    for name, value in zip(ints, (2, 4, 250)):
        assert c.param.set_param_int(name, value) == ParamResult.SUCCESS
        assert c.param.get_param_int(name) == value and sim.get_param(name) == value
    fname = "COM_OF_LOSS_T" if flavour == "px4" else "GUID_TIMEOUT"
    assert c.param.set_param_float(fname, 2.5) == ParamResult.SUCCESS
    assert c.param.get_param_float(fname) == pytest.approx(2.5) and sim.get_param(fname) == pytest.approx(2.5)


def test_mavsdk_arm_takeoff_offboard_land(flight):
    flavour, sim, c, pilots = flight
    wait(lambda: c.tel.health().is_armable, 5, "armable")
    c.action.set_takeoff_altitude(4.0)
    pilots.append(heli_arm(flavour, sim, c))
    c.action.takeoff()
    wait(lambda: -sim.true_state()[2] > 3.7, 15, "take-off to 4 m")
    if flavour == "px4":  # MAVSDK's documented offboard start: one setpoint, then start
        c.offboard.set_position_ned(PositionNedYaw(5.0, 0.0, -4.0, 0.0))
        c.offboard.start()
        wait(lambda: abs(sim.true_state()[0] - 5.0) < 0.3, 15, "offboard position")
        c.offboard.stop()
    c.action.land()
    wait(lambda: not sim.autopilot.armed, 30, "landed and disarmed")
    assert sim.true_state()[2] == pytest.approx(0.0, abs=0.1)


def raw_item(seq: int, command: int, frame: int, lat: float, lon: float, alt: float, p2: float = 0.0):
    return MissionRawItem(seq, frame, command, int(seq == 0), 1, 0.0, p2, 0.0, math.nan,
                          int(round(lat * 1e7)), int(round(lon * 1e7)), alt, 0)


def test_mavsdk_mission_upload_and_fly(flight):
    """PX4: the Mission plugin. ArduPilot: MissionRaw with home as item 0 (ArduCopter keeps item
    0 as home and never flies it; MAVSDK's Mission plugin sends no placeholder for it)."""
    flavour, sim, c, pilots = flight
    wait(lambda: c.tel.health().is_armable, 5, "armable")
    legs = [offset(n, e) for n, e in ((0.0, 0.0), (12.0, 0.0), (12.0, 12.0))]
    if flavour == "px4":
        items = [MissionItem(lat, lon, 5.0, 4.0, True, math.nan, math.nan, MissionItem.CameraAction.NONE,
                             math.nan, math.nan, 1.0, math.nan, math.nan, MissionItem.VehicleAction.NONE)
                 for lat, lon in legs]
        c.mission.upload_mission(MissionPlan(items))
        got = c.mission.download_mission().mission_items
        assert len(got) == 3 and got[2].latitude_deg == pytest.approx(legs[2][0], abs=1e-7)
        c.action.arm()
        c.mission.start_mission()
        finished = c.mission.is_mission_finished
    else:
        raw = MissionRaw(c.system)
        rel = 6  # MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        plan = [raw_item(0, 16, 0, HOME[0], HOME[1], HOME[2]), raw_item(1, 22, rel, *legs[0], 5.0)]
        plan += [raw_item(2 + k, 16, rel, lat, lon, 5.0, p2=1.0) for k, (lat, lon) in enumerate(legs[1:])]
        raw.upload_mission(plan)
        got = raw.download_mission()
        assert [(r.seq, r.command) for r in got] == [(0, 16), (1, 22), (2, 16), (3, 16)]
        assert got[0].z == pytest.approx(HOME[2]) and got[3].x == plan[3].x
        pilots.append(heli_arm(flavour, sim, c))  # ArduCopter arms outside AUTO, then AUTO takes off
        raw.start_mission()
        finished = lambda: sim.autopilot.mission_store.current >= 3  # noqa: E731 (all items done)
    wait(finished, 40, "mission finished")
    # the last item is reached at its acceptance radius; the heli then settles over it
    wait(lambda: math.hypot(sim.true_state()[0] - 12.0, sim.true_state()[1] - 12.0) < 1.0, 10, "settle")
    assert -sim.true_state()[2] == pytest.approx(5.0, abs=1.0)
    c.action.land()
    wait(lambda: not sim.autopilot.armed, 30, "landed")
