"""``heliflight setup``: the requirement tables (pure), the command against our SITL over real
sockets, bad input. The firmware side (reboot, FTP, the Lua script) is tests/test_firmware_actuators.py."""
from __future__ import annotations

import contextlib
import io
import math
from pathlib import Path

import pytest

from heliflight.bridge.setup import required_params, requirements, script_bytes, setup_problems
from heliflight.cli import main

ROOT = Path(__file__).resolve().parent.parent
PROFILE = str(ROOT / "hardware_profiles" / "xcell60_wang2019.yaml")
CHANNELS = {"swash1": 1, "swash2": 2, "swash3": 3, "tail": 4}
ARDUPILOT_FACTORY = {"FRAME_CLASS": 6, "GUID_TIMEOUT": 3.0, "FS_GCS_ENABLE": 0, "GUID_OPTIONS": 0, "SCR_ENABLE": 0,
                     "RC8_OPTION": 32, "SYSID_MYGCS": 255,
                     "SERVO1_FUNCTION": 33, "SERVO2_FUNCTION": 34, "SERVO3_FUNCTION": 35, "SERVO4_FUNCTION": 36}


def test_required_params_per_autopilot_and_output():
    assert required_params("ardupilot", "rates") == ["FRAME_CLASS", "GUID_TIMEOUT", "FS_GCS_ENABLE", "SYSID_MYGCS",
                                                     "RC8_OPTION", "GUID_OPTIONS"]
    act = required_params("ardupilot", "actuators", CHANNELS)
    assert {"SCR_ENABLE", "HFA_TIMEOUT_MS", "SERVO1_FUNCTION", "SERVO4_FUNCTION"} <= set(act)
    assert "GUID_OPTIONS" not in act
    assert required_params("px4", "rates") == ["COM_OF_LOSS_T", "COM_OBL_RC_ACT", "NAV_DLL_ACT"]
    assert "PWM_MAIN_FUNC4" in required_params("px4", "actuators", CHANNELS)
    with pytest.raises(ValueError, match="unknown output"):
        required_params("ardupilot", "servo")


def test_setup_problems_name_each_unmet_requirement():
    probs = setup_problems("ardupilot", "rates", ARDUPILOT_FACTORY)
    assert [p.split(" ")[0] for p in probs] == ["GUID_TIMEOUT", "FS_GCS_ENABLE", "SYSID_MYGCS", "GUID_OPTIONS"]
    assert "needed 254 (the bridge)" in probs[2] and "bit 3 (8)" in probs[3]
    ready = dict(ARDUPILOT_FACTORY, GUID_TIMEOUT=0.5, FS_GCS_ENABLE=5, SYSID_MYGCS=254, GUID_OPTIONS=8 | 4)
    assert setup_problems("ardupilot", "rates", ready) == []
    assert setup_problems("ardupilot", "rates", dict(ready, FS_GCS_ENABLE=1)) == []  # RTL: the pilot's choice stays
    assert setup_problems("ardupilot", "rates", dict(ready, FRAME_CLASS=1))[0].startswith("FRAME_CLASS = 1")
    # the motor interlock: RC8 (factory) or another channel; RC8 unused is written, RC8 in use is refused
    assert setup_problems("ardupilot", "rates", dict(ready, RC8_OPTION=0, RC6_OPTION=32)) == []
    assert setup_problems("ardupilot", "rates", dict(ready, RC8_OPTION=0))[0].startswith("RC8_OPTION = 0")
    rc8 = next(r for r in requirements("ardupilot", "rates") if r.name == "RC8_OPTION")
    assert rc8.verdict(0, dict(ready, RC8_OPTION=0)) == 32
    assert math.isnan(rc8.verdict(41, dict(ready, RC8_OPTION=41)))
    act = setup_problems("ardupilot", "actuators", dict(ready, SCR_ENABLE=1), CHANNELS)
    assert act == [p for p in act if p.startswith("HFA_TIMEOUT_MS not readable (is heliflight_act.lua running?)")]
    assert len(act) == 1
    swapped = dict(ready, SCR_ENABLE=1, HFA_TIMEOUT_MS=100, SERVO4_FUNCTION=31)
    assert setup_problems("ardupilot", "actuators", swapped, CHANNELS)[0].startswith("SERVO4_FUNCTION = 31")


def test_the_lua_script_ships_as_package_data_and_speaks_the_protocol():
    text = script_bytes().decode()
    for needle in ("register_rx_msgid(MSGID_SET_ACTUATOR_CONTROL_TARGET)", "set_output_pwm_chan_timeout",
                   '"TIMEOUT_MS", 100', "heliflight_act: ready, timeout %d ms", "PWM_MIN_US, PWM_MAX_US = 800, 2200",
                   'string.unpack("<ffffffffBB", payload, 9)'):
        assert needle in text, needle
    assert 'unpack("<I8' not in text  # Lua integers are 32-bit on ArduPilot: a 64-bit time_usec cannot be unpacked
    pyproject = (ROOT / "pyproject.toml").read_text()
    assert '"bridge/lua/*.lua"' in pyproject


