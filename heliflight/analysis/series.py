"""The one internal time-series representation every reader produces.

Readers stream rows or column batches into a ``SeriesBuilder`` (compact ``array('d')`` columns,
so a long log is held once, as numbers, never as decoded message objects), then map the
format's own messages onto ``Signals``: canonical, SI, NED/FRD arrays that metrics and plots
use without knowing the format. Times ``t_s`` are seconds from the start of the log (records:
the recorded ``t_s``).
"""
from __future__ import annotations

import sys
import time
from array import array
from dataclasses import dataclass, field
from typing import Iterable, Mapping

import numpy as np


@dataclass
class Series:
    """All samples of one message type / topic: time and named numeric columns."""

    name: str
    t_s: np.ndarray
    cols: dict[str, np.ndarray]

    def __getitem__(self, col: str) -> np.ndarray:
        return self.cols[col]

    def __len__(self) -> int:
        return len(self.t_s)

    def select(self, mask: np.ndarray) -> "Series":
        return Series(self.name, self.t_s[mask], {k: v[mask] for k, v in self.cols.items()})


class SeriesBuilder:
    """Accumulates streamed samples per message name into float64 columns."""

    def __init__(self) -> None:
        self._t: dict[str, array] = {}
        self._cols: dict[str, dict[str, array]] = {}
        self._batches: dict[str, list[tuple[np.ndarray, dict[str, np.ndarray]]]] = {}

    def add_row(self, name: str, t_s: float, values: Mapping[str, float]) -> None:
        cols = self._cols.get(name)
        if cols is None:
            cols = self._cols[name] = {k: array("d") for k in values}
            self._t[name] = array("d")
        self._t[name].append(t_s)
        n = len(self._t[name])
        for k, v in values.items():
            c = cols.get(k)
            if c is None:  # a field that appeared late: pad with NaN
                c = cols[k] = array("d", [np.nan]) * (n - 1)
            c.append(v)
        for k, c in cols.items():
            if len(c) < n:
                c.append(np.nan)

    def table(self, name: str, keys: Iterable[str]) -> tuple[array, list[array]]:
        """Fast path for fixed-layout messages: the time column and value columns of ``name``
        (created on first use); append to all of them together."""
        cols = self._cols.get(name)
        if cols is None:
            cols = self._cols[name] = {k: array("d") for k in keys}
            self._t[name] = array("d")
        return self._t[name], list(cols.values())

    def add_batch(self, name: str, t_s: np.ndarray, cols: dict[str, np.ndarray]) -> None:
        self._batches.setdefault(name, []).append((np.asarray(t_s, float), cols))

    def build(self, t0_s: float = 0.0) -> dict[str, "Series"]:
        out: dict[str, Series] = {}
        for name, t in self._t.items():
            out[name] = Series(name, np.frombuffer(t, float) - t0_s,
                               {k: np.frombuffer(v, float) for k, v in self._cols[name].items()})
        for name, batches in self._batches.items():
            t = np.concatenate([b[0] for b in batches]) - t0_s
            keys = batches[0][1].keys()
            cols = {k: np.concatenate([np.asarray(b[1][k], float) for b in batches]) for k in keys}
            out[name] = Series(name, t, cols)
        return out


@dataclass
class Signal:
    """Canonical signal: ``values`` is N x len(labels), SI units given by ``unit``."""

    t_s: np.ndarray
    values: np.ndarray
    labels: tuple[str, ...]
    unit: str = ""

    def __post_init__(self) -> None:
        self.t_s = np.asarray(self.t_s, float)
        self.values = np.asarray(self.values, float).reshape(len(self.t_s), -1)
        ok = np.isfinite(self.t_s)
        if not ok.all():
            self.t_s, self.values = self.t_s[ok], self.values[ok]

    def __len__(self) -> int:
        return len(self.t_s)


