"""Named simulation scenarios: initial state, reference, disturbances, model uncertainty."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from heliflight.trajectory import ClimbingFigureEight, Hover, Trajectory
from sitl.disturbance_scaling import ScaledDisturbance
from sitl.disturbances import NoDisturbance, Wang2019Disturbance


@dataclass(frozen=True)
class Scenario:
    """Initial state, reference, disturbances and model uncertainty of one simulated case."""

    name: str
    trajectory: Trajectory
    x0: tuple[float, ...]
    disturbance: object
    perturb_fraction: float
    duration_s: float


def _wang2019() -> Scenario:
    """Seed 000 Sec. 4: climbing figure eight, +-10 % parameters, six disturbances from 20 s,
    P(0) = 0, psi(0) = pi/12, 80 s."""
    x0 = (0.0,) * 8 + (math.pi / 12,) + (0.0,) * 3
    return Scenario("wang2019", ClimbingFigureEight(), x0, Wang2019Disturbance(), 0.1, 80.0)


def _wang2019_nominal() -> Scenario:
    """Seed 000 Sec. 4 without parameter uncertainty and disturbances."""
    x0 = (0.0,) * 8 + (math.pi / 12,) + (0.0,) * 3
    return Scenario("wang2019-nominal", ClimbingFigureEight(), x0, NoDisturbance(), 0.0, 80.0)


def _hover() -> Scenario:
    """Hold 5 m above the origin under the paper's disturbances and +-10 % parameters, 60 s."""
    return Scenario("hover", Hover((0.0, 0.0, -5.0)), (0.0, 0.0, -5.0) + (0.0,) * 9, Wang2019Disturbance(), 0.1, 60.0)


def _trex_figure8() -> Scenario:
    """Seed 003 airframe (T-REX 250): seed 000's climbing figure eight scaled by the rotor-diameter
    ratio 0.3 (x 3 m, y 1.8 m, climb 2 m), psi(0) = pi/12, +-10 % parameters, and seed 000's
    disturbances from 20 s at equal accelerations (forces x m ratio 0.35/8.2, torques x J ratio)."""
    x0 = (0.0,) * 8 + (math.pi / 12,) + (0.0,) * 3
    traj = ClimbingFigureEight(climb_m=2.0, x_amp_m=3.0, y_amp_m=1.8, name="trex-figure8")
    dist = ScaledDisturbance(Wang2019Disturbance(), force_scale=0.35 / 8.2, torque_scale=6.9e-4 / 0.18)
    return Scenario("trex-figure8", traj, x0, dist, 0.1, 80.0)


# name -> factory; papers add their own scenarios here
SCENARIOS: dict[str, Callable[[], Scenario]] = {
    "wang2019": _wang2019,
    "wang2019-nominal": _wang2019_nominal,
    "hover": _hover,
    "trex-figure8": _trex_figure8,
}


def make_scenario(name: str) -> Scenario:
    try:
        return SCENARIOS[name]()
    except KeyError:
        raise ValueError(f"unknown scenario '{name}'; available: {sorted(SCENARIOS)}") from None
