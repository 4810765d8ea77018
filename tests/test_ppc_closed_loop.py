"""Seed 003 in closed loop: position errors inside the prescribed envelope rho(t) at all times while
the inputs respect their limits (the paper's claim), on the T-REX 250 and on the seed-000 plant.

trex-figure8: seed 000's climbing figure eight scaled to the T-REX (x 3 m, y 1.8 m, climb 2 m),
psi(0) = pi/12 against a zero yaw reference, +-10 % plant parameters (Monte Carlo seeds), seed 000's
six disturbances from 20 s at equal accelerations, 80 s, control at 50 Hz.
"""
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from heliflight.cli import main
from heliflight.control.registry import make_controller
from heliflight.profile import load_profile
from heliflight.scenarios import make_scenario
from heliflight.sim import estimate_from_state, simulate

_cache = {}


def fly(profile_name_or_path, scenario, seed=0, x0_offset=None):
    key = (str(profile_name_or_path), scenario.name, seed, x0_offset)
    if key not in _cache:
        prof = load_profile(profile_name_or_path)
        if x0_offset is not None:
            scenario = dataclasses.replace(scenario, x0=tuple(np.add(scenario.x0, x0_offset + (0.0,) * 9)))
        res = simulate(prof, "ppc", scenario, seed=seed)
        # the envelope the law prescribes (time origin and any widening of rho0 at its first update)
        ctrl = make_controller("ppc", prof)
        ctrl.update(estimate_from_state(0.0, res.x[0]), scenario.trajectory(0.0), 0.02)
        rho = np.array([ctrl.envelope_m(t) for t in res.t_s])
        rho_yaw = np.array([ctrl.rho_yaw.derivs(t)[0][0] for t in res.t_s])
        _cache[key] = (prof, res, rho, rho_yaw, ctrl)
    return _cache[key]


def errors(res):
    e = np.abs(res.x[:, 0:3] - res.ref_pos_ned_m)
    e_yaw = np.abs((res.x[:, 8] - res.ref_yaw_rad + math.pi) % (2 * math.pi) - math.pi)
    return e, e_yaw


def assert_inside_limits(prof, res):
    assert np.all(res.u_rad >= prof.u_min_rad - 1e-12)
    assert np.all(res.u_rad <= prof.u_max_rad + 1e-12)


@pytest.mark.parametrize("seed", [0, 1])
def test_trex_figure8_errors_inside_prescribed_envelope(seed):
    prof, res, rho, rho_yaw, _ = fly("trex250_ppc", make_scenario("trex-figure8"), seed)
    assert not res.diverged and res.duration_s == pytest.approx(80.0)
    e, e_yaw = errors(res)
    assert np.all(e < rho), (e / rho).max(axis=0)  # at every sample, every axis
    assert np.all(e_yaw < rho_yaw)
    # measured (seed 0): max |e|/rho = 0.09, 0.19, 0.08; RMS error 6, 7, 9 mm
    assert (e / rho).max() < 0.5
    assert np.all(np.sqrt(np.mean(e**2, axis=0)) < 0.03)
    assert_inside_limits(prof, res)
    assert max(np.abs(res.x[:, 6]).max(), np.abs(res.x[:, 7]).max()) < math.pi / 2  # Assumption 3


