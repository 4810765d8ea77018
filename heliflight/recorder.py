"""Append-only, versioned, crash-safe flight record (format described in docs/record_format.md).

A record is an 8-byte file magic followed by frames::

    sync b"\\xa5\\x5a" | type u8 | length u32 LE | payload | CRC32 u32 LE (of type+length+payload)

Frame types: 1 = header (JSON: format, version, meta, fields), 2 = cycle (float64 LE array in
field order), 3 = event (JSON: t_s, kind, message, data), 4 = end (JSON: counts; written by
``close``). Frames are buffered in memory and handed to the OS at least every
``flush_interval_s`` (and at every event), so a crash or ``kill -9`` loses at most the frames of
one flush interval; ``fsync=True`` also forces them to the disk (power loss). The reader steps over
corrupt frames (resynchronising on the next frame whose CRC checks out), stops at a truncated tail
and says what it skipped and how far it got.
"""
from __future__ import annotations

import json
import math
import mmap
import os
import struct
import time
import zlib
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

FORMAT_NAME = "heliflight-record"
FORMAT_VERSION = 1
FILE_MAGIC = b"\x89HFR\r\n\x1a\n"
SYNC = b"\xa5\x5a"
FRAME_HEADER = struct.Struct("<2sBI")  # sync, type, payload length
CRC = struct.Struct("<I")
FRAME_OVERHEAD = FRAME_HEADER.size + CRC.size
MAX_JSON_PAYLOAD = 16 * 1024 * 1024

T_HEADER, T_CYCLE, T_EVENT, T_END = 1, 2, 3, 4
EVENT_KINDS = ("mode", "arm", "disarm", "failsafe", "statustext", "info")


class RecordError(ValueError):
    """The file is not a readable flight record (nothing could be recovered)."""


def _frame(ftype: int, payload: bytes) -> bytes:
    head = FRAME_HEADER.pack(SYNC, ftype, len(payload))
    crc = zlib.crc32(payload, zlib.crc32(head[2:]))
    return head + payload + CRC.pack(crc)


def _json_bytes(obj: Any) -> bytes:
    return json.dumps(obj, separators=(",", ":"), allow_nan=True, default=_json_default).encode()


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return str(obj)


