"""Closed loop of the Zou-Huo law on a plant, recording the law's internal signals (barrier margin,
auxiliary state eta) that ``heliflight.sim.simulate`` does not expose."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from heliflight.control.registry import make_controller
from heliflight.scenarios import make_scenario
from heliflight.sim import estimate_from_state
from sitl.integrate import integrate_zoh
from sitl.plants import make_plant


@dataclass
class LawRun:
    t_s: np.ndarray
    x: np.ndarray
    ref_ned_m: np.ndarray
    u_rad: np.ndarray
    barrier_margin: np.ndarray  # k_R - |Rbar3e|
    eta: np.ndarray
    eta_dot: np.ndarray


def run_zouhuo(profile, scenario_name: str, duration_s: float, control_dt_s: float = 0.01,
               plant_dt_s: float = 0.002) -> LawRun:
    sc = make_scenario(scenario_name)
    plant = make_plant(profile, np.random.default_rng(0), sc.perturb_fraction, sc.disturbance)
    ctrl = make_controller("zouhuo", profile)
    xs = plant.initial_state(sc.x0)
    n = int(round(duration_s / control_dt_s)) + 1
    rec = {k: [] for k in ("t", "x", "r", "u", "b", "e", "ed")}
    for k in range(n):
        t = k * control_dt_s
        ref = sc.trajectory(t)
        rigid = plant.rigid_state(xs)
        cmd = ctrl.update(estimate_from_state(t, rigid), ref, control_dt_s)
        for key, val in zip(rec, (t, rigid, ref.pos_ned_m[0], cmd.u_rad, ctrl.last_barrier_margin,
                                  ctrl.eta.copy(), ctrl.eta_dot.copy())):
            rec[key].append(val)
        xs = integrate_zoh(plant, t, xs, cmd.u_rad.tolist(), control_dt_s, plant_dt_s)
    a = {k: np.array(v) for k, v in rec.items()}
    return LawRun(a["t"], a["x"], a["r"], a["u"], a["b"], a["e"], a["ed"])
