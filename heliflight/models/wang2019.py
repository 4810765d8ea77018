"""Seed 000 model parameters (Wang, Yu, Li, Liu 2019, eq. 7; numbers of Sec. 4).

The same dataclass holds the controller's nominal values and the SITL plant's (perturbed) truth.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np


@dataclass(frozen=True)
class Wang2019Params:
    g_m_s2: float
    mass_kg: float
    inertia_kg_m2: tuple[float, float, float]
    z_w_1_s: float
    z_col_m_rad_s2: float
    a_1_s: tuple[tuple[float, ...], ...]  # 3x3
    b_1_s2: tuple[tuple[float, ...], ...]  # 3x4

    @classmethod
    def from_profile(cls, profile) -> "Wang2019Params":
        """The profile's seed-000 model: its physics (model wang2019) or its ``linear_model``."""
        ph = profile.linear_model
        if ph is None:
            from heliflight.profile import ProfileError

            raise ProfileError(
                f"{profile.source_path}: a law built on the seed-000 model needs a 'linear_model' "
                f"section (hover-linearised wang2019 parameters) for model '{profile.model}'"
            )
        return cls(
            g_m_s2=ph.gravity_m_s2,
            mass_kg=ph.mass_kg,
            inertia_kg_m2=tuple(float(v) for v in ph.inertia_kg_m2),
            z_w_1_s=ph.z_w_1_s,
            z_col_m_rad_s2=ph.z_col_m_rad_s2,
            a_1_s=tuple(tuple(float(v) for v in row) for row in ph.a_matrix_1_s),
            b_1_s2=tuple(tuple(float(v) for v in row) for row in ph.b_matrix_1_s2),
        )

    def perturbed(self, rng: np.random.Generator, fraction: float = 0.1) -> "Wang2019Params":
        """Every model parameter but g scaled by an independent factor U(1-f, 1+f) (seed 000, Sec. 4)."""

        def f() -> float:
            return 1.0 + rng.uniform(-fraction, fraction)

        return replace(
            self,
            mass_kg=self.mass_kg * f(),
            inertia_kg_m2=tuple(v * f() for v in self.inertia_kg_m2),
            z_w_1_s=self.z_w_1_s * f(),
            z_col_m_rad_s2=self.z_col_m_rad_s2 * f(),
            a_1_s=tuple(tuple(v * f() for v in row) for row in self.a_1_s),
            b_1_s2=tuple(tuple(v * f() for v in row) for row in self.b_1_s2),
        )
