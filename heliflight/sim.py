"""Offline closed-loop simulation: a law (pure controller) on a SITL plant, no I/O.

The plant is integrated with fixed-step RK4 (``plant_dt_s``, default 2 ms) and the input is held
(zero-order hold) over each control period ``control_dt_s``, as a digital controller does.
Wind (``sitl.wind``, the MAVLink SITL's model and force): the drag force of the relative air
velocity is computed from the state at the start of each control period and held over it as the
plant's external body force (seed 000 eq. 7's Fd); its gusts step once per period.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from heliflight.control.registry import make_controller
from heliflight.record_fields import cycle_row
from heliflight.scenarios import Scenario, make_scenario  # noqa: F401  (re-export)
from heliflight.types import DISTURBANCE_NAMES, StateEstimate
from sitl.integrate import integrate_zoh
from sitl.plants import make_plant
from sitl.sensors import NoiseParams
from sitl.wind import Wind, WindParams

NOISE = NoiseParams()

DIVERGENCE_POS_ERR_M = 50.0
DIVERGENCE_TILT_RAD = math.radians(80.0)
REF_MASS_KG = 8.2  # seed 000's X-Cell 60
REF_DRAG_AREA_M2 = WindParams().drag_area_m2  # its fuselage Cd*A (estimate, hardware_profiles/xcell60_wang2019.yaml)


class WindUnsupported(ValueError):
    """The plant takes no external force, so it cannot feel wind."""


def profile_mass_kg(profile) -> float | None:
    """Airframe mass from the profile's physics or linear_model section (None without one)."""
    for sec in (profile.physics, profile.linear_model):
        if sec is not None and "mass_kg" in sec:
            return float(sec["mass_kg"])
    return None


def wind_for(profile, speed_m_s: float, from_deg: float = 0.0) -> WindParams:
    """``WindParams.from_speed`` for this airframe: drag area and gust time constant from its
    ``sitl:`` section, else the X-Cell's 0.15 m^2 scaled by (m / 8.2 kg)^(2/3) (geometric similarity)."""
    s = profile.sitl or {}
    if "drag_area_m2" in s:
        area = float(s["drag_area_m2"])
    else:
        mass = profile_mass_kg(profile)
        area = REF_DRAG_AREA_M2 * (1.0 if mass is None else (mass / REF_MASS_KG) ** (2.0 / 3.0))
    return WindParams.from_speed(speed_m_s, from_deg, gust_tau_s=float(s.get("gust_tau_s", 2.0)), drag_area_m2=area)


@dataclass
class SimResult:
    controller: str
    scenario: str
    t_s: np.ndarray
    x: np.ndarray  # (N, 12) true plant state
    ref_pos_ned_m: np.ndarray  # (N, 3)
    ref_yaw_rad: np.ndarray  # (N,)
    u_rad: np.ndarray  # (N, 4) applied
    u_sat: np.ndarray  # (N, 4) bool
    d_true: np.ndarray  # (N, 6) lumped disturbances as seen with the nominal model
    d_hat: np.ndarray  # (N, 6)
    diverged: bool
    wall_time_s: float
    u_min_rad: np.ndarray = field(default_factory=lambda: np.zeros(4))
    u_max_rad: np.ndarray = field(default_factory=lambda: np.zeros(4))

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1]) if self.t_s.size else 0.0


def estimate_from_state(t_s: float, xs) -> StateEstimate:
    xs = np.asarray(xs, dtype=float)
    return StateEstimate(t_s, xs[0:3], xs[3:6], xs[6:9], xs[9:12])


def observer_d_hat(ctrl) -> np.ndarray:
    """Seed-000 disturbance estimates d1..d6 of a law, NaN where the law has none by those names."""
    st = ctrl.observer_status()
    if st is None or tuple(st.names) != DISTURBANCE_NAMES:
        return np.full(6, np.nan)
    return st.d_hat