def signal_from(series: Series | None, cols: Iterable[str], labels: Iterable[str], unit: str = "",
                scale: float = 1.0) -> Signal | None:
    """A Signal from columns of a Series (None if the series or a column is missing/empty)."""
    cols = list(cols)
    if series is None or len(series) == 0 or any(c not in series.cols for c in cols):
        return None
    vals = np.column_stack([series.cols[c] * scale for c in cols])
    return Signal(series.t_s, vals, tuple(labels), unit)


@dataclass
class Signals:
    """What metrics and plots use; any entry may be None when the log lacks it."""

    pos_ned_m: Signal | None = None
    ref_pos_ned_m: Signal | None = None
    truth_pos_ned_m: Signal | None = None
    vel_ned_m_s: Signal | None = None
    euler_rad: Signal | None = None
    rates_frd_rad_s: Signal | None = None
    gyro_rad_s: Signal | None = None
    accel_m_s2: Signal | None = None
    inputs: Signal | None = None
    input_min: np.ndarray | None = None
    input_max: np.ndarray | None = None
    saturation: Signal | None = None
    d_hat: Signal | None = None
    truth_d: Signal | None = None
    loop_period_s: Signal | None = None
    loop_overrun: Signal | None = None
    latency_s: Signal | None = None
    tel_age_s: Signal | None = None


@dataclass
class LogData:
    """A log read by any reader. ``problem`` says why reading stopped early (None if it didn't)."""

    path: str
    format: str  # record | tlog | dataflash | ulog
    series: dict[str, Series] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    events: list[dict] = field(default_factory=list)
    meta: dict = field(default_factory=dict)
    signals: Signals = field(default_factory=Signals)
    packet_loss: dict | None = None
    complete: bool = True
    problem: str | None = None
    t_start_s: float = 0.0
    t_end_s: float = 0.0
    bytes_read: int = 0
    file_size: int = 0
    n_messages: int = 0
    n_corrupt: int = 0

    @property
    def label(self) -> str:
        import os
        return os.path.basename(self.path)

    def recovered_message(self) -> str | None:
        """One line saying what was recovered and why the rest was not (None if all was read)."""
        if self.problem is None:
            return None
        pct = 100.0 * self.bytes_read / self.file_size if self.file_size else 0.0
        return (f"{self.path}: recovered {self.n_messages} messages up to t={self.t_end_s:.3f} s "
                f"({self.bytes_read} of {self.file_size} bytes, {pct:.1f} %); {self.problem}")


class Progress:
    """A tiny progress bar on stderr, shown only after ``delay_s`` and if stderr is a TTY
    (or ``force``)."""

    def __init__(self, label: str, total: int, force: bool = False, delay_s: float = 1.0,
                 stream=None) -> None:
        self.label, self.total, self.delay_s = label, max(1, total), delay_s
        self.stream = stream or sys.stderr
        self.enabled = force or getattr(self.stream, "isatty", lambda: False)()
        self.t0 = time.monotonic()
        self.shown = False
        self._last = 0.0

    def __call__(self, done: int, total: int | None = None) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self.t0 < self.delay_s or now - self._last < 0.1:
            return
        self._last = now
        total = total or self.total
        frac = min(1.0, done / max(1, total))
        bar = "#" * int(30 * frac)
        self.stream.write(f"\r{self.label}: [{bar:<30}] {100 * frac:5.1f} %")
        self.stream.flush()
        self.shown = True

    def close(self) -> None:
        if self.shown:
            self.stream.write("\r" + " " * (len(self.label) + 42) + "\r")
            self.stream.flush()


def load_mapped(path: str, fmt: str, parse, progress: bool = False) -> LogData:
    """Memory-map ``path`` and run ``parse(buf, size, log, prog)`` on it (empty file: a problem)."""
    import mmap
    import os

    size = os.path.getsize(path)
    log = LogData(path=path, format=fmt, file_size=size)
    if size == 0:
        log.problem = "empty file"
        return log
    with open(path, "rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
        parse(buf, size, log, Progress(f"reading {path}", size, force=progress))
    return log
