"""Identification of a set of logs: find the manoeuvres, fit each model, validate on the rest.

Rate loops: each manoeuvre of an axis is fitted, and the fit kept is the one that best predicts
the axis' other manoeuvres (any log), which it did not see (validation VAF; with one manoeuvre,
that one); of fits that predict equally well, the one whose delay is nearest the prior's (the base
profile's loop, predicted or identified before): the same response is fitted by a faster loop
behind a longer delay, and the Smith predictor would then look too far ahead. Servo -> rate: one
fit of every manoeuvre at once, cross-validated. Heave: the log with the largest collective
excursion. Pure: LogData in, ``Identification`` out (no files written here).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from heliflight.identify.data import AXES, Channel, IdentData, Manoeuvre, find_manoeuvres
from heliflight.identify.fit import (SERVO_OF_AXIS, HeaveFit, RateLoopFit, ServoAngularFit, fit_heave, fit_rate_loop,
                                     fit_servo_segments, predict_rate_loop, servo_segment, simulate_heave, vaf_pct)

RATE_THRESHOLD_RAD_S = 0.05  # a rate command this far from its hold is a manoeuvre
COLLECTIVE_THRESHOLD = 0.02  # collective 0..1 excursion that is a heave manoeuvre
SERVO_THRESHOLD_RAD = 0.005  # a servo this far (blade pitch) from its hold is a manoeuvre (no rate command)
SERVO_HELD_OUT = 3  # servo level: so many of the largest manoeuvres are each left out once to validate
EQUAL_VAF_PCT = 2.0  # validation VAFs this close predict equally well
RELATIVE_THRESHOLD = 0.5  # ... and at least this fraction of the log's largest excursion on that input


@dataclass
class Trace:
    """Measured vs predicted over one window, for plots and the report."""

    label: str
    t_s: np.ndarray
    command: tuple[np.ndarray, np.ndarray]  # (t, u)
    measured: np.ndarray
    predicted: np.ndarray
    vaf_pct: float
    role: str  # fit | validation


@dataclass
class AxisResult:
    axis: str
    fit: RateLoopFit | None = None
    source: str = ""
    validations: list[Trace] = field(default_factory=list)
    traces: list[Trace] = field(default_factory=list)
    problem: str | None = None

    @property
    def validation_vaf_pct(self) -> float | None:
        v = [t.vaf_pct for t in self.validations]
        return min(v) if v else None


@dataclass
class HeaveResult:
    fit: HeaveFit | None = None
    source: str = ""
    traces: list[Trace] = field(default_factory=list)
    problem: str | None = None


@dataclass
class AngularResult:
    """Servo level: one output-error fit per axis (servo -> rate), their seed-000 A, B and delay."""

    axes: dict[str, AxisResult] = field(default_factory=dict)
    problem: str | None = None

    @property
    def fit(self) -> ServoAngularFit | None:
        fits = tuple(self.axes[a].fit if a in self.axes else None for a in AXES)
        return ServoAngularFit(fits) if any(f is not None for f in fits) else None


@dataclass
class Identification:
    output: str
    axes: dict[str, AxisResult] = field(default_factory=dict)
    heave: HeaveResult | None = None
    angular: AngularResult | None = None
    logs: list[str] = field(default_factory=list)


def _windows(data: list[IdentData], pick, threshold: float, axis: str) -> list[tuple[IdentData, Manoeuvre, float]]:
    """(log, window, command excursion) of every manoeuvre on ``axis``: an identify mission's known
    schedule (cut at the end of the record), else found in the command."""
    out = []
    for d in data:
        ch = pick(d)
        if ch is None:
            continue
        if d.schedule is not None:
            found = [Manoeuvre(m.start_s, min(m.end_s, float(ch.t_s[-1]))) for m in d.schedule.get(axis, [])
                     if m.start_s + 1.0 < ch.t_s[-1]]
        else:
            found = find_manoeuvres(ch, threshold=threshold, relative=RELATIVE_THRESHOLD)
        for m in found:
            inside = (ch.t_s >= m.start_s) & (ch.t_s <= m.end_s)
            out.append((d, m, float(np.ptp(ch.values[inside])) if inside.any() else 0.0))
    return out


def _rate_trace(fit: RateLoopFit, cmd: Channel, meas: Channel, m: Manoeuvre, label: str, role: str) -> Trace:
    inside = (meas.t_s >= m.start_s) & (meas.t_s <= m.end_s) & np.isfinite(meas.values)
    t, y = meas.t_s[inside], meas.values[inside]
    cm = (cmd.t_s >= m.start_s - 1.0) & (cmd.t_s <= m.end_s)
    y_hat = predict_rate_loop(fit, cmd.t_s[cm], cmd.values[cm], t)
    if role != "fit":  # a validation window's own trim offset (a constant: VAF does not see it)
        y_hat = y_hat + float(np.mean(y) - np.mean(y_hat))
    return Trace(label, t, (cmd.t_s[cm], cmd.values[cm]), y, y_hat, vaf_pct(y, y_hat), role)


def identify_logs(data: list[IdentData], output: str = "rates", axes: tuple[str, ...] = (*AXES, "heave"),
                  order: int = 2, prior_delay_s=None, min_delay_s: float = 0.0) -> Identification:
    """Fit every requested axis from the logs' manoeuvres (rates: rate loop; heave; actuators: A, B)."""
    res = Identification(output, logs=[d.label for d in data])
    for i, axis in enumerate(AXES):
        if axis not in axes:
            continue
        if output != "rates":
            continue
        ar = AxisResult(axis)
        res.axes[axis] = ar
        wins = _windows(data, lambda d: d.rate_cmd_rad_s.col(i) if d.rate_cmd_rad_s is not None
                        and d.rate_meas_rad_s is not None else None, RATE_THRESHOLD_RAD_S, axis)
        if not wins:
            ar.problem = f"no {axis}-rate manoeuvre (command excursion > {RATE_THRESHOLD_RAD_S} rad/s) in the logs"
            continue
        channels = lambda dv, i=i: (dv.rate_cmd_rad_s.col(i), dv.rate_meas_rad_s.col(i))  # noqa: E731
        prior = None if prior_delay_s is None else float(prior_delay_s[i])

        def fit_one(cmd: Channel, meas: Channel, m: Manoeuvre, axis=axis) -> RateLoopFit:
            return fit_rate_loop(cmd.t_s, cmd.values, meas.t_s, meas.values, axis=axis, order=order,
                                 window_s=(m.start_s, m.end_s), min_delay_s=min_delay_s)

        best, problem = _best_fit(ar, wins, channels, fit_one, prior)
        if best is None:
            ar.problem = problem
            continue
        ar.source = wins[best][0].label
        _add_traces(ar, wins, best, channels)
    if "heave" in axes:
        res.heave = _heave(data)
    if output == "actuators":
        res.angular = _angular(data, tuple(a for a in AXES if a in axes), order)
    return res


