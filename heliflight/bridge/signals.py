"""SIGTERM, SIGHUP and SIGINT during a flight: the same hand-back as a failsafe.

``handle_signals()`` (the ``fly`` command, main thread) turns SIGTERM (systemd, ``kill``) and
SIGHUP (the SSH session of a field laptop dropping) into ``Interrupted``, raised where the loop is;
SIGINT stays Python's KeyboardInterrupt. ``Bridge.run`` catches both: after take-over the
fallback mode is requested and confirmed, before it a vehicle the bridge armed on the ground is
disarmed, the record is closed; the command exits 128 + the signal number. After SIGHUP the
terminal is gone: the process's output goes to /dev/null so that a write cannot cut the hand-back
short (the record keeps every event).
"""
from __future__ import annotations

import os
import signal
import sys


class Interrupted(BaseException):
    """A termination signal arrived (BaseException: no ``except Exception`` swallows it)."""

    def __init__(self, signum: int):
        self.signum = signum
        super().__init__(signal.Signals(signum).name)

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


def _detach_output() -> None:
    devnull = open(os.devnull, "w")
    for fd in (1, 2):
        try:
            os.dup2(devnull.fileno(), fd)
        except OSError:
            pass
    sys.stdout = sys.stderr = devnull


def _raise(signum, frame) -> None:
    if signum == signal.SIGHUP:
        _detach_output()
    raise Interrupted(signum)


def handle_signals() -> None:
    """Install the handlers (main thread only; during the hand-back see ``signals_held``)."""
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _raise)


class signals_held:
    """``with signals_held():`` the hand-back runs to its end: SIGTERM and SIGINT are ignored, SIGHUP
    only detaches the output; the previous handlers come back after it (a library caller's own)."""

    SIGNALS = (signal.SIGTERM, signal.SIGHUP, signal.SIGINT)

    def __enter__(self) -> "signals_held":
        self._prev = {}
        for sig in self.SIGNALS:
            try:
                self._prev[sig] = signal.signal(sig, _detach_on_hup if sig == signal.SIGHUP else signal.SIG_IGN)
            except ValueError:  # not the main thread: nothing to hold
                break
        return self

    def __exit__(self, *exc) -> None:
        for sig, prev in self._prev.items():
            signal.signal(sig, prev)


def _detach_on_hup(signum, frame) -> None:
    _detach_output()
