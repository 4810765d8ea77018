"""Recorded input sequences and the laws' outputs on them (tests/data/golden_laws.npz).

The inputs are the states of a closed-loop simulation of each law (seed 000's early-disturbance
scenario on the X-Cell, 12 s at 50 Hz, so the disturbances from 8 s are in), rounded to float32 so
that they are stored exactly; the outputs are what the law computed from them when the file was
written. ``python tests/golden_laws.py`` rewrites the file (only when a law's maths changes on
purpose).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from heliflight.control.registry import FACTORIES, make_controller  # noqa: E402
from heliflight.profile import load_profile  # noqa: E402
from heliflight.scenarios import make_scenario  # noqa: E402
from heliflight.sim import estimate_from_state, observer_d_hat, simulate  # noqa: E402
from heliflight.types import Reference  # noqa: E402

GOLDEN = Path(__file__).parent / "data" / "golden_laws.npz"
PROFILE = "xcell60_wang2019"
SCENARIO = "wang2019-early"
DURATION_S = 12.0
DT_S = 0.02
SIM_LAW = "bbs-gpio"  # its whole simulated state history is stored too


def replay(law: str, t_s: np.ndarray, x: np.ndarray, ref_pos: np.ndarray, ref_yaw: np.ndarray) -> dict:
    """Feed the recorded estimates and references to a fresh law; its outputs per step."""
    ctrl = make_controller(law, load_profile(PROFILE))
    ctrl.reset()
    n = t_s.size
    out = {k: np.zeros((n, m)) for k, m in (("u", 4), ("u_unsat", 4), ("rates_sp", 3), ("thrust", 1),
                                            ("sat", 4), ("d_hat", 6))}
    for k in range(n):
        est = estimate_from_state(float(t_s[k]), x[k].astype(float))
        ref = Reference(float(t_s[k]), ref_pos[k].astype(float), ref_yaw[k].astype(float))
        cmd = ctrl.update(est, ref, DT_S)
        out["u"][k] = cmd.u_rad
        out["u_unsat"][k] = cmd.u_unsat_rad
        out["rates_sp"][k] = cmd.rates_sp_frd_rad_s
        out["thrust"][k] = cmd.thrust_per_mass_m_s2
        out["sat"][k] = cmd.saturated
        out["d_hat"][k] = observer_d_hat(ctrl)
    return out


def record() -> dict:
    prof = load_profile(PROFILE)
    sc = make_scenario(SCENARIO)
    data = {}
    for law in sorted(FACTORIES):
        res = simulate(prof, law, sc, duration_s=DURATION_S, control_dt_s=DT_S)
        t = res.t_s
        refs = [sc.trajectory(float(tk)) for tk in t]
        x = res.x.astype(np.float32)
        rp = np.array([r.pos_ned_m for r in refs]).astype(np.float32)
        ry = np.array([r.yaw_rad for r in refs]).astype(np.float32)
        data[f"{law}/t_s"], data[f"{law}/x"], data[f"{law}/ref_pos"], data[f"{law}/ref_yaw"] = t, x, rp, ry
        for k, v in replay(law, t, x, rp, ry).items():
            data[f"{law}/out_{k}"] = v
        if law == SIM_LAW:
            data["sim/x"] = res.x
            data["sim/u"] = res.u_rad
    return data


if __name__ == "__main__":
    np.savez_compressed(GOLDEN, **record())
    print(f"wrote {GOLDEN} ({GOLDEN.stat().st_size} bytes)")
