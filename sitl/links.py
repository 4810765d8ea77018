"""MAVLink endpoints of the SITL: TCP server, UDP (out to a GCS, or listening), pseudo-terminal.

Every endpoint is non-blocking and polled by the server's select loop. Each connected peer is a
``Link`` with its own pymavlink parser/encoder (own sequence numbers, MAVLink 2) and its own
stream rates. Endpoints bind to loopback unless an address says otherwise.
"""
from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import socket
import time
import tty
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl.telemetry import StreamTable

MAX_PENDING_BYTES = 1 << 20  # a peer that stops reading loses telemetry, never blocks the sim
# Per-link budgets: a flooding peer must never starve the physics or the other links.
READ_CHUNK = 8192  # bytes read per link per server iteration; the rest waits in the kernel (TCP back-pressure)
PARAM_RATE_HZ = 1000.0  # PARAM_VALUE answers per second per link (lists and reads beyond it are queued)
PARAM_BURST = 100
PARAM_READ_QUEUE = 32  # single reads waiting for the budget (the firmware queues about 20); beyond: dropped


class EndpointError(ValueError):
    """A bad endpoint string or an address that cannot be bound (message says which)."""


@dataclass(frozen=True)
class Address:
    kind: str  # "tcp" | "udp"
    host: str
    port: int


def parse_address(text: str) -> Address:
    """'tcp:HOST:PORT' / 'udp:HOST:PORT' (also 'tcpin:'/'udpin:'/'udpout:' spellings)."""
    parts = text.split(":")
    if len(parts) != 3:
        raise EndpointError(f"endpoint '{text}': expected tcp:HOST:PORT or udp:HOST:PORT")
    kind = {"tcp": "tcp", "tcpin": "tcp", "udp": "udp", "udpin": "udp", "udpout": "udp"}.get(parts[0].lower())
    if kind is None:
        raise EndpointError(f"endpoint '{text}': protocol must be tcp or udp, got '{parts[0]}'")
    try:
        port = int(parts[2])
    except ValueError:
        raise EndpointError(f"endpoint '{text}': port '{parts[2]}' is not a number") from None
    if not 0 <= port <= 65535:
        raise EndpointError(f"endpoint '{text}': port {port} out of range 0..65535")
    return Address(kind, parts[1] or "127.0.0.1", port)


# -- MAVLink 2 message signing (MAVLink spec "Message Signing") ---------------------------------

SIGNING_EPOCH_UNIX_S = 1420070400  # 2015-01-01 00:00 UTC: signing timestamps count 10 us from here
NEW_STREAM_WINDOW = 60 * 100_000  # a new stream may start at most 1 min behind our timestamp
ACCEPT_UNSIGNED = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS, mavlink.MAVLINK_MSG_ID_RADIO})  # as ArduPilot


def signing_timestamp_now() -> int:
    """The current time as a signing timestamp (10 us units since 2015-01-01)."""
    return int(max(time.time() - SIGNING_EPOCH_UNIX_S, 0.0) * 100_000)


@dataclass
class SigningState:
    """The secret key and the replay table shared by every link (ArduPilot's signing_streams)."""

    key: bytes
    streams: dict = field(default_factory=dict)  # (link_id, sysid, compid) -> last timestamp
    rejected: dict = field(default_factory=lambda: {"unsigned": 0, "bad_signature": 0, "replayed": 0})

    def __post_init__(self):
        if len(self.key) != 32:
            raise ValueError(f"signing key must be 32 bytes, got {len(self.key)}")

    def accept(self, msg, local_timestamp: int) -> tuple[bool, int]:
        """(accepted, new local timestamp): signature, then timestamp rules, checked in the spec's
        order; the stream's timestamp advances only for a valid signature (pymavlink's own check
        advances it before comparing the signature, so a forged packet could block a stream)."""
        if msg.get_msgId() in ACCEPT_UNSIGNED:
            return True, local_timestamp
        buf = bytes(msg.get_msgbuf())
        if len(buf) < 25 or buf[0] != 0xFD or not buf[2] & mavlink.MAVLINK_IFLAG_SIGNED:
            self.rejected["unsigned"] += 1
            return False, local_timestamp
        if hashlib.sha256(self.key + buf[:-6]).digest()[:6] != buf[-6:]:
            self.rejected["bad_signature"] += 1
            return False, local_timestamp
        ts = int.from_bytes(buf[-12:-6], "little")
        stream = (buf[-13], msg.get_srcSystem(), msg.get_srcComponent())
        last = self.streams.get(stream)
        if (last is not None and ts <= last) or (last is None and ts + NEW_STREAM_WINDOW < local_timestamp):
            self.rejected["replayed"] += 1
            return False, local_timestamp
        self.streams[stream] = ts
        return True, max(local_timestamp, ts)


