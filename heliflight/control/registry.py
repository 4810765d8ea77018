"""The law registry: every law selectable by --controller, its factory and its gain schema.

Data only, read without side effects: the schemas are declared here (as PX4 keeps parameter
metadata beside the module), and a law's module is imported when the law is first built, so
``heliflight.profile`` can validate gain sections without importing any law.
``make_controller(name, profile)`` builds a law with the gains and model knowledge of ``profile``.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Callable

from heliflight.schema import Arr, Int, Map, MapOf, Num, Str, Vec
from heliflight.types import DISTURBANCE_NAMES

# seed 000 (Wang et al. 2019) composite BBS, eqs. (22), (26)-(27), (30), (33), (36)
_BBS_GAINS = {
    "k_z": Num(0.0, 1e3),
    "k_w": Num(0.0, 1e3),
    "k_psi": Num(0.0, 1e3),
    "k_r": Num(0.0, 1e3),
    "k_p1": Arr((2,), 0.0, 1e3),
    "k_v1": Arr((2,), 0.0, 1e3),
    "k_r1": Arr((2,), 0.0, 1e3),
    "k_omega1": Arr((2,), 0.0, 1e3),
}
# seed 002 (Martini et al. 2010) AFLC, eqs. (9)-(13); AADRC adds the ESOs of eqs. (14)-(24)
_AFLC_GAINS = {
    "translation_poles_1_s": Arr((4,), -1e3, -1e-3),
    "yaw_poles_1_s": Arr((2,), -1e3, -1e-3),
    "rate_loop_tau_s": Arr((3,), 0.0, 1.0, required=False, default=[0.04, 0.04, 0.08]),
}


WRAPPABLE = ("bbs-do", "bbs-gpio", "aflc", "aadrc", "zouhuo", "ppc")  # laws the rateloop wrapper can wrap


@dataclass(frozen=True)
class Law:
    """``factory``: "module:Class" whose ``from_profile(profile, name)`` builds the law."""

    factory: str
    schema: Map


LAWS: dict[str, Law] = {
    "bbs-gpio": Law("heliflight.control.bbs:BBSController", Map(
        {
            **_BBS_GAINS,
            "gpio_gains": MapOf(Vec(0.0, 1e6, 2, 12), keys=DISTURBANCE_NAMES),
            "observer_init": Str(("measured", "zero"), required=False, default="measured"),
        }
    )),
    "bbs-do": Law("heliflight.control.bbs:BBSController", Map({**_BBS_GAINS, "do_lambda": Arr((6,), 1e-3, 1e3)})),
    "aflc": Law("heliflight.control.aflc:AFLCController", Map(dict(_AFLC_GAINS))),
    "aadrc": Law("heliflight.control.aadrc:AADRCController", Map(
        {
            **_AFLC_GAINS,
            "eso_bandwidth_pos_rad_s": Num(0.1, 1e4),
            "eso_bandwidth_yaw_rad_s": Num(0.1, 1e4),
            "eso_alpha": Num(0.01, 1.0),
            "eso_delta_pos_m": Num(1e-6, 100.0),
            "eso_delta_yaw_rad": Num(1e-6, 10.0),
        }
    )),
    # seed 001 (Zou & Huo 2016)
    "zouhuo": Law("heliflight.control.zouhuo:ZouHuoController", Map(
        {
            "c_p": Num(1e-3, 1e3),
            "c_v": Num(1e-3, 1e3),
            "c_r": Num(1e-3, 1e3),
            "b_r": Num(1e-3, 1e3),
            "c_psi": Num(1e-3, 1e3),
            "c_omega": Num(1e-3, 1e3),
            "k_eta": Num(1e-3, 1e3),
            "l_eta": Num(1e-3, 1e3),
            "alpha_eta": Num(1e-3, 1e3),
            "beta_eta": Num(1e-3, 1e3),
            "epsilon": Num(1e-4, 1e2),
            "sigma_m_s2": Arr((3,), 0.0, 1e2),
            "varsigma_nm": Arr((3,), 0.0, 1e3),
            "filter_omega_rad_s": Num(1.0, 1e4),
            "filter_zeta": Num(0.1, 5.0),
        }
    )),
    # seed 003 (T-REX 250) prescribed-performance adaptive neural backstepping
    "ppc": Law("heliflight.control.ppc:PPCController", Map(
        {
            "rho0_m": Arr((3,), 1e-3, 1e3),
            "rho_inf_m": Arr((3,), 1e-3, 1e3),
            "rho_decay_1_s": Num(0.0, 100.0),
            "rho0_yaw_rad": Num(1e-3, 3.2),
            "rho_inf_yaw_rad": Num(1e-3, 3.2),
            "k_p_1_s": Arr((3,), 0.0, 1e3),
            "k_v_1_s": Arr((3,), 0.0, 1e3),
            "k_zeta_1_s": Arr((2,), 0.0, 1e3),
            "k_psi_1_s": Num(0.0, 1e3),
            "k_omega_1_s": Arr((3,), 0.0, 1e3),
            "rbf_nodes": Int(1, 64),
            "rbf_span": Num(1e-3, 1e3),
            "rbf_width": Num(1e-3, 1e3),
            "rbf_gamma_v": Num(0.0, 1e4),
            "rbf_sigma_v": Num(0.0, 1e3),
            "rbf_gamma_omega": Num(0.0, 1e4),
            "rbf_sigma_omega": Num(0.0, 1e3),
            "do_lambda_v_1_s": Arr((3,), 1e-3, 1e3),
            "do_lambda_omega_1_s": Arr((3,), 1e-3, 1e3),
            "filter_omega_rad_s": Num(1.0, 1e3),
            "max_tilt_rad": Num(0.05, 1.4),
            "max_rate_rad_s": Num(0.1, 20.0),
            "tm_min_g": Num(0.0, 1.0, required=False, default=0.2),
            "c_zeta_g": Num(0.01, 100.0, required=False, default=1.0),
        }
    )),
    # a wrapper: one of the laws above, with the identified autopilot rate loop (heliflight identify)
    "rateloop": Law("heliflight.control.rateloop:RateLoopController", Map(
        {
            "law": Str(WRAPPABLE),
            "gain": Arr((3,), 0.05, 20.0),
            "wn_rad_s": Arr((3,), 1.0, 300.0),
            "zeta": Arr((3,), 0.02, 3.0),
            "delay_s": Arr((3,), 0.0, 0.5),
            "zeta_target": Num(0.3, 1.5, required=False, default=0.7),
            "predict": Str(("smith", "none"), required=False, default="smith"),
            # optional slope limit of the law's rate command, e.g. the firmware's ATC_ACCEL_R/P/Y_MAX
            # (60000 cdeg/s^2 in copter-heli.parm = 10.47 rad/s^2). Off by default: measured, the figure
            # eight's climb diverged with 10.47 and held 7 s without it (docs/identify.md)
            "accel_max_rad_s2": Arr((3,), 0.1, 1000.0, required=False, default=[1000.0, 1000.0, 1000.0]),
            # velocity-bias complementary filter bandwidth (0: off) and the prediction's
            # acceleration-bias low-pass (0: off); heliflight/control/rateloop.py, part 3
            "vel_bias_bw_rad_s": Num(0.0, 10.0, required=False, default=0.0),
            "acc_bias_tau_s": Num(0.0, 100.0, required=False, default=0.0),
            # the law's rate command limit (the model sees it: no wind-up of the prediction) and
            # the reference smoother's bandwidth (0: the mission's reference as it is)
            "rate_max_rad_s": Arr((3,), 0.1, 20.0, required=False, default=[20.0, 20.0, 20.0]),
            "ref_smooth_rad_s": Num(0.0, 50.0, required=False, default=0.0),
            # the vertical axis' own smoother bandwidth (heave is the collective's: no tilt-rate limit);
            # default: ref_smooth_rad_s
            "ref_smooth_z_rad_s": Num(0.0, 100.0, required=False, default=None),
            # servo level (--output actuators): the identified servo -> rate static gain per axis
            # (rad/s per rad of dlat, dlon, dped) and its rate bias at U = 0; rateloop.py part 7
            "servo_gain_rad_s_per_rad": Arr((3,), -1e4, 1e4, required=False, default=None),
            "servo_bias_rad_s": Arr((3,), -50.0, 50.0, required=False, default=None),
        }
    )),
}

ENTRY_POINT_GROUP = "heliflight.laws"


def _plugin_laws() -> dict[str, Law]:
    """Laws of other installed packages: an entry point ``NAME = "module:Class"`` in the group
    ``heliflight.laws``, the class with ``from_profile(profile, name)`` and a ``GAINS`` schema
    (``heliflight.schema.Map``) of its ``controllers.NAME`` section (docs/api.md)."""
    from importlib.metadata import entry_points

    out = {}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name in LAWS:
            raise ValueError(f"entry point {ep.value!r} ({ep.dist.name if ep.dist else '?'}): law name "
                             f"{ep.name!r} is heliflight's own")
        schema = getattr(ep.load(), "GAINS", None)
        if not isinstance(schema, Map):
            raise ValueError(f"entry point {ep.name} = {ep.value}: the class needs GAINS, a heliflight.schema.Map")
        out[ep.name] = Law(ep.value, schema)
    return out


LAWS.update(_plugin_laws())

CONTROLLER_SCHEMAS: dict[str, Map] = {name: law.schema for name, law in LAWS.items()}
"""Gain schema of every law (``heliflight.profile`` validates ``controllers.<law>`` with it)."""


def _lazy_factory(spec: str) -> Callable:
    module, _, cls = spec.partition(":")

    def build(profile, name: str):
        return getattr(importlib.import_module(module), cls).from_profile(profile, name)

    return build


FACTORIES: dict[str, Callable] = {name: _lazy_factory(law.factory) for name, law in LAWS.items()}
"""name -> factory(profile, name); the law's module is imported on the first build."""


def make_controller(name: str, profile):
    """Build law ``name`` with the gains and model knowledge of ``profile``."""
    try:
        factory = FACTORIES[name]
    except KeyError:
        raise ValueError(f"unknown controller '{name}'; available: {sorted(FACTORIES)}") from None
    return factory(profile, name)
