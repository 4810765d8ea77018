"""Plain data passed between the layers. SI units; the frame is in every name.

NED inertial frame, FRD body frame, ZYX Euler angles (see ``heliflight.frames``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

INPUT_NAMES = ("col", "lon", "lat", "ped")
DISTURBANCE_NAMES = ("d1", "d2", "d3", "d4", "d5", "d6")
"""Seed 000 names: d1 = dw, d2 = dr, d3 = du, d4 = dv, d5 = dp, d6 = dq (Sec. 3, after eq. 10)."""


@dataclass(frozen=True, slots=True)
class StateEstimate:
    """Vehicle state as the controller sees it."""

    t_s: float
    pos_ned_m: np.ndarray  # (3,)
    vel_ned_m_s: np.ndarray  # (3,)
    euler_rad: np.ndarray  # (3,) roll, pitch, yaw; ZYX, body FRD -> NED
    rates_frd_rad_s: np.ndarray  # (3,) p, q, r


@dataclass(frozen=True, slots=True)
class Reference:
    """Desired position and yaw with analytic time derivatives 0..4.

    ``pos_ned_m[k]`` is the k-th derivative of the NED position (shape (5, 3)),
    ``yaw_rad[k]`` the k-th derivative of the yaw angle (shape (5,)).
    """

    t_s: float
    pos_ned_m: np.ndarray
    yaw_rad: np.ndarray


@dataclass(frozen=True, slots=True)
class ControlCommand:
    """Output of a control law.

    ``u_rad`` = [dcol, dlon, dlat, dped], deviations from hover trim, after the law's own
    saturation (this is what the observers are told was applied unless a lower layer reports
    otherwise). ``rates_sp_frd_rad_s`` are the law's virtual rate controls (p*, q* from the
    horizontal block step, r* from the yaw loop) and ``thrust_per_mass_m_s2`` is the specific
    main-rotor thrust Tm along body z (negative = upward, hover = -g), for rate+thrust output.
    """

    u_rad: np.ndarray
    u_unsat_rad: np.ndarray
    rates_sp_frd_rad_s: np.ndarray
    thrust_per_mass_m_s2: float
    saturated: tuple[bool, bool, bool, bool] = (False, False, False, False)


@dataclass(frozen=True, slots=True)
class ObserverStatus:
    """Disturbance estimates of a composite law, in the law's channel units.

    ``d_hat`` holds the estimates named in ``names``; ``d_hat_dot`` their first time
    derivatives where the observer estimates them (zeros otherwise).
    """

    names: tuple[str, ...]
    d_hat: np.ndarray
    d_hat_dot: np.ndarray = field(default_factory=lambda: np.zeros(0))
