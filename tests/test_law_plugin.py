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


def test_a_law_from_another_package_flies(tmp_path):
    site = tmp_path / "site"
    (site / "userlaws-0.1.dist-info").mkdir(parents=True)
    (site / "userlaws.py").write_text(textwrap.dedent(LAW))
    (site / "userlaws-0.1.dist-info" / "METADATA").write_text("Metadata-Version: 2.1\nName: userlaws\nVersion: 0.1\n")
    (site / "userlaws-0.1.dist-info" / "entry_points.txt").write_text("[heliflight.laws]\ngentle-bbs = userlaws:GentleBBS\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(site)])}
    js = tmp_path / "m.json"
    r = subprocess.run([sys.executable, "-m", "heliflight", "sim", "--controller", "gentle-bbs", "--duration", "10",
                        "--json", str(js)], capture_output=True, text=True, timeout=300, env=env, cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    rows = json.loads(js.read_text())
    row = next(m for m in (rows if isinstance(rows, list) else [rows]) if m["controller"] == "gentle-bbs")
    assert not row["diverged"] and max(row["rms_error_m"].values()) < 0.1
