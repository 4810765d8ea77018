"""The rateloop wrapper's view of the state (heliflight/control/rateloop.py, part 3), offline and fast.

Pins what the firmware hover showed (docs/identify.md, "Where the hover error came from"): the
telemetry's steady velocity bias and the tail rotor's side force must not reach the wrapped law.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from heliflight.cli import main
from heliflight.control.rateloop import RateLoopController
from heliflight.control.registry import make_controller
from heliflight.profile import ProfileError, load_profile
from heliflight.types import ControlCommand, Reference, StateEstimate

G = 9.81
# the firmware profile the wrapper was measured with (its loop is our SITL's firmware-like one)
LOOP_PROFILE = str(Path(__file__).resolve().parent / "data" / "firmware_loop_profile.yaml")
ROLL_TRIM_RAD = 0.057  # the firmware's hover roll (tail rotor side force), measured
REF = Reference(0.0, np.zeros((5, 3)), np.zeros(5))


class Seen:
    """A law that holds the hover thrust and remembers what it was handed."""

    def __init__(self, thrust_m_s2: float):
        self.thrust = thrust_m_s2
        self.seen: list[StateEstimate] = []

    def reset(self):
        self.seen.clear()

    def update(self, est, ref, dt):
        self.seen.append(est)
        return ControlCommand(np.zeros(4), np.zeros(4), np.zeros(3), self.thrust)


def _fly(rl: RateLoopController, vel_ned_m_s, roll_rad: float, duration_s: float, dt_s: float = 0.01):
    """Hover standing still (position constant) with the given telemetry velocity and roll."""
    for k in range(int(duration_s / dt_s)):
        est = StateEstimate(k * dt_s, np.array([1.0, -2.0, -5.0]), np.asarray(vel_ned_m_s, float),
                            np.array([roll_rad, 0.0, 0.3]), np.zeros(3))
        rl.update(est, REF, dt_s)


def _wrapper(inner, **kw) -> RateLoopController:
    return RateLoopController(inner, [1.02, 1.07, 1.0], [30.0, 22.4, 30.0], [0.25, 0.23, 0.7],
                              [0.071, 0.095, 0.05], **kw)


def test_velocity_bias_of_the_telemetry_is_removed():
    """The firmware's LOCAL_POSITION_NED velocity reads (-0.013, +0.013) m/s while the position
    stands still: the law is handed (0, 0) within 1 mm/s after 30 s (w_b 0.3 rad/s)."""
    inner = Seen(-G)
    rl = _wrapper(inner, predict="none", vel_bias_bw_rad_s=0.3)
    _fly(rl, [-0.013, 0.013, 0.0], 0.0, 40.0)
    assert np.abs(inner.seen[-1].vel_ned_m_s).max() < 1e-3
    assert rl.vel_bias_ned_m_s[:2] == pytest.approx([-0.013, 0.013], abs=1e-3)
    off = Seen(-G)
    _fly(_wrapper(off, predict="none"), [-0.013, 0.013, 0.0], 0.0, 5.0)
    assert off.seen[-1].vel_ned_m_s[1] == pytest.approx(0.013)  # off by default


def test_prediction_does_not_read_the_trim_roll_as_lateral_acceleration():
    """Hover at 3.3 deg roll, standing still: without the acceleration-bias term the Smith
    prediction hands the law T * g * sin(roll) ~ 0.046 m/s of lateral velocity (a 4-5 cm
    position offset through the BBS steady state); with it, < 3 mm/s after 5 s."""
    thrust = -G / math.cos(ROLL_TRIM_RAD)
    plain = Seen(thrust)
    _fly(_wrapper(plain), [0.0, 0.0, 0.0], ROLL_TRIM_RAD, 5.0)
    assert abs(plain.seen[-1].vel_ned_m_s[1]) > 0.04
    inner = Seen(thrust)
    rl = _wrapper(inner, acc_bias_tau_s=1.0)
    _fly(rl, [0.0, 0.0, 0.0], ROLL_TRIM_RAD, 5.0)
    assert np.abs(inner.seen[-1].vel_ned_m_s).max() < 3e-3
    assert math.hypot(*rl.acc_bias_ned_m_s2[:2]) == pytest.approx(G * math.tan(ROLL_TRIM_RAD), abs=0.01)


def test_shipped_firmware_profile_flies_the_rateloop_law_by_default():
    p = load_profile("ardupilot_sitl_heli")
    assert p.default_controller == "rateloop"
    s = p.gains("rateloop")
    assert s.vel_bias_bw_rad_s > 0 and s.acc_bias_tau_s > 0
    assert load_profile("xcell60_wang2019").default_controller == "bbs-gpio"


def test_default_controller_without_gains_is_one_line(tmp_path, capsys):
    text = load_profile("xcell60_wang2019").source_path
    src = open(text).read().replace("model: wang2019", "model: wang2019\ndefault_controller: rateloop", 1)
    bad = tmp_path / "bad.yaml"
    bad.write_text(src)
    with pytest.raises(ProfileError, match="default_controller"):
        load_profile(bad)
    rc = main(["fly", "--profile", str(bad), "--connect", "tcp:127.0.0.1:9", "--mission", "hover"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "default_controller" in err[0]


def test_reference_smoother_turns_the_velocity_step_into_a_catch_up():
    """The figure eight's lateral velocity jumps by 1.05 m/s at 7 s: the law is handed a reference
    whose position, velocity and acceleration are continuous, that needs at most ~3.5 m/s^2, and
    that is back on the mission's within 1 cm 2.5 s later (a = 5 rad/s). On a smooth reference
    started at the vehicle's state it is the reference itself."""
    from heliflight.bridge.missions import make_mission

    mission = make_mission("figure8", (0.0, 0.0, -5.0), 0.0)
    inner = Seen(-G)
    rl = _wrapper(inner, predict="none", ref_smooth_rad_s=5.0)
    seen_refs = []

    class Keep(Seen):
        def update(self, est, ref, dt):
            seen_refs.append(ref)
            return super().update(est, ref, dt)

    rl.inner = Keep(-G)
    dt = 0.01
    for k in range(int(12.0 / dt)):
        t = 5.0 + k * dt
        ref = mission.trajectory(t)
        if k == 0:  # the vehicle is on the reference, moving with it
            est = StateEstimate(t, ref.pos_ned_m[0].copy(), ref.pos_ned_m[1].copy(), np.zeros(3), np.zeros(3))
        rl.update(replace_t(est, t), replace_t(ref, t), dt)
    ts = 5.0 + dt * np.arange(len(seen_refs))
    pos = np.array([r.pos_ned_m[0] for r in seen_refs])
    vel = np.array([r.pos_ned_m[1] for r in seen_refs])
    acc = np.array([r.pos_ned_m[2] for r in seen_refs])
    raw = np.array([mission.trajectory(t).pos_ned_m[0] for t in ts])
    before = ts < 7.0
    # the smooth climb passes through (the smoother starts with the vehicle's zero acceleration: 4 mm)
    assert np.abs(pos[before] - raw[before]).max() < 5e-3
    assert np.abs(np.diff(vel, axis=0)).max() < 0.05 and np.abs(np.diff(acc, axis=0)).max() < 0.5  # no jumps
    assert np.abs(acc[:, :2]).max() < 3.5
    late = ts > 9.5
    assert np.abs(pos[late] - raw[late]).max() < 0.01


