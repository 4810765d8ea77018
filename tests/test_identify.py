"""`heliflight identify`: fits recover known parameters; the firmware's rate loop from the shared log."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from heliflight.bridge.excitation import ExcitedLaw, make_excitation, parse_axes
from heliflight.bridge.missions import MissionError, make_mission
from heliflight.cli import main
from heliflight.control.rateloop import angle_loop_phase_margin_deg, max_attitude_gain, zoh_second_order
from heliflight.identify.data import Channel, find_manoeuvres
from heliflight.identify.fit import (fit_angular, fit_heave, fit_rate_loop, simulate_heave, simulate_rate_loop,
                                     vaf_pct)
from heliflight.profile import load_profile

DATA = Path(__file__).parent / "data"
FW_BIN = DATA / "ardupilot_heli_sitl_flight.bin"


def _doublet_3211(t0: float, amp: float):
    """Command breakpoints of a doublet then a 3-2-1-1 (as the identify mission flies them)."""
    exc = make_excitation(("roll",), {"roll": amp})
    ts, vs = [0.0], [0.0]
    for p in exc.pulses:
        ts += [t0 + p.t0_s, t0 + p.t1_s]
        vs += [p.value, 0.0]
    return np.array(ts), np.array(vs), t0 + exc.duration_s


def test_rate_loop_fit_recovers_known_second_order_with_delay():
    rng = np.random.default_rng(3)
    t_cmd, cmd, t_end = _doublet_3211(0.0, 0.4)
    truth = dict(gain=1.08, wn_rad_s=24.0, zeta=0.27, delay_s=0.085)
    t_meas = np.arange(0.0, t_end, 0.04)  # 25 Hz, as the firmware's IMU log
    y = simulate_rate_loop(t_cmd, cmd, t_meas, order=2, bias=0.01, **truth)
    y = y + rng.normal(0.0, 0.01, len(y))
    f = fit_rate_loop(t_cmd, cmd, t_meas, y, axis="roll", order=2)
    for k, v in truth.items():
        assert getattr(f, k) == pytest.approx(v, rel=0.10), k
    assert f.vaf_pct > 95.0
    assert 0 < f.stderr["wn_rad_s"] < 0.1 * f.wn_rad_s
    assert f.at_bound == ()


def test_rate_loop_fit_says_which_parameter_it_holds_on_a_bound():
    """A loop damped below the search's zeta bound (0.05) is fitted at the bound, and says so: identify
    then prefers another manoeuvre's fit (the bound, not the data, set this one)."""
    t_cmd, cmd, t_end = _doublet_3211(0.0, 0.4)
    t_meas = np.arange(0.0, t_end, 0.01)
    y = simulate_rate_loop(t_cmd, cmd, t_meas, order=2, gain=1.0, wn_rad_s=30.0, zeta=0.01, delay_s=0.05)
    f = fit_rate_loop(t_cmd, cmd, t_meas, y, axis="roll", order=2)
    assert "zeta" in f.at_bound and f.zeta == pytest.approx(0.05)


def test_rate_loop_first_order_and_window():
    t_cmd = np.array([0.0, 1.0, 1.5, 2.0, 20.0, 20.5])
    cmd = np.array([0.0, 0.5, -0.5, 0.0, 1.0, 0.0])
    truth = dict(gain=0.9, tau_s=0.06, delay_s=0.04)
    t = np.arange(0.0, 22.0, 0.01)
    y = simulate_rate_loop(t_cmd, cmd, t, order=1, **truth)
    f = fit_rate_loop(t_cmd, cmd, t, y, order=1, window_s=(0.5, 4.0))
    assert f.gain == pytest.approx(0.9, rel=0.02) and f.tau_s == pytest.approx(0.06, rel=0.05)
    assert f.delay_s == pytest.approx(0.04, abs=0.002)
    assert f.window_s[0] >= 0.5 and f.window_s[1] <= 4.0


