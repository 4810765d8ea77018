"""MAVLink FTP server (FILE_TRANSFER_PROTOCOL, msg 110) over a small file store (no I/O of its own).

Wire format and behaviour follow mavlink.io/en/services/ftp.html and, where the spec leaves room,
ArduPilot's libraries/GCS_MAVLink/GCS_FTP.cpp as measured on the 4.5.7 SITL:
- payload header: seq u16, session u8, opcode u8, size u8, req_opcode u8, burst_complete u8,
  padding u8, offset u32, then data; the reply's seq is the request's seq + 1;
- paths are relative to the vehicle's run directory; a leading "/" is the same directory
  ("scripts/x.lua" and "/scripts/x.lua" name one file), ".." is refused;
- ListDirectory: entries "D<name>" / "F<name>\\t<size>", each followed by two NULs, "." and ".."
  first; the offset skips that many entries; none left -> NAK EndOfFile;
- one session at a time: opening a second file -> NAK Fail; ReadFile/WriteFile without an open
  file -> NAK FileNotFound; reading at or past the end -> NAK EndOfFile;
- CalcFileCRC32: ArduPilot's crc_crc32 (reflected 0xEDB88320, initial value 0, no final xor);
- unsupported opcodes (TruncateFile, Rename here, unknown) -> NAK Fail.
"""
from __future__ import annotations

import struct
import zlib
from pathlib import Path

# opcodes (MAVLink FTP spec)
NONE, TERMINATE, RESET, LIST, OPEN_RO, READ, CREATE, WRITE, REMOVE, MKDIR, RMDIR, OPEN_WO = range(12)
TRUNCATE, RENAME, CRC32, BURST_READ = 12, 13, 14, 15
ACK, NAK = 128, 129
# NAK error codes
ERR_FAIL, ERR_FAIL_ERRNO, ERR_INVALID_SIZE, ERR_INVALID_SESSION, ERR_NO_SESSIONS, ERR_EOF = 1, 2, 3, 4, 5, 6
ERR_UNKNOWN_COMMAND, ERR_FILE_EXISTS, ERR_FILE_PROTECTED, ERR_FILE_NOT_FOUND = 7, 8, 9, 10
DATA_MAX = 239
HEADER = struct.Struct("<HBBBBBBI")


class StoreError(Exception):
    """A file-store failure carrying the FTP NAK code."""

    def __init__(self, code: int):
        super().__init__(code)
        self.code = code


def ardupilot_crc32(data: bytes) -> int:
    """ArduPilot crc_crc32(0, data): the zlib table without the initial and final inversion."""
    return (~zlib.crc32(data, 0xFFFFFFFF)) & 0xFFFFFFFF


def _norm(path: str) -> str:
    parts = [p for p in path.replace("\\", "/").split("/") if p not in ("", ".")]
    if any(p == ".." for p in parts):
        raise StoreError(ERR_FILE_NOT_FOUND)
    return "/".join(parts)


class FileStore:
    """The vehicle's files: in memory, or a real directory when ``root`` is given."""

    def __init__(self, root: str | Path | None = None):
        self.root = Path(root) if root is not None else None
        self._files: dict[str, bytes] = {}
        self._dirs: set[str] = {""}
        if self.root is not None:
            self.root.mkdir(parents=True, exist_ok=True)

    def _p(self, path: str) -> Path:
        return self.root / _norm(path)

    def is_dir(self, path: str) -> bool:
        n = _norm(path)
        return self._p(n).is_dir() if self.root is not None else n in self._dirs

    def exists(self, path: str) -> bool:
        n = _norm(path)
        return self._p(n).is_file() if self.root is not None else n in self._files

    def read(self, path: str) -> bytes:
        n = _norm(path)
        if self.root is not None:
            if not self._p(n).is_file():
                raise StoreError(ERR_FILE_NOT_FOUND)
            return self._p(n).read_bytes()
        if n not in self._files:
            raise StoreError(ERR_FILE_NOT_FOUND)
        return self._files[n]

    def write(self, path: str, data: bytes) -> None:
        n = _norm(path)
        parent = n.rsplit("/", 1)[0] if "/" in n else ""
        if not n or not self.is_dir(parent) or self.is_dir(n):
            raise StoreError(ERR_FILE_NOT_FOUND)
        if self.root is not None:
            self._p(n).write_bytes(data)
        else:
            self._files[n] = bytes(data)

    def remove(self, path: str) -> None:
        n = _norm(path)
        if self.root is not None:
            p = self._p(n)
            if p.is_file():
                p.unlink()
            elif n and p.is_dir() and not any(p.iterdir()):
                p.rmdir()
            else:
                raise StoreError(ERR_FILE_NOT_FOUND)
            return
        if n in self._files:
            del self._files[n]
        elif n and n in self._dirs and not self.listdir(n):
            self._dirs.discard(n)
        else:
            raise StoreError(ERR_FILE_NOT_FOUND)

    def mkdir(self, path: str) -> None:
        n = _norm(path)
        parent = n.rsplit("/", 1)[0] if "/" in n else ""
        if self.is_dir(n) or self.exists(n):
            raise StoreError(ERR_FILE_EXISTS)
        if not n or not self.is_dir(parent):
            raise StoreError(ERR_FILE_NOT_FOUND)
        if self.root is not None:
            self._p(n).mkdir()
        else:
            self._dirs.add(n)

    def listdir(self, path: str) -> list[tuple[str, bool, int]]:
        """(name, is_dir, size) of a directory's entries, directories first, by name."""
        n = _norm(path)
        if not self.is_dir(n):
            raise StoreError(ERR_FILE_NOT_FOUND)
        if self.root is not None:
            out = [(p.name, p.is_dir(), 0 if p.is_dir() else p.stat().st_size) for p in self._p(n).iterdir()]
        else:
            pre = n + "/" if n else ""
            out = [(d[len(pre):], True, 0) for d in self._dirs if d.startswith(pre) and d != n and "/" not in d[len(pre):]]
            out += [(f[len(pre):], False, len(b)) for f, b in self._files.items()
                    if f.startswith(pre) and "/" not in f[len(pre):]]
        return sorted(out, key=lambda e: (not e[1], e[0]))


