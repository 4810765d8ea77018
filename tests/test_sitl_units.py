"""SITL building blocks without sockets: servos, sensors, stream rates, autopilot rules, profile, CLI."""
import math
import time
from pathlib import Path

import numpy as np
import pytest

from heliflight.cli import main
from heliflight.profile import ProfileError, load_profile
from sitl.actuators import ServoBank, ServoParams
from sitl.autopilot import ARDUPILOT_MODES, PX4_MODES
from sitl.engine import Engine, EngineConfig
from sitl.sensors import NoiseParams, SensorModel
from sitl.telemetry import StreamTable

ROOT = Path(__file__).resolve().parent.parent
PROFILE = load_profile("xcell60_wang2019")


def test_servo_delay_lag_and_rate_limit():
    dt = 0.0025
    bank = ServoBank(ServoParams(delay_s=0.005, lag_s=0.0, rate_norm_s=1e6), dt, [0.0])
    assert [bank.step([1.0])[0] for _ in range(3)] == [0.0, 0.0, 1.0]  # two-step transport delay
    lag = ServoBank(ServoParams(delay_s=0.0, lag_s=0.02, rate_norm_s=1e6), dt, [0.0])
    ys = [lag.step([0.1])[0] for _ in range(8)]  # one time constant
    assert ys[-1] == pytest.approx(0.1 * (1 - math.exp(-1)), rel=1e-6)
    slew = ServoBank(ServoParams(delay_s=0.0, lag_s=0.0, rate_norm_s=10.0), dt, [0.0])
    ys = [slew.step([1.0])[0] for _ in range(4)]
    assert ys == pytest.approx([0.025, 0.05, 0.075, 0.1])
    assert slew.step([5.0])[0] <= 1.0
    with pytest.raises(ValueError):
        ServoBank(ServoParams(rate_norm_s=0.0), dt, [0.0])


def test_sensor_noise_levels_latency_and_seed():
    x = [1.0, 2.0, -5.0, 0, 0, 0, 0.1, -0.1, 0.3, 0, 0, 0]
    s = SensorModel(NoiseParams.from_sitl(PROFILE.sitl, "none"), 0.0, 0.0025, np.random.default_rng(0))
    out = s.sample(0, x, [0, 0, -9.81])
    assert out.pos_ned_m == [1.0, 2.0, -5.0] and out.rates_frd_rad_s == [0, 0, 0]
    sens = [SensorModel(NoiseParams.from_sitl(PROFILE.sitl, "default"), 0.03, 0.0025, np.random.default_rng(7))
            for _ in range(2)]
    gyro = np.array([sens[0].sample(k, x, [0, 0, -9.81]).rates_frd_rad_s for k in range(4000)])
    assert np.std(gyro) == pytest.approx(0.015, rel=0.1)
    again = np.array([sens[1].sample(k, x, [0, 0, -9.81]).rates_frd_rad_s for k in range(4000)])
    np.testing.assert_array_equal(gyro, again)  # every draw from the given Generator
    lat = SensorModel(NoiseParams.from_sitl(PROFILE.sitl, "none"), 0.03, 0.0025, np.random.default_rng(0))
    for k in range(20):
        lat.sample(k, [float(k)] + x[1:], [0, 0, -9.81])
    assert lat.latest.pos_ned_m[0] == 19.0 and lat.telemetry().pos_ned_m[0] == 19.0 - 12  # 30 ms = 12 steps
    gnss = SensorModel(NoiseParams.from_sitl(PROFILE.sitl, "gnss"), 0.0, 0.0025, np.random.default_rng(3))
    pos = np.array([gnss.sample(k, x, [0, 0, -9.81]).pos_ned_m for k in range(40000)])
    assert 0.2 < np.std(pos[:, 0]) < 0.9  # 0.5 m Gauss-Markov (tau 2 s, 100 s sample)
    with pytest.raises(ValueError):
        NoiseParams.from_sitl(PROFILE.sitl, "loud")


def test_stream_table_intervals():
    st = StreamTable("ardupilot")
    st.set_interval(30, 1e6 / 400, 0)
    assert sum(len([m for m in st.due(t) if m == 30]) for t in range(0, 1_000_000, 2500)) == 400
    st.set_interval(30, 1000, 0)  # faster than 400 Hz: clamped
    assert st.get_interval_us(30) == 2500
    st.set_interval(30, -1, 0)
    assert st.get_interval_us(30) == -1
    st.set_interval(30, 0, 0)  # 0 = the flavour's default (ATTITUDE 4 Hz)
    assert st.get_interval_us(30) == 250000


