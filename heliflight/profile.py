"""Airframe profiles: one YAML file per airframe, validated against a declarative schema.

Every error names the file, the dotted key and what was expected (``ProfileError``), never a
traceback. Physics sections are model-specific (``PHYSICS_SCHEMAS``); everything else is shared.
Units are in key names (``_kg``, ``_rad``, ``_1_s`` ...).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

import numpy as np

from heliflight.yamlfile import YamlFileError, load_yaml

from heliflight.control.registry import CONTROLLER_SCHEMAS
from heliflight.schema import (  # noqa: F401  (the leaves are part of this module's interface)
    Arr, Bool, Int, Map, MapOf, Num, ProfileError, Section, Str, Vec, _validate,
)

PROFILE_DIR = Path(__file__).resolve().parent.parent / "hardware_profiles"


# --- the schema ----------------------------------------------------------------------------

INPUTS = ("col", "lon", "lat", "ped")

PHYSICS_SCHEMAS: dict[str, Map] = {
    # Seed 000 (Wang et al. 2019) eq. (7); numbers of Sec. 4 (from Fang et al. 2016).
    "wang2019": Map(
        {
            "gravity_m_s2": Num(9.7, 9.9),
            "mass_kg": Num(0.1, 500.0),
            "inertia_kg_m2": Arr((3,), 1e-4, 500.0),
            "z_w_1_s": Num(-20.0, 0.0),
            "z_col_m_rad_s2": Num(-5000.0, -1.0),
            "a_matrix_1_s": Arr((3, 3), -1000.0, 1000.0),
            "b_matrix_1_s2": Arr((3, 4), -1e5, 1e5),
        }
    ),
    # Seed 002 (Martini, Leonard, Abba 2010) VARIO 7-DOF model: heliflight/models/vario2010.py
    "vario2010": Map(
        {
            "gravity_m_s2": Num(9.7, 9.9),
            "mass_kg": Num(0.1, 500.0),
            "inertia_kg_m2": Arr((3,), 1e-4, 500.0),
            "rotor_inertia_kg_m2": Num(1e-4, 100.0),
            "air_density_kg_m3": Num(0.5, 1.5),
            "rotor_radius_m": Num(0.05, 10.0),
            "blade_count": Int(2, 8),
            "blade_chord_m": Num(0.005, 1.0),
            "blade_lift_slope_1_rad": Num(2.0, 7.0),
            "hover_rotor_speed_rad_s": Num(10.0, 1000.0),
            "hover_thrust_n": Num(0.1, 1e4),
            "hover_rotor_torque_nm": Num(1e-3, 1e4),
            "hub_stiffness_nm_rad": Arr((2,), 0.0, 1e4),
            "hub_height_m": Num(0.0, 2.0),
            "flap_rate_lag_s": Num(0.0, 1.0),
            "tail_arm_m": Num(0.05, 10.0),
            "tail_thrust_n_s2_rad": Num(1e-6, 10.0),
            "tail_inflow_n_s_m": Num(0.0, 10.0),
            "fuselage_drag_kg_m": Arr((3,), 0.0, 100.0),
        }
    ),
    # Seed 001 (Zou & Huo 2016) Sec. 3.1 forces/torques, Sec. 5 numbers; actuator map estimated
    # (heliflight.models.zouhuo2016).
    "zouhuo2016": Map(
        {
            "gravity_m_s2": Num(9.7, 9.9),
            "mass_kg": Num(0.1, 500.0),
            "inertia_kg_m2": Arr((3,), 1e-4, 500.0),
            "inertia_xz_kg_m2": Num(-100.0, 100.0),
            "hub_height_hm_m": Num(0.0, 5.0),
            "hub_aft_lm_m": Num(-1.0, 1.0),
            "tail_height_ht_m": Num(-2.0, 2.0),
            "tail_arm_lt_m": Num(0.05, 10.0),
            "rotor_stiffness_l_nm_rad": Num(0.0, 1e4),
            "rotor_stiffness_m_nm_rad": Num(0.0, 1e4),
            "main_torque_c_nm_n1_5": Num(0.0, 1.0),
            "main_torque_d_nm": Num(0.0, 100.0),
            "tail_torque_c_nm_n1_5": Num(0.0, 1.0),
            "tail_torque_d_nm": Num(0.0, 100.0),
            "col_thrust_n_rad": Num(1.0, 1e5),
            "heave_damping_n_s_m": Num(0.0, 1e4),
            "lon_flap_rad_rad": Num(0.05, 20.0),
            "lat_flap_rad_rad": Num(0.05, 20.0),
            "ped_thrust_n_rad": Num(0.1, 1e4),
            "flap_time_constant_s": Num(0.001, 1.0),
        }
    ),
}

LIMITS_SCHEMA = Map(
    {
        "input_min_rad": Arr((4,), -1.0, 0.0),
        "input_max_rad": Arr((4,), 0.0, 1.0),
    }
)

ENVELOPE_SCHEMA = Map(
    {
        "max_tilt_rad": Num(0.05, 1.4),
        "max_rate_rad_s": Num(0.1, 20.0),
        "max_speed_m_s": Num(0.1, 100.0),
        "geofence_north_m": Arr((2,), -1e4, 1e4),
        "geofence_east_m": Arr((2,), -1e4, 1e4),
        "altitude_m": Arr((2,), -10.0, 5000.0),
    },
    required=False,
)

ACTUATOR_SCHEMA = Map(
    {
        "swashplate": Str(("H1", "H3-120", "H3-140")),
        "collective_deg": Map({"min": Num(-30, 0), "max": Num(0, 30), "trim": Num(-30, 30)}),
        "cyclic_max_deg": Num(0.5, 30),
        "tail_deg": Map({"min": Num(-60, 0), "max": Num(0, 60), "trim": Num(-60, 60)}),
        "servo_pwm_us": Map({"min": Int(500, 1500), "max": Int(1500, 2500), "trim": Int(800, 2200)}),
        "channels": Map({"swash1": Int(1, 16), "swash2": Int(1, 16), "swash3": Int(1, 16), "tail": Int(1, 16)}),
        "reversed": Map({"swash1": Bool(), "swash2": Bool(), "swash3": Bool(), "tail": Bool()}),
    },
    required=False,
)

# Controller gain sections are validated per law against heliflight.control.registry's schemas.
SITL_SCHEMA = MapOf(Num(-1e6, 1e6), required=False, default=Section({}))


@dataclass(frozen=True)
class AirframeProfile:
    name: str
    model: str
    description: str
    physics: Section
    linear_model: Section | None
    limits: Section
    envelope: Section | None
    actuators: Section | None
    controllers: Mapping[str, Section]
    sitl: Section
    source_path: str
    default_controller: str = "bbs-gpio"  # the law `heliflight fly` flies without --controller

    @property
    def u_min_rad(self) -> np.ndarray:
        return self.limits.input_min_rad

    @property
    def u_max_rad(self) -> np.ndarray:
        return self.limits.input_max_rad

    def gains(self, controller: str) -> Section:
        try:
            return self.controllers[controller]
        except KeyError:
            raise ProfileError(
                f"{self.source_path}: no gains for controller '{controller}' under 'controllers'; "
                f"available: {sorted(self.controllers)}"
            ) from None


def _top_schema(model: str) -> Map:
    return Map(
        {
            "schema_version": Int(1, 1),
            "name": Str(),
            "description": Str(required=False, default=""),
            "model": Str(tuple(PHYSICS_SCHEMAS)),
            "physics": PHYSICS_SCHEMAS[model],
            # hover-linearised seed-000 model of any airframe: the model knowledge of laws built
            # on eq. (7) (BBS); a wang2019 profile's physics is its own linear model
            "linear_model": Map(PHYSICS_SCHEMAS["wang2019"].fields, required=False),
            "limits": LIMITS_SCHEMA,
            "envelope": ENVELOPE_SCHEMA,
            "actuators": ACTUATOR_SCHEMA,
            "controllers": MapOf(None, keys=tuple(CONTROLLER_SCHEMAS)),  # validated below
            # the law `heliflight fly` flies when no --controller is given (it needs gains below)
            "default_controller": Str(tuple(CONTROLLER_SCHEMAS), required=False, default="bbs-gpio"),
            "sitl": SITL_SCHEMA,
        }
    )


def resolve_profile_path(name_or_path: str | Path) -> Path:
    """Accept a path, or a bare airframe name looked up in ``hardware_profiles/``."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        return p
    return PROFILE_DIR / f"{name_or_path}.yaml"


