"""What a ground station meets at once: SYS_STATUS health bits, HOME_POSITION, the PX4 offboard start."""
import time

import pytest
from sitl_client import M, command, connect, drain, position_setpoint, rc_override, set_mode_px4, wait_position

from sitl.autopilot import PX4_MODES
from sitl.simulator import Simulator


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_sys_status_geofence_and_prearm_bits(flavour):
    with Simulator(flavour=flavour, noise="none", speedup=4.0) as sim:
        m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
        st = m.recv_match(type="SYS_STATUS", blocking=True, timeout=3)
        fence, prearm = M.MAV_SYS_STATUS_GEOFENCE, M.MAV_SYS_STATUS_PREARM_CHECK
        # no fence: not present, but healthy (MAVProxy prints "fence breach" otherwise)
        assert not st.onboard_control_sensors_present & fence and st.onboard_control_sensors_health & fence
        # pre-arm checks pass: MAVSDK's is_armable
        assert st.onboard_control_sensors_present & prearm and st.onboard_control_sensors_health & prearm
        assert st.onboard_control_sensors_health & M.MAV_SYS_STATUS_AHRS
        m.close()


def test_home_position_px4_stream_and_ardupilot_requests():
    with Simulator(flavour="px4", noise="none", speedup=4.0) as sim:
        m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
        t0 = sim.time_s
        got = [m.recv_match(type="HOME_POSITION", blocking=True, timeout=2) for _ in range(2)]
        assert all(got) and 1.5 < sim.time_s - t0 < 5.5  # 0.5 Hz of simulation time
        assert abs(got[0].latitude * 1e-7 - 47.397742) < 1e-6
        m.close()
    with Simulator(flavour="ardupilot", noise="none", speedup=4.0) as sim:
        m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
        wait_position(m)  # the firmware has no home before its EKF has a position
        assert command(m, M.MAV_CMD_GET_HOME_POSITION) == M.MAV_RESULT_ACCEPTED
        assert m.recv_match(type="HOME_POSITION", blocking=True, timeout=2) is not None
        other, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
        drain(other)
        rc_override(m, {8: 1000})  # TradHeli: the motor interlock low to arm
        drain(m, max_s=0.1)
        assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        assert other.recv_match(type="HOME_POSITION", blocking=True, timeout=2) is not None  # to every link
        m.close()
        other.close()


def test_px4_canonical_offboard_start():
    """MAVSDK's documented start: one setpoint, then OFFBOARD at once (real PX4 accepts it)."""
    with Simulator(flavour="px4", noise="none", speedup=2.0) as sim:
        m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
        position_setpoint(m, 0.0, 0.0, -2.0)
        assert set_mode_px4(m, 6) == M.MAV_RESULT_ACCEPTED
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=3,
                          condition=f"HEARTBEAT.custom_mode=={PX4_MODES['OFFBOARD']}")
        assert hb is not None
        # a setpoint older than COM_OF_LOSS_T (1 s) is no longer enough
        assert set_mode_px4(m, 4, 3) == M.MAV_RESULT_ACCEPTED
        time.sleep(1.5 / 2.0 + 0.2)
        assert set_mode_px4(m, 6) == M.MAV_RESULT_DENIED
        m.close()