def _best_fit(ar: AxisResult, wins, channels, fit_one,
              prior_delay_s: float | None = None) -> tuple[int | None, str | None]:
    """Fit each manoeuvre (``fit_one(input, measured, window)``); keep the fit that best predicts the
    manoeuvres it did not see (the largest of their smallest validation VAF; with one manoeuvre, that
    one), and of fits within ``EQUAL_VAF_PCT`` of it the one with the delay nearest ``prior_delay_s``.
    Fits whose dynamics sit on a bound of the search (not a minimum: the bound set them) compete only
    when no other is left. Sets ``ar.fit``."""
    order_k = sorted(range(len(wins)), key=lambda k: -wins[k][2])  # largest excursion first
    fits: dict[int, RateLoopFit] = {}
    problem = None
    for k in order_k:
        d, m, _ = wins[k]
        cmd, meas = channels(d)
        try:
            fits[k] = fit_one(cmd, meas, m)
        except ValueError as exc:
            problem = str(exc)
    if not fits:
        return None, problem
    if any(_fit_trusted(f) for f in fits.values()):
        fits = {k: f for k, f in fits.items() if _fit_trusted(f)}

    def score(k: int) -> float:
        vafs = []
        for j in range(len(wins)):
            if j == k:
                continue
            dv, mv, _ = wins[j]
            u, y = channels(dv)
            vafs.append(_rate_trace(fits[k], u, y, mv, "", "validation").vaf_pct)
        return min(vafs) if vafs else fits[k].vaf_pct

    scores = {k: score(k) for k in order_k if k in fits}
    top = max(scores.values())
    best = max(scores, key=lambda k: scores[k])
    if prior_delay_s is not None:
        # fits that predict the unseen manoeuvres about equally well trade dead time for dynamics
        # (a fast loop behind a long delay, or a slower one behind a short one): keep the one whose
        # delay is nearest the prior's (the loop flown: predicted or identified before)
        near = [k for k in order_k if k in scores and scores[k] >= top - EQUAL_VAF_PCT]
        best = min(near, key=lambda k: abs(fits[k].delay_s - prior_delay_s))  # ties: the largest excursion
    ar.fit = fits[best]
    return best, None


