"""Shared helpers of the bridge tests: profiles and SITL runs."""
from __future__ import annotations

from pathlib import Path

import yaml

from heliflight.profile import PROFILE_DIR, load_profile

XCELL = PROFILE_DIR / "xcell60_wang2019.yaml"


def profile_with(tmp_path: Path, name: str = "variant.yaml", **sections):
    """The X-Cell profile with some sections replaced/merged (e.g. sitl={...}, envelope={...})."""
    raw = yaml.safe_load(XCELL.read_text())
    for key, val in sections.items():
        if isinstance(val, dict) and isinstance(raw.get(key), dict):
            raw[key] = {**raw[key], **val}
        else:
            raw[key] = val
    path = tmp_path / name
    path.write_text(yaml.safe_dump(raw))
    return load_profile(path)


IDEAL_SERVOS = {"servo_delay_s": 0.0, "servo_lag_s": 0.0, "servo_rate_norm_s": 1.0e5}


class BlackholeRelay:
    """A loopback TCP relay between a client and a server port that can drop everything, both ways,
    for a while (a radio link gone silent) and then carry on, the connection kept."""

    def __init__(self, server_port: int):
        import socket
        import threading

        self._socket, self._threading = socket, threading
        self.srv = socket.create_server(("127.0.0.1", 0))
        self.port = self.srv.getsockname()[1]
        self.server_port = server_port
        self.dropping = False
        threading.Thread(target=self._serve, daemon=True).start()

    def blackhole(self, seconds: float) -> None:
        self.dropping = True
        self._threading.Timer(seconds, lambda: setattr(self, "dropping", False)).start()

    def _serve(self) -> None:
        client, _ = self.srv.accept()
        server = self._socket.create_connection(("127.0.0.1", self.server_port))
        self._threading.Thread(target=self._pipe, args=(client, server), daemon=True).start()
        self._pipe(server, client)

    def _pipe(self, src, dst) -> None:
        try:
            while True:
                data = src.recv(65536)
                if not data:
                    break
                if not self.dropping:
                    dst.sendall(data)
        except OSError:
            pass
        finally:
            for s in (src, dst):
                try:
                    s.close()
                except OSError:
                    pass
