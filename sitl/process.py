"""``SimulatorProcess``: the SITL in its own process, as an autopilot is another computer.

In one process the SITL's thread and the bridge share the interpreter's lock, so the simulator's
steps delay the bridge's cycles (measured on a busy 2-core host: loop p99 27 ms, 148 overruns).
Here the SITL runs in a child process (``multiprocessing``, spawn) and talks MAVLink over loopback
TCP as before; its truth (rigid 12-state and the six true disturbances, for scoring only) is
published after every physics step into shared memory under a sequence lock, so reading it costs
the bridge no round trip.

    with SimulatorProcess(profile, scenario="wang2019", start="air") as sim:
        port = sim.tcp_port
        rigid12, d6 = sim.truth()
"""
from __future__ import annotations

import multiprocessing as mp
import os

import numpy as np

_N = 1 + 12 + 6  # sequence, rigid 12-state, disturbances


def _publish(buf, engine) -> None:
    buf[0] += 1.0  # odd: being written
    buf[1:13] = engine.rigid()
    buf[13:19] = list(engine.true_disturbances())
    buf[0] += 1.0


def _serve(profile, kwargs: dict, conn, buf, parent_pid: int) -> None:
    from sitl.simulator import Simulator

    sim = Simulator(profile, **kwargs)
    sim.server.on_step = lambda: _publish(buf, sim.engine)
    sim.start()
    conn.send(("ready", sim.tcp_port))
    try:
        while sim.server.running and os.getppid() == parent_pid:
            if not conn.poll(0.5):
                continue
            try:
                op, args = conn.recv()
            except EOFError:
                break
            if op == "stop":
                break
            try:
                conn.send(("ok", getattr(sim, op)(*args)))
            except Exception as exc:  # the caller re-raises it
                conn.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        sim.stop()


class SimulatorProcess:
    """``sitl.Simulator``'s arguments; the endpoints, ``truth()``, ``set_param`` and ``get_param``."""

    def __init__(self, profile, **kwargs):
        """``profile``: a name, a path or a loaded profile (the child loads it again from its file)."""
        if kwargs.get("serial_pty"):
            raise ValueError("SimulatorProcess serves TCP/UDP links; use Simulator for a pseudo-terminal")
        path = getattr(profile, "source_path", None)
        self._profile, self._kwargs = str(path) if path else profile, kwargs
        self._ctx = mp.get_context("spawn")
        self._buf = self._ctx.Array("d", _N, lock=False)
        self._proc = None
        self._conn = None
        self.tcp_port: int | None = None

    def start(self, timeout_s: float = 60.0) -> "SimulatorProcess":
        parent, child = self._ctx.Pipe()
        self._proc = self._ctx.Process(target=_serve, args=(self._profile, self._kwargs, child, self._buf, os.getpid()),
                                       name="heliflight-sitl", daemon=True)
        self._proc.start()
        child.close()
        self._conn = parent
        if not parent.poll(timeout_s):
            self.stop()
            raise RuntimeError(f"the SITL process did not start within {timeout_s:.0f} s")
        status, port = parent.recv()
        self.tcp_port = port
        return self

    def _call(self, op: str, *args):
        self._conn.send((op, args))
        if not self._conn.poll(10.0):
            raise RuntimeError(f"the SITL process did not answer {op}")
        status, value = self._conn.recv()
        if status == "error":
            raise RuntimeError(f"SITL {op}{args}: {value}")
        return value

    def set_param(self, name: str, value: float) -> None:
        self._call("set_param", name, float(value))

    def get_param(self, name: str) -> float:
        return self._call("get_param", name)

    def truth(self) -> tuple[np.ndarray, np.ndarray]:
        """(rigid12, d6) after the newest physics step (a consistent copy)."""
        buf = self._buf
        while True:
            seq = buf[0]
            vals = buf[1:_N]
            if seq == buf[0] and int(seq) % 2 == 0:
                return np.array(vals[0:12]), np.array(vals[12:18])

    def stop(self, timeout_s: float = 10.0) -> None:
        if self._proc is None:
            return
        try:
            if self._proc.is_alive():
                self._conn.send(("stop", ()))
        except (BrokenPipeError, OSError):
            pass
        self._proc.join(timeout_s)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(2.0)
        self._conn.close()
        self._proc = None

    def __enter__(self) -> "SimulatorProcess":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