def replace_t(obj, t):
    from dataclasses import replace
    return replace(obj, t_s=t)


def test_rate_command_limit_is_what_the_model_sees():
    """A law asking 5 rad/s: the wrapper sends the limit (1.5 rad/s through 1/K), and its
    prediction integrates 1.5 rad/s, not 5 (no wind-up of the predicted attitude)."""

    class Ask(Seen):
        def update(self, est, ref, dt):
            self.seen.append(est)
            return ControlCommand(np.zeros(4), np.zeros(4), np.array([5.0, -5.0, 0.0]), -G)

    inner = Ask(-G)
    rl = _wrapper(inner, rate_max_rad_s=(1.5, 1.5, 1.5))
    sent = None
    for k in range(300):
        est = StateEstimate(k * 0.01, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
        sent = rl.update(est, REF, 0.01).rates_sp_frd_rad_s
    assert sent[0] == pytest.approx(1.5 / 1.02, rel=1e-3) and sent[1] == pytest.approx(-1.5 / 1.07, rel=1e-3)
    # predicted roll = int over the delay of the model's 1.5 rad/s
    assert inner.seen[-1].euler_rad[0] == pytest.approx(1.5 * 0.071, rel=0.05)


def _f8_on_our_sitl(profile_path, duration_s: float):
    """Our SITL (lockstep, the firmware-like GUIDED rate loop, no noise) flying the figure eight in
    rates output with the profile's default law; returns (FlightResult, 3-D RMS of est - ref)."""
    from heliflight.commands.demo import fly_against_sitl

    prof = load_profile(profile_path)
    res, _ = fly_against_sitl(prof, output="rates", controller=prof.default_controller, lockstep=True,
                              duration_s=duration_s, scenario="hover", mission="figure8",
                              sim_kwargs={"rate_loop": "firmware"}, log=lambda s: None)
    err = res.x[:, :3] - res.ref_pos_ned_m
    return res, float(np.sqrt(np.mean(np.sum(err ** 2, axis=1))))


def test_figure_eight_step_on_the_firmware_like_rate_loop(tmp_path):
    """The failure of the firmware's figure eight, on our SITL: the climb's and the 7 s lateral
    velocity step. The shipped wrapper (rate limit 1.0 rad/s + reference smoother at 4 rad/s) flies
    them with roll rates at most at the limit and roll <= 0.40 rad (measured 0.091 m 3-D RMS over
    30 s); without both the step drives the roll rate to 2.8 rad/s and the roll to 0.51 rad, at the
    envelope's edge (3 rad/s, 0.6 rad), where the firmware's flights tripped."""
    res, rms = _f8_on_our_sitl(LOOP_PROFILE, 20.0)
    assert res.completed, res.failsafe
    assert rms < 0.12
    assert np.abs(res.x[:, 9]).max() < 1.1 and np.abs(res.x[:, 6]).max() < 0.42
    src = open(load_profile(LOOP_PROFILE).source_path).read()
    bare = tmp_path / "bare.yaml"
    bare.write_text(src.replace("    rate_max_rad_s: [1.0, 1.0, 1.5]", "").replace("    ref_smooth_rad_s: 4.0", ""))
    res, _ = _f8_on_our_sitl(bare, 20.0)
    assert not res.completed or np.abs(res.x[:, 9]).max() > 2.4


def test_figure_eight_tolerates_more_delay_than_identified(tmp_path, monkeypatch):
    """The rate limit's own hazard: a position loop held above it builds a rate-limited roll limit
    cycle. With the firmware-like loop 25 ms slower than the profile's model, the shipped wrapper
    still flies the figure eight's step (measured 0.097 m over 30 s, roll 0.40 rad); with the
    smoother at 5 rad/s, whose feed-forward alone asks 1.9 rad/s there, the same loop trips the tilt
    failsafe (measured at 12-13 s)."""
    import dataclasses

    import sitl.apcontrol as apc

    base = apc.FIRMWARE_RATE_RESPONSE
    monkeypatch.setattr(apc, "FIRMWARE_RATE_RESPONSE",
                        dataclasses.replace(base, delay_s=tuple(d + 0.025 for d in base.delay_s)))
    res, rms = _f8_on_our_sitl(LOOP_PROFILE, 30.0)
    assert res.completed, res.failsafe
    assert rms < 0.12 and np.abs(res.x[:, 6]).max() < 0.45
    src = open(load_profile(LOOP_PROFILE).source_path).read()
    fast = tmp_path / "fast.yaml"
    fast.write_text(src.replace("    ref_smooth_rad_s: 4.0", "    ref_smooth_rad_s: 5.0"))
    res, _ = _f8_on_our_sitl(fast, 30.0)
    assert not res.completed and "tilt" in res.failsafe


def test_servo_level_turns_the_sent_rate_into_servo_and_keeps_the_laws_own_feedback():
    """Part 7: with the identified servo -> rate gain K and bias, the sent rate r becomes the servo
    (r - bias) / K (p <- dlat, q <- dlon, r <- dped); the collective stays the law's, and the law's
    observers are told its own cyclic and pedal (as in rates output), with the applied collective."""

    class Law(Seen):
        told = None

        def update(self, est, ref, dt):
            return ControlCommand(np.array([0.01, 0.02, 0.03, 0.04]), np.zeros(4), np.array([0.5, -0.4, 0.3]), -G)

        def feedback_applied(self, u):
            self.told = np.array(u)

    inner = Law(-G)
    k, bias = (27.2, 28.1, 67.5), (0.002, 0.005, 0.0)
    rl = RateLoopController(inner, [1.0, 1.0, 1.0], [71.6, 29.8, 18.5], [0.31, 0.22, 3.0], [0.071, 0.087, 0.049],
                            servo_gain_rad_s_per_rad=k, servo_bias_rad_s=bias)
    for n in range(200):
        cmd = rl.update(StateEstimate(n * 0.01, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3)), REF, 0.01)
    sent = cmd.rates_sp_frd_rad_s
    assert cmd.u_rad[0] == 0.01  # the law's collective
    assert cmd.u_rad[2] == pytest.approx((sent[0] - bias[0]) / k[0])
    assert cmd.u_rad[1] == pytest.approx((sent[1] - bias[1]) / k[1])
    assert cmd.u_rad[3] == pytest.approx(sent[2] / k[2])
    assert sent[0] == pytest.approx(0.5, rel=1e-3)  # held command: the prefilter passes it at DC (gain 1)
    rl.feedback_applied(np.array([0.011, 9.0, 9.0, 9.0]))
    assert inner.told.tolist() == pytest.approx([0.011, 0.02, 0.03, 0.04])


