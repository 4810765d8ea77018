"""Every law's outputs, and a closed-loop simulation, equal the recorded ones within 1e-9.

The recording (tests/golden_laws.py) was made with the code before the laws and plants were
optimised; this keeps every optimisation an exact refactoring.
"""
from __future__ import annotations

import numpy as np
import pytest

from golden_laws import DT_S, DURATION_S, GOLDEN, PROFILE, SCENARIO, SIM_LAW, replay
from heliflight.control.registry import WRAPPABLE
from heliflight.profile import load_profile
from heliflight.scenarios import make_scenario
from heliflight.sim import simulate

TOL = 1e-9
# and 1e-10 of the value: the same maths compiled by another numba/LLVM (or run as plain Python)
# differs in the last digits of large values (measured: 1.2e-9 on 37.3, numba 0.68.1)
RTOL = 1e-10


@pytest.fixture(scope="module")
def golden():
    with np.load(GOLDEN) as z:
        return {k: z[k] for k in z.files}


@pytest.mark.parametrize("law", sorted(WRAPPABLE))  # the papers' laws (rateloop wraps them, recorded after)
def test_law_outputs_equal_recorded(golden, law):
    out = replay(law, golden[f"{law}/t_s"], golden[f"{law}/x"], golden[f"{law}/ref_pos"], golden[f"{law}/ref_yaw"])
    assert golden[f"{law}/t_s"].size == int(round(DURATION_S / DT_S)) + 1
    for k, v in out.items():
        np.testing.assert_allclose(v, golden[f"{law}/out_{k}"], rtol=RTOL, atol=TOL, err_msg=f"{law} {k}")


def test_simulation_equals_recorded(golden):
    res = simulate(load_profile(PROFILE), SIM_LAW, make_scenario(SCENARIO), duration_s=DURATION_S, control_dt_s=DT_S)
    np.testing.assert_allclose(res.x, golden["sim/x"], rtol=RTOL, atol=TOL)
    np.testing.assert_allclose(res.u_rad, golden["sim/u"], rtol=RTOL, atol=TOL)
