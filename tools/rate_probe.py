"""Measure an ArduPilot TradHeli's closed rate-loop response to GUIDED body-rate input.

Works against the real firmware SITL (/work/shared/ardupilot-sitl/run.sh, ARMING_CHECK 0 overlay)
and against our SITL alike, since both start up the same way: EKF wait, motor interlock low (RC8
override), arm, interlock high, rotor run-up, GUIDED take-off to 10 m. Then GUID_OPTIONS 8 (thrust =
collective) and 0.5 rad/s doublets per axis (0.5 s +A, 0.5 s -A) in hover, position hold between.

    python tools/rate_probe.py --connect tcp:127.0.0.1:5870 [--reps 2] [--amplitude 0.5]

Prints per axis: delay to 10 %, 10-90 % rise, overshoot, ringing frequency, and a least-squares fit
of a pure delay + unit-gain second order (the model of sitl.apcontrol.RateResponse) with its RMS error.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink
POS_ONLY = 0b110111111000
AXES = ("roll", "pitch", "yaw")


class Pilot:
    """One link: GCS heartbeat, RC8 override and a setpoint stream kept alive while waiting."""

    def __init__(self, url: str):
        self.m = mavutil.mavlink_connection(url, source_system=255, source_component=190, autoreconnect=False)
        if self.m.wait_heartbeat(timeout=10) is None:
            raise SystemExit(f"rate_probe: no HEARTBEAT on {url}")
        self.rc8 = 1000
        self.sp = None
        self.att: list[tuple[float, int, float, float, float]] = []  # t_recv, time_boot_ms, p, q, r
        self.pos = None
        self._hb = self._rc = self._sp = 0.0

    def pump(self, seconds: float, sp_period_s: float = 0.01) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            now = time.monotonic()
            if now - self._hb > 1.0:
                self.m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                self._hb = now
            if now - self._rc > 0.2:
                self.m.mav.rc_channels_override_send(1, 1, *([65535] * 7 + [self.rc8] + [0] * 10))
                self._rc = now
            if self.sp is not None and now - self._sp >= sp_period_s:
                self.sp()
                self._sp = now
            msg = self.m.recv_match(blocking=True, timeout=0.002)
            if msg is None:
                continue
            t = msg.get_type()
            if t == "ATTITUDE":
                self.att.append((time.monotonic(), msg.time_boot_ms, msg.rollspeed, msg.pitchspeed, msg.yawspeed))
            elif t == "LOCAL_POSITION_NED":
                self.pos = msg
            elif t == "STATUSTEXT":
                print(f"  autopilot: {msg.text}")

    def command(self, cmd: int, *p: float, wait_s: float = 2.0) -> int | None:
        self.m.mav.command_long_send(1, 1, cmd, 0, *(list(p) + [0.0] * (7 - len(p))))
        end = time.monotonic() + wait_s
        while time.monotonic() < end:
            ack = self.m.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.05)
            if ack is not None and ack.command == cmd:
                return ack.result
            self.pump(0.0)
        return None


def fly_to_hover(p: Pilot, alt_m: float) -> None:
    for mid, hz in ((M.MAVLINK_MSG_ID_ATTITUDE, 100), (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50)):
        p.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 1e6 / hz)
    t0 = time.monotonic()
    while p.pos is None:  # the EKF warm-up: no LOCAL_POSITION_NED before a position estimate
        p.pump(0.5)
        if time.monotonic() - t0 > 120:
            raise SystemExit("rate_probe: no position estimate after 120 s")
    p.command(M.MAV_CMD_DO_SET_MODE, 1, 4)
    p.pump(0.5)
    if p.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) != 0:
        raise SystemExit("rate_probe: arming refused (ARMING_CHECK 0 overlay on the firmware?)")
    p.rc8 = 1800
    for _ in range(6):  # the firmware takes a moment to see the interlock
        p.pump(0.5)
        if p.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt_m) == 0:
            break
    else:
        raise SystemExit("rate_probe: take-off refused")
    t0 = time.monotonic()
    while p.pos.z > -(alt_m - 0.3):  # run-up (~10 s), then the climb
        p.pump(0.5)
        if time.monotonic() - t0 > 60:
            raise SystemExit("rate_probe: no climb within 60 s")
    p.pump(3.0)


def doublets(p: Pilot, reps: int, amp: float) -> list[tuple[int, float, float]]:
    """Fly the doublets; returns (axis, t_send, amplitude) of each step onset."""
    p.command(M.MAV_CMD_DO_SET_MODE, 1, 4)
    p.m.mav.param_set_send(1, 1, b"GUID_OPTIONS", 8, M.MAV_PARAM_TYPE_INT32)
    p.pump(0.5)
    onsets = []
    cmd = [0.0, 0.0, 0.0]
    for _ in range(reps):
        for axis in range(3):
            hold = p.pos
            p.sp = lambda h=hold: p.m.mav.set_position_target_local_ned_send(
                0, 1, 1, M.MAV_FRAME_LOCAL_NED, POS_ONLY, h.x, h.y, h.z, 0, 0, 0, 0, 0, 0, 0, 0)
            p.pump(4.0, 0.1)
            p.sp = lambda: p.m.mav.set_attitude_target_send(0, 1, 1, 128, [1, 0, 0, 0], *cmd, 0.5)
            for value, dur in ((0.0, 0.4), (amp, 0.5), (-amp, 0.5), (0.0, 0.8)):
                cmd[:] = [0.0, 0.0, 0.0]
                cmd[axis] = value
                p.sp()
                if value == amp:
                    onsets.append((axis, time.monotonic(), amp))
                p.pump(dur)
            cmd[:] = [0.0, 0.0, 0.0]
    return onsets


def analyse(att: np.ndarray, onsets) -> None:
    from scipy.optimize import least_squares
    from scipy.signal import lsim, lti

    t_local = att[:, 1] / 1000.0 + np.min(att[:, 0] - att[:, 1] / 1000.0)  # sample time on our clock
    T = np.arange(-0.2, 1.6, 0.01)
    U = np.where(T < 0, 0.0, np.where(T < 0.5, 1.0, np.where(T < 1.0, -1.0, 0.0)))
    for axis in range(3):
        ys = []
        for ax, t0, amp in onsets:
            if ax == axis:
                y = np.interp(t0 + T, t_local, att[:, 2 + axis])
                ys.append((y - y[T < 0].mean()) / amp)
        if not ys:
            continue
        Y = np.mean(ys, axis=0)
        post = (T >= 0) & (T < 0.5)
        tt, yy = T[post], Y[post]
        fin = yy[tt > 0.35].mean()
        t10, t90 = tt[np.argmax(yy >= 0.1 * fin)], tt[np.argmax(yy >= 0.9 * fin)]
        k = int(np.argmax(yy))
        kmin = int(np.argmin(yy[k:k + 30]))
        ring = 1.0 / (2.0 * (tt[k + kmin] - tt[k])) if kmin else float("nan")

        def sim(q):
            tau, wn, z = q
            return lsim(lti([wn * wn], [1, 2 * z * wn, wn * wn]), np.interp(T - tau, T, U, left=0.0), T - T[0])[1]

        fit = least_squares(lambda q: sim(q) - Y, [0.08, 25.0, 0.4], bounds=([0, 5, 0.05], [0.3, 80, 1.5]))
        rms = float(np.sqrt(np.mean(fit.fun ** 2)))
        print(f"{AXES[axis]:5s}: delay {t10 * 1000:.0f} ms, rise {(t90 - t10) * 1000:.0f} ms, overshoot "
              f"{100 * (yy[k] - fin) / fin:.0f} %, ringing {ring:.1f} Hz ({len(ys)} doublets); fit delay "
              f"{fit.x[0] * 1000:.0f} ms, wn {fit.x[1]:.1f} rad/s, zeta {fit.x[2]:.2f}, RMS error {rms:.2f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", default="tcp:127.0.0.1:5760", help="MAVLink URL of the autopilot")
    ap.add_argument("--reps", type=int, default=2, help="doublets per axis (default 2)")
    ap.add_argument("--amplitude", type=float, default=0.5, help="rate step, rad/s (default 0.5)")
    ap.add_argument("--alt", type=float, default=10.0, help="hover altitude above home, m (default 10)")
    a = ap.parse_args(argv)
    if not (1 <= a.reps <= 10 and 0.05 <= a.amplitude <= 2.0 and 2.0 <= a.alt <= 50.0):
        print("rate_probe: --reps 1..10, --amplitude 0.05..2 rad/s, --alt 2..50 m", file=sys.stderr)
        return 2
    p = Pilot(a.connect)
    fly_to_hover(p, a.alt)
    onsets = doublets(p, a.reps, a.amplitude)
    analyse(np.array(p.att), onsets)
    p.command(M.MAV_CMD_NAV_LAND)
    return 0


if __name__ == "__main__":
    sys.exit(main())