def test_wrapped_law_is_told_the_shaped_rate_loop():
    """AFLC/AADRC lead their rate setpoint for a first-order loop (``rate_loop_tau_s``, the profile's
    identified raw loop: delay + 2 zeta / wn). Inside the wrapper they drive the shaped, delay-free
    loop wn^2 / (s^2 + 2 zeta_d wn s + wn^2): tau = 2 zeta_d / wn (plus the delay with no predictor),
    so the delay is not compensated twice."""
    from heliflight.control.registry import make_controller

    p = load_profile(LOOP_PROFILE)
    wn = np.array([30.0, 22.4, 30.0])
    for law in ("aflc", "aadrc"):
        inner = make_controller(law, p)
        assert inner.rate_tau == pytest.approx([0.0877, 0.1152, 0.08])
        _wrapper(inner)
        assert inner.rate_tau == pytest.approx(2 * 0.7 / wn)
        inner = make_controller(law, p)
        _wrapper(inner, predict="none")
        assert inner.rate_tau == pytest.approx(2 * 0.7 / wn + [0.071, 0.095, 0.05])


def _aadrc_profile(tmp_path, eso_pos: float, eso_yaw: float):
    """The shipped firmware profile with AADRC inside the wrapper and the given ESO bandwidths."""
    src = open(load_profile(LOOP_PROFILE).source_path).read()
    src = src.replace("    law: bbs-do", "    law: aadrc", 1)
    src = src.replace("    eso_bandwidth_pos_rad_s: 10.0", f"    eso_bandwidth_pos_rad_s: {eso_pos}", 1)
    src = src.replace("    eso_bandwidth_yaw_rad_s: 10.0", f"    eso_bandwidth_yaw_rad_s: {eso_yaw}", 1)
    path = tmp_path / f"aadrc_{eso_pos:g}.yaml"
    path.write_text(src)
    return path


