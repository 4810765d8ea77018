"""Pure pieces of the bridge's autopilot handling: EKF flags, fallback choice, virtual RC, link kinds."""
from __future__ import annotations

from types import SimpleNamespace

import pytest

from heliflight.bridge import ardupilot, px4, setup
from heliflight.bridge.link import RcChannels, StatusText, SysStatus
from heliflight.bridge.safety import Action, CycleInputs, FailsafeMonitor
from heliflight.bridge.session import BridgeError
from heliflight.bridge.vehicle import SENSOR_RC_RECEIVER, VehicleStatus, ekf_problems
from heliflight.bridge.virtual_rc import VirtualRC


def test_ekf_flags_as_the_firmware_reports_them():
    # ArduCopter-heli 4.5.7 SITL: 167 until GPS is used (constant-position mode), then 831
    assert "constant-position mode (no GPS yet)" in ekf_problems(167)
    assert any("absolute horizontal position" in p for p in ekf_problems(167))
    assert ekf_problems(831) == []
    assert ekf_problems(831 | 32768) == ["GPS glitching"]


def _vehicle(ch3_us: int, rssi: int = 255, rc_healthy: bool = True) -> VehicleStatus:
    v = VehicleStatus()
    pwm = [1500, 1500, ch3_us, 1500, 1800, 1000, 1000, 1800] + [0] * 10
    v.on_message(RcChannels(1000, tuple(pwm), 16, rssi), 0.0)
    v.on_message(SysStatus(SENSOR_RC_RECEIVER, SENSOR_RC_RECEIVER, SENSOR_RC_RECEIVER if rc_healthy else 0), 0.0)
    return v


def test_fallback_loiter_only_with_a_live_pilot_on_centred_sticks():
    assert ardupilot.fallback_for_rc(_vehicle(1500), "auto", False, 1500, 3)[0] == "LOITER"
    mode, why = ardupilot.fallback_for_rc(_vehicle(1000), "auto", False, 1500, 3)  # no radio: the firmware reads 1000
    assert mode == "LAND" and "1000 us" in why and "descend" in why
    assert ardupilot.fallback_for_rc(_vehicle(1500, rc_healthy=False), "auto", False, 1500, 3)[0] == "LAND"
    assert ardupilot.fallback_for_rc(_vehicle(1500, rssi=0), "auto", False, 1500, 3)[0] == "LAND"
    mode, why = ardupilot.fallback_for_rc(_vehicle(1500), "auto", True, 1500, 3)
    assert mode == "LAND" and "virtual RC" in why
    with pytest.raises(BridgeError, match="LOITER refused.*descend"):
        ardupilot.fallback_for_rc(_vehicle(1000), "LOITER", False, 1500, 3)
    with pytest.raises(BridgeError, match="PX4's"):
        ardupilot.fallback_for_rc(_vehicle(1500), "HOLD", False, 1500, 3)
    assert ardupilot.fallback_for_rc(_vehicle(1000), "LAND", False, 1500, 3)[0] == "LAND"
    cfg = SimpleNamespace(fallback_mode="auto", virtual_rc=False)
    assert px4.choose_fallback(None, cfg, {}, None)[0] == "HOLD"
    with pytest.raises(BridgeError, match="PX4 needs none"):
        px4.pilot_for(None, SimpleNamespace(virtual_rc=True), {})


def test_param_problems_name_the_parameter_and_the_fix():
    ok = {"FRAME_CLASS": 6.0, "GUID_OPTIONS": 8.0, "GUID_TIMEOUT": 0.5, "FS_GCS_ENABLE": 5.0, "RC8_OPTION": 32.0,
          "SYSID_MYGCS": 254.0}
    assert setup.setup_problems("ardupilot", "rates", ok) == []
    assert "FRAME_CLASS = 1" in setup.setup_problems("ardupilot", "rates", {**ok, "FRAME_CLASS": 1.0})[0]
    assert "GUID_OPTIONS = 0: needed bit 3 (8)" in setup.setup_problems("ardupilot", "rates", {**ok, "GUID_OPTIONS": 0.0})[0]
    assert setup.setup_problems("ardupilot", "position", {**ok, "GUID_OPTIONS": 0.0}) == []
    # a ground station at its default system id would keep the GCS failsafe from firing when the bridge dies
    assert "SYSID_MYGCS = 255: needed 254 (the bridge)" in setup.setup_problems("ardupilot", "position",
                                                                               {**ok, "SYSID_MYGCS": 255.0})[0]
    params = {f"RC{i}_OPTION": 0.0 for i in range(1, 17)}
    assert ardupilot.interlock_channel(params) is None
    assert ardupilot.interlock_channel({**params, "RC8_OPTION": 32.0}) == 8


def test_virtual_rc_channels_and_rate():
    rc = VirtualRC({1: 1500, 2: 1500, 3: 1500, 4: 1500}, interlock_channel=8)
    assert rc.channels_us() == {1: 1500, 2: 1500, 3: 1500, 4: 1500, 8: 1000}
    assert rc.due(0.0)
    rc.sent(0.0)
    assert not rc.due(0.1) and rc.due(0.2)  # 5 Hz: >= 2 Hz keeps the firmware's 3 s override alive
    rc.set_interlock(True)
    assert rc.channels_us()[8] == 2000 and rc.due(0.05)  # a change goes out at once
    rev = VirtualRC({}, interlock_channel=8, interlock_reversed=True)
    assert rev.interlock_us() == 2000  # reversed switch: high PWM = interlock off


def test_simulator_evidence_is_the_autopilot_s_own():
    assert ardupilot.simulator_evidence({"SIM_SPEEDUP": 1.0}).startswith("it has SIM_SPEEDUP")
    assert ardupilot.simulator_evidence({"SIM_SPEEDUP": None}) is None and ardupilot.simulator_evidence({}) is None
    assert "SIM_SPEEDUP" in ardupilot.startup_params("rates", virtual_rc=True)
    assert "SIM_SPEEDUP" not in ardupilot.startup_params("rates")  # a real aircraft would not answer: not asked


def test_disarm_in_flight_is_its_own_failsafe_reason():
    mon = FailsafeMonitor()
    mon.activate()
    d = mon.evaluate(CycleInputs(0.0, 0.0, 0.0, mode_ok=False, mode="GUIDED", new_telemetry=True, armed=False))
    assert d.action is Action.STOP and "disarmed in flight" in d.reason  # before the mode check


def test_statustext_kept_for_refusal_reasons():
    v = VehicleStatus()
    v.on_message(StatusText(2, "old"), 1.0)
    v.on_message(StatusText(2, "Arm: Motor Interlock Enabled"), 5.0)
    assert v.texts_since(4.0) == ["Arm: Motor Interlock Enabled"]
