"""Wind in the offline simulation: the MAVLink SITL's model and force (sitl.wind), entering every
plant where the SITL's does (body Fd), seeded per run, and nothing at all without wind."""
from __future__ import annotations

import numpy as np
import pytest

from heliflight.cli import main
from heliflight.frames import rotation_body_to_ned
from heliflight.profile import load_profile
from heliflight.scenarios import make_scenario
from heliflight.sim import simulate, wind_for
from sitl.engine import Engine, EngineConfig
from sitl.integrate import integrate_zoh
from sitl.plants import make_plant
from sitl.wind import RHO_KG_M3, Wind, WindParams

XCELL = load_profile("xcell60_wang2019")
# a moving, banked, yawed state: the relative air velocity has all three body components
STATE = [1.0, -2.0, -5.0, 1.5, -0.5, 0.3, 0.1, -0.05, 2.0, 0.02, -0.01, 0.05]


def test_wind_from_speed_is_mean_horizontal_wind_from_the_north():
    w = WindParams.from_speed(4.0)
    assert w.mean_ned_m_s == pytest.approx((-4.0, 0.0, 0.0)) and w.gust_std_m_s == pytest.approx(0.8)
    assert WindParams.from_speed(4.0, from_deg=90.0).mean_ned_m_s == pytest.approx((0.0, -4.0, 0.0))
    assert not WindParams.from_speed(0.0).active
    # airframes without sitl.drag_area_m2: the X-Cell's 0.15 m^2 scaled by (m / 8.2 kg)^(2/3)
    assert wind_for(XCELL, 4.0).drag_area_m2 == 0.15
    assert wind_for(load_profile("trex250_ppc"), 4.0).drag_area_m2 == pytest.approx(0.15 * (0.35 / 8.2) ** (2 / 3))


def test_offline_force_is_the_sitl_force():
    """The SITL engine's wind and the offline one are the same object type and give the same force
    for the same state; the force is 0.5 rho CdA |v_rel| v_rel in body FRD."""
    params = WindParams.from_speed(6.0, from_deg=30.0, gust_fraction=0.0)
    eng = Engine(XCELL, EngineConfig(start="air", noise="none", wind_ned_m_s=params.mean_ned_m_s, gust_std_m_s=0.0))
    offline = Wind(params, 0.02, np.random.default_rng(0))
    assert type(eng.wind) is Wind
    f_sitl, f_off = eng.wind.force_frd_n(STATE), offline.force_frd_n(STATE)
    rel = np.array(params.mean_ned_m_s) - np.array(STATE[3:6])
    f_ned = 0.5 * RHO_KG_M3 * 0.15 * np.linalg.norm(rel) * rel
    expected = rotation_body_to_ned(*STATE[6:9]).T @ f_ned
    np.testing.assert_allclose(f_sitl, expected, rtol=1e-12)
    assert f_off == f_sitl


@pytest.mark.parametrize("profile, scenario, t", [
    ("xcell60_wang2019", "wang2019", 29.0), ("xcell60_wang2019", "wang2019-nominal", 29.0),
    ("raptor90_zouhuo2016", "zouhuo-compare", 29.0), ("trex250_ppc", "trex-figure8", 29.0),
    ("vario_martini2010", "martini-gust-0.5", 10.0)])  # before the gust (an inflow, not a force)
def test_external_force_enters_like_the_sitl_disturbance(profile, scenario, t):
    """Every plant: external_force_frd_n = F moves the state as adding F to the disturbance's
    force Fd does, and F = 0 leaves it bit-identical."""
    prof = load_profile(profile)
    sc = make_scenario(scenario)
    f = (1.2, -0.7, 0.4)
    u = [0.01, -0.005, 0.003, 0.002]

    def sitl_dist(tt):
        d = sc.disturbance(tt)
        return (d[0] + f[0], d[1] + f[1], d[2] + f[2], *d[3:6])

    plain = make_plant(prof, None, 0.0, sc.disturbance)
    forced = make_plant(prof, None, 0.0, sc.disturbance)
    as_sitl = make_plant(prof, None, 0.0, sitl_dist)
    x0 = plain.initial_state(STATE)
    base = integrate_zoh(plain, t, x0, u, 0.02, 0.002)
    forced.external_force_frd_n = (0.0, 0.0, 0.0)
    assert integrate_zoh(forced, t, x0, u, 0.02, 0.002) == base
    forced.external_force_frd_n = f
    np.testing.assert_allclose(integrate_zoh(forced, t, x0, u, 0.02, 0.002),
                               integrate_zoh(as_sitl, t, x0, u, 0.02, 0.002), rtol=0, atol=1e-12)
    np.testing.assert_allclose(forced(t, x0, u), as_sitl(t, x0, u), rtol=0, atol=1e-12)
    assert not np.allclose(forced(t, x0, u), plain(t, x0, u))