def test_eso_bandwidth_separation_is_checked(tmp_path, capsys):
    """AADRC's paper bandwidths (50 / 25 rad/s) sit above 0.5 x the identified loop's wn (pitch
    22.4 rad/s: limit 11.2; yaw 30: 15): the wrapper refuses them in one line, exit 2."""
    from heliflight.control.rateloop import max_eso_bandwidth
    from heliflight.control.registry import make_controller

    assert max_eso_bandwidth([29.98, 22.4, 30.0]) == pytest.approx((11.2, 15.0))
    make_controller("rateloop", load_profile(_aadrc_profile(tmp_path, 10.0, 10.0)))  # the shipped values pass
    bad = _aadrc_profile(tmp_path, 50.0, 25.0)
    with pytest.raises(ProfileError, match="eso_bandwidth_pos_rad_s 50 .* lower it to <= 11.2"):
        make_controller("rateloop", load_profile(bad))
    rc = main(["fly", "--profile", str(bad), "--connect", "tcp:127.0.0.1:9", "--mission", "hover", "--output", "rates"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "eso_bandwidth_pos_rad_s" in err[0]


def test_aadrc_hovers_the_firmware_like_loop_inside_the_wrapper(tmp_path, monkeypatch):
    """Our SITL with the firmware-like GUIDED rate loop (lockstep, no noise), AADRC inside the
    wrapper, 10 s hover: with the shipped ESO bandwidths (10 / 10 rad/s) it holds within 5 mm 3-D
    RMS; at the paper's 50 / 25 rad/s (the check bypassed) it trips the tilt failsafe, as on the
    firmware (docs/identify.md)."""
    from heliflight.commands.demo import fly_against_sitl
    from heliflight.control import rateloop

    def hover(path):
        prof = load_profile(path)
        res, _ = fly_against_sitl(prof, output="rates", controller="rateloop", lockstep=True, duration_s=10.0,
                                  scenario="hover", mission="hover", sim_kwargs={"rate_loop": "firmware"},
                                  log=lambda s: None)
        err = res.x[:, :3] - res.ref_pos_ned_m
        return res, float(np.sqrt(np.mean(np.sum(err ** 2, axis=1))))

    res, rms = hover(_aadrc_profile(tmp_path, 10.0, 10.0))
    assert res.completed, res.failsafe
    assert rms < 0.005
    monkeypatch.setattr(rateloop, "ESO_SEPARATION", 10.0)
    res, _ = hover(_aadrc_profile(tmp_path, 50.0, 25.0))
    # it diverges: an envelope failsafe (tilt, or speed first on another host), or (a step earlier) the
    # law's non-finite output caught before it reaches an actuator
    assert not res.completed and ("envelope:" in str(res.failsafe) or "non-finite" in str(res.failsafe)), res.failsafe


@pytest.mark.parametrize("law", ["bbs-do", "bbs-gpio"])
def test_take_over_starts_the_observers_at_the_trim(law):
    """Bumpless take-over (part 10): the vehicle hovers at 0.09 rad of roll (a 3 m/s crosswind on the
    firmware), standing still on its reference. With the observers started at zero the law reads the
    trim as an attitude error and asks for a roll rate of the order of 0.7 rad/s; started at the
    trim's disturbance, it asks for less than a third of that and its estimate is the trim's."""
    from heliflight.control.rateloop import trim_disturbance

    prof = load_profile(LOOP_PROFILE)
    roll = 0.09
    est = StateEstimate(0.0, np.array([0.0, 0.0, -5.0]), np.zeros(3), np.array([roll, 0.0, 0.0]), np.zeros(3))
    ref = Reference(0.0, np.vstack([[0.0, 0.0, -5.0], np.zeros((4, 3))]), np.zeros(5))
    first = {}
    for warm in (False, True):
        rl = RateLoopController.from_profile(prof)
        rl.inner = make_controller(law, prof)
        rl.warm_start = warm
        rl.reset()
        first[warm] = float(rl.update(est, ref, 0.01).rates_sp_frd_rad_s[0])
    assert abs(first[False]) > 0.4
    assert abs(first[True]) < abs(first[False]) / 3
    d = trim_disturbance(est.euler_rad, 9.81)
    assert d[3] == pytest.approx(-9.81 * math.tan(roll), rel=1e-9)  # d4 (NED y): the wind's push
    assert np.count_nonzero(d) == 1


def test_predictor_hands_the_law_the_smoothed_reference_one_horizon_ahead():
    """With the Smith predictor the law is handed the smoothed reference T ahead: the smoother's
    own output T later (not a Taylor series of it, whose 4th-derivative term asked 1.7 g of climb
    at the figure eight's take-over on the firmware). The climb's 1.2 m/s step at 0 s, the vertical
    smoother at 17 rad/s as `identify` derives it for a 30 ms heave delay."""
    from heliflight.bridge.missions import make_mission

    mission = make_mission("figure8", (0.0, 0.0, -5.0), 0.0)
    delay = 0.04
    steps = {"none": 0.0005, "smith": 0.005}  # the smoother's own output on a fine step, the law's cycle
    seen: dict[str, list] = {"none": [], "smith": []}
    for predict, dt in steps.items():
        class Keep(Seen):
            def update(self, est, ref, dt_s, _out=seen[predict]):
                _out.append(ref)
                return super().update(est, ref, dt_s)

        rl = RateLoopController(Keep(-G), [1.0, 1.0, 1.0], [20.0, 20.0, 12.0], [0.45, 0.45, 0.45],
                                [delay, delay, delay], predict=predict, ref_smooth_rad_s=3.4, ref_smooth_z_rad_s=17.45)
        for k in range(int(1.5 / dt)):
            t = k * dt
            est = StateEstimate(t, np.array([0.0, 0.0, -5.0]), np.zeros(3), np.zeros(3), np.zeros(3))
            rl.update(est, mission.trajectory(t), dt)
    ratio, n = int(round(steps["smith"] / steps["none"])), int(round(delay / steps["none"]))
    ahead = np.array([r.pos_ned_m[:, 2] for r in seen["smith"]])[: -(n // ratio + 1)]  # z: position .. snap
    later = np.array([r.pos_ned_m[:, 2] for r in seen["none"][n::ratio]])[: len(ahead)]
    assert np.abs(ahead[:, 0] - later[:, 0]).max() < 5e-3  # m (the law's 5 ms integration of the smoother: 4 mm)
    assert np.abs(ahead[:, 1] - later[:, 1]).max() < 0.04  # m/s
    peak = np.abs(later[:, 2]).max()
    assert np.abs(ahead[:, 2] - later[:, 2]).max() < 0.1 * peak
    assert np.abs(ahead[:, 2]).max() < 1.1 * peak  # the take-over asks no more than the smoothed climb