def test_heave_fit_recovers_zw_zcol_hover():
    t_col = np.array([0.0, 2.0, 4.0, 6.0, 8.0])
    col = np.array([0.50, 0.60, 0.50, 0.42, 0.50])
    t = np.arange(0.0, 11.0, 0.1)
    truth = dict(z_w_1_s=-0.76, z_c_m_s2=-26.0, hover_collective=0.505, delay_s=0.05)
    w = simulate_heave(t_col, col, t, **truth) + np.random.default_rng(1).normal(0, 0.01, len(t))
    f = fit_heave(t_col, col, t, w)
    assert f.z_w_1_s == pytest.approx(-0.76, rel=0.10)
    assert f.z_c_m_s2 == pytest.approx(-26.0, rel=0.10)
    assert f.hover_collective == pytest.approx(0.505, abs=0.005)


def test_angular_fit_recovers_the_sitl_plant_a_b():
    """Servo-level data from our SITL's seed-000 plant (sitl/plants/wang2019.py, known truth)."""
    from heliflight.models.wang2019 import Wang2019Params
    from sitl.plants.wang2019 import Wang2019Plant

    truth = Wang2019Params.from_profile(load_profile("xcell60_wang2019"))
    plant = Wang2019Plant(truth)
    rng = np.random.default_rng(7)
    dt, n = 0.002, 4000
    x = np.zeros(12)
    ts, rates, us = [], [], []
    u = np.zeros(4)
    for k in range(n):
        if k % 50 == 0:  # random steps every 0.1 s, small (hover-linear)
            u = np.array([0.0, *rng.uniform(-0.004, 0.004, 2), rng.uniform(-0.01, 0.01)])
        # stabilise the slow modes a little, as a pilot would (known, removed by the fit: it is in U)
        u_applied = u - np.array([0.0, 0.002 * x[10], 0.002 * x[9], 0.002 * x[11]])
        ts.append(k * dt)
        rates.append(x[9:12].copy())
        us.append(u_applied.copy())
        xd = np.asarray(plant(k * dt, x, u_applied))
        x = x + dt * xd
    f = fit_angular(np.array(ts), np.array(rates), np.array(us))
    a, b = np.asarray(truth.a_1_s), np.asarray(truth.b_1_s2)
    for (i, j) in ((0, 0), (1, 1), (2, 2)):
        assert f.a_1_s[i, j] == pytest.approx(a[i, j], rel=0.10), (i, j)
    for (i, j) in ((0, 2), (1, 1), (2, 3)):
        assert f.b_1_s2[i, j] == pytest.approx(b[i, j], rel=0.10), (i, j)
    assert min(f.vaf_pct) > 90.0


def test_firmware_rate_loop_from_the_shared_dataflash_log(tmp_path):
    """The body-rate steps in GUIDED of ArduCopter-heli 4.5.7 (tests/data): delay + underdamped 2nd order."""
    out = tmp_path / "fw.yaml"
    rep = tmp_path / "rep"
    rc = main(["identify", str(FW_BIN), "--base", "xcell60_wang2019", "--out", str(out), "--mass-kg", "4.54",
               "--report", str(rep), "--allow-unvalidated"])  # one step per axis in this log
    assert rc == 0
    p = load_profile(out)
    rl = p.gains("rateloop")
    # measured on this log: roll wn 30 rad/s zeta 0.25 delay 71 ms, pitch wn 22 rad/s zeta 0.23 delay 95 ms
    assert 0.05 <= rl.delay_s[0] <= 0.10 and 0.07 <= rl.delay_s[1] <= 0.12
    assert 15 <= rl.wn_rad_s[0] <= 40 and 15 <= rl.wn_rad_s[1] <= 35
    assert 0.1 <= rl.zeta[0] <= 0.4 and 0.1 <= rl.zeta[1] <= 0.4
    assert p.physics.mass_kg == 4.54
    k_r1 = p.gains("bbs-do").k_r1  # lowered for 60 deg phase margin around the identified loops
    assert 5.0 <= k_r1[0] <= 6.0 and 4.0 <= k_r1[1] <= 4.6
    # hover collective ~0.50 (the issue): trim deg = min + 0.50 (max - min)
    c = p.actuators.collective_deg
    assert (c.trim - c.min) / (c.max - c.min) == pytest.approx(0.50, abs=0.02)
    assert p.physics.z_w_1_s < 0 and p.physics.z_col_m_rad_s2 < 0
    text = out.read_text()
    assert "# Provenance" in text and "VAF" in text and "from base xcell60_wang2019 (not identified)" in text
    side = json.loads(out.with_suffix(".provenance.json").read_text())
    keys = {v["key"]: v for v in side["values"]}
    assert keys["controllers.rateloop.delay_s[1]"]["vaf_pct"] >= 95.0
    assert keys["controllers.rateloop.wn_rad_s[0]"]["log"] == FW_BIN.name
    assert "not identified" in keys["controllers.rateloop.*[2]"]["status"]  # no yaw steps in the log
    html = (rep / "index.html").read_text()
    assert "rate_roll_0.png" in html and (rep / "rate_pitch_0.png").stat().st_size > 1000


