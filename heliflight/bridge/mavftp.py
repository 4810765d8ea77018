"""MAVLink FTP (FILE_TRANSFER_PROTOCOL, msg 110): payload codec and a small client. No pymavlink here.

Payload layout (mavlink.io/en/services/ftp.html, "Payload"; ArduPilot GCS_FTP.cpp), 251 bytes:

    0-1 seq_number (uint16 LE)   2 session   3 opcode   4 size   5 req_opcode   6 burst_complete
    7 padding                    8-11 offset (uint32 LE)          12-250 data (239 bytes)

The client is driven by two callables (send one payload, receive the next payload addressed to us
within a timeout) and a clock, so it runs over ``heliflight.bridge.link`` or a test double alike.
A request whose reply does not arrive is sent again with the same seq_number; the server (GCS_FTP.cpp
``ftp_worker``) recognises a repeat by seq_number and resends its last reply instead of acting twice.
"""
from __future__ import annotations

import enum
import struct
import time
import zlib
from dataclasses import dataclass
from typing import Callable

PAYLOAD_LEN = 251
HEADER = struct.Struct("<HBBBBBxI")
DATA_LEN = PAYLOAD_LEN - HEADER.size  # 239


class Op(enum.IntEnum):
    """FTP opcodes (mavlink.io ftp.html "Opcodes"; GCS.h ``FTP_OP``)."""

    NONE = 0
    TERMINATE_SESSION = 1
    RESET_SESSIONS = 2
    LIST_DIRECTORY = 3
    OPEN_FILE_RO = 4
    READ_FILE = 5
    CREATE_FILE = 6
    WRITE_FILE = 7
    REMOVE_FILE = 8
    CREATE_DIRECTORY = 9
    REMOVE_DIRECTORY = 10
    OPEN_FILE_WO = 11
    TRUNCATE_FILE = 12
    RENAME = 13
    CALC_FILE_CRC32 = 14
    BURST_READ_FILE = 15
    ACK = 128
    NAK = 129


class NakCode(enum.IntEnum):
    """NAK error codes, data[0] of a NAK (mavlink.io ftp.html "NAK Error Information")."""

    NONE = 0
    FAIL = 1
    FAIL_ERRNO = 2
    INVALID_DATA_SIZE = 3
    INVALID_SESSION = 4
    NO_SESSIONS_AVAILABLE = 5
    EOF = 6
    UNKNOWN_COMMAND = 7
    FILE_EXISTS = 8
    FILE_PROTECTED = 9
    FILE_NOT_FOUND = 10


NAK_TEXT = {
    NakCode.NONE: "no error code",
    NakCode.FAIL: "the autopilot refused the operation",
    NakCode.FAIL_ERRNO: "file system error",
    NakCode.INVALID_DATA_SIZE: "invalid data size (path empty or too long?)",
    NakCode.INVALID_SESSION: "invalid session (another FTP transfer is open)",
    NakCode.NO_SESSIONS_AVAILABLE: "no FTP session available",
    NakCode.EOF: "end of file",
    NakCode.UNKNOWN_COMMAND: "operation not supported by this autopilot",
    NakCode.FILE_EXISTS: "file or directory exists",
    NakCode.FILE_PROTECTED: "file is write-protected",
    NakCode.FILE_NOT_FOUND: "no such file or directory",
}


@dataclass(frozen=True, slots=True)
class Packet:
    """One FTP payload, decoded; ``data`` holds the first ``size`` bytes only."""

    seq: int
    session: int
    opcode: int
    size: int
    req_opcode: int
    burst_complete: bool
    offset: int
    data: bytes


def encode(p: Packet) -> bytes:
    """Packet -> the 251-byte payload (data zero-padded)."""
    if len(p.data) > DATA_LEN:
        raise ValueError(f"FTP data of {len(p.data)} bytes exceeds {DATA_LEN}")
    head = HEADER.pack(p.seq & 0xFFFF, p.session & 0xFF, int(p.opcode), p.size & 0xFF, int(p.req_opcode),
                       1 if p.burst_complete else 0, p.offset & 0xFFFFFFFF)
    return head + p.data + bytes(DATA_LEN - len(p.data))


def decode(payload: bytes) -> Packet:
    """Payload bytes (MAVLink 2 may have truncated trailing zeros) -> Packet."""
    raw = bytes(payload)[:PAYLOAD_LEN].ljust(PAYLOAD_LEN, b"\x00")
    seq, session, opcode, size, req_opcode, burst, offset = HEADER.unpack_from(raw)
    size_in = min(size, DATA_LEN)
    return Packet(seq, session, opcode, size, req_opcode, bool(burst), offset, raw[HEADER.size:HEADER.size + size_in])


def request(seq: int, session: int, opcode: Op, data: bytes = b"", offset: int = 0, size: int | None = None) -> Packet:
    return Packet(seq, session, int(opcode), len(data) if size is None else size, 0, False, offset, data)


def nak_reason(p: Packet) -> str:
    """A NAK's error code (and errno for FAIL_ERRNO) as words."""
    if not p.data:
        return "NAK without an error code"
    code = p.data[0]
    try:
        text = NAK_TEXT[NakCode(code)]
    except ValueError:
        return f"unknown NAK code {code}"
    if code == NakCode.FAIL_ERRNO and len(p.data) > 1:
        text += f" (errno {p.data[1]})"
    return text


