"""Seed 000 plant (Wang, Yu, Li, Liu 2019, eq. 7), NED inertial / FRD body frame.

    P' = V
    V' = g e3 + R(Theta) e3 (-g + Zw w + Zcol dcol) + R Fd / m
    Theta' = H(Theta) Omega
    Omega' = -J^-1 (Omega x J Omega) + A Omega + B U + J^-1 tau_d

State x = [x, y, z, u, v, w, phi, theta, psi, p, q, r] (NED position m, NED velocity m/s,
ZYX Euler rad, body rates rad/s); input U = [dcol, dlon, dlat, dped] (rad, deviations from hover
trim). As in the paper, Zw multiplies the inertial vertical velocity w.
"""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from heliflight.models.wang2019 import Wang2019Params

from sitl.disturbance_scaling import ScaledDisturbance
from sitl.disturbances import DisturbanceCache, NoDisturbance, Wang2019Disturbance
from sitl.plants import wang2019_kernel as kernel

N_STATES = 12
STATE_NAMES = ("x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r")


DisturbanceFn = Callable[[float], Sequence[float]]
_NO_D = np.zeros(6)
_NO_TABLE = np.zeros((0, 3, 6))
_NO_F = np.zeros(3)


def _kernel_disturbance(fn) -> tuple[int, np.ndarray]:
    """How the compiled kernel evaluates ``fn``: (mode, parameters) (sitl.plants.wang2019_kernel)."""
    scaled = isinstance(fn, ScaledDisturbance) and isinstance(fn.base, Wang2019Disturbance)
    base = fn.base if scaled else fn
    if fn is None or isinstance(fn, NoDisturbance):
        return kernel.DIST_NONE, np.zeros(8)
    if isinstance(base, Wang2019Disturbance):
        fs, ts = (fn.force_scale, fn.torque_scale) if scaled else (1.0, 1.0)
        return kernel.DIST_WANG2019, np.array([base.t_start_s, base.t1_s, base.t2_s, base.t3_s, base.scale,
                                               fs, ts, 1.0 if scaled else 0.0])
    return kernel.DIST_TABLE, np.zeros(8)


class Wang2019Plant:
    """x' = f(t, x, u) for eq. (7) with a disturbance function d(t) -> (Fd[3] N, tau_d[3] N m).

    ``external_force_frd_n``: a body-FRD force [N] added to Fd until changed (plant protocol)."""

    n_states = N_STATES
    state_names = STATE_NAMES

    def __init__(self, params: Wang2019Params, disturbance: DisturbanceFn | None = None,
                 nominal: Wang2019Params | None = None):
        self.params = params
        self.nominal = nominal or params
        self.disturbance = disturbance
        self._dist = DisturbanceCache(disturbance)
        self._prm = kernel.pack_params(params)
        self._prm_nominal = kernel.pack_params(self.nominal)
        self._mode, self._dp = _kernel_disturbance(disturbance)
        self.external_force_frd_n = (0.0, 0.0, 0.0)
        # load the compiled kernels now (level hover), not in the first simulation step
        x0, u0 = np.zeros(12), np.zeros(4)
        kernel.deriv(x0, u0, self._prm, False, _NO_D, np.empty(12))
        kernel.advance(0.0, x0, u0, 1, 1e-3, self._prm, kernel.DIST_NONE, self._dp, _NO_TABLE, False, _NO_F)
        kernel.lumped_disturbances(0.0, x0, u0, self._prm, self._prm_nominal, kernel.DIST_NONE, self._dp, _NO_D,
                                   False, _NO_F)

    def _force(self) -> tuple[bool, np.ndarray]:
        f = self.external_force_frd_n
        return (True, np.asarray(f, dtype=float)) if any(f) else (False, _NO_F)

    def __call__(self, t: float, x: Sequence[float], u: Sequence[float]) -> list:
        d = self._dist(t)
        f = self.external_force_frd_n
        if any(f):
            d = (f[0], f[1], f[2], 0.0, 0.0, 0.0) if d is None else (d[0] + f[0], d[1] + f[1], d[2] + f[2], *d[3:6])
        out = np.empty(12)
        kernel.deriv(np.asarray(x, dtype=float), np.asarray(u, dtype=float), self._prm, d is not None,
                     np.asarray(d if d is not None else _NO_D, dtype=float), out)
        return out.tolist()

    def advance(self, t: float, x: Sequence[float], u: Sequence[float], n: int, h: float) -> list:
        """``n`` RK4 steps of length ``h`` with ``u`` held, in one compiled call (sitl.integrate)."""
        table = _NO_TABLE
        if self._mode == kernel.DIST_TABLE:
            fn = self.disturbance
            table = np.array([[fn(ti), fn(ti + 0.5 * h), fn(ti + h)] for ti in (t + i * h for i in range(n))], dtype=float)
        xs = kernel.advance(t, np.asarray(x, dtype=float), np.asarray(u, dtype=float), n, h, self._prm,
                            self._mode, self._dp, table, *self._force())
        return xs.tolist()

    @staticmethod
    def rigid_state(x: Sequence[float]) -> list:
        return list(x[:12])

    @staticmethod
    def initial_state(rigid12: Sequence[float]) -> list:
        return [float(v) for v in rigid12]

    def true_disturbances(self, t: float, x: Sequence[float], u: Sequence[float]) -> np.ndarray:
        """Lumped disturbances d1..d6 (seed 000 names) as seen by a controller holding ``nominal``.

        d = (true derivative) - (nominal model term h), i.e. external disturbance plus the effect of
        parameter error, on the channels w', r', u', v', p', q' (what the observers estimate).
        """
        d_now = np.asarray(self.disturbance(t), dtype=float) if self._mode == kernel.DIST_TABLE else _NO_D
        return kernel.lumped_disturbances(t, np.asarray(x, dtype=float), np.asarray(u, dtype=float), self._prm,
                                          self._prm_nominal, self._mode, self._dp, d_now, *self._force())


def make_plant(profile, rng: np.random.Generator, perturb_fraction: float, disturbance) -> Wang2019Plant:
    """Truth plant of a wang2019 profile: parameters perturbed by U(+-perturb_fraction) each."""
    nominal = Wang2019Params.from_profile(profile)
    truth = nominal.perturbed(rng, perturb_fraction) if perturb_fraction > 0 else nominal
    return Wang2019Plant(truth, disturbance, nominal=nominal)