def test_trex_saturated_inputs_and_initial_offset_keep_the_envelope(tmp_path):
    """Cyclic limited to +-0.006 rad (4 % of the airframe's) and collective to +-0.02 rad, start 1.2 m,
    0.8 m, 0.6 m off the reference: rho0_x is widened to 1.2/0.9 m, the law saturates, and the errors
    still stay inside rho(t) while the applied inputs never leave the limits."""
    text = Path(load_profile("trex250_ppc").source_path).read_text()
    text = text.replace("input_min_rad: [-0.17, -0.14, -0.14, -0.35]", "input_min_rad: [-0.02, -0.006, -0.006, -0.35]")
    text = text.replace("input_max_rad: [0.12, 0.14, 0.14, 0.35]", "input_max_rad: [0.02, 0.006, 0.006, 0.35]")
    path = tmp_path / "trex_tight.yaml"
    path.write_text(text)
    prof, res, rho, rho_yaw, ctrl = fly(path, make_scenario("trex-figure8"), 0, x0_offset=(1.2, -0.8, 0.6))
    assert ctrl.envelope_m(0.0) == pytest.approx([1.2 / 0.9, 1.0, 1.0])
    assert not res.diverged
    e, e_yaw = errors(res)
    assert np.all(e < rho), (e / rho).max(axis=0)
    assert np.all(e_yaw < rho_yaw)
    assert res.u_sat[:, 1:3].any(), "the test must exercise saturation"
    assert_inside_limits(prof, res)
    assert np.all(np.abs(res.u_rad[:, 1:3]) <= 0.006 + 1e-12)
    # the observers are told the applied (saturated) input: no windup of the estimates while saturated
    sat = res.u_sat.any(axis=1)
    assert np.all(np.abs(res.d_hat[sat]) <= np.abs(res.d_true).max(axis=0) + 0.2)


def test_ppc_flies_seed000_plant_on_the_figure_eight():
    """The X-Cell of seed 000 on its own paper scenario (climbing figure eight, disturbances from 20 s,
    +-10 % parameters): same envelope claim; measured RMS 9, 25, 26 mm, max |e|/rho 0.33."""
    prof, res, rho, rho_yaw, _ = fly("xcell60_wang2019", make_scenario("wang2019"), 0)
    assert not res.diverged and res.duration_s == pytest.approx(80.0)
    e, e_yaw = errors(res)
    assert np.all(e < rho)
    assert np.all(e_yaw < rho_yaw)
    assert np.all(np.sqrt(np.mean(e**2, axis=0)) < 0.06)
    late = res.t_s >= 30.0
    assert e[late].max() < 0.1
    assert_inside_limits(prof, res)
    # the disturbance estimates (RBF + NDO, seed-000 names) follow the true lumped disturbances
    err = res.d_hat[late] - res.d_true[late]
    assert np.all(np.sqrt(np.mean(err**2, axis=0)) < 0.5 * np.sqrt(np.mean(res.d_true[late] ** 2, axis=0)))


def test_selectable_in_heliflight_sim(tmp_path, capsys):
    out = tmp_path / "m.json"
    rc = main(["sim", "--controller", "ppc", "--airframe", "trex250_ppc", "--scenario", "trex-figure8",
               "--duration", "10", "--json", str(out)])
    assert rc == 0
    m = json.loads(out.read_text())
    m = m[0] if isinstance(m, list) else m
    assert m["controller"] == "ppc" and not m["diverged"]
    assert max(m["max_error_m"].values()) < 0.2


@pytest.mark.parametrize(
    "profile, scenario, bound",
    [
        # VARIO, 0.5 m/s vertical gust (seed 002): measured max |e|/rho 0.01, 0.02, 0.20
        ("vario_martini2010", "martini-gust-0.5", 0.3),
        # Raptor 90, 7 m initial offset and a 90-deg turn of the 2 m/s reference at 10 s (seed 001):
        # rho0 is widened to the offset; measured max |e|/rho 0.91, 0.97, 0.91, max tilt 0.44 rad
        ("raptor90_zouhuo2016", "zouhuo-compare", 1.0),
    ],
)
def test_ppc_flies_the_other_papers_plants_inside_its_envelope(profile, scenario, bound):
    prof, res, rho, rho_yaw, _ = fly(profile, make_scenario(scenario), 0)
    assert not res.diverged
    e, _ = errors(res)
    assert np.all(e < bound * rho), (e / rho).max(axis=0)
    assert_inside_limits(prof, res)
    assert np.abs(res.x[:, 6:8]).max() < 0.6