def simulate(
    profile,
    controller_name: str,
    scenario: Scenario,
    seed: int = 0,
    duration_s: float | None = None,
    control_dt_s: float = 0.02,
    plant_dt_s: float = 0.002,
    record=None,
    latency_s: float = 0.0,
    noise_scale: float = 0.0,
    wind: WindParams | None = None,
) -> SimResult:
    """Run ``controller_name`` (nominal parameters) on the scenario's (perturbed) plant.

    ``record``: an open ``heliflight.recorder.RecordWriter`` with ``CYCLE_FIELDS`` to log every
    control cycle into (the estimate is the true state: a simulation has no estimator).
    ``latency_s``: the law sees the state of that long ago (rounded to whole control periods;
    before the start, the initial state). ``noise_scale``: white Gaussian noise on the estimate,
    this many times the SITL's default levels (``sitl.sensors.NoiseParams``: position 0.02 m,
    velocity 0.02 m/s, attitude 0.002 rad, gyro 0.015 rad/s), from its own stream of ``seed``.
    Errors and the recorded state are always the true ones. ``wind``: steady wind and gusts (the
    gusts from their own stream of ``seed``); None or inactive: no wind. Raises ``WindUnsupported``
    for a plant without ``external_force_frd_n`` (``sitl.plants`` protocol).
    """
    plant = make_plant(profile, np.random.default_rng(seed), scenario.perturb_fraction, scenario.disturbance)
    air = None
    if wind is not None and wind.active:
        if not hasattr(plant, "external_force_frd_n"):
            raise WindUnsupported(f"plant '{profile.model}' takes no external force, so no wind")
        air = Wind(wind, control_dt_s, np.random.default_rng([seed, 2]))
    ctrl = make_controller(controller_name, profile)
    ctrl.reset()
    duration = scenario.duration_s if duration_s is None else duration_s
    n = int(round(duration / control_dt_s)) + 1
    xs = plant.initial_state(scenario.x0)
    T = np.zeros(n)
    X = np.zeros((n, 12))
    RP = np.zeros((n, 3))
    RY = np.zeros(n)
    U = np.zeros((n, 4))
    US = np.zeros((n, 4), dtype=bool)
    DT = np.zeros((n, 6))
    DH = np.zeros((n, 6))
    diverged = False
    delay_steps = int(round(latency_s / control_dt_s))
    noise_rng = np.random.default_rng([seed, 1]) if noise_scale > 0.0 else None
    noise_std = noise_scale * np.repeat([NOISE.pos_m, NOISE.vel_m_s, NOISE.att_rad, NOISE.gyro_rad_s], 3)
    wall0 = time.perf_counter()
    k_end = n
    for k in range(n):
        t = k * control_dt_s
        ref = scenario.trajectory(t)
        rigid = plant.rigid_state(xs)
        X[k] = rigid
        if air is not None:
            air.step()
            plant.external_force_frd_n = tuple(air.force_frd_n(rigid))
        seen = X[max(k - delay_steps, 0)] if delay_steps else rigid
        if noise_rng is not None:
            seen = seen + noise_std * noise_rng.standard_normal(12)
        est = estimate_from_state(t, seen)
        try:
            cmd = ctrl.update(est, ref, control_dt_s)
        except (FloatingPointError, np.linalg.LinAlgError):  # a law refusing a non-finite command
            diverged = True
            k_end = k
            break
        u = cmd.u_rad.tolist()
        T[k], RP[k], RY[k], U[k], US[k] = t, ref.pos_ned_m[0], ref.yaw_rad[0], u, cmd.saturated
        DH[k] = observer_d_hat(ctrl)
        DT[k] = plant.true_disturbances(t, xs, u)
        if record is not None:
            record.write_cycle(cycle_row(t, est, ref, cmd, DH[k], DT[k], rigid[0:3], (control_dt_s, 0.0, 0.0, 0.0)))
        err = math.dist(rigid[0:3], ref.pos_ned_m[0].tolist())
        tilt = max(abs(rigid[6]), abs(rigid[7]))
        if not (math.isfinite(math.fsum(xs)) and err < DIVERGENCE_POS_ERR_M and tilt < DIVERGENCE_TILT_RAD):
            diverged = True
            k_end = k + 1
            break
        if k < n - 1:
            xs = integrate_zoh(plant, t, xs, u, control_dt_s, plant_dt_s)
    wall = time.perf_counter() - wall0
    s = slice(0, k_end)
    return SimResult(
        controller=controller_name,
        scenario=scenario.name,
        t_s=T[s],
        x=X[s],
        ref_pos_ned_m=RP[s],
        ref_yaw_rad=RY[s],
        u_rad=U[s],
        u_sat=US[s],
        d_true=DT[s],
        d_hat=DH[s],
        diverged=diverged,
        wall_time_s=wall,
        u_min_rad=np.asarray(profile.u_min_rad),
        u_max_rad=np.asarray(profile.u_max_rad),
    )
