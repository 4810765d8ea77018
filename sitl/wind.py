"""Steady wind plus gusts as a body force on the airframe (drag of the relative air velocity).

Gusts: first-order Gauss-Markov per NED axis (std ``gust_std_m_s``, correlation time
``gust_tau_s``), a simple stand-in for the Dryden model. Force F = 0.5 rho CdA |v_rel| v_rel with
v_rel = wind - vehicle velocity (NED), rotated to body FRD for the plant's Fd (seed 000 eq. 7).
Used by the MAVLink SITL (``sitl.engine``, every 2.5 ms step) and the offline simulation
(``heliflight.sim``, every control period) alike.

"Wind speed" V (``WindParams.from_speed``): the mean horizontal wind, blowing FROM ``from_deg``
(0 = from the north, so towards the south: mean NED velocity (-V, 0, 0)), with gusts of std
``GUST_FRACTION`` x V per axis and correlation time 2 s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from heliflight.frames import rotation_body_to_ned

RHO_KG_M3 = 1.225
MAX_WIND_M_S = 25.0  # allowed on the command line (a small helicopter's limit is well below)
GUST_FRACTION = 0.2  # gust std per axis / mean wind speed (light-to-moderate turbulence)


@dataclass(frozen=True)
class WindParams:
    mean_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_std_m_s: float = 0.0
    gust_tau_s: float = 2.0
    drag_area_m2: float = 0.15  # Cd*A of a 60-size helicopter fuselage (estimate)

    @classmethod
    def from_sitl(cls, s) -> "WindParams":
        d = cls()
        return cls(
            mean_ned_m_s=(float(s.get("wind_n_m_s", 0.0)), float(s.get("wind_e_m_s", 0.0)), 0.0),
            gust_std_m_s=float(s.get("gust_std_m_s", 0.0)),
            gust_tau_s=float(s.get("gust_tau_s", d.gust_tau_s)),
            drag_area_m2=float(s.get("drag_area_m2", d.drag_area_m2)),
        )

    @classmethod
    def from_speed(cls, speed_m_s: float, from_deg: float = 0.0, gust_fraction: float = GUST_FRACTION,
                   gust_tau_s: float = 2.0, drag_area_m2: float = 0.15) -> "WindParams":
        """Mean horizontal wind ``speed_m_s`` from the direction ``from_deg`` (0 = north, 90 = east)
        with gusts of std ``gust_fraction`` x speed."""
        a = math.radians(from_deg)
        return cls(mean_ned_m_s=(-speed_m_s * math.cos(a), -speed_m_s * math.sin(a), 0.0),
                   gust_std_m_s=gust_fraction * speed_m_s, gust_tau_s=gust_tau_s, drag_area_m2=drag_area_m2)

    @property
    def active(self) -> bool:
        return self.gust_std_m_s > 0 or any(self.mean_ned_m_s)


class Wind:
    def __init__(self, params: WindParams, dt_s: float, rng: np.random.Generator):
        self.p = params
        self.rng = rng
        self._a = math.exp(-dt_s / params.gust_tau_s)
        self._b = params.gust_std_m_s * math.sqrt(1.0 - self._a**2)
        self.gust_ned_m_s = [0.0, 0.0, 0.0]

    def step(self) -> None:
        if self.p.gust_std_m_s > 0:
            w = self.rng.normal(0.0, 1.0, 3)
            self.gust_ned_m_s = [self._a * g + self._b * wi for g, wi in zip(self.gust_ned_m_s, w)]

    def wind_ned_m_s(self) -> list[float]:
        return [m + g for m, g in zip(self.p.mean_ned_m_s, self.gust_ned_m_s)]

    def force_frd_n(self, rigid12) -> list[float]:
        v = rigid12[3:6]
        rel = [w - vi for w, vi in zip(self.wind_ned_m_s(), v)]
        k = 0.5 * RHO_KG_M3 * self.p.drag_area_m2 * math.sqrt(sum(r * r for r in rel))
        f_ned = np.array([k * r for r in rel])
        return (rotation_body_to_ned(*rigid12[6:9]).T @ f_ned).tolist()
