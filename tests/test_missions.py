"""Missions: start at the current position, analytic derivatives to 4th order, files, envelope check."""
from __future__ import annotations

import numpy as np
import pytest

from heliflight.bridge.missions import MissionError, Waypoints, check_envelope, make_mission
from heliflight.bridge.safety import Envelope

START = np.array([3.0, -2.0, -4.0])


def fd_check(traj, ts, h=1e-3, tol=2e-3):
    """Each derivative k+1 equals the central difference of derivative k."""
    for t in ts:
        r0, rp, rm = traj(t), traj(t + h), traj(t - h)
        for k in range(4):
            fd = (rp.pos_ned_m[k] - rm.pos_ned_m[k]) / (2 * h)
            scale = max(1.0, float(np.max(np.abs(r0.pos_ned_m[k + 1]))))
            assert np.max(np.abs(fd - r0.pos_ned_m[k + 1])) < tol * scale, (t, k)
            fdy = (rp.yaw_rad[k] - rm.yaw_rad[k]) / (2 * h)
            assert abs(fdy - r0.yaw_rad[k + 1]) < tol * max(1.0, abs(r0.yaw_rad[k + 1])), (t, k)


@pytest.mark.parametrize("name", ["hover", "figure8", "circle"])
def test_builtin_missions_start_at_the_current_position(name):
    m = make_mission(name, START, 0.7)
    r = m.trajectory(0.0)
    assert r.pos_ned_m[0] == pytest.approx(START)
    assert r.pos_ned_m.shape == (5, 3) and r.yaw_rad.shape == (5,)
    expected_yaw = 0.0 if name == "figure8" else 0.7  # figure eight keeps the paper's yaw 0
    assert r.yaw_rad[0] == pytest.approx(expected_yaw)
    fd_check(m.trajectory, [1.0, 12.3, 40.0])


def test_figure8_is_the_paper_shape_shifted():
    m = make_mission("figure8", START, 0.0)
    r = m.trajectory(25.0)  # x = 10(1 - cos(pi 18/36)) = 10, y = 6 sin(pi 18/18) = 0
    assert r.pos_ned_m[0] == pytest.approx(START + [10.0, 0.0, -6 * (1 - np.exp(-5.0))])


def test_waypoints_yaml_csv_smooth_and_resting_at_points(tmp_path):
    y = tmp_path / "wp.yaml"
    y.write_text("speed_m_s: 2.0\nwaypoints:\n  - {north_m: 0, east_m: 0, up_m: 5, hold_s: 1}\n"
                 "  - {north_m: 10, east_m: 0, up_m: 5, yaw_deg: 90}\n")
    c = tmp_path / "wp.csv"
    c.write_text("north_m,east_m,up_m,yaw_deg,hold_s\n0,0,5,,1\n10,0,5,90,0\n")
    for path in (y, c):
        m = make_mission(str(path), START, 0.0)
        w = m.trajectory
        assert isinstance(w, Waypoints)
        assert w(0.0).pos_ned_m[0] == pytest.approx(START)
        seg1 = w._segs[0][1]
        at_wp1 = w(seg1 + 0.5)  # holding at waypoint 1
        assert at_wp1.pos_ned_m[0] == pytest.approx(START + [0, 0, -5])
        assert np.abs(at_wp1.pos_ned_m[1:]).max() == pytest.approx(0.0, abs=1e-12)
        end = w(m.duration_s)
        assert end.pos_ned_m[0] == pytest.approx(START + [10, 0, -5]) and end.yaw_rad[0] == pytest.approx(np.pi / 2)
        speeds = [np.linalg.norm(w(t).pos_ned_m[1]) for t in np.linspace(0, m.duration_s, 400)]
        assert max(speeds) == pytest.approx(2.0, rel=0.02)  # cruise speed reached, not exceeded
        fd_check(w, np.linspace(0.3, m.duration_s - 0.3, 9))
        # C4 across a junction: derivatives continuous at the segment boundary
        a, b = w(seg1 - 1e-6), w(seg1 + 1e-6)
        assert np.abs(a.pos_ned_m - b.pos_ned_m).max() < 1e-3


@pytest.mark.parametrize("text, word", [
    ("waypoints: []\n", "no waypoints"),
    ("speed_m_s: -1\nwaypoints:\n  - {north_m: 0, east_m: 0, up_m: 5}\n", "speed_m_s"),
    ("waypoints:\n  - {north_m: 0, east_m: 0}\n", "missing 'up_m'"),
    ("waypoints:\n  - {north_m: 0, east_m: x, up_m: 1}\n", "'east_m' must be a number"),
    ("waypoints:\n  - {north_m: 0, east_m: 0, up_m: 1, speed: 3}\n", "unknown key 'speed'"),
    ("- 1\n", "'waypoints' list"),
])
def test_waypoint_file_errors_are_clear(tmp_path, text, word):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(MissionError, match=word):
        make_mission(str(p), START, 0.0)


def test_unknown_mission_and_missing_file():
    with pytest.raises(MissionError, match="unknown mission"):
        make_mission("loop-the-loop", START, 0.0)
    with pytest.raises(MissionError, match="cannot read"):
        make_mission("/nonexistent/wp.csv", START, 0.0)


def test_envelope_check_before_take_over(tmp_path):
    env = Envelope(max_tilt_rad=0.6, max_rate_rad_s=3, max_speed_m_s=8, north_m=(-60, 60), east_m=(-60, 60),
                   altitude_m=(-1, 40))
    assert check_envelope(make_mission("figure8", (0, 0, 0), 0.0), env) == []
    probs = check_envelope(make_mission("figure8", (55, 0, -36), 0.0), env)
    assert any("north" in p for p in probs) and any("altitude" in p for p in probs)
    p = tmp_path / "fast.csv"
    p.write_text("north_m,east_m,up_m\n40,0,5\n")
    fast = tmp_path / "fast.yaml"
    fast.write_text("speed_m_s: 12\nwaypoints:\n  - {north_m: 40, east_m: 0, up_m: 5}\n")
    assert check_envelope(make_mission(str(p), (0, 0, 0), 0.0), env) == []
    assert any("m/s" in s for s in check_envelope(make_mission(str(fast), (0, 0, 0), 0.0), env))
    tight = Envelope(max_tilt_rad=0.01, max_speed_m_s=8)  # the circle needs 0.02 rad
    assert any("tilt" in s for s in check_envelope(make_mission("circle", (0, 0, -5), 0.0), tight))


def test_a_mission_moved_to_the_take_over_position_has_its_extent_moved():
    """The take-over re-anchors the checked mission without sampling it again (a 30 min mission takes
    over a second to sample): the moved extent is the moved mission's, sampled."""
    from heliflight.bridge.missions import extent

    m = make_mission("figure8", (1.0, -2.0, -5.0), 0.3)
    d = np.array([0.4, -0.3, 0.2])
    moved = m.moved_to(np.array([1.4, -2.3, -4.8]))
    assert moved.trajectory(0.0).pos_ned_m[0] == pytest.approx([1.4, -2.3, -4.8])
    assert moved.trajectory(12.0).yaw_rad[0] == pytest.approx(m.trajectory(12.0).yaw_rad[0])
    a, b = extent(m).moved(d), extent(moved)
    for key in ("north_m", "east_m", "up_m"):
        assert getattr(a, key) == pytest.approx(getattr(b, key), abs=1e-9)
    assert (a.speed_m_s, a.tilt_rad) == pytest.approx((b.speed_m_s, b.tilt_rad), abs=1e-12)