def run_cli(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(list(argv))
    return rc, out.getvalue(), err.getvalue()


def factory(sim) -> None:
    """The firmware's factory values of what rates output needs (the SITL may start set up)."""
    ap = sim.autopilot
    # the firmware's RC8_OPTION = 32 (motor interlock), which an older SITL does not list
    sim.call(lambda: (ap.params.setdefault("RC8_OPTION", 32.0), ap.param_types.setdefault("RC8_OPTION", True)))
    for name, value in {"GUID_OPTIONS": 0, "GUID_TIMEOUT": 3.0, "FS_GCS_ENABLE": 0}.items():
        sim.set_param(name, value)


def test_setup_rates_against_our_sitl_applies_then_has_nothing_to_change():
    from sitl.simulator import Simulator

    with Simulator("xcell60_wang2019", flavour="ardupilot", noise="none") as sim:
        factory(sim)
        conn = f"tcp:127.0.0.1:{sim.tcp_port}"
        rc, out, _ = run_cli("setup", "--connect", conn, "--profile", PROFILE, "--output", "rates")
        assert rc == 1 and "run again with --apply" in out, out
        rows = {ln.split()[0]: ln for ln in out.splitlines() if ln and ln.split()[0].isupper()}
        assert "write" in rows["GUID_OPTIONS"] and "write" in rows["GUID_TIMEOUT"] and "ok" in rows["FRAME_CLASS"]
        rc, out, _ = run_cli("setup", "--connect", conn, "--profile", PROFILE, "--output", "rates", "--apply", "--yes")
        assert rc == 0, out
        assert "GUID_OPTIONS = 8 (read back)" in out and "rebooting" not in out  # no reboot for these
        params = sim.autopilot.params
        assert (params["GUID_OPTIONS"], params["GUID_TIMEOUT"], params["FS_GCS_ENABLE"]) == (8, 0.5, 5)
        rc, out, _ = run_cli("setup", "--connect", conn, "--profile", PROFILE, "--output", "rates", "--apply", "--yes")
        assert rc == 0 and "nothing to change" in out, out


def test_setup_refuses_apply_while_armed():
    from sitl.simulator import Simulator

    with Simulator("xcell60_wang2019", flavour="ardupilot", noise="none", start="air") as sim:
        factory(sim)
        conn = f"tcp:127.0.0.1:{sim.tcp_port}"
        rc, out, _ = run_cli("setup", "--connect", conn, "--profile", PROFILE, "--output", "rates", "--apply", "--yes")
        assert rc == 1 and "refusing to change an armed vehicle" in out, out
        assert sim.autopilot.params["GUID_OPTIONS"] == 0


def test_bad_input_is_one_line_and_exit_2():
    rc, _, err = run_cli("setup", "--connect", "bogus", "--profile", PROFILE)
    assert rc == 2 and err.count("\n") == 1 and "connection 'bogus' not understood" in err
    rc, _, err = run_cli("setup", "--connect", "tcp:127.0.0.1:9", "--profile", "no_such_profile.yaml")
    assert rc == 2 and err.count("\n") == 1
    with pytest.raises(SystemExit) as exc:
        run_cli("setup", "--connect", "tcp:127.0.0.1:9", "--profile", PROFILE, "--output", "servo")
    assert exc.value.code == 2


def test_setup_px4_rates_against_our_sitl():
    from sitl.simulator import Simulator

    with Simulator("xcell60_wang2019", flavour="px4", noise="none") as sim:
        for name, value in {"COM_OF_LOSS_T": 1.0, "COM_OBL_RC_ACT": 0, "NAV_DLL_ACT": 0}.items():
            sim.set_param(name, value)  # PX4's defaults
        conn = f"tcp:127.0.0.1:{sim.tcp_port}"
        rc, out, _ = run_cli("setup", "--connect", conn, "--profile", PROFILE, "--output", "rates", "--apply", "--yes")
        assert rc == 0, out
        assert sim.autopilot.params["NAV_DLL_ACT"] == 3 and sim.autopilot.params["COM_OF_LOSS_T"] == 1.0
        rc, out, _ = run_cli("setup", "--connect", conn, "--profile", PROFILE, "--output", "rates")
        assert rc == 0 and "nothing to change" in out, out


def test_setup_actuators_against_our_sitl_uploads_reboots_and_rechecks(tmp_path):
    from sitl.simulator import Simulator

    with Simulator("xcell60_wang2019", flavour="ardupilot", noise="none", factory_params=True,
                   fs_dir=tmp_path) as sim:
        conn = f"tcp:127.0.0.1:{sim.tcp_port}"
        rc, out, _ = run_cli("setup", "--connect", conn, "--profile", PROFILE, "--output", "actuators",
                             "--apply", "--yes")
        assert rc == 0, out
        assert "uploaded scripts/heliflight_act.lua" in out and "rebooting" in out and "heliflight_act running" in out
        assert (tmp_path / "scripts" / "heliflight_act.lua").read_bytes() == script_bytes()
        rc, out, _ = run_cli("setup", "--connect", conn, "--profile", PROFILE, "--output", "actuators")
        assert rc == 0 and "nothing to change" in out, out
