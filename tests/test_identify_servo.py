"""Servo-level identification from DataFlash RCOU + IMU (`heliflight identify X.bin --output actuators`).

The log is written here in the DataFlash format (FMT, RCOU at 10 Hz as Copter.cpp's
ten_hz_logging_loop logs it, IMU at 400 Hz) from a known plant: per axis the seed-000 row
``Omega_i' = A_ii Omega_i + B_ij U_j(t - T)`` behind ArduPilot SIM_Helicopter's 50 ms servo buffer,
driven through the profile's mixing to PWM. The fit must recover A, B and T; the firmware's own log
gives the numbers in docs/identify.md.
"""
from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest

from heliflight.cli import main
from heliflight.mixing import ActuatorMap
from heliflight.profile import load_profile

BASE = "ardupilot_sitl_heli"
# truth: roll and pitch of SIM_Helicopter.cpp's quasi-steady flapping (A = -1/(tf Lb1s)... scaled to
# a first order), yaw as its tail rotor (A = -2.96 1/s); B per rad of blade pitch; 50 ms buffer
TRUTH_A = (-120.0, -60.0, -2.96)
TRUTH_B = (3000.0, 1800.0, 183.0)
DELAY_S = 0.05
SERVO = (2, 1, 3)  # p <- dlat, q <- dlon, r <- dped


def _fmt(type_id: int, name: str, fmt: str, cols: str, length: int) -> bytes:
    return b"\xa3\x95\x80" + struct.pack("<BB4s16s64s", type_id, length, name.encode(), fmt.encode(), cols.encode())


def _write_bin(path, amap: ActuatorMap) -> None:
    dt, t_end = 0.0025, 24.0
    t = np.arange(0.0, t_end, dt)
    u = np.zeros((len(t), 4))
    # one doublet and one 3-2-1-1 per axis (0.02 rad of cyclic, 0.01 rad of tail), 0.33 s steps
    # (their edges fall anywhere between two 10 Hz RCOU samples), smoothed as a servo would (20 ms)
    rng = np.random.default_rng(3)
    for i, j in enumerate(SERVO):
        amp = 0.01 if j == 3 else 0.02
        for t0, pattern in ((1.037 + 8 * i, (1, -1)), (4.037 + 8 * i, (1, 1, 1, -1, -1, 1, -1))):
            for k, s in enumerate(pattern):
                u[(t >= t0 + 0.33 * k) & (t < t0 + 0.33 * (k + 1)), j] = s * amp
    a_f = np.exp(-dt / 0.02)
    for k in range(1, len(t)):
        u[k] = a_f * u[k - 1] + (1 - a_f) * u[k]
    n_delay = int(round(DELAY_S / dt))
    w = np.zeros((len(t), 3))
    for k in range(1, len(t)):
        ud = u[max(0, k - 1 - n_delay)]
        for i, j in enumerate(SERVO):
            w[k, i] = w[k - 1, i] + dt * (TRUTH_A[i] * w[k - 1, i] + TRUTH_B[i] * ud[j])
    w += rng.normal(0.0, 0.002, w.shape)
    out = bytearray()
    out += _fmt(128, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns", 89)
    out += _fmt(60, "RCOU", "QHHHHHHHHHHHHHH", "TimeUS,C1,C2,C3,C4,C5,C6,C7,C8,C9,C10,C11,C12,C13,C14", 3 + 8 + 28)
    out += _fmt(61, "IMU", "QBfff", "TimeUS,I,GyrX,GyrY,GyrZ", 3 + 8 + 1 + 12)
    for k in range(len(t)):
        tu = int(round(t[k] * 1e6)) + 1
        out += b"\xa3\x95\x3d" + struct.pack("<QBfff", tu, 0, *w[k])
        if k % 40 == 0:  # 10 Hz, a sample of the 400 Hz output
            pwm = amap.mix(u[k]).pwm_us
            ch = [pwm.get(c, 1500) for c in range(1, 15)]
            out += b"\xa3\x95\x3c" + struct.pack("<Q14H", tu, *ch)
    path.write_bytes(bytes(out))


def test_servo_level_fit_recovers_a_b_and_delay_from_rcou(tmp_path):
    amap = ActuatorMap.from_profile(load_profile(BASE))
    log = tmp_path / "servo.bin"
    _write_bin(log, amap)
    out = tmp_path / "act.yaml"
    rc = main(["identify", str(log), "--base", BASE, "--output", "actuators", "--axes", "roll,pitch,yaw",
               "--order", "1", "--out", str(out), "--report", str(tmp_path / "rep")])
    assert rc == 0
    p = load_profile(out)
    a, b = np.asarray(p.physics.a_matrix_1_s), np.asarray(p.physics.b_matrix_1_s2)
    side = {v["key"]: v for v in json.loads(out.with_suffix(".provenance.json").read_text())["values"]}
    for i, j in enumerate(SERVO):
        # what 10 Hz RCOU resolves: the static gain -B/A (rad/s per rad) and the total lag T - 1/A;
        # (to a quarter sample); a roll/pitch time constant of 8-17 ms trades against the delay
        assert -b[i, j] / a[i, i] == pytest.approx(-TRUTH_B[i] / TRUTH_A[i], rel=0.08), ("gain", i)
        s2r = side[f"physics.b_matrix_1_s2[{i}][{j}]"]["servo_to_rate"]
        assert s2r["delay_s"] + s2r["tau_s"] == pytest.approx(DELAY_S - 1 / TRUTH_A[i], abs=0.025), ("lag", i)
        e = side[f"physics.b_matrix_1_s2[{i}][{j}]"]
        assert e["log"] == "servo.bin" and e["vaf_pct"] > 94.0
        assert e["validation_vaf_pct"] > 90.0  # the other manoeuvre of the axis, not fitted
    # the slow yaw (tail rotor) is resolved: A, B and the 50 ms buffer
    assert a[2, 2] == pytest.approx(TRUTH_A[2], rel=0.10) and b[2, 3] == pytest.approx(TRUTH_B[2], rel=0.10)
    assert side["physics.b_matrix_1_s2[2][3]"]["servo_to_rate"]["delay_s"] == pytest.approx(DELAY_S, abs=0.012)
    assert "servo_roll_0.png" in (tmp_path / "rep" / "index.html").read_text()


def test_servo_level_without_rcou_says_so(tmp_path, capsys):
    amap = ActuatorMap.from_profile(load_profile(BASE))
    log = tmp_path / "servo.bin"
    _write_bin(log, amap)
    # a base whose channels the log does not have: nothing to identify, one line, exit 2
    base = tmp_path / "b.yaml"
    base.write_text(Path(load_profile(BASE).source_path).read_text().replace("tail: 4}", "tail: 15}"))
    rc = main(["identify", str(log), "--base", str(base), "--output", "actuators", "--axes", "roll",
               "--out", str(tmp_path / "x.yaml")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "RCOU" in err and len(err.strip().splitlines()) == 1


def test_servo_level_profile_refuses_rates_output(capsys):
    """The actuators profile's rateloop is the servo loop (gain 1, the rotor's wn): in rates output it
    would drive the autopilot's rate loop with the wrong model; one line, exit 2, before any link."""
    rc = main(["fly", "--profile", "ardupilot_sitl_heli_act", "--connect", "tcp:127.0.0.1:9", "--mission", "hover",
               "--output", "rates"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "servo-level" in err and "--output actuators" in err and len(err.strip().splitlines()) == 1
