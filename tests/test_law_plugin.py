"""A user's package adds a law through the ``heliflight.laws`` entry point, without editing heliflight:
an installed distribution (its dist-info on the path) whose law then flies ``heliflight sim``."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

LAW = '''
from heliflight.control.bbs import BBSController
from heliflight.schema import Map, Num


class GentleBBS(BBSController):
    """The X-Cell's BBS+GPIO with its position gain scaled (a user's own law)."""

    GAINS = Map({"scale": Num(0.1, 2.0, required=False, default=1.0)})

    @classmethod
    def from_profile(cls, profile, name):
        return BBSController.from_profile(profile, "bbs-gpio")
'''


def _user_package(tmp_path: Path, module: str, source: str, entry: str) -> dict:
    """An installed distribution ``module`` (its dist-info on the path) with one ``heliflight.laws``
    entry point; returns the environment that has it on the path."""
    site = tmp_path / "site"
    (site / f"{module}-0.1.dist-info").mkdir(parents=True)
    (site / f"{module}.py").write_text(textwrap.dedent(source))
    (site / f"{module}-0.1.dist-info" / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {module}\nVersion: 0.1\n")
    (site / f"{module}-0.1.dist-info" / "entry_points.txt").write_text(f"[heliflight.laws]\n{entry}\n")
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(site)])}


def test_a_law_from_another_package_flies(tmp_path):
    env = _user_package(tmp_path, "userlaws", LAW, "gentle-bbs = userlaws:GentleBBS")
    js = tmp_path / "m.json"
    r = subprocess.run([sys.executable, "-m", "heliflight", "sim", "--controller", "gentle-bbs", "--duration", "10",
                        "--json", str(js)], capture_output=True, text=True, timeout=300, env=env, cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    rows = json.loads(js.read_text())
    row = next(m for m in (rows if isinstance(rows, list) else [rows]) if m["controller"] == "gentle-bbs")
    assert not row["diverged"] and max(row["rms_error_m"].values()) < 0.1


SLOW_LAW = '''
import time

from heliflight.control.bbs import BBSController
from heliflight.schema import Map, Num


class SlowBBS(BBSController):
    """BBS+GPIO that needs 3 ms of this computer per update (a heavy law of a user's own)."""

    GAINS = Map({"scale": Num(0.1, 2.0, required=False, default=1.0)})

    @classmethod
    def from_profile(cls, profile, name):
        law = BBSController.from_profile(profile, "bbs-gpio")
        law.__class__ = cls
        return law

    def update(self, est, ref, dt_s):
        t_end = time.perf_counter() + 0.003
        while time.perf_counter() < t_end:
            pass
        return super().update(est, ref, dt_s)
'''


def test_a_law_this_computer_cannot_run_at_the_rate_is_refused_before_arming(tmp_path):
    """3 ms per update at 400 Hz (2.5 ms period): refused before arming, with the measured time and the fix."""
    from sitl.simulator import Simulator

    env = _user_package(tmp_path, "slowlaws", SLOW_LAW, "slow-bbs = slowlaws:SlowBBS")
    with Simulator("xcell60_wang2019", flavour="ardupilot", noise="none", latency_s=0.0) as sim:
        r = subprocess.run([sys.executable, "-m", "heliflight", "fly", "--profile", "xcell60_wang2019", "--connect",
                            f"tcp:127.0.0.1:{sim.tcp_port}", "--mission", "hover", "--controller", "slow-bbs",
                            "--rate", "400", "--arm", "--takeoff-alt", "5", "--virtual-rc"],
                           capture_output=True, text=True, timeout=180, env=env, cwd=tmp_path)
        armed = sim.autopilot.armed
    out = r.stdout + r.stderr
    assert r.returncode == 2 and "Traceback" not in out, out[-3000:]
    assert "this computer cannot hold 400 Hz: the law's update (slow-bbs) takes" in out and "lower --rate" in out
    assert not armed
