"""An airframe profile as ArduPilot TradHeli parameters (``heliflight setup --write-parm``). PURE.

Every value comes with the rule that made it (``ParmValue.rule``), written beside it in the file.
The contract with the physics (``sitl.ardupilot_json``) and with ``heliflight.mixing``:

- Swash servos: the firmware writes PWM = SERVOn_TRIM +- 500 s_i (AP_MotorsHeli_Swash::rc_write,
  SRV_Channels::set_output_pwm_trimmed) with s_i = 2 (0.45 (R_i roll + P_i pitch) + c_s) - 1 and
  c_s = (H_COL_MIN - 1000 + c (H_COL_MAX - H_COL_MIN)) / 1000 (AP_MotorsHeli_Single::move_actuators).
  ``heliflight.mixing`` puts the profile's whole collective range on c in 0..1 over the whole servo
  travel, so H_COL_MIN/MAX = 1000/2000 and H_COL_ANG_MIN/MAX = the profile's collective_deg min/max.
- Cyclic: the firmware limits |(roll, pitch)| to H_CYC_MAX/4500; roll = 1 is the profile's
  cyclic_max_deg, so H_CYC_MAX = 4500.
- Tail: rc_write_angle(servo4_out 4500) over SERVO4_MIN/TRIM/MAX, as ``mixing`` maps the tail
  norm. The hover tail pitch is the firmware's collective-to-yaw feed-forward
  (AP_MotorsHeli_Single::get_yaw_offset: H_COL2YAW |c - c_zt|^1.5, H_YAW_TRIM acts on DDFP tails
  only): H_COL2YAW = n_trim / (c_hover - c_zt)^1.5, n_trim the tail norm of the profile's hover
  tail pitch, c_zt the collective of H_COL_ZERO_THRST.
- Rotor: H_RSC_MODE 2 (external governor set point): the physics reads the RSC channel's output
  over H_RSC_SETPOINT as the fraction of the nominal rotor speed.
- Rate loop start (before AUTOTUNE), ATC_RAT_{RLL,PIT,YAW}_* from the profile's linear model
  (seed 000 eq. 6: Omega' = A Omega + B U); b = B_ii x the input's full travel (rad/s^2 per unit
  of the firmware's normalised output), a = -A_ii:
  FF = a / b (the steady-state inverse: a target rate of 1 rad/s asks the output that holds it);
  P = w_c / b with the crossover w_c = 12 rad/s roll/pitch, 8 rad/s yaw (the middle of ArduPilot's
  TradHeli tuning range, AC_AutoTune_Heli starts its sweeps there); I = 0.5 FF roll/pitch
  (copter-heli.parm's ratio), I = 0.1 w_c P yaw; D = 0. ATC_ACCEL_{R,P,Y}_MAX = 0.5 b (half the
  angular acceleration of the full input) up to the firmware's 180000 cdeg/s^2: the firmware slews
  GUIDED's rate command at this limit (AC_AttitudeControl::input_rate_bf_roll_pitch_yaw), and a
  limit below the airframe's capability makes the loop's delay grow with the command's size.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from heliflight.models.wang2019 import Wang2019Params

SWASH_TYPES = {"H3-140": 2, "H3-120": 3, "H1": 1}  # AP_MotorsHeli_Swash.cpp H_SW_TYPE values
SERVO_FUNCTIONS = {"swash1": 33, "swash2": 34, "swash3": 35, "tail": 36}  # heli Motor1..3 swash, Motor4 tail
RSC_FUNCTION = 31  # SRV_Channel k_heli_rsc
RSC_CHANNEL = 8
RSC_SETPOINT_PCT = 70.0
RSC_RAMP_TIME_S = 2.0
RSC_RUNUP_TIME_S = 5.0
COL2YAW_RANGE = 5.0  # AP_MOTORS_HELI_SINGLE_COLYAW_RANGE
ACCEL_FRACTION = 0.5  # ATC_ACCEL_*_MAX: half the angular acceleration of the full cyclic / tail
ACCEL_MAX_CDEG_S2 = 180000.0  # the firmware's range of ATC_ACCEL_*_MAX
CROSSOVER_RP_RAD_S = 12.0
CROSSOVER_YAW_RAD_S = 8.0


@dataclass(frozen=True)
class ParmValue:
    name: str
    value: float
    rule: str


def _deg_range(lo: float, hi: float) -> str:
    return f"{lo:g}..{hi:g} deg"


def rate_loop_start(profile) -> list[ParmValue]:
    """ATC_RAT_* and ATC_ACCEL_*_MAX from the profile's linear model (rule in the module docstring)."""
    p = Wang2019Params.from_profile(profile)
    a = profile.actuators
    travel_rad = {"lat": math.radians(a.cyclic_max_deg), "lon": math.radians(a.cyclic_max_deg),
                  "ped": math.radians(0.5 * (a.tail_deg.max - a.tail_deg.min))}
    out: list[ParmValue] = []
    for axis, row, col, inp in (("RLL", 0, 2, "lat"), ("PIT", 1, 1, "lon"), ("YAW", 2, 3, "ped")):
        b = abs(p.b_1_s2[row][col]) * travel_rad[inp]
        damp = max(-p.a_1_s[row][row], 0.0) + 0.0
        wc = CROSSOVER_YAW_RAD_S if axis == "YAW" else CROSSOVER_RP_RAD_S
        ff, kp = damp / b, wc / b
        ki = 0.1 * wc * kp if axis == "YAW" else 0.5 * ff
        src = f"a = {damp:.4g} 1/s, b = {b:.4g} rad/s^2 per unit"
        accel_cdeg_s2 = min(ACCEL_FRACTION * math.degrees(b) * 100.0, ACCEL_MAX_CDEG_S2)
        out += [
            ParmValue(f"ATC_ACCEL_{axis[0]}_MAX", round(accel_cdeg_s2, -2),
                      f"{ACCEL_FRACTION:g} b in cdeg/s^2, at most {ACCEL_MAX_CDEG_S2:g}: {src}"),
            ParmValue(f"ATC_RAT_{axis}_FF", round(ff, 5), f"a/b: {src}"),
            ParmValue(f"ATC_RAT_{axis}_P", round(kp, 5), f"w_c/b, w_c = {wc:g} rad/s: {src}"),
            ParmValue(f"ATC_RAT_{axis}_I", round(ki, 5), "0.1 w_c P" if axis == "YAW" else "0.5 FF"),
            ParmValue(f"ATC_RAT_{axis}_D", 0.0, "no derivative before AUTOTUNE"),
        ]
    return out


