"""Closed loop over MAVLink in lockstep against the SITL: the MAVLink path adds no error."""
from __future__ import annotations

import numpy as np
import pytest

from bridge_helpers import IDEAL_SERVOS, profile_with
from heliflight import sim as simmod
from heliflight.commands.demo import flight_metrics, fly_against_sitl
from heliflight.metrics import sim_metrics
from heliflight.models.wang2019 import Wang2019Params
from heliflight.profile import load_profile
from heliflight.recorder import read_record
from heliflight.scenarios import Scenario, make_scenario
from sitl.plants.wang2019 import Wang2019Plant

DURATION_S = 40.0  # climb, figure eight from 7 s, the paper's disturbances from ~19 s


def test_actuator_path_matches_offline_sim_within_5_percent(tmp_path, monkeypatch):
    """Same law, same truth plant, same reference and disturbance timing: metrics agree."""
    profile = profile_with(tmp_path, sitl=IDEAL_SERVOS)  # the offline sim has ideal actuators
    truth = {}
    rec = tmp_path / "lockstep.hfr"
    res, wall = fly_against_sitl(profile, output="actuators", lockstep=True, duration_s=DURATION_S,
                                 scenario="wang2019", record_path=str(rec), log=lambda s: None,
                                 bridge_kwargs={"slew_full_travel_s": 0.01},  # ideal servos: no slew limit
                                 on_start=lambda sim: truth.setdefault("params", sim.engine.plant.params))
    assert res.completed and res.failsafe is None and res.fallback_confirmed
    bridge = flight_metrics(res, "bbs-gpio", "wang2019", wall)

    # offline: heliflight.sim.simulate on the SITL's truth plant, from the take-over state, with the
    # SITL's disturbance clock (engine time = mission time + t0) and the bridge's mission
    base = make_scenario("wang2019")
    t0 = res.t0_tel_s
    scen = Scenario("wang2019@takeover", res.mission.trajectory, tuple(res.x[0]),
                    lambda t: base.disturbance(t + t0), base.perturb_fraction, DURATION_S)
    nominal = Wang2019Params.from_profile(profile)
    monkeypatch.setattr(simmod, "make_plant", lambda prof, rng, f, d: Wang2019Plant(truth["params"], d, nominal=nominal))
    offline = sim_metrics(simmod.simulate(profile, "bbs-gpio", scen, control_dt_s=0.01, plant_dt_s=0.0025))

    for axis in "xyz":
        b, s = bridge["rms_error_m"][axis], offline["rms_error_m"][axis]
        # 5 %, or 1 mm where the error itself is millimetres (SITL telemetry is sampled one
        # 2.5 ms physics step before its stamp: v * 2.5 ms ~ 2 mm on x)
        assert abs(b - s) <= max(0.05 * s, 1e-3), (axis, b, s)
        assert abs(bridge["max_error_m"][axis] - offline["max_error_m"][axis]) <= max(0.05 * offline["max_error_m"][axis], 2e-3)
    assert bridge["rms_error_yaw_rad"] == pytest.approx(offline["rms_error_yaw_rad"], rel=0.05)
    e3_b = np.sqrt(sum(bridge["rms_error_m"][a] ** 2 for a in "xyz"))
    e3_s = np.sqrt(sum(offline["rms_error_m"][a] ** 2 for a in "xyz"))
    assert e3_b == pytest.approx(e3_s, rel=0.05)
    assert bridge["loop"]["overruns"] == 0 and res.loop["cycles"] >= DURATION_S * 100

    r = read_record(rec)  # the record is complete and holds what the issue lists
    assert r.complete and r.meta["source"] == "sitl" and r.meta["controller"] == "bbs-gpio"
    assert r.data.shape[0] == res.t_s.size
    for name in ("obs.d_hat.d1", "truth.d.d6", "cmd.u_rad.col", "loop.latency_s", "tel.age_s", "ref.yaw_rad"):
        assert np.all(np.isfinite(r.column(name)))
    assert np.allclose(np.diff(r.column("t_s")), 0.01, atol=1e-9)  # dt from telemetry stamps
    kinds = {e["kind"] for e in r.events}
    assert {"mode", "info"} <= kinds


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_rates_output_flies_the_figure_eight_in_lockstep(flavour):
    res, wall = fly_against_sitl(load_profile("xcell60_wang2019"), output="rates",
                                 flavour=flavour, lockstep=True, duration_s=18.0, log=lambda s: None)
    assert res.completed and res.failsafe is None and res.fallback_confirmed
    m = flight_metrics(res, "bbs-gpio", "wang2019", wall)
    # the whole-run RMS is the paper's take-off transient (z error 0.52 m at t = 1 s: the reference starts
    # climbing at 1.2 m/s) and varies by a step with PX4's pre-stream; after it the tracking is tight
    assert max(m["rms_error_m"].values()) < 0.2
    after = res.t_s >= 12.0  # after the reference's y-velocity jump at 7 s (seed 000)
    assert np.max(np.abs(res.ref_pos_ned_m[after] - res.x[after, :3])) < 0.03
    assert res.fallback_mode == ("LAND" if flavour == "ardupilot" else "HOLD")  # no live pilot RC in the SITL