def load_profile(name_or_path: str | Path) -> AirframeProfile:
    """Load and validate a profile; raises ``ProfileError`` with file, key and expectation."""
    path = resolve_profile_path(name_or_path)
    fname = str(path)
    try:
        raw = load_yaml(path, "profile")
    except YamlFileError as exc:
        raise ProfileError(str(exc)) from None
    if not isinstance(raw, dict):
        raise ProfileError(f"{fname}: expected a YAML mapping at the top level, got {type(raw).__name__}")
    model = raw.get("model")
    if model not in PHYSICS_SCHEMAS:
        raise ProfileError(f"{fname}: key 'model': expected one of {sorted(PHYSICS_SCHEMAS)}, got {model!r}")
    schema = _top_schema(model)
    ctrl_raw = raw.get("controllers")
    raw_wo = {k: v for k, v in raw.items() if k != "controllers"}
    schema_wo = Map({k: v for k, v in schema.fields.items() if k != "controllers"})
    top = _validate(schema_wo, raw_wo, "", fname)
    if not isinstance(ctrl_raw, dict) or not ctrl_raw:
        raise ProfileError(f"{fname}: key 'controllers': expected a mapping of controller name to gains, got {ctrl_raw!r}")
    controllers = {}
    for cname, gains in ctrl_raw.items():
        if cname not in CONTROLLER_SCHEMAS:
            raise ProfileError(
                f"{fname}: unknown key 'controllers.{cname}'; allowed here: {sorted(CONTROLLER_SCHEMAS)}"
            )
        controllers[cname] = _validate(CONTROLLER_SCHEMAS[cname], gains, f"controllers.{cname}", fname)
    if top.default_controller not in controllers:
        raise ProfileError(f"{fname}: key 'default_controller': '{top.default_controller}' has no gains under "
                           f"'controllers'; available: {sorted(controllers)}")
    lim = top.limits
    if np.any(lim.input_min_rad >= lim.input_max_rad):
        raise ProfileError(f"{fname}: key 'limits': every input_min_rad must be below input_max_rad")
    chans = getattr(top.actuators, "channels", None) if top.actuators is not None else None
    if chans is not None:
        used = {k: getattr(chans, k) for k in ("swash1", "swash2", "swash3", "tail")}
        if len(set(used.values())) < len(used):
            raise ProfileError(f"{fname}: key 'actuators.channels': each servo needs its own output channel, got {used}")
    return AirframeProfile(
        name=top.name,
        model=top.model,
        description=top.description,
        physics=top.physics,
        linear_model=top.physics if model == "wang2019" else top.linear_model,
        limits=lim,
        envelope=top.envelope,
        actuators=top.actuators,
        controllers=MappingProxyType(controllers),
        sitl=top.sitl,
        source_path=fname,
        default_controller=top.default_controller,
    )