def test_mode_numbers_match_the_flavours():
    assert ARDUPILOT_MODES == {"STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6,
                               "CIRCLE": 7, "LAND": 9}
    assert PX4_MODES["AUTO.MISSION"] == (4 << 16) | (4 << 24)
    assert PX4_MODES["OFFBOARD"] == 6 << 16 and PX4_MODES["POSCTL"] == 3 << 16
    assert PX4_MODES["AUTO.LOITER"] == (4 << 16) | (3 << 24) and PX4_MODES["AUTO.LAND"] == (4 << 16) | (6 << 24)


def run_engine(eng, n, fn=None):
    for k in range(n):
        if fn:
            fn(k)
        eng.step()


def test_ardupilot_thrust_semantics_and_nan_rejection():
    eng = Engine(PROFILE, EngineConfig(start="air", noise="none", scenario="wang2019-nominal"))
    ap = eng.autopilot
    eng.x = eng.plant.initial_state([0, 0, -5.0] + [0.0] * 9)
    assert ap.param_set("GUID_OPTIONS", 0)  # the firmware default (the SITL starts set up with 8)
    # GUID_OPTIONS bit 3 clear: thrust 0.8 is a climb-rate demand (0.6 * WPNAV_SPEED_UP = 1.5 m/s)
    run_engine(eng, 1600, lambda k: ap.attitude_target(128, [1, 0, 0, 0], (0, 0, 0), 0.8))
    assert -eng.rigid()[5] == pytest.approx(1.5, abs=0.1)
    assert not ap.attitude_target(128, [1, 0, 0, 0], (math.nan, 0, 0), 0.5)
    assert not ap.position_target(1, 0b110111111000, (math.inf, 0, 0), (0, 0, 0), (0, 0, 0), 0, 0)
    assert ap.events[-1][1].startswith("Rejected")
    # bit 3 set: thrust is the collective, linear over collective_deg min..max
    assert ap.param_set("GUID_OPTIONS", 8)
    ap.attitude_target(128, [1, 0, 0, 0], (0, 0, 0), 0.25)
    eng.step()
    assert eng.autopilot.step(eng.t_us, eng.est)[0] == pytest.approx(eng.amap.dcol_from_thrust01(0.25))
    assert not ap.param_set("NO_SUCH_PARAM", 1.0)
    assert all(math.isfinite(v) for v in eng.u_plant)


def test_engine_is_deterministic_for_a_seed():
    def run():
        eng = Engine(PROFILE, EngineConfig(start="air", noise="default", scenario="hover", seed=5))
        run_engine(eng, 400, lambda k: eng.autopilot.position_target(
            1, 0b110111111000, (1.0, 0.0, -5.0), (0, 0, 0), (0, 0, 0), 0.0, 0.0))
        return eng.rigid()
    assert run() == run()


def test_wind_pushes_and_the_baseline_holds():
    eng = Engine(PROFILE, EngineConfig(start="air", noise="none", scenario="wang2019-nominal",
                                       wind_ned_m_s=(5.0, 0.0, 0.0), gust_std_m_s=1.0))
    eng.x = eng.plant.initial_state([0, 0, -5.0] + [0.0] * 9)
    eng.autopilot._capture_hold()
    eng.autopilot.hold.pos_ned_m = (0.0, 0.0, -5.0)
    run_engine(eng, 3000)
    r = eng.rigid()
    # wind towards north pushes north: holding needs thrust tilted south, i.e. nose up
    assert abs(r[0]) < 1.0 and r[7] > 0.005


def test_unknown_sitl_key_is_refused(tmp_path):
    text = (ROOT / "hardware_profiles" / "xcell60_wang2019.yaml").read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("  servo_lag_s: 0.015", "  servo_lagg_s: 0.015"))
    with pytest.raises(ProfileError, match="sitl.servo_lagg_s"):
        Engine(load_profile(bad), EngineConfig())


