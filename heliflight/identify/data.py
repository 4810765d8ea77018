"""What identification needs from a log, in one shape for every format the analysis reads.

Sources per format (the readers of ``heliflight.analysis`` are used unchanged):
- heliflight record: ``cmd.rates_sp_frd_rad_s`` vs ``est.rates_frd_rad_s``; collective = the
  applied ``cmd.u_rad.col`` mapped to 0..1 by the profile's actuators; ``est.vel_ned_m_s.z``;
  servo level ``cmd.u_rad.*``.
- ArduPilot DataFlash: GUIA RollRt/PitchRt/YawRt (deg/s, the GUIDED body-rate target as received)
  vs IMU[0] GyrX/Y/Z (rad/s); collective GUIA Thrust (GUID_OPTIONS bit 3: collective 0..1); XKF1 VD.
  Servo level: RCOU C<n> (PWM of the profile's four channels, 10 Hz: Copter.cpp
  ten_hz_logging_loop) through the profile's mixing inverse (``ActuatorMap.unmix_pwm``) to U,
  against IMU[0] gyro on its own time base; the collective of U is then the collective.
- MAVLink tlog: SET_ATTITUDE_TARGET (as sent) vs ATTITUDE roll/pitch/yawspeed; LOCAL_POSITION_NED vz.
- PX4 ULog: vehicle_rates_setpoint vs vehicle_angular_velocity; vehicle_local_position vz.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from heliflight.analysis.series import LogData

AXES = ("roll", "pitch", "yaw")


@dataclass(frozen=True)
class Channel:
    """A sampled signal: times (s from log start) and values (N or N x k)."""

    t_s: np.ndarray
    values: np.ndarray

    @staticmethod
    def of(t, v) -> "Channel | None":
        t, v = np.asarray(t, float), np.asarray(v, float)
        if len(t) < 2:
            return None
        order = np.argsort(t, kind="stable")
        return Channel(t[order], v[order])

    def col(self, i: int) -> "Channel":
        return Channel(self.t_s, self.values[:, i])


@dataclass(frozen=True)
class IdentData:
    """One log's identification signals (any may be None)."""

    label: str
    rate_cmd_rad_s: Channel | None = None  # N x 3 (p, q, r) commanded body rate
    rate_meas_rad_s: Channel | None = None  # N x 3 measured body rate
    collective01: Channel | None = None  # commanded collective 0..1
    vel_d_m_s: Channel | None = None  # NED vertical velocity
    servo_u_rad: Channel | None = None  # N x 4 applied [dcol, dlon, dlat, dped] (servo level)
    servo_rates_rad_s: Channel | None = None  # N x 3 body rates (a record: the servo time base)
    schedule: dict | None = None  # axis -> [Manoeuvre] of an identify mission's known excitation


def _cols(series, names):
    return np.column_stack([series.cols[n] for n in names])


def _has(series, names) -> bool:
    return series is not None and len(series) > 1 and all(n in series.cols for n in names)


