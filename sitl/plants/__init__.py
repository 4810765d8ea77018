"""Plant models: pure dynamics ``plant(t, x, u) -> x_dot``, one module per paper model.

Every plant follows the same protocol so that every law can fly every airframe:
- ``u`` = [col, lon, lat, ped] in rad, deviations from the airframe's hover trim (the actuator
  boundary, as on the real helicopter); a law with other internal inputs (thrust, flapping)
  maps them to these through its profile's model knowledge.
- ``rigid_state(x)`` -> the 12 rigid-body states [pos_ned_m(3), vel_ned_m_s(3), euler_rad(3),
  rates_frd_rad_s(3)] of the full state (which may carry more: rotor speed, flapping, ...).
- ``initial_state(rigid12)`` -> a full state (extra states at their trim values).
- ``true_disturbances(t, x, u)`` -> seed-000 lumped disturbances d1..d6 seen by a law holding
  the nominal model, or NaNs where the model has no such notion.
- ``external_force_frd_n``: a body-FRD force [N] (3-tuple) the simulator sets and the plant adds to
  its external forces (seed 000 eq. 7's Fd) until changed: wind drag (``sitl.wind``). (0, 0, 0),
  the default, leaves the arithmetic unchanged.

``make_plant(profile, rng, perturb_fraction, disturbance)`` builds the plant named by
``profile.model`` (the truth, perturbed) from ``PLANT_MODULES``.
"""
from __future__ import annotations

import importlib

import numpy as np

# profile.model -> module with make_plant(profile, rng, perturb_fraction, disturbance)
PLANT_MODULES = {
    "wang2019": "sitl.plants.wang2019",
    "vario2010": "sitl.plants.vario2010",
    "zouhuo2016": "sitl.plants.zouhuo2016",
}


def make_plant(profile, rng: np.random.Generator | None = None, perturb_fraction: float = 0.0, disturbance=None):
    try:
        mod = importlib.import_module(PLANT_MODULES[profile.model])
    except KeyError:
        raise ValueError(f"no plant for model '{profile.model}'; available: {sorted(PLANT_MODULES)}") from None
    return mod.make_plant(profile, rng or np.random.default_rng(0), perturb_fraction, disturbance)