def test_cli_bad_input_is_one_line(capsys):
    assert main(["sitl", "--listen", "tcp:127.0.0.1:notaport"]) == 2
    assert main(["sitl", "--scenario", "nope"]) == 2
    assert main(["sitl", "--out", "tcp:127.0.0.1:5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(line.startswith("heliflight sitl: error:") for line in err)


def test_cli_subprocess_serves_and_stops_on_sigterm():
    from sitl_client import connect

    from sitl.simulator import spawn

    t0 = None
    with spawn("--flavour", "px4", "--serial-pty", "--speedup", "2") as proc:
        assert proc.pty_path.startswith("/dev/")
        m, hb = connect(f"tcp:127.0.0.1:{proc.tcp_port}")
        assert hb.autopilot == 12  # MAV_AUTOPILOT_PX4
        m.close()
        t0 = time.monotonic()
    assert proc.proc.returncode == 0 and time.monotonic() - t0 < 5  # SIGTERM: clean exit
    with pytest.raises(RuntimeError, match="error"):
        spawn("--scenario", "nope")


def airborne(flavour="ardupilot", **kw):
    eng = Engine(PROFILE, EngineConfig(flavour=flavour, start="air", noise="none", scenario="hover", **kw))
    return eng, eng.autopilot


def test_attitude_target_and_body_offset_frame():
    from heliflight.frames import quaternion_from_euler

    eng, ap = airborne()
    q = quaternion_from_euler(0.1, -0.05, 0.3).tolist()
    run_engine(eng, 800, lambda k: ap.attitude_target(0b00000111, q, (0, 0, 0), 0.5))
    np.testing.assert_allclose(eng.rigid()[6:9], [0.1, -0.05, 0.3], atol=0.01)
    eng, ap = airborne()
    # BODY_OFFSET_NED: 2 m forward of the current position, yaw pi/2 -> east
    eng.x = eng.plant.initial_state([0, 0, -5.0] + [0.0] * 5 + [math.pi / 2, 0, 0, 0])
    eng.step()
    assert ap.position_target(9, 0b110111111000, (2.0, 0.0, 0.0), (0, 0, 0), (0, 0, 0), math.pi / 2, 0.0)
    assert ap.setpoint.pos_ned_m == pytest.approx((0.0, 2.0, -5.0), abs=1e-6)
    assert not ap.position_target(6, 0, (0, 0, 0), (0, 0, 0), (0, 0, 0), 0, 0)  # unsupported frame


def test_ardupilot_velocity_targets_time_out_position_targets_persist():
    eng, ap = airborne()
    assert ap.param_set("GUID_TIMEOUT", 3.0)  # the firmware default (heliflight setup writes 0.5 s)
    ap.position_target(1, 0b110111000111, (0, 0, 0), (1.0, 0.0, 0.0), (0, 0, 0), 0.0, 0.0)  # velocity only
    run_engine(eng, int(2.0 / eng.dt_s))
    assert eng.rigid()[3] == pytest.approx(1.0, abs=0.2) and ap.setpoint.kind == "velocity"
    run_engine(eng, int(1.2 / eng.dt_s))
    assert ap.setpoint is None and ap.failsafe == "offboard" and ap.mode_name == "GUIDED"
    ap.position_target(1, 0b110111111000, (0.0, 0.0, -5.0), (0, 0, 0), (0, 0, 0), 0.0, 0.0)
    run_engine(eng, int(4.0 / eng.dt_s))
    assert ap.setpoint.kind == "position" and ap.failsafe == ""


def test_px4_offboard_needs_a_setpoint_younger_than_com_of_loss_t():
    """PX4's commander offers OFFBOARD while the newest setpoint is younger than COM_OF_LOSS_T
    (1 s): MAVSDK's one setpoint, then start, is accepted; a stale one is not."""
    eng, ap = airborne("px4")
    ap.position_target(1, 0b110111111000, (0, 0, -5.0), (0, 0, 0), (0, 0, 0), 0.0, 0.0)
    run_engine(eng, 440)  # 1.1 s later
    assert ap.set_mode(PX4_MODES["OFFBOARD"]) == 2  # MAV_RESULT_DENIED
    ap.position_target(1, 0b110111111000, (0, 0, -5.0), (0, 0, 0), (0, 0, 0), 0.0, 0.0)
    run_engine(eng, 4)
    assert ap.set_mode(PX4_MODES["OFFBOARD"]) == 0 and ap.setpoint.kind == "position"


@pytest.mark.parametrize("path", sorted((ROOT / "hardware_profiles").glob("*.yaml")), ids=lambda p: p.stem)
def test_every_airframe_hovers_in_the_sitl(path):
    """The SITL flies any profile's plant (sitl.plants.make_plant) with its own baseline."""
    prof = load_profile(path)
    eng = Engine(prof, EngineConfig(start="air", noise="none", scenario="hover"))
    eng.x = eng.plant.initial_state([0.0, 0.0, -5.0] + [0.0] * 9)
    eng.autopilot.hold.pos_ned_m = (0.0, 0.0, -5.0)
    err = []
    for k in range(int(10.0 / eng.dt_s)):
        eng.step()
        err.append(np.linalg.norm(np.array(eng.rigid()[:3]) - [0, 0, -5.0]))
    assert max(err[len(err) // 2:]) < 0.2, f"{prof.name}: hover error {max(err):.2f} m"