def extract(log: LogData, amap=None, output: str = "rates") -> IdentData:
    """Identification signals of ``log``; ``amap`` (ActuatorMap) maps a record's dcol to 0..1 and a
    DataFlash log's servo PWM to U. ``output`` actuators: a DataFlash log's collective is its
    servos' (the profile's collective 0..1), not GUIA Thrust (the firmware's own normalisation)."""
    S = log.series.get
    if log.format == "record":
        c = S("cycle")
        rsp = [f"cmd.rates_sp_frd_rad_s.{a}" for a in "pqr"]
        est = [f"est.rates_frd_rad_s.{a}" for a in "pqr"]
        u = [f"cmd.u_rad.{n}" for n in ("col", "lon", "lat", "ped")]
        cmd = Channel.of(c.t_s, _cols(c, rsp)) if _has(c, rsp) and np.isfinite(c.cols[rsp[0]]).any() else None
        meas = Channel.of(c.t_s, _cols(c, est)) if _has(c, est) else None
        col = None
        if _has(c, u[:1]) and amap is not None:
            col = Channel.of(c.t_s, [amap.thrust01_from_dcol(v) if math.isfinite(v) else math.nan
                                     for v in c.cols[u[0]]])
        vz = Channel.of(c.t_s, c.cols["est.vel_ned_m_s.z"]) if _has(c, ["est.vel_ned_m_s.z"]) else None
        servo = Channel.of(c.t_s, _cols(c, u)) if _has(c, u) else None
        return IdentData(log.label, cmd, meas, col, vz, servo, meas, _schedule(str(log.meta.get("mission", ""))))
    if log.format == "dataflash":
        g, imu, xkf = S("GUIA"), S("IMU"), S("XKF1")
        cmd = meas = col = vz = None
        if _has(g, ["RollRt", "PitchRt", "YawRt"]):
            cmd = Channel.of(g.t_s, np.radians(_cols(g, ["RollRt", "PitchRt", "YawRt"])))
            if "Thrust" in g.cols:
                th = g.cols["Thrust"]
                keep = th > 0.02  # Thrust 0: the rates message had no collective (climb-rate mode idle)
                col = Channel.of(g.t_s[keep], th[keep])
        if _has(imu, ["GyrX", "GyrY", "GyrZ"]):
            first = imu.cols["I"] == np.nanmin(imu.cols["I"]) if "I" in imu.cols else np.ones(len(imu), bool)
            meas = Channel.of(imu.t_s[first], _cols(imu, ["GyrX", "GyrY", "GyrZ"])[first])
        if _has(xkf, ["VD"]):
            first = xkf.cols["C"] == np.nanmin(xkf.cols["C"]) if "C" in xkf.cols else np.ones(len(xkf), bool)
            vz = Channel.of(xkf.t_s[first], xkf.cols["VD"][first])
        servo = None
        rc = S("RCOU")
        if amap is not None and _has(rc, [f"C{ch}" for ch in amap.channels]):
            pwm = _cols(rc, [f"C{ch}" for ch in amap.channels])
            live = np.all(pwm > 0, axis=1)  # 0: the channel had no output yet
            u = np.array([amap.unmix_pwm(dict(zip(amap.channels, row))) for row in pwm[live]])
            servo = _upsampled(Channel.of(rc.t_s[live], u)) if len(u) > 1 else None
        if servo is not None and output == "actuators":
            keep = np.ones(len(servo.t_s), bool)
            if cmd is not None:  # the collective excitation of a rates flight, not take-off and landing
                keep = (servo.t_s >= cmd.t_s[0]) & (servo.t_s <= cmd.t_s[-1])
            col = Channel.of(servo.t_s[keep], [amap.thrust01_from_dcol(v) for v in servo.values[keep, 0]])
        return IdentData(log.label, cmd, meas, col, vz, servo, meas)
    if log.format == "tlog":
        sp, att, lp = S("SET_ATTITUDE_TARGET"), S("ATTITUDE"), S("LOCAL_POSITION_NED")
        names = ["body_roll_rate", "body_pitch_rate", "body_yaw_rate"]
        cmd = Channel.of(sp.t_s, _cols(sp, names)) if _has(sp, names) else None
        col = Channel.of(sp.t_s, sp.cols["thrust"]) if _has(sp, ["thrust"]) else None
        meas = Channel.of(att.t_s, _cols(att, ["rollspeed", "pitchspeed", "yawspeed"])) \
            if _has(att, ["rollspeed", "pitchspeed", "yawspeed"]) else None
        vz = Channel.of(lp.t_s, lp.cols["vz"]) if _has(lp, ["vz"]) else None
        return IdentData(log.label, cmd, meas, col, vz)
    if log.format == "ulog":
        sp, av, lp = S("vehicle_rates_setpoint"), S("vehicle_angular_velocity"), S("vehicle_local_position")
        cmd = Channel.of(sp.t_s, _cols(sp, ["roll", "pitch", "yaw"])) if _has(sp, ["roll", "pitch", "yaw"]) else None
        xyz = ["xyz[0]", "xyz[1]", "xyz[2]"]
        meas = Channel.of(av.t_s, _cols(av, xyz)) if _has(av, xyz) else None
        col = Channel.of(sp.t_s, -sp.cols["thrust_body[2]"]) if _has(sp, ["thrust_body[2]"]) else None
        vz = Channel.of(lp.t_s, lp.cols["vz"]) if _has(lp, ["vz"]) else None
        return IdentData(log.label, cmd, meas, col, vz)
    return IdentData(log.label)


def _upsampled(ch: Channel | None, dt_s: float = 0.0025) -> Channel | None:
    """A sampled continuous signal (RCOU: every 100 ms of a 400 Hz output) on a ``dt_s`` grid by
    linear interpolation: held, a 10 Hz sample would read as 50 ms more delay on average."""
    if ch is None:
        return None
    t = np.arange(ch.t_s[0], ch.t_s[-1], dt_s)
    return Channel(t, np.column_stack([np.interp(t, ch.t_s, ch.values[:, k]) for k in range(ch.values.shape[1])]))


def _schedule(mission: str, pre_s: float = 0.5, post_s: float = 1.5) -> dict | None:
    """The excitation windows of an ``identify[:axes]`` mission record (mission time), per axis."""
    if not (mission == "identify" or mission.startswith("identify:")):
        return None
    from heliflight.bridge.excitation import make_excitation, parse_axes

    try:
        exc = make_excitation(parse_axes(mission))
    except ValueError:
        return None
    out: dict = {}
    for axis, _kind, t0, t1 in exc.manoeuvres():
        out.setdefault(axis, []).append(Manoeuvre(t0 - pre_s, t1 + post_s))
    return out


@dataclass(frozen=True)
class Manoeuvre:
    """A stretch of a log where one input leaves its hold: the excitation window (s)."""

    start_s: float
    end_s: float


def find_manoeuvres(ch: Channel, *, threshold: float, relative: float = 0.0, pre_s: float = 0.5,
                    post_s: float = 1.5, merge_gap_s: float = 1.0) -> list[Manoeuvre]:
    """Windows where ``|value - hold|`` exceeds ``max(threshold, relative * peak)`` (hold: the
    median; peak: the largest excursion; ``relative`` keeps a law's own hold activity out of the
    excitation windows), padded and merged."""
    v = ch.values
    ok = np.isfinite(v)
    if ok.sum() < 2:
        return []
    hold = float(np.median(v[ok]))
    dev = np.abs(v - hold)
    threshold = max(threshold, relative * float(np.max(dev[ok])))
    active = ok & (dev > threshold)
    if not active.any():
        return []
    t = ch.t_s
    out: list[list[float]] = []
    for ti in t[active]:
        if out and ti - out[-1][1] <= merge_gap_s:
            out[-1][1] = ti
        else:
            out.append([ti, ti])
    return [Manoeuvre(max(t[0], a - pre_s), min(t[-1], b + post_s)) for a, b in out]
