"""Is a fitted rate loop fit to fly on? The checks ``heliflight identify`` runs before it writes one. PURE.

A rate loop is written only when
- it was validated: at least one manoeuvre of that axis it was not fitted on, predicted with a VAF
  of at least ``MIN_VALIDATION_VAF_PCT``;
- its delay is not below what the hardware has anyway: the servo's transport delay plus one
  autopilot loop of telemetry (``min_delay_s``);
- its damping is below 1 when the measured response rings: a measured overshoot of the
  manoeuvre's steady level (``rings``) with a fitted zeta >= 1 is a fit that traded delay for damping.
Each refusal names the axis and the manoeuvre to fly again (``--mission identify:AXIS``).
``identify --allow-unvalidated`` writes a loop fitted on a log's only manoeuvre (the provenance
then has no validation VAF); it never passes a failed validation or an unphysical value.
"""
from __future__ import annotations

import numpy as np

MIN_VALIDATION_VAF_PCT = 60.0
AUTOPILOT_LOOP_S = 0.0025  # ArduCopter's 400 Hz loop: one period of telemetry at least
RING_OVERSHOOT = 0.15  # measured peak above the command's largest level by this fraction


def min_delay_s(servo_delay_s: float) -> float:
    return servo_delay_s + AUTOPILOT_LOOP_S


def rings(trace) -> bool:
    """The measured response overshoots the largest commanded level by RING_OVERSHOOT (x gain 1)."""
    _, u = trace.command
    if len(u) == 0 or not np.any(np.isfinite(trace.measured)):
        return False
    level = float(np.max(np.abs(u)))
    return level > 0 and float(np.nanmax(np.abs(trace.measured))) > (1.0 + RING_OVERSHOOT) * level


def problems(ident, servo_delay_s: float, allow_unvalidated: bool = False) -> list[str]:
    """One text per rate-loop fit that must not be written (``allow_unvalidated``: a fit with no
    other manoeuvre to validate it on passes; a failed validation never does)."""
    out = []
    for axis, r in ident.axes.items():
        f = r.fit
        if f is None:
            continue
        again = f"fly `--mission identify:{axis}` again (a doublet and a 3-2-1-1) and identify from both logs"
        v = r.validation_vaf_pct
        if v is None and not allow_unvalidated:
            out.append(f"{axis}: fitted on its only manoeuvre ({r.source}), none left to validate it on; {again}")
        elif v is not None and v < MIN_VALIDATION_VAF_PCT:
            out.append(f"{axis}: the fit predicts its validation manoeuvre with VAF {v:.0f} % < "
                       f"{MIN_VALIDATION_VAF_PCT:g} %; {again}")
        if f.delay_s < min_delay_s(servo_delay_s) - 1e-9:
            out.append(f"{axis}: delay {1000 * f.delay_s:.0f} ms is below the servo and telemetry delays "
                       f"({1000 * min_delay_s(servo_delay_s):.1f} ms): not physical; {again}")
        if f.order == 2 and f.zeta >= 1.0 and any(rings(t) for t in r.traces):
            out.append(f"{axis}: damping {f.zeta:.2f} >= 1 while the measured response rings; {again}")
    return out