def test_identify_some_axes_only(tmp_path):
    out = tmp_path / "p.yaml"
    assert main(["identify", str(FW_BIN), "--base", "xcell60_wang2019", "--out", str(out), "--axes", "pitch",
                 "--order", "1", "--allow-unvalidated"]) == 0
    rl = load_profile(out).gains("rateloop")
    assert rl.delay_s[1] == pytest.approx(0.137, abs=0.01) and rl.delay_s[0] == 0.05  # roll: default, marked
    side = json.loads(out.with_suffix(".provenance.json").read_text())
    assert any(v["key"] == "controllers.rateloop.*[0]" and "axis not requested" in v["why"] for v in side["values"])


def test_identify_bad_input_is_one_line_exit_2(tmp_path, capsys):
    assert main(["identify", str(FW_BIN), "--base", "xcell60_wang2019", "--out", str(tmp_path / "x.txt")]) == 2
    assert "--out" in capsys.readouterr().err
    assert main(["identify", str(FW_BIN), "--base", "xcell60_wang2019", "--out", str(tmp_path / "x.yaml"),
                 "--axes", "roll,spin"]) == 2
    assert "unknown axis 'spin'" in capsys.readouterr().err
    junk = tmp_path / "junk.bin"
    junk.write_bytes(b"\x00" * 64)
    assert main(["identify", str(junk), "--base", "xcell60_wang2019", "--out", str(tmp_path / "x.yaml")]) == 2
    assert "junk.bin" in capsys.readouterr().err


def test_find_manoeuvres_pads_and_merges():
    t = np.arange(0.0, 20.0, 0.1)
    v = np.where((t > 5) & (t < 6), 0.4, 0.0) + np.where((t > 6.3) & (t < 7), -0.4, 0.0) + \
        np.where((t > 14) & (t < 15), 0.4, 0.0)
    ms = find_manoeuvres(Channel(t, v), threshold=0.05, pre_s=0.5, post_s=1.5)
    assert len(ms) == 2
    assert ms[0].start_s == pytest.approx(4.6, abs=0.11) and ms[0].end_s == pytest.approx(8.4, abs=0.11)


def test_identify_mission_schedule():
    assert parse_axes("identify") == ("roll", "pitch", "yaw", "heave")
    assert parse_axes("identify:pitch,heave") == ("pitch", "heave")
    with pytest.raises(ValueError, match="unknown axis 'x'"):
        parse_axes("identify:x")
    with pytest.raises(MissionError, match="unknown axis"):
        make_mission("identify:roll,x", (0, 0, -5), 0.0)
    m = make_mission("identify:roll,pitch", (1.0, 2.0, -5.0), 0.3)
    exc = m.excitation
    assert m.duration_s == pytest.approx(exc.duration_s) and m.duration_s < 25.0
    man = exc.manoeuvres()
    assert [(a, k) for a, k, *_ in man] == [("roll", "doublet"), ("roll", "3-2-1-1"), ("pitch", "doublet"),
                                            ("pitch", "3-2-1-1")]
    assert np.allclose(m.trajectory(10.0).pos_ned_m[0], (1.0, 2.0, -5.0))
    r, dcol = exc.value(man[0][2] + 0.1)
    assert r[0] == pytest.approx(0.4) and r[1] == 0 and dcol == 0
    assert np.all(exc.value(0.0)[0] == 0) and np.all(exc.value(m.duration_s - 0.5)[0] == 0)