def zero_thrust_deg(profile) -> float:
    """Collective pitch (deg) of zero rotor thrust on the linear model: Tm = -g + Zcol dcol = 0."""
    p = Wang2019Params.from_profile(profile)
    return profile.actuators.collective_deg.trim + math.degrees(p.g_m_s2 / p.z_col_m_rad_s2)


def parameters(profile) -> list[ParmValue]:
    """The TradHeli parameters that make the firmware's mixer the profile's (module docstring)."""
    from heliflight.profile import ProfileError

    a = profile.actuators
    if a is None:
        raise ProfileError(f"{profile.source_path}: a parameter file needs the profile's 'actuators' section")
    if a.swashplate not in SWASH_TYPES:
        raise ProfileError(f"{profile.source_path}: actuators.swashplate '{a.swashplate}' has no ArduPilot "
                           f"H_SW_TYPE; allowed: {sorted(SWASH_TYPES)}")
    if RSC_CHANNEL in a.channels.values():
        raise ProfileError(f"{profile.source_path}: actuators.channels uses channel {RSC_CHANNEL}, the rotor "
                           "speed controller's (SERVO8_FUNCTION 31, RC8 interlock); use channels 1-7")
    col, tail, pwm = a.collective_deg, a.tail_deg, a.servo_pwm_us
    hover = (col.trim - col.min) / (col.max - col.min)
    tail_norm = 2.0 * (tail.trim - tail.min) / (tail.max - tail.min) - 1.0
    zt = zero_thrust_deg(profile)
    zt_parm = round(min(max(zt, -5.0), 0.0), 3)
    c_zt = (zt_parm - col.min) / (col.max - col.min)
    col2yaw = tail_norm / (hover - c_zt) ** 1.5 if hover > c_zt else 0.0
    if abs(col2yaw) > COL2YAW_RANGE:
        raise ProfileError(f"{profile.source_path}: actuators.tail_deg.trim {tail.trim:g} deg needs H_COL2YAW "
                           f"{col2yaw:.2f}, beyond the firmware's +-{COL2YAW_RANGE:g}; center the tail servo nearer the trim")
    out = [
        ParmValue("FRAME_CLASS", 6, "single-rotor helicopter"),
        ParmValue("H_SW_TYPE", SWASH_TYPES[a.swashplate], f"actuators.swashplate {a.swashplate}"),
        ParmValue("H_SW_COL_DIR", 0, "collective up = servos up (mixing.py's convention)"),
        ParmValue("H_SW_LIN_SVO", 0, "servo travel linear in PWM (mixing.py's convention)"),
        ParmValue("H_TAIL_TYPE", 0, "servo-driven variable-pitch tail"),
        ParmValue("H_COL_MIN", 1000, "c = 0 at the servos' full travel (mixing.py)"),
        ParmValue("H_COL_MAX", 2000, "c = 1 at the servos' full travel (mixing.py)"),
        ParmValue("H_COL_ANG_MIN", col.min, f"actuators.collective_deg.min ({_deg_range(col.min, col.max)})"),
        ParmValue("H_COL_ANG_MAX", col.max, "actuators.collective_deg.max"),
        ParmValue("H_COL_HOVER", round(min(max(hover, 0.3), 0.8), 4),
                  f"(trim - min)/(max - min) = {hover:.4f}, firmware range 0.3..0.8"),
        ParmValue("H_COL_ZERO_THRST", zt_parm,
                  f"trim + g/Zcol = {zt:.3f} deg on the linear model, firmware range -5..0"),
        ParmValue("H_COL_LAND_MIN", round(min(max(col.min, -5.0), 0.0), 3),
                  "actuators.collective_deg.min, firmware range -5..0"),
        ParmValue("H_CYC_MAX", 4500, f"roll = 1 is actuators.cyclic_max_deg ({a.cyclic_max_deg:g} deg)"),
        ParmValue("H_COL2YAW", round(col2yaw, 4),
                  f"n_trim / (c_hover - c_zt)^1.5: tail norm {tail_norm:.4f} of actuators.tail_deg.trim {tail.trim:g} deg "
                  f"over {_deg_range(tail.min, tail.max)}, c_hover {hover:.4f}, c_zt {c_zt:.4f}"),
        ParmValue("H_RSC_MODE", 2, "external governor set point (the physics' rotor follows it)"),
        ParmValue("H_RSC_SETPOINT", RSC_SETPOINT_PCT, "nominal rotor speed at this output"),
        ParmValue("H_RSC_RAMP_TIME", RSC_RAMP_TIME_S, "throttle ramp"),
        ParmValue("H_RSC_RUNUP_TIME", RSC_RUNUP_TIME_S, "longer than the ramp and the rotor's spool-up"),
        ParmValue(f"SERVO{RSC_CHANNEL}_FUNCTION", RSC_FUNCTION, "rotor speed controller output"),
        ParmValue(f"SERVO{RSC_CHANNEL}_MIN", 1000, "RSC output range"),
        ParmValue(f"SERVO{RSC_CHANNEL}_MAX", 2000, "RSC output range"),
        ParmValue("ATC_HOVR_ROL_TRM", 0, "the model has no tail-rotor side force to trim"),
    ]
    for servo, ch in sorted(a.channels.items(), key=lambda kv: kv[1]):
        out += [
            ParmValue(f"SERVO{ch}_FUNCTION", SERVO_FUNCTIONS[servo], f"actuators.channels.{servo}"),
            ParmValue(f"SERVO{ch}_REVERSED", int(bool(a.reversed[servo])), f"actuators.reversed.{servo}"),
            ParmValue(f"SERVO{ch}_TRIM", pwm.trim, "actuators.servo_pwm_us.trim"),
            ParmValue(f"SERVO{ch}_MIN", pwm.min, "actuators.servo_pwm_us.min"),
            ParmValue(f"SERVO{ch}_MAX", pwm.max, "actuators.servo_pwm_us.max"),
        ]
    return out + rate_loop_start(profile)