def test_sitl_plant_gets_the_scenario_disturbance_as_offline():
    """The SITL engine hands the scenario's disturbance to its plant unchanged (wind goes in as the
    external force): inside seed 002's gust the VARIO's dynamics are the offline plant's, the gust
    acting through the induced velocity (eq. 7), not as a force."""
    prof = load_profile("vario_martini2010")
    eng = Engine(prof, EngineConfig(scenario="martini-gust-0.5", start="air", noise="none"))
    offline = make_plant(prof, None, 0.0, make_scenario("martini-gust-0.5").disturbance)
    x0 = offline.initial_state(STATE)
    u = [0.01, -0.005, 0.003, 0.002]
    np.testing.assert_array_equal(eng.plant(29.0, x0, u), offline(29.0, x0, u))
    no_gust = make_plant(prof, None, 0.0, None)
    assert not np.allclose(eng.plant(29.0, x0, u), no_gust(29.0, x0, u))


def test_zero_wind_is_no_wind_and_gusts_follow_the_seed():
    sc = make_scenario("wang2019")
    run = lambda seed, wind: simulate(XCELL, "bbs-gpio", sc, seed=seed, duration_s=6.0, wind=wind)
    calm = run(0, None)
    np.testing.assert_array_equal(run(0, WindParams.from_speed(0.0)).x, calm.x)
    w = wind_for(XCELL, 6.0)
    a, b, c = run(0, w), run(0, w), run(1, w)
    np.testing.assert_array_equal(a.x, b.x)  # deterministic per seed
    assert not np.array_equal(a.x, calm.x)
    # another seed: other parameters and other gusts; the wind's own stream differs too
    g0, g1 = Wind(w, 0.02, np.random.default_rng([0, 2])), Wind(w, 0.02, np.random.default_rng([1, 2]))
    g0.step(), g1.step()
    assert g0.gust_ned_m_s != g1.gust_ned_m_s and not np.array_equal(a.x, c.x)
    # the recorded true disturbances include the drag: d3 (u') from the north-south wind
    assert np.max(np.abs(a.d_true[:, 2] - calm.d_true[:, 2])) > 0.05


def test_steady_wind_drifts_the_airframe_downwind():
    """From the north, no gusts, no law correction large enough at first: the helicopter is pushed
    south (-x NED) relative to the calm flight within the first second."""
    sc = make_scenario("wang2019-nominal")
    w = WindParams.from_speed(10.0, gust_fraction=0.0)
    calm = simulate(XCELL, "bbs-do", sc, duration_s=1.0)
    windy = simulate(XCELL, "bbs-do", sc, duration_s=1.0, wind=w)
    dx = windy.x[-1, 0] - calm.x[-1, 0]
    # 0.5 rho CdA V^2 / m = 0.56 m/s^2 south: about 0.28 m in 1 s before the law reacts
    assert -0.3 < dx < -0.01 and abs(windy.x[-1, 1] - calm.x[-1, 1]) < abs(dx)


@pytest.mark.parametrize("argv, says", [
    (["--wind-m-s", "30"], "--wind-m-s must be in [0, 25] m/s"),
    (["--wind-m-s", "nan"], "--wind-m-s must be in"),
    (["--wind-m-s", "2", "--wind-from-deg", "360"], "--wind-from-deg must be in [0, 360)"),
])
def test_sim_bad_wind_is_one_line(capsys, argv, says):
    assert main(["sim", "--duration", "1", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0]


def test_sim_wind_flag(capsys):
    assert main(["sim", "--duration", "2", "--wind-m-s", "5", "--wind-from-deg", "90"]) == 0
    assert "wind 5 m/s from 90 deg" in capsys.readouterr().out


def test_plant_without_external_force_is_a_no_wind_cell(monkeypatch):
    """A plant that cannot take the force is refused for that cell (status 'no wind'), not a crash."""
    from heliflight import sim
    from heliflight.compare import RunSpec, aggregate, run_one

    class ForceBlind:  # the real plant, minus the external-force input
        def __init__(self, plant):
            self._p = plant

        def __getattr__(self, name):
            if name == "external_force_frd_n":
                raise AttributeError(name)
            return getattr(self._p, name)

        def __call__(self, t, x, u):
            return self._p(t, x, u)

    real = sim.make_plant
    monkeypatch.setattr(sim, "make_plant", lambda *a: ForceBlind(real(*a)))
    spec = RunSpec("bbs-gpio", str(XCELL.source_path), "wang2019", 0, 1.0, 0.1, wind_m_s=4.0)
    res = run_one(spec)
    assert res.status == "no wind" and "takes no external force" in res.message
    assert run_one(RunSpec("bbs-gpio", str(XCELL.source_path), "wang2019", 0, 1.0, 0.1)).status == "ok"
    assert aggregate([res])[0]["status"] == "no wind"
