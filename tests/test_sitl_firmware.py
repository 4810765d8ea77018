"""Our SITL's ArduPilot flavour against numbers measured on the real ArduCopter-heli 4.5.7 firmware
(docs/sitl.md, "Behaviour modelled on the firmware"): real sockets, pymavlink's codec."""
import math
import struct
import time

import numpy as np
import pytest
from sitl_client import (M, Lockstep, arm_and_run_up, command, connect, drain, gcs_heartbeat, position_setpoint,
                         rates_setpoint, rc_override, set_mode, set_param, sitl_factory, wait_position)  # noqa: F401

from heliflight.mixing import ActuatorMap
from sitl.ftp import ardupilot_crc32

GUIDED, LOITER = 4, 5
# firmware, 0.5 rad/s doublets in hover (mean of two): delay to 10 %, 10-90 % rise, overshoot, ringing
FIRMWARE_RATE_STEP = {  # axis: (delay_s, rise_s, overshoot_pct, ring_hz)
    0: (0.088, 0.030, 46.0, 4.0),
    1: (0.098, 0.050, 57.0, 3.8),
    2: (0.080, 0.060, 33.0, 2.6),
}


def wait_for(m, mtype: str, pred=lambda msg: True, timeout_s: float = 5.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = m.recv_match(type=mtype, blocking=True, timeout=0.2)
        if msg is not None and pred(msg):
            return msg
    raise AssertionError(f"no matching {mtype} within {timeout_s} s")


def step_numbers(t: np.ndarray, y: np.ndarray) -> tuple[float, float, float, float]:
    """Delay to 10 %, 10-90 % rise, overshoot over the value at 0.35-0.5 s, ringing frequency."""
    fin = y[(t > 0.35) & (t < 0.5)].mean()
    t10 = t[np.argmax(y >= 0.1 * fin)]
    t90 = t[np.argmax(y >= 0.9 * fin)]
    k = int(np.argmax(y[t < 0.5]))
    after = y[k:k + 30]
    kmin = int(np.argmin(after))
    ring = 1.0 / (2.0 * (t[k + kmin] - t[k])) if kmin > 0 else float("nan")
    return t10, t90 - t10, 100.0 * (y[k] - fin) / fin, ring


def test_rate_loop_step_response_matches_firmware(sitl_factory):
    sim = sitl_factory(flavour="ardupilot", lockstep=True, noise="none", start="air", scenario="wang2019-nominal",
                       latency_s=0.0)
    m, _ = connect(f"tcp:127.0.0.1:{sim.tcp_port}")
    thrust = ActuatorMap.from_profile(sim.profile).thrust01_from_dcol(0.0)
    assert command(m, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 10000) == 0
    lock = Lockstep(m)
    for axis, field in enumerate(("rollspeed", "pitchspeed", "yawspeed")):
        for _ in range(150):
            lock.step(lambda: position_setpoint(m, 0.0, 0.0, -5.0))
        cmd = [0.0, 0.0, 0.0]
        ys, ts = [], []
        for k in range(100):  # 0.5 s +0.5 rad/s then 0.5 s -0.5 rad/s: the firmware probe's doublet
            cmd[axis] = 0.5 if k < 50 else -0.5
            lock.step(lambda: rates_setpoint(m, *cmd, thrust))
            ys.append(getattr(lock.attitude, field) / 0.5)
            ts.append(k * 0.01)  # the setpoint of step k acts from t = k * 10 ms; the sample is 10 ms later
        t = np.array(ts) + 0.01
        delay, rise, overshoot, ring = step_numbers(t[:50], np.array(ys[:50]))
        fw = FIRMWARE_RATE_STEP[axis]
        print(f"{field}: delay {delay * 1000:.0f} ms (firmware {fw[0] * 1000:.0f}), rise {rise * 1000:.0f} ms "
              f"({fw[1] * 1000:.0f}), overshoot {overshoot:.0f} % ({fw[2]:.0f}), ringing {ring:.1f} Hz ({fw[3]:.1f})")
        assert abs(delay - fw[0]) <= 0.02
        assert abs(rise - fw[1]) <= 0.03
        assert abs(overshoot - fw[2]) <= 20.0
        assert abs(ring - fw[3]) <= 1.0