class Link:
    """One MAVLink peer: parse incoming bytes, pack outgoing messages, per-link stream rates."""

    name = "link"

    def __init__(self, flavour: str):
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.mav.robust_parsing = True
        self.streams = StreamTable(flavour)
        self.closed = False
        self.bytes_dropped = 0
        self._pending = bytearray()
        self._batch: bytearray | None = None
        self.signing: SigningState | None = None
        self.param_queue: list[str] = []  # PARAM_REQUEST_LIST in progress (a new request restarts it)
        self.param_reads: list[str] = []  # PARAM_REQUEST_READs over budget, answered first as it refills
        self.param_tokens = float(PARAM_BURST)
        self.param_dropped = 0
        self._param_t = time.monotonic()

    def param_budget(self) -> int:
        """PARAM_VALUE messages this link may send now (token bucket, PARAM_RATE_HZ)."""
        now = time.monotonic()
        self.param_tokens = min(PARAM_BURST, self.param_tokens + (now - self._param_t) * PARAM_RATE_HZ)
        self._param_t = now
        return int(self.param_tokens)

    def spend_params(self, n: int) -> None:
        self.param_tokens -= n

    def set_signing(self, state: SigningState | None, link_id: int) -> None:
        """Sign everything sent and accept only validly signed messages (None: signing off)."""
        sg = self.mav.signing
        self.signing = state
        sg.secret_key = state.key if state else None
        sg.sign_outgoing = state is not None
        sg.link_id = link_id & 0xFF
        sg.timestamp = max(sg.timestamp, signing_timestamp_now())
        sg.allow_unsigned_callback = (lambda mav, msg_id: True) if state else None  # checked in parse()

    def fileno(self) -> int:  # pragma: no cover - overridden
        raise NotImplementedError

    def parse(self, data: bytes) -> list:
        try:
            msgs = self.mav.parse_buffer(data) or []
        except mavlink.MAVError:
            return []
        msgs = [m for m in msgs if m.get_type() != "BAD_DATA"]
        if self.signing is not None:
            kept = []
            for m in msgs:
                ok, self.mav.signing.timestamp = self.signing.accept(m, self.mav.signing.timestamp)
                if ok:
                    kept.append(m)
            msgs = kept
        return msgs

    def pack(self, msg) -> bytes:
        """Encode ``msg`` for this peer and advance the link's sequence number (MAVLink spec:
        seq counts every packet a component sends on a link; pymavlink's ``pack`` leaves it to the
        caller, ``MAVLink.send`` does the same increment)."""
        if self.signing is not None:  # timestamps follow the clock (spec), +1 per packet at least
            self.mav.signing.timestamp = max(self.mav.signing.timestamp, signing_timestamp_now())
        data = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.mav.total_packets_sent += 1
        self.mav.total_bytes_sent += len(data)
        return data

    def send(self, msg) -> None:
        if self.closed:
            return
        self.write(self.pack(msg))

    @contextlib.contextmanager
    def batched(self):
        """What is sent inside goes out in one write at the end: one step's telemetry as one
        segment, so the reader wakes once for it, not once per message (datagram links send each
        message as its own datagram regardless)."""
        self._batch = bytearray()
        try:
            yield self
        finally:
            data, self._batch = self._batch, None
            if data:
                self.write(bytes(data))

    def write(self, data: bytes) -> None:
        if self._batch is not None:
            self._batch += data
            return
        if self._pending:
            if len(self._pending) + len(data) > MAX_PENDING_BYTES:
                self.bytes_dropped += len(data)
                return
            self._pending += data
            self.flush()
            return
        n = self._raw_write(data)
        if n < len(data):
            self._pending += data[n:]

    def flush(self) -> None:
        if self._pending and not self.closed:
            n = self._raw_write(bytes(self._pending))
            del self._pending[:n]

    @property
    def wants_write(self) -> bool:
        return bool(self._pending)

    def _raw_write(self, data: bytes) -> int:  # pragma: no cover - overridden
        raise NotImplementedError

    def read(self) -> bytes:  # pragma: no cover - overridden
        raise NotImplementedError

    def close(self) -> None:
        self.closed = True