class RecordWriter:
    """Write a flight record: one ``write_cycle`` per control cycle, events as they happen.

    Use as a context manager; ``close`` writes the end frame that marks the record complete.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        fields: Sequence[str],
        meta: dict,
        flush_interval_s: float = 0.5,
        *,
        fsync: bool = False,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.fields = [str(f) for f in fields]
        if not self.fields:
            raise ValueError("a record needs at least one field")
        if len(set(self.fields)) != len(self.fields):
            raise ValueError("duplicate field names")
        self.path = os.fspath(path)
        self.flush_interval_s = float(flush_interval_s)
        self.fsync = fsync
        self._clock = clock
        self._pack = struct.Struct(f"<{len(self.fields)}d").pack
        self._buf = bytearray()
        self.cycles_written = 0
        self.events_written = 0
        self.cycles_flushed = 0
        self._t_last_s = math.nan
        self._fd: int | None = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        header = {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "created_unix_s": time.time(),
            "meta": dict(meta),
            "fields": self.fields,
        }
        self._buf += FILE_MAGIC + _frame(T_HEADER, _json_bytes(header))
        self.flush()

    # -- writing ---------------------------------------------------------------------------
    def write_cycle(self, values: Sequence[float]) -> None:
        """Append one cycle; ``values`` in field order (``len(values) == len(fields)``)."""
        if len(values) != len(self.fields):
            raise ValueError(f"write_cycle: {len(values)} values for {len(self.fields)} fields")
        self._check_open()
        self._buf += _frame(T_CYCLE, self._pack(*values))
        self.cycles_written += 1
        self._t_last_s = float(values[0])
        if self._clock() - self._t_flush >= self.flush_interval_s:
            self.flush()

    def write_event(self, t_s: float, kind: str, message: str, **data: Any) -> None:
        """Append an event (kind: mode, arm, disarm, failsafe, statustext, info) and flush."""
        self._check_open()
        ev = {"t_s": float(t_s), "kind": str(kind), "message": str(message), "data": data}
        self._buf += _frame(T_EVENT, _json_bytes(ev))
        self.events_written += 1
        self.flush()

    def flush(self) -> None:
        """Hand buffered frames to the OS (and to the disk if ``fsync``)."""
        if self._fd is None:
            return
        with memoryview(self._buf) as view:
            done = 0
            while done < len(view):
                done += os.write(self._fd, view[done:])
        self._buf.clear()
        if self.fsync:
            os.fsync(self._fd)
        self.cycles_flushed = self.cycles_written
        self._t_flush = self._clock()

    def close(self) -> None:
        """Write the end frame, flush and close (idempotent)."""
        if self._fd is None:
            return
        end = {"cycles": self.cycles_written, "events": self.events_written, "t_last_s": self._t_last_s}
        self._buf += _frame(T_END, _json_bytes(end))
        try:
            self.flush()
            os.fsync(self._fd)
        finally:
            os.close(self._fd)
            self._fd = None

    def _check_open(self) -> None:
        if self._fd is None:
            raise ValueError("record is closed")

    def __enter__(self) -> "RecordWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# -- reading -------------------------------------------------------------------------------
@dataclass
class Record:
    """A flight record read back. ``data`` is N x F (float64) in ``fields`` order."""

    path: str
    version: int
    meta: dict
    fields: list[str]
    data: np.ndarray
    events: list[dict] = field(default_factory=list)
    complete: bool = False
    problem: str | None = None
    bytes_read: int = 0
    file_size: int = 0

    def column(self, name: str) -> np.ndarray:
        """One field as a 1-D array (a view into ``data``)."""
        try:
            return self.data[:, self.fields.index(name)]
        except ValueError:
            raise KeyError(f"{self.path}: no field {name!r} in record") from None

    def has(self, name: str) -> bool:
        return name in self.fields

    @property
    def t_last_s(self) -> float:
        return float(self.data[-1, 0]) if len(self.data) else math.nan


def is_record(head: bytes) -> bool:
    return head.startswith(FILE_MAGIC)


def read_record(path: str | os.PathLike, progress: Callable[[int, int], None] | None = None) -> Record:
    """Read a record; stops cleanly at the first truncated/corrupt frame (see ``problem``).

    Raises RecordError only when not even the header can be recovered.
    """
    path = os.fspath(path)
    size = os.path.getsize(path)
    with open(path, "rb") as f:
        if size == 0:
            raise RecordError(f"{path}: empty file, nothing recovered")
        buf = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        try:
            return _parse(path, buf, size, progress)
        finally:
            buf.close()


def _parse(path: str, buf: mmap.mmap, size: int, progress) -> Record:
    if not buf[: len(FILE_MAGIC)] == FILE_MAGIC:
        raise RecordError(f"{path}: not a heliflight record (bad file magic), nothing recovered")
    pos = len(FILE_MAGIC)
    frame, problem = _next_frame(buf, pos, size)
    if frame is None or frame[0] != T_HEADER:
        raise RecordError(f"{path}: header frame unreadable ({problem or 'not a header'}), nothing recovered")
    try:
        header = json.loads(bytes(buf[frame[1] : frame[1] + frame[2]]))
        fields = [str(x) for x in header["fields"]]
        version = int(header["version"])
        meta = dict(header.get("meta", {}))
    except (ValueError, KeyError, TypeError) as exc:
        raise RecordError(f"{path}: header is not valid JSON with fields/version ({exc})") from None
    if header.get("format") != FORMAT_NAME or version > FORMAT_VERSION:
        raise RecordError(f"{path}: format {header.get('format')!r} version {version} not supported "
                          f"(this reader: {FORMAT_NAME} <= {FORMAT_VERSION})")
    nf = len(fields)
    cyc_len = 8 * nf
    pos = frame[1] + frame[2] + CRC.size
    rows = np.empty((max(16, (size - pos) // (cyc_len + FRAME_OVERHEAD) + 1), nf))
    n = 0
    events: list[dict] = []
    complete = False
    t_last = math.nan
    next_report = 1 << 20
    skipped: list[tuple[int, int]] = []  # (byte, length) of corrupt regions stepped over
    while pos < size:
        frame, problem = _next_frame(buf, pos, size)
        if frame is None:
            nxt = _resync(buf, pos + 1, size)
            if nxt is None:
                break  # nothing valid follows: truncated (or corrupt) tail
            skipped.append((pos, nxt - pos))
            pos, problem = nxt, None
            continue
        ftype, start, length = frame
        if ftype == T_CYCLE and length == cyc_len:
            if n == len(rows):
                rows = np.resize(rows, (2 * n, nf))
            rows[n] = np.frombuffer(buf, dtype="<f8", count=nf, offset=start)
            t_last = rows[n, 0]
            n += 1
        elif ftype == T_EVENT:
            try:
                events.append(json.loads(bytes(buf[start : start + length])))
            except ValueError:
                skipped.append((pos, start + length + CRC.size - pos))
        elif ftype == T_END:
            complete = True
        else:  # a valid frame this reader cannot use (wrong cycle size, unknown type)
            skipped.append((pos, start + length + CRC.size - pos))
        pos = start + length + CRC.size
        if complete:
            break
        if progress is not None and pos >= next_report:
            progress(pos, size)
            next_report = pos + (1 << 20)
    if problem is not None:
        where = f"after t={t_last:.3f} s" if n else "before the first cycle"
        problem = f"{problem} at byte {pos} of {size}, {where}"
        complete = False
    elif complete and pos < size:
        problem = f"{size - pos} bytes after the end frame ignored"
    elif not complete:
        problem = f"no end frame (writer did not close; crash or kill?) after t={t_last:.3f} s"
    if skipped:
        note = (f"{len(skipped)} corrupt region(s) skipped ({sum(k for _, k in skipped)} bytes; "
                f"first: {skipped[0][1]} bytes at byte {skipped[0][0]})")
        problem = note if problem is None else f"{note}; {problem}"
        complete = False
    return Record(path, version, meta, fields, rows[:n].copy() if n < len(rows) // 2 else rows[:n],
                  events, complete, problem, pos, size)


def _resync(buf, pos: int, size: int) -> int | None:
    """Start of the next frame that checks out (sync, length, CRC), as the tlog reader resynchronises."""
    while True:
        i = buf.find(SYNC, pos)
        if i < 0:
            return None
        if _next_frame(buf, i, size)[0] is not None:
            return i
        pos = i + 1


def _next_frame(buf, pos: int, size: int) -> tuple[tuple[int, int, int] | None, str | None]:
    """(type, payload start, payload length) of the frame at ``pos`` or (None, problem)."""
    if pos + FRAME_HEADER.size > size:
        return None, "truncated frame header"
    sync, ftype, length = FRAME_HEADER.unpack_from(buf, pos)
    if sync != SYNC:
        return None, "lost sync (corrupt data)"
    if ftype not in (T_CYCLE, T_HEADER) and length > MAX_JSON_PAYLOAD:
        return None, f"implausible frame length {length} (corrupt data)"
    start = pos + FRAME_HEADER.size
    end = start + length
    if end + CRC.size > size:
        return None, "truncated frame"
    crc = zlib.crc32(buf[start:end], zlib.crc32(buf[pos + 2 : start]))
    if crc != CRC.unpack_from(buf, end)[0]:
        return None, "CRC mismatch (corrupt frame)"
    return (ftype, start, length), None
