"""``Simulator``: the SITL as a Python object (in-process background thread) for tests and demos.

    with Simulator("xcell60_wang2019", flavour="px4", lockstep=True, noise="none") as sim:
        port = sim.tcp_port          # connect any MAVLink client to tcp:127.0.0.1:port
        ...
        sim.true_state()             # rigid 12-state [pos_ned, vel_ned, euler, rates_frd]

``inject`` offers what tests need from a "pilot" or a broken link: ``stop_heartbeats``,
``drop_telemetry``, ``mode`` (switch mode as the pilot would), ``disarm`` (kill switch).
"""
from __future__ import annotations

import threading
from pathlib import Path

import numpy as np

from heliflight.profile import AirframeProfile, load_profile
from sitl.engine import DEFAULT_HOME, Engine, EngineConfig
from sitl.server import Server


class Simulator:
    def __init__(
        self,
        profile: AirframeProfile | str | Path = "xcell60_wang2019",
        flavour: str = "ardupilot",
        listen=("tcp:127.0.0.1:0",),
        out=(),
        serial_pty: bool = False,
        lockstep: bool = False,
        lockstep_dt_s: float = 0.01,
        speedup: float = 1.0,
        scenario: str = "hover",
        noise: str = "default",
        latency_s: float | None = None,
        seed: int = 0,
        home: tuple[float, float, float] = DEFAULT_HOME,
        start: str = "ground",
        wind_ned_m_s: tuple[float, float, float] | None = None,
        gust_std_m_s: float | None = None,
        ekf_warmup_s: float = 2.0,
        factory_params: bool = False,
        fs_dir: str | Path | None = None,
        rate_loop: str = "firmware",
        signing_key: bytes | None = None,
        pacing: str = "sleep",
    ):
        if not isinstance(profile, AirframeProfile):
            profile = load_profile(profile)
        self.profile = profile
        cfg = EngineConfig(flavour=flavour, scenario=scenario, noise=noise, latency_s=latency_s, seed=seed,
                           home=tuple(home), start=start, wind_ned_m_s=wind_ned_m_s, gust_std_m_s=gust_std_m_s,
                           ekf_warmup_s=ekf_warmup_s, factory_params=factory_params,
                           fs_dir=None if fs_dir is None else str(fs_dir), rate_loop=rate_loop)
        self.engine = Engine(profile, cfg)
        self.server = Server(self.engine, listen=tuple(listen), out=tuple(out), serial_pty=serial_pty,
                             lockstep=lockstep, lockstep_dt_s=lockstep_dt_s, speedup=speedup, pacing=pacing,
                             signing_key=signing_key)
        self._thread: threading.Thread | None = None

    # -- life cycle -----------------------------------------------------------------------

    def start(self) -> "Simulator":
        if self._thread is None:
            self._thread = threading.Thread(target=self.server.run, name="heliflight-sitl", daemon=True)
            self._thread.start()
            while not self.server.running and self._thread.is_alive():
                threading.Event().wait(0.001)
        return self

    def stop(self) -> None:
        self.server.running = False
        if self._thread is not None:
            try:
                self.server.call(lambda: None)
            except Exception:
                pass
            self._thread.join(timeout=5.0)
            self._thread = None
        self.server.close()

    def run_forever(self) -> None:
        """Run in the calling thread until ``stop()`` or Ctrl-C (the CLI)."""
        self.server.run()

    def __enter__(self) -> "Simulator":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # -- endpoints --------------------------------------------------------------------------

    @property
    def tcp_port(self) -> int | None:
        return self.server.tcp_port

    @property
    def udp_ports(self) -> list[int]:
        return list(self.server.udp_ports)

    @property
    def pty_path(self) -> str | None:
        return self.server.pty.path if self.server.pty else None

    # -- truth for scoring ----------------------------------------------------------------------

    @property
    def time_s(self) -> float:
        return self.engine.t_us * 1e-6

    def true_state(self) -> np.ndarray:
        return np.array(self.server.call(self.engine.rigid))

    def true_disturbances(self) -> np.ndarray:
        return np.asarray(self.server.call(self.engine.true_disturbances))

    @property
    def autopilot(self):
        """The autopilot state machine (read it; change it only through ``call``/``inject``)."""
        return self.engine.autopilot

    def call(self, fn):
        """Run ``fn()`` inside the simulation thread between steps and return its result."""
        return self.server.call(fn)

    def set_param(self, name: str, value: float) -> None:
        if not self.server.call(lambda: self.engine.autopilot.param_set(name, float(value))):
            raise KeyError(f"unknown parameter {name!r} for flavour {self.engine.autopilot.flavour}")

    def get_param(self, name: str) -> float:
        return self.engine.autopilot.params[name]

    def inject(self, event: str, value=True) -> None:
        """Test hooks: stop_heartbeats, drop_telemetry (bool), mode (name), disarm."""
        ap = self.engine.autopilot
        srv = self.server
        if event == "stop_heartbeats":
            fn = lambda: setattr(srv, "heartbeats", not value)  # noqa: E731
        elif event == "drop_telemetry":
            fn = lambda: setattr(srv, "drop_telemetry", bool(value))  # noqa: E731
        elif event == "mode":
            if value not in ap.modes:
                raise ValueError(f"unknown mode {value!r}; available: {sorted(ap.modes)}")
            fn = lambda: ap.set_mode(ap.modes[value])  # noqa: E731
        elif event == "disarm":
            fn = lambda: ap.arm(False, force=True)  # noqa: E731
        else:
            raise ValueError(f"unknown inject event {event!r}")
        srv.call(fn)


class SpawnedSimulator:
    """A ``heliflight sitl`` subprocess; endpoints parsed from what it prints."""

    def __init__(self, proc, tcp_port: int | None, pty_path: str | None):
        self.proc = proc
        self.tcp_port = tcp_port
        self.pty_path = pty_path

    def stop(self, timeout_s: float = 10.0) -> int:
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            return self.proc.wait(timeout=timeout_s)
        finally:
            for f in (self.proc.stdout, self.proc.stderr):
                if f:
                    f.close()

    def __enter__(self) -> "SpawnedSimulator":
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def spawn(*cli_args: str, timeout_s: float = 20.0) -> SpawnedSimulator:
    """Start ``python -m heliflight sitl --listen tcp:127.0.0.1:0 *cli_args`` as a subprocess."""
    import os
    import subprocess
    import sys
    import time

    root = str(Path(__file__).resolve().parent.parent)
    env = dict(os.environ)
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    args = list(cli_args)
    if "--listen" not in args:
        args = ["--listen", "tcp:127.0.0.1:0", *args]
    proc = subprocess.Popen([sys.executable, "-m", "heliflight", "sitl", *args], env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    tcp_port, pty_path = None, None
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            err = proc.stderr.read()
            proc.wait()
            raise RuntimeError(f"heliflight sitl exited: {err.strip()}")
        if "TCP server:" in line:
            tcp_port = int(line.split("TCP server:")[1].split()[0].rsplit(":", 1)[1])
        if "serial pty:" in line:
            pty_path = line.split("serial pty:")[1].strip()
        if tcp_port is not None and ("--serial-pty" not in args or pty_path):
            return SpawnedSimulator(proc, tcp_port, pty_path)
    proc.terminate()
    raise RuntimeError("heliflight sitl did not report its endpoints in time")