def parm_text(profile) -> str:
    """The parameter file: one ``NAME VALUE`` a line (Mission Planner / MAVProxy / --defaults format)."""
    from pathlib import Path

    lines = [f"# ArduPilot TradHeli parameters of heliflight profile {profile.name} ({Path(str(profile.source_path)).name})",
             "# written by `heliflight setup --write-parm`; every value's rule follows it (heliflight/bridge/ardupilot_parm.py)"]
    for v in parameters(profile):
        lines.append(f"{v.name} {v.value:g}  # {v.rule}")
    return "\n".join(lines) + "\n"


def linkage_mismatches(profile, params: dict[str, float]) -> list[str]:
    """Where an autopilot's parameters (read) mix differently from the profile: one text each.

    The mixing-relevant subset only (swashplate, channels, reversal, trims, collective and cyclic
    range); tuning values (ATC_*, H_COL_HOVER, RSC times) may differ."""
    keys = ("H_SW_TYPE", "H_SW_COL_DIR", "H_COL_MIN", "H_COL_MAX", "H_CYC_MAX", "H_COL_ANG_MIN", "H_COL_ANG_MAX")
    want = {v.name: v for v in parameters(profile)}
    names = list(keys) + [n for n in want if n.startswith("SERVO") and not n.endswith(("_MIN", "_MAX"))]
    out = []
    for n in names:
        if n not in params:
            continue
        have, w = float(params[n]), want[n]
        if not math.isclose(have, float(w.value), abs_tol=1e-3):
            out.append(f"{n} is {have:g}, the profile needs {w.value:g} ({w.rule})")
    return out
