"""Output mapping per mode and flavour: a law's ``ControlCommand`` -> one setpoint message.

- ``rates``: SET_ATTITUDE_TARGET with the law's virtual rate controls p*, q* (horizontal block
  step, seed 000 eq. 33) and r* (yaw loop, eq. 26) and thrust = collective 0..1 of the law's dcol
  (``ActuatorMap.thrust01_from_dcol``; ArduPilot with GUID_OPTIONS bit 3, PX4 normalised thrust).
- ``actuators``: the full law's u_rad through ``heliflight.mixing`` to servo PWM per output channel
  in SET_ACTUATOR_CONTROL_TARGET for ``heliflight_act.lua`` (ArduPilot; docs/setup.md) or
  MAV_CMD_DO_SET_ACTUATOR servo norms (PX4); the realised input goes back to the law
  (``feedback_applied``) so its observers do not wind up. (RC_CHANNELS_OVERRIDE 1-4 would be stick
  input on ArduPilot, ignored in GUIDED: not a servo path.)
- ``position``: the autopilot's own position controller (baseline), SET_POSITION_TARGET_LOCAL_NED
  with the reference's position, velocity, acceleration and yaw; no law involved.
Every value passes a saturation and slew limiter (``heliflight.bridge.safety``) and a finiteness check
before it can be sent.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from heliflight.bridge.link import Link
from heliflight.mixing import ActuatorMap
from heliflight.bridge.safety import Envelope, input_limiter, rates_limiter
from heliflight.types import ControlCommand, Reference

OUTPUT_MODES = ("rates", "actuators", "position")


@dataclass(frozen=True)
class Setpoint:
    """One cycle's output: what is sent, and what the law should be told was applied."""

    kind: str  # rates | servo_pwm | px4_actuators | position
    rates_frd_rad_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    thrust01: float = 0.0
    pwm_us: dict | None = None
    servo_norm: np.ndarray | None = None
    u_applied_rad: np.ndarray = field(default_factory=lambda: np.zeros(4))
    saturated: tuple[bool, bool, bool, bool] = (False, False, False, False)
    ref: Reference | None = None

    def send(self, link: Link, time_boot_ms: int) -> None:
        if self.kind == "rates":
            link.send_rates(time_boot_ms, self.rates_frd_rad_s, self.thrust01)
        elif self.kind == "servo_pwm":
            link.send_servo_pwm(self.pwm_us)
        elif self.kind == "px4_actuators":
            link.send_actuators_px4(self.servo_norm)
        else:
            r = self.ref
            link.send_position_target(time_boot_ms, r.pos_ned_m[0], r.pos_ned_m[1], r.pos_ned_m[2],
                                      float(r.yaw_rad[0]), float(r.yaw_rad[1]))


class Output:
    """Builds setpoints for one output mode and autopilot flavour."""

    def __init__(self, mode: str, flavour: str, profile, envelope: Envelope, slew_full_travel_s: float = 0.2):
        if mode not in OUTPUT_MODES:
            raise ValueError(f"unknown output '{mode}'; available: {list(OUTPUT_MODES)}")
        self.mode, self.flavour = mode, flavour
        self.amap = ActuatorMap.from_profile(profile) if profile.actuators is not None else None
        if mode in ("rates", "actuators") and self.amap is None:
            raise ValueError(f"{profile.source_path}: '{mode}' output needs the profile's 'actuators' section")
        self.u_limiter = input_limiter(profile, slew_full_travel_s)
        self.r_limiter = rates_limiter(envelope)
        self.last: Setpoint | None = None

    @property
    def uses_law(self) -> bool:
        return self.mode != "position"

    def reset(self) -> None:
        self.u_limiter.reset()
        self.r_limiter.reset()
        self.last = None

    def from_command(self, cmd: ControlCommand, dt_s: float) -> Setpoint:
        """Limit and map a law's command; raises ValueError on non-finite values."""
        if self.mode == "rates":
            dcol = float(cmd.u_rad[0])
            thrust = self.amap.thrust01_from_dcol(dcol) if math.isfinite(dcol) else math.nan
            v, sat = self.r_limiter.limit([*cmd.rates_sp_frd_rad_s, thrust], dt_s)
            u_app = np.array(cmd.u_rad, dtype=float)
            u_app[0] = self.amap.dcol_from_thrust01(v[3])
            sp = Setpoint("rates", rates_frd_rad_s=v[:3], thrust01=float(v[3]), u_applied_rad=u_app,
                          saturated=(sat[3], sat[1], sat[0], sat[2]))
        elif self.mode == "actuators":
            u, sat_lim = self.u_limiter.limit(cmd.u_rad, dt_s)
            mix = self.amap.mix(u)
            sat = tuple(a or b for a, b in zip(sat_lim, mix.saturated))
            kind = "servo_pwm" if self.flavour == "ardupilot" else "px4_actuators"
            sp = Setpoint(kind, pwm_us=dict(mix.pwm_us), servo_norm=np.asarray(mix.servo_norm, dtype=float),
                          u_applied_rad=np.asarray(mix.u_applied_rad, dtype=float), saturated=sat)
        else:
            raise ValueError("position output takes a reference, not a law command")
        self.last = sp
        return sp

    def from_reference(self, ref: Reference) -> Setpoint:
        if not (np.all(np.isfinite(ref.pos_ned_m[:3])) and np.all(np.isfinite(ref.yaw_rad[:2]))):
            raise ValueError("non-finite reference")
        self.last = Setpoint("position", ref=ref)
        return self.last

    def release(self, link: Link) -> None:
        """After the last setpoint: nothing to send. ArduPilot's servos return to its mixer when
        HFA_TIMEOUT_MS passes without a setpoint (heliflight_act.lua); PX4 leaves offboard itself."""
        self.last = None
