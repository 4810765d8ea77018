"""Format detection and one entry point, ``load_log(path) -> LogData``, for every format."""
from __future__ import annotations

import os

from heliflight.analysis.series import LogData
from heliflight.recorder import FILE_MAGIC, RecordError

ULOG_MAGIC = b"ULog\x01\x12\x35"
DATAFLASH_FMT = b"\xa3\x95\x80\x80"  # first message: the FMT message describing FMT
FORMATS = ("record", "tlog", "dataflash", "ulog")


class LogFormatError(ValueError):
    """The file cannot be read as any supported log (nothing was recovered)."""


def detect_format(path: str) -> str:
    """'record' | 'tlog' | 'dataflash' | 'ulog' from the first bytes (the extension is a hint)."""
    try:
        with open(path, "rb") as f:
            head = f.read(64)
    except IsADirectoryError:
        raise LogFormatError(f"{path}: is a directory, not a log file") from None
    if not head:
        raise LogFormatError(f"{path}: empty file, nothing to analyse")
    if head.startswith(FILE_MAGIC):
        return "record"
    if head.startswith(ULOG_MAGIC):
        return "ulog"
    if head.startswith(DATAFLASH_FMT):
        return "dataflash"
    if len(head) >= 11 and head[8] in (0xFD, 0xFE):
        return "tlog"
    ext = os.path.splitext(path)[1].lower()
    hint = {".tlog": "tlog", ".bin": "dataflash", ".ulg": "ulog", ".hfr": "record"}.get(ext)
    what = f" (extension says {hint}, but the content does not start like one)" if hint else ""
    raise LogFormatError(f"{path}: unknown log format{what}; first bytes {head[:12].hex(' ')}; "
                         "expected a heliflight record, MAVLink .tlog, DataFlash .bin or PX4 .ulg")


def load_log(path: str, progress: bool = False, fmt: str | None = None) -> LogData:
    """Read any supported log; partial logs come back with ``problem`` set.

    Raises LogFormatError when nothing at all can be recovered.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise LogFormatError(f"{path}: no such file")
    fmt = fmt or detect_format(path)
    try:
        if fmt == "record":
            from heliflight.analysis.read_record import load_record
            log = load_record(path, progress)
        elif fmt == "tlog":
            from heliflight.analysis.read_tlog import load_tlog
            log = load_tlog(path, progress)
        elif fmt == "dataflash":
            from heliflight.analysis.read_dataflash import load_dataflash
            log = load_dataflash(path, progress)
        elif fmt == "ulog":
            from heliflight.analysis.read_ulog import MissingDependency, load_ulog
            try:
                log = load_ulog(path, progress)
            except MissingDependency as exc:
                raise LogFormatError(str(exc)) from None
        else:
            raise LogFormatError(f"{path}: unknown format {fmt!r} (one of {', '.join(FORMATS)})")
    except RecordError as exc:
        raise LogFormatError(str(exc)) from None
    except (OSError, MemoryError) as exc:
        raise LogFormatError(f"{path}: cannot read ({exc})") from None
    except LogFormatError:
        raise
    except Exception as exc:  # noqa: BLE001 - bad input must give a message, never a traceback
        raise LogFormatError(f"{path}: {fmt} log unreadable ({type(exc).__name__}: {exc}); nothing recovered") from None
    if log.n_messages == 0:
        why = f": {log.problem}" if log.problem else ""
        raise LogFormatError(f"{path}: no {fmt} messages could be decoded{why}; nothing recovered")
    return log
