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
