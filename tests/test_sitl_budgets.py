"""Per-link budgets: a flooding client never starves the physics or another client's telemetry."""
import socket
import threading
import time

import pytest

from sitl_client import M, command, connect, param_list

from sitl.simulator import Simulator


def flood(port: int, packet: bytes, seconds: float, stop: threading.Event, sent: list) -> None:
    s = socket.create_connection(("127.0.0.1", port))
    s.setblocking(False)
    burst = packet * 100
    t_end = time.monotonic() + seconds
    n = 0
    while time.monotonic() < t_end and not stop.is_set():
        try:
            s.send(burst)
            n += 100
        except BlockingIOError:
            time.sleep(0.001)
        try:
            while s.recv(65536):
                pass
        except BlockingIOError:
            pass
        time.sleep(0.005)
    sent.append(n)
    s.close()


def _encode(fn) -> bytes:
    mav = M.MAVLink(None, srcSystem=250, srcComponent=190)
    return fn(mav).pack(mav)


def test_param_flood_starves_nothing():
    with Simulator(flavour="ardupilot", noise="none", speedup=1.0) as sim:
        m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
        assert command(m, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 20000) == 0  # 50 Hz
        pkt = _encode(lambda mav: mav.param_request_list_encode(1, 1)) + \
            _encode(lambda mav: mav.param_request_read_encode(1, 1, b"GUID_TIMEOUT", -1))
        stop, sent = threading.Event(), []
        th = threading.Thread(target=flood, args=(sim.tcp_port, pkt, 3.0, stop, sent))
        w0, s0 = time.monotonic(), sim.time_s
        th.start()
        stamps = []
        while time.monotonic() - w0 < 3.0:
            msg = m.recv_match(type="ATTITUDE", blocking=True, timeout=0.5)
            if msg is not None:
                stamps.append(time.monotonic())
        th.join(timeout=5)
        ratio = (sim.time_s - s0) / (time.monotonic() - w0)
        gaps = [b - a for a, b in zip(stamps, stamps[1:])]
        rate = len(stamps) / (stamps[-1] - stamps[0])
        print(f"flood: {sent[0] / 3.0:.0f} msg/s; sim/wall {ratio:.3f}; ATTITUDE {rate:.1f} Hz, max gap {max(gaps) * 1e3:.0f} ms")
        assert sent[0] > 5000  # a real flood
        assert ratio > 0.95
        assert 45 < rate < 55 and max(gaps) < 0.2
        # the flooding link still gets complete parameter lists, paced
        assert len(param_list(m, timeout_s=3.0)) == len(sim.autopilot.params)
        m.close()


def test_data_stream_rates_capped():
    """REQUEST_DATA_STREAM at 65535 Hz: at most 400 Hz per message (of simulation time)."""
    with Simulator(flavour="ardupilot", noise="none", speedup=1.0) as sim:
        m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
        m.mav.request_data_stream_send(1, 1, 0, 65535, 1)
        time.sleep(0.3)
        while m.recv_match(blocking=False) is not None:
            pass
        stamps = []
        t0 = time.monotonic()
        while time.monotonic() - t0 < 1.5:
            msg = m.recv_match(type="ATTITUDE", blocking=True, timeout=0.2)
            if msg is not None:
                stamps.append(msg.time_boot_ms)
        rate = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) * 1e-3)
        print(f"ATTITUDE at 65535 Hz requested: {rate:.0f} Hz")
        assert 300 < rate <= 401
        m.close()


def test_spin_pacing_keeps_real_time_on_the_step_grid():
    """pacing 'spin' (loop benchmarks): simulation time follows the wall clock, each step's telemetry
    goes out once, stamped on the 2.5 ms step grid, and commands are still answered."""
    with Simulator(flavour="ardupilot", noise="none", start="air", pacing="spin") as sim:
        m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
        m.mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, M.MAVLINK_MSG_ID_ATTITUDE, 2500, 0, 0, 0, 0, 0)
        time.sleep(0.3)
        while m.recv_match(blocking=False) is not None:
            pass
        stamps, walls = [], []
        t0 = time.monotonic()
        while time.monotonic() - t0 < 1.5:
            msg = m.recv_match(type="ATTITUDE", blocking=True, timeout=0.2)
            if msg is not None:
                stamps.append(msg.time_boot_ms)
                walls.append(time.monotonic())
        sim_s, wall_s = (stamps[-1] - stamps[0]) * 1e-3, walls[-1] - walls[0]
        steps = {b - a for a, b in zip(stamps, stamps[1:])}
        print(f"spin pacing: {len(stamps)} ATTITUDE in {wall_s:.3f} s wall, {sim_s:.3f} s sim, spacings {sorted(steps)} ms")
        assert abs(sim_s - wall_s) < 0.1 * wall_s
        assert steps <= {2, 3}  # each step once, none skipped (2.5 ms in whole ms)
        assert command(m, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == 0
        m.close()


def test_spin_pacing_refuses_lockstep():
    with pytest.raises(ValueError, match="lockstep"):
        Simulator(flavour="ardupilot", lockstep=True, pacing="spin")
    with pytest.raises(ValueError, match="pacing"):
        Simulator(flavour="ardupilot", pacing="busy")
