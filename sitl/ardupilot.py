"""ArduPilot TradHeli behaviour the real firmware shows and the bridge meets (no I/O).

Each piece is measured on ArduCopter-heli 4.5.7 SITL (docs/sitl.md, "Behaviour modelled on the
firmware") and read in its source:
- ``RcInputs``: SITL RC defaults without a radio and RC_CHANNELS_OVERRIDE (GCS_Common.cpp
  handle_rc_channels_override, RC_Channel.cpp set_override / has_override, RC_OVERRIDE_TIME);
- ``Rotor``: the rotor speed controller's ramp and run-up estimate (AP_MotorsHeli_RSC.cpp
  update_rotor_ramp / update_rotor_runup, H_RSC_RAMP_TIME, H_RSC_RUNUP_TIME, H_RSC_CRITICAL);
- ``EkfWarmup``: what the vehicle streams and refuses from boot until a position estimate exists;
- ``LuaActuators``: the heliflight_act.lua script (SET_ACTUATOR_CONTROL_TARGET -> per-channel
  SRV_Channels:set_output_pwm_chan_timeout);
- stick shaping: ``climb_rate_from_throttle_m_s`` (Copter::get_pilot_desired_climb_rate) and
  ``stick_from_pwm`` (RC_Channel::pwm_to_angle_dz).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from heliflight.bridge.link import OUR_SYSID

# measured on the firmware SITL with no radio (RC_CHANNELS, chancount 16, rssi 255)
SITL_RC_DEFAULTS_US = (1500, 1500, 1000, 1500, 1800, 1000, 1000, 1800) + (0,) * 8
RC_CHANCOUNT = 16
RC_RSSI = 255
INTERLOCK_CH = 8  # RC8_OPTION 32 (motor interlock) in copter-heli.parm
AUX_LOW_MAX_US, AUX_HIGH_MIN_US = 1200, 1800  # RC_Channel.cpp AUX_SWITCH_PWM_TRIGGER_LOW / _HIGH
UINT16_MAX = 65535
RSC_RPM_NOMINAL = 1500.0  # SIM_Helicopter rotor speed, RPM message rpm1 (RPM1_TYPE 10)
HFA_SCRIPT = "scripts/heliflight_act.lua"
HFA_PWM_MIN_US, HFA_PWM_MAX_US = 800.0, 2200.0
HFA_CHANNELS = 8

# parameters: the one table in sitl/params.py; GUID_OPTIONS / SCR_ENABLE are set up by `heliflight setup`
HELIFLIGHT_SETUP = {"GUID_OPTIONS": 8.0, "SCR_ENABLE": 1.0, "GUID_TIMEOUT": 0.5, "FS_GCS_ENABLE": 5.0,
                    "SYSID_MYGCS": float(OUR_SYSID)}  # as setup writes
HFA_PARAMS = ("HFA_TIMEOUT_MS",)  # created by the script: they exist only while it runs


def switch_position(pwm_us: int) -> str:
    """Aux switch position as RC_Channel::read_3pos_switch: LOW < 1200 <= MIDDLE <= 1800 < HIGH."""
    if pwm_us < AUX_LOW_MAX_US:
        return "LOW"
    return "HIGH" if pwm_us > AUX_HIGH_MIN_US else "MIDDLE"


def stick_from_pwm(pwm_us: int, dz_us: int, trim_us: int = 1500, lo_us: int = 1000, hi_us: int = 2000) -> float:
    """Stick -1..1 around trim with the channel dead zone (RC_Channel::pwm_to_angle_dz)."""
    if pwm_us <= 0:
        return 0.0
    p = min(max(pwm_us, lo_us), hi_us)
    if p > trim_us + dz_us:
        return (p - trim_us - dz_us) / (hi_us - trim_us - dz_us)
    if p < trim_us - dz_us:
        return (p - trim_us + dz_us) / (trim_us - dz_us - lo_us)
    return 0.0


def climb_rate_from_throttle_m_s(pwm_us: int, params: dict) -> float:
    """Collective stick -> climb rate (m/s, up positive) as Copter::get_pilot_desired_climb_rate.

    Throttle 0..1000 from RC3 (dead zone RC3_DZ at the bottom), hold band mid +- THR_DZ,
    full stick = PILOT_SPEED_UP, bottom = PILOT_SPEED_DN (0: PILOT_SPEED_UP), in cm/s.
    """
    dz = params["RC3_DZ"]
    low = 1000 + dz
    thr = 0.0 if pwm_us <= low else min(1000.0 * (pwm_us - low) / (2000 - low), 1000.0)
    mid, band = 500.0, params["THR_DZ"]
    up = params["PILOT_SPEED_UP"]
    dn = params["PILOT_SPEED_DN"] or up
    if thr < mid - band:
        return dn * (thr - (mid - band)) / (mid - band) / 100.0
    if thr > mid + band:
        return up * (thr - (mid + band)) / (1000.0 - (mid + band)) / 100.0
    return 0.0


@dataclass
class RcInputs:
    """RC input as the flight code sees it: SITL defaults, overridden per channel by the GCS."""

    defaults_us: tuple = SITL_RC_DEFAULTS_US
    _value_us: list = field(default_factory=lambda: [0] * 18)
    _t_us: list = field(default_factory=lambda: [0] * 18)

    def override(self, t_us: int, chans: list[int]) -> None:
        """RC_CHANNELS_OVERRIDE chan1..chan18: ch1-8 0 = release, UINT16_MAX = ignore;
        ch9-18 0 / UINT16_MAX = ignore, UINT16_MAX-1 = release (MAVLink spec, GCS_Common.cpp)."""
        for i, v in enumerate(list(chans)[:18]):
            v = int(v)
            if i < 8:
                if v == UINT16_MAX:
                    continue
            elif v in (0, UINT16_MAX):
                continue
            elif v == UINT16_MAX - 1:
                v = 0
            self._value_us[i] = v
            self._t_us[i] = t_us

    def release_all(self) -> None:
        self._value_us = [0] * 18

    def value_us(self, ch: int, t_us: int, timeout_s: float) -> int:
        """Channel ``ch`` (1-based): the override while fresh, else the default. RC_OVERRIDE_TIME
        ``timeout_s``: 0 disables overrides, < 0 never times out (RC_Channel::has_override)."""
        i = ch - 1
        v = self._value_us[i]
        if v > 0 and timeout_s != 0 and (timeout_s < 0 or t_us - self._t_us[i] < timeout_s * 1e6):
            return v
        return self.defaults_us[i] if i < len(self.defaults_us) else 0

    def channels_us(self, t_us: int, timeout_s: float) -> list[int]:
        return [self.value_us(ch, t_us, timeout_s) for ch in range(1, 19)]


@dataclass
class Rotor:
    """Rotor speed controller (RSC setpoint mode): throttle ramp and estimated rotor speed 0..1.

    Interlock on: the ramp rises over H_RSC_RAMP_TIME, the speed estimate follows at
    1/H_RSC_RUNUP_TIME per second (never above the ramp); run-up completes when both reach 1 and
    is lost below H_RSC_CRITICAL. Interlock off: the ramp drops at once, the estimate runs down
    at the same rate (AP_MotorsHeli_RSC.cpp).
    """

    ramp: float = 0.0
    speed: float = 0.0
    runup_complete: bool = False

    def update(self, dt_s: float, on: bool, params: dict) -> None:
        ramp_time = max(int(params["H_RSC_RAMP_TIME"]), 1)
        runup_time = max(int(params["H_RSC_RUNUP_TIME"]), ramp_time + 1, 1)
        if on:
            self.ramp = min(self.ramp + dt_s / ramp_time, 1.0)
        else:
            self.ramp = 0.0
        inc = dt_s / runup_time
        self.speed = min(self.speed + inc, self.ramp) if self.speed < self.ramp else max(self.speed - inc, self.ramp)
        if not self.runup_complete and self.ramp >= 1.0 and self.speed >= 1.0:
            self.runup_complete = True
        if self.runup_complete and self.speed < params["H_RSC_CRITICAL"] / 100.0:
            self.runup_complete = False

    def set_running(self) -> None:
        self.ramp, self.speed, self.runup_complete = 1.0, 1.0, True

    def output_pwm_us(self, armed: bool, params: dict) -> int:
        """SERVO8 (HeliRSC): 1000 + ramp * H_RSC_SETPOINT % of the 1000-2000 range."""
        if not armed:
            return 1000
        return int(round(1000 + 10.0 * self.ramp * params["H_RSC_SETPOINT"]))

    @property
    def rpm(self) -> float:
        return RSC_RPM_NOMINAL * self.speed


# EKF_STATUS_REPORT flags measured on the firmware from a cold boot (ardupilotmega EKF_STATUS_FLAGS)
EKF_UNINITIALIZED = 0x400
EKF_ATTITUDE_ONLY = 0xA7  # attitude, vel horiz/vert, pos vert abs, const pos mode
EKF_POSITION = 0x33F  # + pos horiz rel/abs, pred pos horiz rel/abs (no pos vert agl)
# phases as fractions of the warm-up (firmware, time_boot_ms: attitude 6.2 s, GPS 3D fix 10.2 s,
# origin and home 19.8 s, position 41.8 s)
EKF_PHASES = {"attitude": 6.2 / 41.8, "gps": 10.2 / 41.8, "home": 19.8 / 41.8}


@dataclass(frozen=True)
class EkfWarmup:
    """Boot-to-position-estimate sequence; ``warmup_s`` is when a position exists (firmware ~42 s)."""

    warmup_s: float = 2.0
    boot_us: int = 0

    def _frac(self, t_us: int) -> float:
        if self.warmup_s <= 0:
            return math.inf
        return (t_us - self.boot_us) * 1e-6 / self.warmup_s

    def attitude_ok(self, t_us: int) -> bool:
        return self._frac(t_us) >= EKF_PHASES["attitude"]

    def gps_fix(self, t_us: int) -> bool:
        return self._frac(t_us) >= EKF_PHASES["gps"]

    def home_set(self, t_us: int) -> bool:
        return self._frac(t_us) >= EKF_PHASES["home"]

    def position_ok(self, t_us: int) -> bool:
        return self._frac(t_us) >= 1.0

    def flags(self, t_us: int) -> int:
        if self.position_ok(t_us):
            return EKF_POSITION
        return EKF_ATTITUDE_ONLY if self.attitude_ok(t_us) else EKF_UNINITIALIZED


@dataclass
class LuaActuators:
    """heliflight_act.lua as the firmware runs it: each valid PWM holds its servo channel for
    HFA_TIMEOUT_MS, then the firmware's own mixer has it back (SRV_Channels:set_output_pwm_chan_timeout)."""

    timeout_ms: float = 100.0
    _pwm: dict = field(default_factory=dict)  # channel -> (pwm_us, until_us)

    def apply(self, t_us: int, controls) -> int:
        """SET_ACTUATOR_CONTROL_TARGET group 0 controls[i] = PWM for channel i+1; returns channels taken."""
        n = 0
        for i, v in enumerate(list(controls)[:HFA_CHANNELS]):
            v = float(v)
            if math.isfinite(v) and HFA_PWM_MIN_US <= v <= HFA_PWM_MAX_US:
                self._pwm[i + 1] = (int(round(v)), t_us + int(self.timeout_ms * 1000))
                n += 1
        return n

    def active(self, t_us: int) -> dict[int, int]:
        """Channel -> PWM still held by the script at ``t_us``."""
        return {ch: pwm for ch, (pwm, until) in self._pwm.items() if t_us < until}

    def clear(self) -> None:
        self._pwm = {}
