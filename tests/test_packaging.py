"""A built wheel carries what a field install needs: the profiles (by name, from any folder), their
ArduPilot parameter files and the Lua script; ``--version`` names the release."""
from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_wheel_ships_profiles_parm_files_and_the_lua_script(tmp_path):
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                        str(tmp_path / "dist"), str(ROOT)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    wheel = next((tmp_path / "dist").glob("heliflight-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    for f in ("hardware_profiles/trex250_ppc.yaml", "hardware_profiles/vario_martini2010.parm",
              "hardware_profiles/ardupilot_sitl_heli.provenance.json", "heliflight/bridge/lua/heliflight_act.lua"):
        assert f in names, f
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    code = ("from heliflight.profile import load_profile; from heliflight.bridge.setup import script_bytes; "
            "p = load_profile('trex250_ppc'); print(p.source_path); print(len(script_bytes()))")
    env = {**os.environ, "PYTHONPATH": str(site)}
    out = subprocess.run([sys.executable, "-c", code], cwd="/", env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    path, n = out.stdout.split()
    assert Path(path).is_relative_to(site) and int(n) > 1000
    v = subprocess.run([sys.executable, "-m", "heliflight", "--version"], cwd="/", env=env, capture_output=True,
                       text=True, timeout=120)
    assert v.returncode == 0 and v.stdout.strip().startswith("heliflight 0."), v.stdout + v.stderr
