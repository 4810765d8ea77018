"""The rateloop wrapper's design values and the heave gains, computed from what was identified. PURE.

``heliflight identify`` writes these; each rule is stated here once and named in the provenance:

- ``rate_max_rad_s`` = the envelope's rate trip / 3 (roll, pitch), / 2 (yaw): the firmware adds its
  own angle recovery to the GUIDED body-rate command (measured up to 2.2x the command,
  docs/identify.md), so the command stays a factor 3 inside the failsafe's trip.
- ``ref_smooth_rad_s`` = 0.2 x the slower identified roll/pitch natural frequency: the reference
  smoother's poles a decade-ish (5x) below the loop the law drives, so a velocity step of the
  mission becomes a catch-up the loop can follow, not a rate spike.
- ``acc_bias_tau_s`` = 4 / ``ref_smooth_rad_s``: the smoother's own settling (four poles at a:
  mean delay 4/a), so the acceleration bias does not chase the smoothed manoeuvre.
- ``vel_bias_bw_rad_s`` = min(k_p1) / 12: the complementary filter's crossover more than a decade
  below the law's position gain, so it removes a steady bias without shaping the position loop.
- Heave of the BBS laws (seed 000 eq. 22, z and w chains): the inner gain at the phase margin
  ``HEAVE_PHASE_MARGIN_DEG`` around the identified heave delay T (a loop k/s e^(-sT) has margin
  90 deg - k T): k_w = (90 - PM) deg / T; k_z = k_w / 2 (chain separation); the BBS+DO heave
  disturbance observer (do_lambda[0]) = k_w / 2. T is floored at ``HEAVE_DELAY_FLOOR_S``.
"""
from __future__ import annotations

import math

HEAVE_PHASE_MARGIN_DEG = 60.0
HEAVE_DELAY_FLOOR_S = 0.03
RATE_MAX_DIVISOR = (3.0, 3.0, 2.0)
SMOOTH_SEPARATION = 0.2
VEL_BIAS_SEPARATION = 12.0


def rate_max_rad_s(envelope_max_rate_rad_s: float) -> list[float]:
    return [round(envelope_max_rate_rad_s / d, 3) for d in RATE_MAX_DIVISOR]


def ref_smooth_rad_s(wn_rad_s) -> float:
    return round(SMOOTH_SEPARATION * min(float(wn_rad_s[0]), float(wn_rad_s[1])), 2)


def acc_bias_tau_s(ref_smooth: float) -> float:
    return round(4.0 / ref_smooth, 3)


def vel_bias_bw_rad_s(k_p1) -> float:
    return round(min(float(v) for v in k_p1) / VEL_BIAS_SEPARATION, 3)


def heave_gains(delay_s: float) -> tuple[float, float]:
    """(k_z, k_w) 1/s for an identified heave delay."""
    t = max(float(delay_s), HEAVE_DELAY_FLOOR_S)
    k_w = math.radians(90.0 - HEAVE_PHASE_MARGIN_DEG) / t
    return round(k_w / 2.0, 2), round(k_w, 2)