def crc32_ardupilot(data: bytes) -> int:
    """The CRC of CalcFileCRC32 on ArduPilot: reflected 0xEDB88320, initial value 0, no final xor
    (AP_Filesystem.cpp ``crc32`` -> AP_Math/crc.cpp ``crc_crc32``); zlib's CRC-32 with pre/post inversion undone."""
    return zlib.crc32(data, 0xFFFFFFFF) ^ 0xFFFFFFFF


def parse_listing(data: bytes) -> list[tuple[str, str, int]]:
    """ListDirectory reply data -> [(kind 'F'|'D'|'S', name, size_bytes)] (NUL-separated entries,
    files as ``F<name>\\t<size>``)."""
    out: list[tuple[str, str, int]] = []
    for entry in data.split(b"\x00"):
        if not entry:
            continue
        text = entry.decode(errors="replace")
        kind, rest = text[0], text[1:]
        if kind == "F" and "\t" in rest:
            name, size = rest.split("\t", 1)
            out.append(("F", name, int(size) if size.isdigit() else 0))
        else:
            out.append((kind, rest, 0))
    return out


class FtpError(RuntimeError):
    """An FTP operation failed; the message names the operation, the path and the reason."""

    def __init__(self, message: str, code: int | None = None):
        super().__init__(message)
        self.code = code


class FtpClient:
    """Request/reply MAVLink FTP client with retries on lost packets.

    ``send(payload)`` transmits one 251-byte payload; ``receive(timeout_s)`` returns the next FTP
    payload addressed to us (bytes) or None on timeout.
    """

    def __init__(self, send: Callable[[bytes], None], receive: Callable[[float], bytes | None],
                 clock: Callable[[], float] = time.monotonic, reply_timeout_s: float = 0.5, retries: int = 6):
        self._send, self._receive, self._clock = send, receive, clock
        self.reply_timeout_s, self.retries = reply_timeout_s, retries
        self._seq = 0
        self.session = 0
        self.resends = 0

    def _transact(self, op: Op, data: bytes = b"", offset: int = 0, size: int | None = None, what: str = "") -> Packet:
        req = request(self._seq, self.session, op, data, offset, size)
        payload = encode(req)
        for _attempt in range(self.retries + 1):
            self._send(payload)
            deadline = self._clock() + self.reply_timeout_s
            while True:
                left = deadline - self._clock()
                if left <= 0:
                    break
                raw = self._receive(left)
                if raw is None:
                    continue
                rep = decode(raw)
                if rep.seq != (req.seq + 1) & 0xFFFF or rep.req_opcode != int(op):
                    continue  # a stale reply to an earlier attempt or another client
                self._seq = (req.seq + 2) & 0xFFFF
                if rep.opcode == Op.NAK:
                    code = rep.data[0] if rep.data else None
                    raise FtpError(f"FTP {op.name} {what}: {nak_reason(rep)}".replace("  ", " "), code)
                return rep
            self.resends += 1
        raise FtpError(f"FTP {op.name} {what}: no reply after {self.retries + 1} attempts "
                       f"({self.reply_timeout_s:g} s each): is MAVLink FTP enabled on this link?")

    @staticmethod
    def _path(path: str) -> bytes:
        b = path.encode()
        if not b or len(b) >= DATA_LEN:
            raise FtpError(f"FTP path '{path}': must be 1..{DATA_LEN - 1} bytes")
        return b

    def reset_sessions(self) -> None:
        self._transact(Op.RESET_SESSIONS, what="(all sessions)")

    def list_directory(self, path: str) -> list[tuple[str, str, int]]:
        """All entries of a directory (repeated ListDirectory with an entry offset until EOF)."""
        entries: list[tuple[str, str, int]] = []
        while True:
            try:
                rep = self._transact(Op.LIST_DIRECTORY, self._path(path), offset=len(entries), what=f"'{path}'")
            except FtpError as exc:
                if exc.code == NakCode.EOF:
                    return entries
                raise
            batch = parse_listing(rep.data)
            if not batch:
                return entries
            entries.extend(batch)

    def create_directory(self, path: str, exist_ok: bool = True) -> None:
        try:
            self._transact(Op.CREATE_DIRECTORY, self._path(path), what=f"'{path}'")
        except FtpError as exc:
            if not (exist_ok and exc.code == NakCode.FILE_EXISTS):
                raise

    def remove_file(self, path: str, missing_ok: bool = False) -> None:
        try:
            self._transact(Op.REMOVE_FILE, self._path(path), what=f"'{path}'")
        except FtpError as exc:
            if not (missing_ok and exc.code == NakCode.FILE_NOT_FOUND):
                raise

    def crc32(self, path: str) -> int:
        """CalcFileCRC32 (ArduPilot's CRC, see ``crc32_ardupilot``)."""
        rep = self._transact(Op.CALC_FILE_CRC32, self._path(path), what=f"'{path}'")
        if len(rep.data) < 4:
            raise FtpError(f"FTP CALC_FILE_CRC32 '{path}': reply of {len(rep.data)} bytes, expected 4")
        return struct.unpack_from("<I", rep.data)[0]

    def upload(self, path: str, content: bytes, chunk: int = DATA_LEN) -> None:
        """CreateFile, WriteFile in chunks (offset per chunk), TerminateSession (also on failure)."""
        rep = self._transact(Op.CREATE_FILE, self._path(path), what=f"'{path}'")
        self.session = rep.session
        try:
            for off in range(0, len(content), chunk):
                self._transact(Op.WRITE_FILE, content[off:off + chunk], offset=off, what=f"'{path}' at {off}")
        finally:
            self._transact(Op.TERMINATE_SESSION, what=f"'{path}'")
