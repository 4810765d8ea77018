"""Identification excitation: doublets and 3-2-1-1 inputs superposed on a hover hold.

As ArduPilot's SystemID mode (ArduCopter/mode_systemid.cpp) injects a chirp on top of its own
attitude controller, the law keeps holding the hover position and the excitation is added to
what it sends: body-rate inputs (rad/s) on roll, pitch, yaw and a collective input (rad) for
heave. Per axis: a doublet (+A, -A, ``DOUBLET_S`` each), a settle, a 3-2-1-1 (+A, -A, +A, -A for
3, 2, 1, 1 units of ``UNIT_S``; Tischler & Remple ch. 5), a settle. Amplitudes are small so the
law's hold and the envelope stay in charge. Pure: ``value(t_s)`` from mission time.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

AXES = ("roll", "pitch", "yaw", "heave")
AMPLITUDE = {"roll": 0.4, "pitch": 0.4, "yaw": 0.5, "heave": 0.03}  # rad/s (rates), rad (collective)
LEAD_S = 4.0  # hover before the first manoeuvre
DOUBLET_S = 0.5
UNIT_S = 0.2
SETTLE_S = 3.0
HEAVE_DOUBLET_S = 1.0


@dataclass(frozen=True)
class Pulse:
    axis: str
    t0_s: float
    t1_s: float
    value: float


@dataclass(frozen=True)
class Excitation:
    """A schedule of constant pulses; ``value(t)`` = (rates add-on [3] rad/s, dcol add-on rad)."""

    pulses: tuple[Pulse, ...]
    duration_s: float
    axes: tuple[str, ...]

    def value(self, t_s: float) -> tuple[np.ndarray, float]:
        rates = np.zeros(3)
        dcol = 0.0
        for p in self.pulses:
            if p.t0_s <= t_s < p.t1_s:
                if p.axis == "heave":
                    dcol += p.value
                else:
                    rates[AXES.index(p.axis)] += p.value
        return rates, dcol

    def manoeuvres(self) -> list[tuple[str, str, float, float]]:
        """(axis, kind, start_s, end_s) of every manoeuvre."""
        out = []
        for p in self.pulses:
            kind = "doublet" if (p.t1_s - p.t0_s) in (DOUBLET_S, HEAVE_DOUBLET_S) else "3-2-1-1"
            if out and out[-1][0] == p.axis and out[-1][1] == kind and abs(out[-1][3] - p.t0_s) < 1e-9:
                out[-1] = (p.axis, kind, out[-1][2], p.t1_s)
            else:
                out.append((p.axis, kind, p.t0_s, p.t1_s))
        return out


def parse_axes(spec: str) -> tuple[str, ...]:
    """'identify' -> all axes; 'identify:roll,pitch' -> those (ValueError naming the bad one)."""
    _, _, rest = spec.partition(":")
    axes = tuple(a.strip() for a in rest.split(",") if a.strip()) if rest else AXES
    for a in axes:
        if a not in AXES:
            raise ValueError(f"mission '{spec}': unknown axis '{a}'; allowed: {','.join(AXES)}")
    return axes


def make_excitation(axes: tuple[str, ...], amplitude: dict | None = None) -> Excitation:
    amp = {**AMPLITUDE, **(amplitude or {})}
    pulses: list[Pulse] = []
    t = LEAD_S
    for axis in axes:
        a = amp[axis]
        d = HEAVE_DOUBLET_S if axis == "heave" else DOUBLET_S
        pulses += [Pulse(axis, t, t + d, a), Pulse(axis, t + d, t + 2 * d, -a)]
        t += 2 * d + SETTLE_S
        unit = 2 * UNIT_S if axis == "heave" else UNIT_S
        for n, sign in ((3, 1), (2, -1), (1, 1), (1, -1)):
            pulses.append(Pulse(axis, t, t + n * unit, sign * a))
            t += n * unit
        t += SETTLE_S
    return Excitation(tuple(pulses), t, tuple(axes))


class ExcitedLaw:
    """A law with the excitation added to its rate setpoints and collective (mission time = ref.t_s)."""

    def __init__(self, inner, excitation: Excitation):
        self.inner = inner
        self.excitation = excitation

    def update(self, est, ref, dt_s: float):
        cmd = self.inner.update(est, ref, dt_s)
        rates, dcol = self.excitation.value(float(ref.t_s))
        u = np.array(cmd.u_rad, dtype=float)
        u[0] += dcol
        return replace(cmd, rates_sp_frd_rad_s=np.asarray(cmd.rates_sp_frd_rad_s, float) + rates, u_rad=u)

    def reset(self) -> None:
        self.inner.reset()

    def __getattr__(self, k):
        if k == "inner":
            raise AttributeError(k)
        return getattr(self.inner, k)
