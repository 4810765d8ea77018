"""Named simulation scenarios: initial state, reference, disturbances, model uncertainty."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from heliflight.frames import ned_from_zup
from heliflight.trajectory import (AccelerateThenCircle, Circle, ClimbingFigureEight, Hover, MartiniTrajectory,
                                   Trajectory)
from sitl.disturbance_scaling import ScaledDisturbance
from sitl.disturbances import NoDisturbance, Wang2019Disturbance
from sitl.gusts import InducedVelocityGust


@dataclass(frozen=True)
class Scenario:
    """Initial state, reference, disturbances and model uncertainty of one simulated case."""

    name: str
    trajectory: Trajectory
    x0: tuple[float, ...]
    disturbance: object
    perturb_fraction: float
    duration_s: float
    eval_window_s: tuple[float, float] = (0.0, math.inf)
    """[start, end] of the evaluation window (the part of the run the paper's result is about)."""


def _wang2019() -> Scenario:
    """Seed 000 Sec. 4: climbing figure eight, +-10 % parameters, six disturbances from 20 s,
    P(0) = 0, psi(0) = pi/12, 80 s. Evaluated over [30, 80] s, after the disturbances set in
    (the paper's Figs. 3-6 compare GPIO and DO there)."""
    x0 = (0.0,) * 8 + (math.pi / 12,) + (0.0,) * 3
    return Scenario("wang2019", ClimbingFigureEight(), x0, Wang2019Disturbance(), 0.1, 80.0, (30.0, 80.0))


def _wang2019_nominal() -> Scenario:
    """Seed 000 Sec. 4 without parameter uncertainty and disturbances; seed 000's window [30, 80] s."""
    x0 = (0.0,) * 8 + (math.pi / 12,) + (0.0,) * 3
    return Scenario("wang2019-nominal", ClimbingFigureEight(), x0, NoDisturbance(), 0.0, 80.0, (30.0, 80.0))


def _wang2019_early() -> Scenario:
    """wang2019 with the disturbances from 8 s instead of 20 s, 30 s: short real-time runs see them.
    Window [15, 30] s: seed 000's 10 s after the onset, shifted with it."""
    x0 = (0.0,) * 8 + (math.pi / 12,) + (0.0,) * 3
    return Scenario("wang2019-early", ClimbingFigureEight(), x0, Wang2019Disturbance(t_start_s=8.0), 0.1, 30.0,
                    (15.0, 30.0))


def _hover() -> Scenario:
    """Hold 5 m above the origin under the paper's disturbances and +-10 % parameters, 60 s;
    window [30, 60] s as seed 000's (10 s after the onset at 20 s)."""
    return Scenario("hover", Hover((0.0, 0.0, -5.0)), (0.0, 0.0, -5.0) + (0.0,) * 9, Wang2019Disturbance(), 0.1, 60.0,
                    (30.0, 60.0))


def _martini_gust(v_gm_m_s: float) -> Callable[[], Scenario]:
    """Seed 002 Sec. 5: the VARIO rising through a vertical gust v_gm sin(2.1 (t - 28)), 28-33 s;
    nominal parameters (the laws' errors are the neglected forces and the gust), 45 s. Window
    [28, 45] s: the gust and the recovery after it (the paper's Figs. 6-8 compare AFLC and AADRC there)."""

    def make() -> Scenario:
        traj = MartiniTrajectory()
        x0 = tuple(traj.start_ned_m) + (0.0,) * 9
        return Scenario(f"martini-gust-{v_gm_m_s}", traj, x0, InducedVelocityGust(v_gm_m_s), 0.0, 45.0, (28.0, 45.0))

    return make


def _zouhuo_x0() -> tuple[float, ...]:
    """Seed 001 Sec. 5.1: 'initially still at p(0) = [0, 5, 0] m (z-up) with psi(0) = 0', level."""
    return tuple(ned_from_zup([0.0, 5.0, 0.0]).tolist()) + (0.0,) * 9


def _zouhuo_circle() -> Scenario:
    """Seed 001 Sec. 5.1: circle [5 cos 0.2t, 5 sin 0.2t, 5] m (z-up), psi_r = 0, no disturbance;
    window [10, 60] s, after the convergence from the offset start (the paper's Fig. 3 shows it by ~10 s)."""
    return Scenario("zouhuo-circle", Circle(5.0, 0.2, 5.0, duration_s=60.0), _zouhuo_x0(), NoDisturbance(), 0.0, 60.0,
                    (10.0, 60.0))


def _zouhuo_compare() -> Scenario:
    """Seed 001 Sec. 5.2: [0.1 t^2, 0, 5] for t <= 10 s, then a 10 m circle at 0.2 rad/s (z-up);
    window [10, 60] s, the circle the paper's comparison (Figs. 7-9) is about."""
    return Scenario("zouhuo-compare", AccelerateThenCircle(), _zouhuo_x0(), NoDisturbance(), 0.0, 60.0, (10.0, 60.0))


def _trex_figure8() -> Scenario:
    """Seed 003 airframe (T-REX 250): seed 000's climbing figure eight scaled by the rotor-diameter
    ratio 0.3 (x 3 m, y 1.8 m, climb 2 m), psi(0) = pi/12, +-10 % parameters, and seed 000's
    disturbances from 20 s at equal accelerations (forces x m ratio 0.35/8.2, torques x J ratio);
    seed 000's window [30, 80] s."""
    x0 = (0.0,) * 8 + (math.pi / 12,) + (0.0,) * 3
    traj = ClimbingFigureEight(climb_m=2.0, x_amp_m=3.0, y_amp_m=1.8, name="trex-figure8")
    dist = ScaledDisturbance(Wang2019Disturbance(), force_scale=0.35 / 8.2, torque_scale=6.9e-4 / 0.18)
    return Scenario("trex-figure8", traj, x0, dist, 0.1, 80.0, (30.0, 80.0))


# name -> factory; papers add their own scenarios here
SCENARIOS: dict[str, Callable[[], Scenario]] = {
    "wang2019": _wang2019,
    "wang2019-nominal": _wang2019_nominal,
    "wang2019-early": _wang2019_early,
    "hover": _hover,
    "martini-gust-0.3": _martini_gust(0.3),
    "martini-gust-0.5": _martini_gust(0.5),
    "zouhuo-circle": _zouhuo_circle,
    "zouhuo-compare": _zouhuo_compare,
    "trex-figure8": _trex_figure8,
}


def make_scenario(name: str) -> Scenario:
    try:
        return SCENARIOS[name]()
    except KeyError:
        raise ValueError(f"unknown scenario '{name}'; available: {sorted(SCENARIOS)}") from None
