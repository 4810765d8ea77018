"""Seed-002 laws on the seed-000 airframe, and the seed-000 law on the VARIO (every law, every plant).

Measured (0.02 s step): X-Cell figure eight with the paper's disturbances and +-10 % parameters
(scenario wang2019, 80 s): RMS 3-D error AFLC 31.8 mm, AADRC 13.2 mm, max tilt 0.59 / 0.69 rad
(the reference's jump in d2x/dt2 at 7 s). VARIO gust 0.5 m/s: BBS-GPIO RMS 105 mm, BBS-DO 40 mm.
"""
import numpy as np
import pytest
import yaml

from bridge_helpers import XCELL, profile_with
from heliflight.profile import load_profile
from heliflight.sim import make_scenario, simulate


def rms(res) -> float:
    return float(np.sqrt(np.mean(np.sum((res.x[:, 0:3] - res.ref_pos_ned_m) ** 2, axis=1))))


@pytest.mark.parametrize("law, bound_m", [("aflc", 0.05), ("aadrc", 0.03)])
def test_seed002_laws_fly_the_xcell_figure_eight(law, bound_m, tmp_path):
    """The paper's poles (4 x -10 1/s) on the X-Cell offline (ideal servos); the profile's own, slower
    poles are for servo dynamics and are flown through the bridge in tests/test_bridge_all_laws.py."""
    gains = {**yaml.safe_load(XCELL.read_text())["controllers"][law], "translation_poles_1_s": [-10.0] * 4}
    res = simulate(profile_with(tmp_path, controllers={law: gains}), law, make_scenario("wang2019"))
    assert not res.diverged
    assert res.duration_s == pytest.approx(80.0)
    assert rms(res) < bound_m
    assert np.max(np.abs(res.x[:, 6:8])) < 0.8


def test_bbs_gpio_flies_the_vario():
    res = simulate(load_profile("vario_martini2010"), "bbs-gpio", make_scenario("martini-gust-0.5"))
    assert not res.diverged
    assert rms(res) < 0.2
    assert np.max(np.abs(res.x[:, 6:8])) < 0.2


@pytest.mark.parametrize("law", ["aflc", "aadrc"])
def test_nan_telemetry_never_becomes_an_actuator_command(law):
    from heliflight.control.registry import make_controller
    from heliflight.trajectory import Hover
    from heliflight.types import StateEstimate

    ctrl = make_controller(law, load_profile("vario_martini2010"))
    ref = Hover((0.0, 0.0, -2.0))(0.0)
    good = StateEstimate(0.0, np.array([0.0, 0.0, -2.0]), np.zeros(3), np.zeros(3), np.zeros(3))
    assert np.all(np.isfinite(ctrl.update(good, ref, 0.02).u_rad))
    bad = StateEstimate(0.02, np.array([0.0, np.nan, -2.0]), np.zeros(3), np.zeros(3), np.zeros(3))
    with pytest.raises((FloatingPointError, np.linalg.LinAlgError)):
        ctrl.update(bad, ref, 0.02)


def test_aadrc_survives_cyclic_saturation_on_the_vario_figure_eight():
    """The figure eight's jump in d2x/dt2 at 7 s saturates the cyclic; the ESOs are fed the realised
    virtual input (anti-windup). Measured: RMS 23 mm, max tilt 0.57 rad (without: divergence at 8.1 s)."""
    res = simulate(load_profile("vario_martini2010"), "aadrc", make_scenario("wang2019"))
    assert not res.diverged
    assert np.any(res.u_sat)  # the case really exercises saturation
    assert rms(res) < 0.05


def test_sim_counts_a_law_refusing_a_command_as_divergence(monkeypatch):
    from heliflight.control import registry

    class Refuses:
        def __init__(self):
            self.law = registry.make_controller("aflc", load_profile("vario_martini2010"))

        def reset(self):
            self.law.reset()

        def update(self, est, ref, dt_s):
            if est.t_s > 0.5:
                raise FloatingPointError("non-finite actuator command")
            return self.law.update(est, ref, dt_s)

        def observer_status(self):
            return None

    monkeypatch.setitem(registry.FACTORIES, "refuses", lambda profile, name: Refuses())
    res = simulate(load_profile("vario_martini2010"), "refuses", make_scenario("martini-gust-0.3"), duration_s=2.0)
    assert res.diverged and res.duration_s == pytest.approx(0.5)