def _fit_trusted(f: RateLoopFit) -> bool:
    """A fit whose damping, frequency or time constant the optimum holds on the search's bound is not
    a minimum: the bound set them, not the data."""
    return not {"wn_rad_s", "zeta", "tau_s"} & set(f.at_bound)


def _heave(data: list[IdentData]) -> HeaveResult:
    hr = HeaveResult()
    wins = [w for w in _windows(data, lambda d: d.collective01 if d.vel_d_m_s is not None else None,
                                COLLECTIVE_THRESHOLD, "heave")]
    if not wins:
        hr.problem = f"no collective manoeuvre (excursion > {COLLECTIVE_THRESHOLD}) with vertical velocity"
        return hr
    # fit on every collective manoeuvre of the log with the largest one, joined (one window)
    best = max(range(len(wins)), key=lambda k: wins[k][2])
    d = wins[best][0]
    mine = [m for dd, m, _ in wins if dd is d]
    window = (min(m.start_s for m in mine), max(m.end_s for m in mine))
    col, vz = d.collective01, d.vel_d_m_s
    try:
        hr.fit = fit_heave(col.t_s, col.values, vz.t_s, vz.values, window_s=window)
    except ValueError as exc:
        hr.problem = str(exc)
        return hr
    hr.source = d.label
    inside = (vz.t_s >= window[0]) & (vz.t_s <= window[1]) & np.isfinite(vz.values)
    t, y = vz.t_s[inside], vz.values[inside]
    f = hr.fit
    y_hat = simulate_heave(col.t_s, col.values, t, z_w_1_s=f.z_w_1_s, z_c_m_s2=f.z_c_m_s2,
                           hover_collective=f.hover_collective, delay_s=f.delay_s, w0_m_s=float(y[0]))
    hr.traces.append(Trace(f"{d.label} {window[0]:.1f}-{window[1]:.1f} s", t, (col.t_s, col.values), y, y_hat,
                           vaf_pct(y, y_hat), "fit"))
    return hr


def _add_traces(res, wins, best: int, channels, suffix: str = "") -> None:
    """The fit's predicted-vs-measured trace on its own manoeuvre, then one per other manoeuvre
    (validation). ``channels(log)`` gives the (input, measured rate) channels of a log."""
    for k in [best] + [k for k in range(len(wins)) if k != best]:
        dv, mv, _ = wins[k]
        u, y = channels(dv)
        kind = "fit" if k == best else "validation"
        tr = _rate_trace(res.fit, u, y, mv, f"{dv.label} {mv.start_s:.1f}-{mv.end_s:.1f} s{suffix}", kind)
        if kind == "validation":
            res.validations.append(tr)
        res.traces.append(tr)


