"""The laws' own-model paths on their papers' airframes equal the recorded outputs within 1e-9.

tests/test_golden_outputs.py records every law on the X-Cell, where AFLC, AADRC and Zou-Huo act
through the seed-000 linear allocation. Their own input maps (the nominal VARIO model of seed 002,
the zouhuo2016 model inverse of seed 001) run only on those airframes: recorded here the same way
(a closed-loop simulation's states rounded to float32, 8 s at 50 Hz, and the outputs the law
computed from them), with the code before the laws were optimised. ``python
tests/test_golden_airframes.py`` rewrites tests/data/golden_airframes.npz (only when a law's maths
changes on purpose).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from heliflight.control.registry import make_controller  # noqa: E402
from heliflight.profile import load_profile  # noqa: E402
from heliflight.scenarios import make_scenario  # noqa: E402
from heliflight.sim import estimate_from_state, observer_d_hat, simulate  # noqa: E402
from heliflight.types import Reference  # noqa: E402

GOLDEN = Path(__file__).parent / "data" / "golden_airframes.npz"
CASES = (("vario_martini2010", "aflc", "martini-gust-0.5"), ("vario_martini2010", "aadrc", "martini-gust-0.5"),
         ("raptor90_zouhuo2016", "zouhuo", "zouhuo-circle"))
DURATION_S = 8.0
DT_S = 0.02
TOL = 1e-9
# and 1e-10 of the value: the same maths compiled by another numba/LLVM (or run as plain Python)
# differs in the last digits of large values (measured: 1.2e-9 on 37.3, numba 0.68.1)
RTOL = 1e-10


def replay(profile: str, law: str, t_s, x, ref_pos, ref_yaw) -> np.ndarray:
    """A fresh law fed the recorded estimates and references: per step u, u_unsat, rates setpoint,
    thrust, saturation flags, disturbance estimates (NaN where the law has none)."""
    ctrl = make_controller(law, load_profile(profile))
    ctrl.reset()
    rows = []
    for k in range(t_s.size):
        est = estimate_from_state(float(t_s[k]), x[k].astype(float))
        cmd = ctrl.update(est, Reference(float(t_s[k]), ref_pos[k].astype(float), ref_yaw[k].astype(float)), DT_S)
        rows.append(np.concatenate((cmd.u_rad, cmd.u_unsat_rad, cmd.rates_sp_frd_rad_s, [cmd.thrust_per_mass_m_s2],
                                    np.array(cmd.saturated, dtype=float), observer_d_hat(ctrl))))
    return np.array(rows)


def record() -> dict:
    data = {}
    for profile, law, scenario in CASES:
        sc = make_scenario(scenario)
        res = simulate(load_profile(profile), law, sc, duration_s=DURATION_S, control_dt_s=DT_S)
        refs = [sc.trajectory(float(t)) for t in res.t_s]
        key = f"{profile}/{law}"
        data[f"{key}/t_s"] = res.t_s
        data[f"{key}/x"] = res.x.astype(np.float32)
        data[f"{key}/ref_pos"] = np.array([r.pos_ned_m for r in refs]).astype(np.float32)
        data[f"{key}/ref_yaw"] = np.array([r.yaw_rad for r in refs]).astype(np.float32)
        data[f"{key}/out"] = replay(profile, law, *(data[f"{key}/{n}"] for n in ("t_s", "x", "ref_pos", "ref_yaw")))
    return data


@pytest.fixture(scope="module")
def golden():
    with np.load(GOLDEN) as z:
        return {k: z[k] for k in z.files}


@pytest.mark.parametrize("profile,law", [c[:2] for c in CASES])
def test_own_model_outputs_equal_recorded(golden, profile, law):
    key = f"{profile}/{law}"
    out = replay(profile, law, *(golden[f"{key}/{n}"] for n in ("t_s", "x", "ref_pos", "ref_yaw")))
    assert out.shape[0] == int(round(DURATION_S / DT_S)) + 1
    np.testing.assert_allclose(out, golden[f"{key}/out"], rtol=RTOL, atol=TOL, equal_nan=True, err_msg=key)


if __name__ == "__main__":
    np.savez_compressed(GOLDEN, **record())
    print(f"wrote {GOLDEN} ({GOLDEN.stat().st_size} bytes)")
