"""A recorded autopilot conversation as the bridge's message source: a ``.tlog`` replayed at its own
timestamps on a virtual clock.

``ReplaySource(path)`` stands where the socket or serial port is (``Link(..., source=...)``): the
autopilot's messages arrive when the virtual clock reaches their recorded time (relative to the
first), a wait on the link (``select``) moves the clock on, and what the bridge sends is decoded
and kept in ``sent`` (time, message) instead of reaching an autopilot. The bridge runs on
``source.clock``, so a recorded start-up, flight or hand-back replays in milliseconds and the same
way every time. A recorded COMMAND_ACK waits for the command it answers (the replayed bridge may
ask a little later than the recorded one did); after the answer to a decision (a mode change, arming,
take-off) nothing passes until the replay has made it too, since what follows is its consequence.
After the last message the link is silent, or closed by the autopilot (``end="close"``).

Record one with ``heliflight fly --tlog F`` (the autopilot's messages as received, pymavlink's tlog:
8-byte big-endian microseconds then the frame).
"""
from __future__ import annotations

from pathlib import Path

from pymavlink import mavutil

mavlink = mavutil.mavlink
# commands the bridge sends on a decision (mode, arm/disarm, take-off): the recording after their
# answer is their consequence (a HEARTBEAT in the new mode), so it waits until the replay asks too
BARRIER_COMMANDS = frozenset({mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
                              mavlink.MAV_CMD_NAV_TAKEOFF})


def read_tlog(path: str | Path) -> list[tuple[float, bytes, int | None]]:
    """(seconds from the first message, frame bytes, the command a COMMAND_ACK answers or None) of
    every message in a tlog."""
    m = mavutil.mavlink_connection(str(path), dialect="ardupilotmega", robust_parsing=True)
    out: list[tuple[float, bytes]] = []
    t0 = None
    try:
        while True:
            msg = m.recv_msg()
            if msg is None:
                break
            if msg.get_type() == "BAD_DATA":
                continue
            t0 = msg._timestamp if t0 is None else t0
            acked = msg.command if msg.get_type() == "COMMAND_ACK" else None
            out.append((msg._timestamp - t0, bytes(msg.get_msgbuf()), acked))
    finally:
        m.close()
    return out


class ReplaySource(mavutil.mavfile):
    """A pymavlink ``mavfile`` over a recording (see the module docstring)."""

    def __init__(self, path: str | Path, source_system: int, source_component: int, start_s: float = 0.0,
                 end: str = "silence"):
        """``end``: what the link does after the last message: "silence" (nothing more arrives: the
        recording stopped with the bridge that made it) or "close" (the autopilot closed it)."""
        if end not in ("silence", "close"):
            raise ValueError(f"end must be 'silence' or 'close', got {end!r}")
        self.end = end
        self.frames = read_tlog(path)
        if not self.frames:
            raise ValueError(f"{path}: no MAVLink messages")
        mavutil.mavfile.__init__(self, None, str(path), source_system=source_system, source_component=source_component)
        self.t_s = float(start_s)
        self._next = 0
        self._pending = b""
        self.sent: list[tuple[float, object]] = []
        self._decoder = mavlink.MAVLink(None)
        self._decoder.robust_parsing = True
        self._asked: dict[int, int] = {}  # commands sent and not yet answered
        self._held: dict[int, list[bytes]] = {}  # answers recorded before this replay asked
        self._barrier: tuple[int, bytes] | None = None  # a decision's answer not yet asked: nothing passes it
        self.closed = False

    # -- the clock the bridge runs on --
    def clock(self) -> float:
        return self.t_s

    # -- mavfile --
    def recv(self, n=None) -> bytes:
        while self._barrier is None and self._next < len(self.frames) and self.frames[self._next][0] <= self.t_s:
            _, frame, acked = self.frames[self._next]
            self._next += 1
            if acked is not None and not self._asked.get(acked):
                if acked in BARRIER_COMMANDS:  # what follows is the command's consequence: all of it waits
                    self._barrier = (acked, frame)
                    break
                self._held.setdefault(acked, []).append(frame)  # an answer waits for its question
                continue
            if acked is not None:
                self._asked[acked] -= 1
            self._pending += frame
        if not self._pending:
            if self._next >= len(self.frames) and self.end == "close":
                raise ConnectionResetError("the recording ended")
            return b""
        n = len(self._pending) if n is None else max(int(n), 1)
        out, self._pending = self._pending[:n], self._pending[n:]
        return out

    def select(self, timeout: float) -> bool:
        """Move the clock on by ``timeout``, or to the next message if it comes sooner."""
        nxt = self.frames[self._next][0] if self._next < len(self.frames) and self._barrier is None else float("inf")
        self.t_s = max(self.t_s, min(self.t_s + max(timeout, 0.0), nxt))
        return nxt <= self.t_s

    def write(self, buf) -> None:
        for msg in self._decoder.parse_buffer(bytes(buf)) or []:
            self.sent.append((self.t_s, msg))
            if msg.get_type() in ("COMMAND_LONG", "COMMAND_INT"):
                held = self._held.get(msg.command)
                if self._barrier is not None and self._barrier[0] == msg.command:
                    self._pending += self._barrier[1]
                    self._barrier = None
                elif held:
                    self._pending += held.pop(0)
                else:
                    self._asked[msg.command] = self._asked.get(msg.command, 0) + 1

    def close(self) -> None:
        self.closed = True

    def sent_of(self, type_name: str) -> list[tuple[float, object]]:
        return [(t, m) for t, m in self.sent if m.get_type() == type_name]