def _angular(data: list[IdentData], axes: tuple[str, ...], order: int) -> AngularResult:
    """Per axis: servo U[SERVO_OF_AXIS] -> body rate, fitted on every manoeuvre at once (shared gain,
    dynamics and delay, a bias each: one manoeuvre of closed-loop data trades the delay for dynamics,
    docs/identify.md), validated by leaving each of the ``SERVO_HELD_OUT`` largest out in turn.
    Manoeuvres: an identify mission's schedule, else where the rate command (a rates flight's
    excitation: the firmware's own servos then move) or, without one, the servo leaves its hold."""
    ar = AngularResult()
    logs = [d for d in data if d.servo_u_rad is not None and d.servo_rates_rad_s is not None]
    if not logs:
        ar.problem = "no servo outputs in the logs (a heliflight actuators record, or DataFlash RCOU with --base's channels)"
        return ar
    for i, axis in enumerate(AXES):
        if axis not in axes:
            continue
        j = SERVO_OF_AXIS[i]
        res = AxisResult(axis)
        ar.axes[axis] = res

        def pick(d: IdentData, i=i, j=j) -> Channel:
            return d.rate_cmd_rad_s.col(i) if d.rate_cmd_rad_s is not None else d.servo_u_rad.col(j)

        wins = []
        for d in logs:
            thr = RATE_THRESHOLD_RAD_S if d.rate_cmd_rad_s is not None else SERVO_THRESHOLD_RAD
            wins += _windows([d], pick, thr, axis)
        # the window's own servo excursion ranks it (a rate command's size says little of the servo's)
        ranked = []
        for d, m, _ in wins:
            u = d.servo_u_rad.col(j)
            inside = (u.t_s >= m.start_s) & (u.t_s <= m.end_s)
            if inside.sum() >= 5:
                ranked.append((d, m, float(np.ptp(u.values[inside]))))
        if not ranked:
            res.problem = f"no {axis} manoeuvre with servo outputs in the logs"
            continue
        channels = lambda dv, i=i, j=j: (dv.servo_u_rad.col(j), dv.servo_rates_rad_s.col(i))  # noqa: E731
        segs = []
        for d, m, _ in ranked:
            u, meas = channels(d)
            try:
                segs.append(servo_segment(u.t_s, u.values, meas.t_s, meas.values, (m.start_s, m.end_s), axis))
            except ValueError as exc:
                res.problem = str(exc)
                segs.append(None)
        use = [k for k, sg in enumerate(segs) if sg is not None]
        if not use:
            continue
        res.fit = fit_servo_segments([segs[k] for k in use], axis=axis, order=order)
        res.problem = None
        res.source = ", ".join(dict.fromkeys(ranked[k][0].label for k in use))
        for k in use:
            dv, mv, _ = ranked[k]
            res.traces.append(_rate_trace(res.fit, *channels(dv), mv, f"{dv.label} {mv.start_s:.1f}-{mv.end_s:.1f} s"
                                          " (servo)", "fit"))
        # validation: each of the largest manoeuvres predicted by the joint fit of the others
        for k in sorted(use, key=lambda k: -ranked[k][2])[:SERVO_HELD_OUT] if len(use) > 1 else []:
            held = fit_servo_segments([segs[o] for o in use if o != k], axis=axis, order=order)
            dv, mv, _ = ranked[k]
            tr = _rate_trace(held, *channels(dv), mv, f"{dv.label} {mv.start_s:.1f}-{mv.end_s:.1f} s (servo, held out)",
                             "validation")
            res.validations.append(tr)
            res.traces.append(tr)
    if ar.fit is None:
        ar.problem = "; ".join(filter(None, (r.problem for r in ar.axes.values()))) or "no axis requested"
    return ar
