"""The rateloop wrapper's view of the state (heliflight/control/rateloop.py, part 3), offline and fast.

Pins what the firmware hover showed (docs/identify.md, "Where the hover error came from"): the
telemetry's steady velocity bias and the tail rotor's side force must not reach the wrapped law.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from heliflight.cli import main
from heliflight.control.rateloop import RateLoopController
from heliflight.profile import ProfileError, load_profile
from heliflight.types import ControlCommand, Reference, StateEstimate

G = 9.81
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