class FtpServer:
    """One FTP session at a time, as ArduPilot's worker; ``handle(payload) -> reply payload``."""

    def __init__(self, store: FileStore):
        self.store = store
        self._session: int | None = None
        self._path = ""
        self._mode = ""
        self._buf = bytearray()

    def _close(self) -> None:
        if self._session is not None and self._mode == "w":
            self.store.write(self._path, bytes(self._buf))
        self._session, self._path, self._mode, self._buf = None, "", "", bytearray()

    def handle(self, payload) -> bytes | None:
        """A request payload (251 bytes) -> the reply payload, or None (ACK/NAK sent to us)."""
        raw = bytes(payload)
        seq, session, op, size, _req, _burst, _pad, offset = HEADER.unpack_from(raw.ljust(12, b"\0"))
        data = raw[12:12 + DATA_MAX]
        if op in (ACK, NAK):
            return None
        rep = {"seq": (seq + 1) & 0xFFFF, "session": session, "req": op, "op": ACK, "size": 0, "offset": 0,
               "data": b""}
        try:
            if size > DATA_MAX:
                raise StoreError(ERR_INVALID_SIZE)
            self._dispatch(op, session, size, offset, data, rep)
        except StoreError as exc:
            rep.update(op=NAK, size=1, data=bytes([exc.code]))
        body = rep["data"][:DATA_MAX]
        head = HEADER.pack(rep["seq"], rep["session"], rep["op"], rep["size"], rep["req"], 0, 0, rep["offset"])
        return (head + body).ljust(251, b"\0")

    @staticmethod
    def _name(size: int, data: bytes) -> str:
        name = data.split(b"\0", 1)[0]
        if size == 0 or len(name) != size:
            raise StoreError(ERR_INVALID_SIZE)
        return name.decode("utf-8", errors="replace")

    def _dispatch(self, op: int, session: int, size: int, offset: int, data: bytes, rep: dict) -> None:  # noqa: C901
        st = self.store
        if op == NONE:
            return
        if op in (TERMINATE, RESET):
            self._close()
            return
        if op == LIST:
            rep["offset"] = offset
            entries = st.listdir(self._name(size, data))
            out = bytearray()
            for name, is_dir, nbytes in [(".", True, 0), ("..", True, 0)] + entries:
                if offset > 0:
                    offset -= 1
                    continue
                e = (f"D{name}" if is_dir else f"F{name}\t{nbytes}").encode() + b"\0"
                if len(out) + len(e) >= DATA_MAX:
                    break
                out += e + b"\0"
            if not out:
                raise StoreError(ERR_EOF)
            rep.update(size=len(out), data=bytes(out))
            return
        if op in (OPEN_RO, OPEN_WO, CREATE):
            if self._session is not None:
                raise StoreError(ERR_FAIL)
            path = self._name(size, data)
            if op == OPEN_RO:
                content = st.read(path)
                rep.update(size=4, data=struct.pack("<I", len(content)))
                self._buf, self._mode = bytearray(content), "r"
            else:
                if op == OPEN_WO:
                    self._buf = bytearray(st.read(path))
                else:
                    st.write(path, b"")  # O_CREAT|O_TRUNC: fails here if the directory is missing
                    self._buf = bytearray()
                self._mode = "w"
            self._session, self._path = session, path
            return
        if op == READ:
            if self._session is None:
                raise StoreError(ERR_FILE_NOT_FOUND)
            if self._mode != "r":
                raise StoreError(ERR_FAIL)
            chunk = bytes(self._buf[offset:offset + min(size, DATA_MAX)])
            if not chunk:
                raise StoreError(ERR_EOF)
            rep.update(offset=offset, size=len(chunk), data=chunk)
            return
        if op == WRITE:
            if self._session is None:
                raise StoreError(ERR_FILE_NOT_FOUND)
            if self._mode != "w":
                raise StoreError(ERR_FAIL)
            if len(self._buf) < offset:
                self._buf.extend(b"\0" * (offset - len(self._buf)))
            self._buf[offset:offset + size] = data[:size]
            st.write(self._path, bytes(self._buf))
            rep["offset"] = offset
            return
        if op in (REMOVE, RMDIR):
            st.remove(self._name(size, data))
            return
        if op == MKDIR:
            st.mkdir(self._name(size, data))
            return
        if op == CRC32:
            crc = ardupilot_crc32(st.read(self._name(size, data)))
            rep.update(size=4, data=struct.pack("<I", crc))
            return
        raise StoreError(ERR_FAIL)