def test_rateloop_prefilter_gives_the_damped_loop():
    """C(s) G(s) = wn^2/(s^2 + 2 zeta_d wn s + wn^2): the prefiltered command through the identified
    loop follows the target model (step), i.e. the resonance is cancelled."""
    from heliflight.control.rateloop import RateLoopController

    class Const:
        def __init__(self):
            self.u = 0.0

        def reset(self):
            pass

        def update(self, est, ref, dt):
            from heliflight.types import ControlCommand
            return ControlCommand(np.zeros(4), np.zeros(4), np.array([self.u, 0.0, 0.0]), -9.81)

    inner = Const()
    K, wn, z = 1.07, 22.4, 0.227
    rl = RateLoopController(inner, [K] * 3, [wn] * 3, [z] * 3, [0.0] * 3, 0.7, predict="none")
    from heliflight.types import Reference, StateEstimate
    est = StateEstimate(0.0, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
    ref = Reference(0.0, np.zeros((5, 3)), np.zeros(5))
    dt = 0.002
    ad, bd = zoh_second_order(K, wn, z, dt)  # the autopilot's loop
    at, bt = zoh_second_order(1.0, wn, 0.7, dt)  # the target
    x, xt = np.zeros(2), np.zeros(2)
    ys, yt = [], []
    rl.update(est, ref, dt)
    inner.u = 0.5
    for _ in range(500):
        sent = rl.update(est, ref, dt).rates_sp_frd_rad_s[0]
        x = ad @ x + bd * sent
        xt = at @ xt + bt * 0.5
        ys.append(x[0])
        yt.append(xt[0])
    assert vaf_pct(np.array(yt), np.array(ys)) > 99.0
    assert max(ys) < 0.5 * 1.06  # overshoot of zeta 0.7 (4.6 %), not the 48 % of zeta 0.23


def test_bandwidth_separation_check():
    # the observation: an angle loop of ~10 1/s around the firmware's delayed pitch loop is unstable
    assert angle_loop_phase_margin_deg(9.5, 22.4, 0.227, 0.095) < 0
    assert angle_loop_phase_margin_deg(9.5, 22.4, 0.7) > 45  # with the prefilter and the delay predicted
    k = max_attitude_gain(22.4, 0.227, 0.095, 60.0)
    assert 4.0 < k < 4.6 and angle_loop_phase_margin_deg(k, 22.4, 0.227, 0.095) == pytest.approx(60.0, abs=0.5)


def test_excited_law_adds_to_the_hold():
    from heliflight.types import ControlCommand, Reference, StateEstimate

    class Hold:
        def update(self, est, ref, dt):
            return ControlCommand(np.full(4, 0.01), np.zeros(4), np.array([0.1, 0.2, 0.3]), -9.81)

        def reset(self):
            pass

    exc = make_excitation(("heave",))
    law = ExcitedLaw(Hold(), exc)
    est = StateEstimate(0.0, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
    t = exc.pulses[0].t0_s + 0.1
    cmd = law.update(est, Reference(t, np.zeros((5, 3)), np.zeros(5)), 0.02)
    assert cmd.u_rad[0] == pytest.approx(0.01 + 0.03) and np.allclose(cmd.rates_sp_frd_rad_s, [0.1, 0.2, 0.3])
    assert math.isfinite(cmd.thrust_per_mass_m_s2)
