"""Cross flights: the Zou-Huo law on seed 000's X-Cell plant (through the linear-model
allocation), and the seed-000 BBS laws on the Zou-Huo Raptor-90 plant (through its linear_model).

Seed 000 figure eight with its disturbances from 20 s and +-10 % parameter uncertainty
(scenario 'wang2019', 80 s, control 50 Hz). Measured RMS position error [x, y, z]:
zouhuo on xcell60 [0.041, 0.032, 0.073] m (max 0.08, 0.22, 0.39); bbs-gpio on raptor90
[0.025, 0.030, 0.036] m (max 0.15, 0.30, 0.33); bbs-do on raptor90 [0.015, 0.028, 0.038] m.
"""
import numpy as np
import pytest

from heliflight.control.command_filter import CommandFilter
from heliflight.metrics import sim_metrics
from heliflight.profile import load_profile
from heliflight.scenarios import make_scenario
from heliflight.sim import simulate


def _fly(airframe, law, scenario="wang2019"):
    res = simulate(load_profile(airframe), law, make_scenario(scenario))
    return res, sim_metrics(res)


def test_zouhuo_flies_xcell60_figure_eight():
    res, m = _fly("xcell60_wang2019", "zouhuo")
    assert not res.diverged and res.duration_s == pytest.approx(80.0)
    assert all(v < 0.15 for v in m["rms_error_m"].values())
    assert all(v < 0.8 for v in m["max_error_m"].values())
    assert m["max_abs_roll_rad"] < 0.6


@pytest.mark.parametrize("law, rms_max", [("bbs-gpio", 0.1), ("bbs-do", 0.1)])
def test_bbs_flies_raptor90_figure_eight(law, rms_max):
    res, m = _fly("raptor90_zouhuo2016", law)
    assert not res.diverged and res.duration_s == pytest.approx(80.0)
    assert all(v < rms_max for v in m["rms_error_m"].values()), m["rms_error_m"]
    assert m["max_abs_roll_rad"] < 0.6


def test_command_filter_tracks_derivative_of_a_sine():
    f = CommandFilter(30.0, 0.9)
    dt, w = 0.01, 2.0
    errs = []
    for k in range(400):
        t = k * dt
        x1, x2 = f.update([np.sin(w * t)], dt)
        if t > 1.0:
            errs.append(abs(x2[0] - w * np.cos(w * t)))
    # second-order filter at 30 rad/s: derivative lag ~ 2 zeta w / omega_n = 0.12 rad of phase
    assert max(errs) < 0.3 * w
    assert f.update([1.0], 0.0)[1].shape == (1,)
