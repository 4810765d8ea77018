"""Named simulation scenarios: initial state, reference, disturbances, model uncertainty."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from heliflight.trajectory import ClimbingFigureEight, Hover, Trajectory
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


def _wang2019_early() -> Scenario:
    """wang2019 with the disturbances from 8 s instead of 20 s, 30 s: short real-time runs see them."""
    x0 = (0.0,) * 8 + (math.pi / 12,) + (0.0,) * 3
    return Scenario("wang2019-early", ClimbingFigureEight(), x0, Wang2019Disturbance(t_start_s=8.0), 0.1, 30.0)


def _hover() -> Scenario:
    """Hold 5 m above the origin under the paper's disturbances and +-10 % parameters, 60 s."""
    return Scenario("hover", Hover((0.0, 0.0, -5.0)), (0.0, 0.0, -5.0) + (0.0,) * 9, Wang2019Disturbance(), 0.1, 60.0)


# name -> factory; papers add their own scenarios here
SCENARIOS: dict[str, Callable[[], Scenario]] = {
    "wang2019": _wang2019,
    "wang2019-nominal": _wang2019_nominal,
    "wang2019-early": _wang2019_early,
    "hover": _hover,
}


def make_scenario(name: str) -> Scenario:
    try:
        return SCENARIOS[name]()
    except KeyError:
        raise ValueError(f"unknown scenario '{name}'; available: {sorted(SCENARIOS)}") from None