class TcpLink(Link):
    name = "tcp"

    def __init__(self, sock: socket.socket, flavour: str):
        super().__init__(flavour)
        self.sock = sock
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

    def fileno(self) -> int:
        return self.sock.fileno()

    def read(self) -> bytes:
        try:
            data = self.sock.recv(READ_CHUNK)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError:
            data = b""
        if not data:
            self.close()
        return data

    def _raw_write(self, data: bytes) -> int:
        try:
            return self.sock.send(data)
        except (BlockingIOError, InterruptedError):
            return 0
        except OSError:
            self.close()
            return len(data)

    def close(self) -> None:
        """Orderly close: FIN after draining what the peer already sent (unread data makes the
        kernel answer with a reset, which a client sees as an error instead of end of stream)."""
        if not self.closed:
            try:
                self.sock.shutdown(socket.SHUT_WR)
                while self.sock.recv(65536):
                    pass
            except OSError:
                pass
        super().close()
        self.sock.close()


class TcpListener:
    """``--listen tcp:HOST:PORT``: accepts any number of clients (port 0 = pick a free port)."""

    def __init__(self, addr: Address):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.sock.bind((addr.host, addr.port))
        except OSError as exc:
            self.sock.close()
            raise EndpointError(f"cannot listen on tcp:{addr.host}:{addr.port}: {exc.strerror}") from None
        self.sock.listen(8)
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]

    def fileno(self) -> int:
        return self.sock.fileno()

    def accept(self, flavour: str) -> TcpLink | None:
        try:
            conn, _ = self.sock.accept()
        except (BlockingIOError, InterruptedError):
            return None
        return TcpLink(conn, flavour)

    def close(self) -> None:
        self.sock.close()


class UdpLink(Link):
    """``--out udp:HOST:PORT`` (fixed peer, we send first, like ArduPilot --out) or
    ``--listen udp:HOST:PORT`` (we reply to whoever last sent to us, like PX4's onboard port)."""

    name = "udp"

    def __init__(self, addr: Address, flavour: str, listen: bool):
        super().__init__(flavour)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((addr.host, addr.port) if listen else (addr.host if addr.host.startswith("127.") else "", 0))
        except OSError as exc:
            self.sock.close()
            raise EndpointError(f"cannot bind udp:{addr.host}:{addr.port}: {exc.strerror}") from None
        self.sock.setblocking(False)
        self.peer = None if listen else (addr.host, addr.port)
        self.port = self.sock.getsockname()[1]

    def fileno(self) -> int:
        return self.sock.fileno()

    def read(self) -> bytes:
        try:
            data, peer = self.sock.recvfrom(65536)
        except (BlockingIOError, InterruptedError, ConnectionRefusedError):
            return b""
        except OSError:
            return b""
        if self.peer is None or self.peer != peer:
            self.peer = peer
        return data

    def send(self, msg) -> None:  # one datagram per message, never queued
        if self.peer is None or self.closed:
            return
        try:
            self.sock.sendto(self.pack(msg), self.peer)
        except (BlockingIOError, InterruptedError):
            self.bytes_dropped += 1
        except OSError:  # ECONNREFUSED etc.: nobody listening yet
            pass

    def close(self) -> None:
        super().close()
        self.sock.close()


class PtyLink(Link):
    """``--serial-pty``: a pseudo-terminal; clients open ``path`` like a serial port."""

    name = "pty"

    def __init__(self, flavour: str):
        super().__init__(flavour)
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no line discipline: a clean 8-bit serial line
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self._slave)

    def fileno(self) -> int:
        return self.master

    def read(self) -> bytes:
        try:
            return os.read(self.master, READ_CHUNK)
        except BlockingIOError:
            return b""
        except OSError as exc:
            if exc.errno == errno.EIO:  # no client on the other side
                return b""
            raise

    def _raw_write(self, data: bytes) -> int:
        try:
            return os.write(self.master, data)
        except (BlockingIOError, InterruptedError):
            return 0
        except OSError:
            return len(data)

    def write(self, data: bytes) -> None:
        # a tty buffers only a few kB: a client that does not read just loses telemetry
        n = self._raw_write(data)
        if n < len(data):
            self.bytes_dropped += len(data) - n

    def close(self) -> None:
        super().close()
        for fd in (self.master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass
