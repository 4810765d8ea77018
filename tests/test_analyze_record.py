"""Analysis of the bridge's own records: metrics against independently computed values, every
plot written, self-contained HTML, compare mode, truncated records, CLI errors."""
from __future__ import annotations

import base64
import json
import re
from pathlib import Path

import numpy as np
import pytest

from heliflight.analysis.metrics import compute_metrics
from heliflight.analysis.readers import load_log
from heliflight.cli import main as cli_main
from heliflight.recorder import RecordWriter

AX = "xyz"
FIELDS = (["t_s"] + [f"est.pos_ned_m.{a}" for a in AX] + [f"est.vel_ned_m_s.{a}" for a in AX]
          + [f"est.euler_rad.{a}" for a in ("roll", "pitch", "yaw")] + [f"est.rates_frd_rad_s.{a}" for a in "pqr"]
          + [f"ref.pos_ned_m.{a}" for a in AX] + ["ref.yaw_rad"]
          + [f"cmd.u_rad.{c}" for c in ("col", "lon", "lat", "ped")] + [f"cmd.sat.{c}" for c in ("col", "lon", "lat", "ped")]
          + [f"obs.d_hat.d{i}" for i in range(1, 7)] + [f"truth.d.d{i}" for i in range(1, 7)]
          + [f"truth.pos_ned_m.{a}" for a in AX] + ["loop.period_s", "loop.overrun", "loop.latency_s", "tel.age_s"])
U_MAX = 0.2
DT = 0.01


def make_record(path: Path, seed: int = 0, gain: float = 1.0, n: int = 2000) -> np.ndarray:
    """20 s figure-8-like mission at 100 Hz with known errors, saturation, overruns, events."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * DT
    ref = np.column_stack([3 * np.sin(0.5 * t), 3 * np.sin(t), -5 + 0 * t])
    err = gain * np.column_stack([0.1 * np.sin(2 * t), 0.05 * rng.standard_normal(n), 0.02 + 0 * t])
    pos = ref + err
    truth = pos + 0.01 * rng.standard_normal((n, 3))
    vel = np.gradient(pos, DT, axis=0)
    eul = np.column_stack([0.2 * np.sin(t), -0.3 * np.cos(0.7 * t), 0.1 * t])
    rates = np.column_stack([0.5 * np.sin(2 * np.pi * 12 * t), 0.1 * rng.standard_normal(n), 0.01 + 0 * t])
    u_raw = np.column_stack([0.25 * np.sin(0.8 * t), 0.1 * np.sin(t), 0.05 + 0 * t, -0.3 * np.cos(t)])
    u = np.clip(u_raw, -U_MAX, U_MAX)
    sat = (np.abs(u_raw) > U_MAX).astype(float)
    d_true = np.column_stack([np.sin(0.2 * (i + 1) * t) for i in range(6)])
    d_hat = d_true + 0.05 * (np.arange(6) + 1) * np.cos(3 * t)[:, None]
    period = DT + 0.0005 * rng.standard_normal(n)
    period[::97] = 0.025
    overrun = (period > 0.015).astype(float)
    latency = 0.004 + 0.001 * rng.random(n)
    age = 0.02 * rng.random(n)
    data = np.column_stack([t, pos, vel, eul, rates, ref, 0 * t, u, sat, d_hat, d_true, truth, period, overrun,
                            latency, age])
    assert data.shape[1] == len(FIELDS)
    meta = {"controller": "bbs-gpio" if gain == 1.0 else "bbs-do", "airframe": "trex450", "mission": "figure8",
            "source": "sitl", "u_min_rad": [-U_MAX] * 4, "u_max_rad": [U_MAX] * 4,
            "segments": [{"name": "climb", "t0_s": 0.0, "t1_s": 5.0}, {"name": "eight", "t0_s": 5.0, "t1_s": 20.0}]}
    with RecordWriter(path, FIELDS, meta) as w:
        w.write_event(0.0, "arm", "armed")
        w.write_event(0.0, "mode", "OFFBOARD", mode="OFFBOARD")
        for i, row in enumerate(data):
            if i == 1000:
                w.write_event(t[i], "failsafe", "telemetry stale", age_s=0.3)
                w.write_event(t[i], "mode", "HOLD", mode="HOLD")
            w.write_cycle(row)
        w.write_event(t[-1], "disarm", "disarmed")
    return data


def col(data: np.ndarray, name: str) -> np.ndarray:
    return data[:, FIELDS.index(name)]


def test_record_metrics_against_raw_arrays(tmp_path: Path) -> None:
    data = make_record(tmp_path / "a.hfr")
    m = compute_metrics(load_log(str(tmp_path / "a.hfr")))
    assert m["format"] == "record" and m["complete"] and m["controller"] == "bbs-gpio"
    assert m["duration_s"] == pytest.approx(19.99)
    assert m["message_rates_hz"]["cycle"] == pytest.approx(100.0)
    t = col(data, "t_s")
    for a in AX:
        e = col(data, f"est.pos_ned_m.{a}") - col(data, f"ref.pos_ned_m.{a}")
        assert m["rms_error_m"][a] == pytest.approx(np.sqrt(np.mean(e ** 2)), rel=1e-12)
        assert m["max_error_m"][a] == pytest.approx(np.max(np.abs(e)), rel=1e-12)
        seg = e[(t >= 5.0) & (t < 20.0)]
        assert m["segments"][1]["rms_error_m"][a] == pytest.approx(np.sqrt(np.mean(seg ** 2)), rel=1e-12)
        est_e = col(data, f"est.pos_ned_m.{a}") - col(data, f"truth.pos_ned_m.{a}")
        assert m["estimation_rms_error_m"][a] == pytest.approx(np.sqrt(np.mean(est_e ** 2)), rel=1e-12)
    assert m["rms_error_m"]["z"] == pytest.approx(0.02)
    assert [s["name"] for s in m["segments"]] == ["climb", "eight"]
    per = col(data, "loop.period_s")
    assert m["loop_period_s"]["p50"] == pytest.approx(np.percentile(per, 50))
    assert m["loop_period_s"]["p99"] == pytest.approx(np.percentile(per, 99))
    assert m["loop_period_s"]["max"] == pytest.approx(0.025)
    assert m["loop_overruns"] == len(range(0, 2000, 97))
    assert m["telemetry_age_s"]["max"] == pytest.approx(col(data, "tel.age_s").max())
    assert m["telemetry_to_setpoint_latency_s"]["p50"] == pytest.approx(np.median(col(data, "loop.latency_s")))
    for c in ("col", "lon", "lat", "ped"):
        s = col(data, f"cmd.sat.{c}")
        assert m["actuators"][c]["saturated_pct"] == pytest.approx(100 * s.mean())
        assert m["actuators"][c]["time_saturated_s"] == pytest.approx(DT * s[:-1].sum())
        assert m["actuators"][c]["limits"] == [-U_MAX, U_MAX]
    assert m["actuators"]["col"]["saturated_pct"] > 10 and m["actuators"]["lat"]["saturated_pct"] == 0
    for i in range(1, 7):
        de = col(data, f"obs.d_hat.d{i}") - col(data, f"truth.d.d{i}")
        assert m["disturbance_estimates"][f"d{i}"]["rms_estimation_error"] == pytest.approx(np.sqrt(np.mean(de ** 2)))
    assert m["attitude_extremes_rad"]["pitch_max_abs"] == pytest.approx(np.max(np.abs(col(data, "est.euler_rad.pitch"))))
    assert m["vibration"]["gyro"]["axes"]["p"]["peak_hz"] == pytest.approx(12.0, abs=0.5)
    assert m["modes"] == [{"t_s": 0.0, "mode": "OFFBOARD"}, {"t_s": pytest.approx(10.0), "mode": "HOLD"}]
    assert m["n_failsafes"] == 1 and [a["armed"] for a in m["arming"]] == [True, False]


def test_metrics_without_optional_fields(tmp_path: Path) -> None:
    with RecordWriter(tmp_path / "min.hfr", ["t_s", "est.pos_ned_m.x", "est.pos_ned_m.y", "est.pos_ned_m.z"], {}) as w:
        for k in range(50):
            w.write_cycle([k * 0.02, k * 0.1, 0.0, -1.0])
    m = compute_metrics(load_log(str(tmp_path / "min.hfr")))
    assert m["duration_s"] == pytest.approx(0.98) and "rms_error_m" not in m and "loop_period_s" not in m


PNG = b"\x89PNG\r\n\x1a\n"
ALL_PLOTS = {"path_3d", "path_top", "error", "attitude", "inputs", "disturbance", "loop_period", "spectrum"}


def test_cli_writes_json_plots_html(tmp_path: Path, capsys) -> None:
    make_record(tmp_path / "a.hfr")
    rc = cli_main(["analyze", str(tmp_path / "a.hfr"), "--json", str(tmp_path / "m.json"),
                   "--plots", str(tmp_path / "plots"), "--html", str(tmp_path / "r.html")])
    assert rc == 0
    out = capsys.readouterr().out
    assert "RMS error x [m]" in out and "a.hfr" in out
    m = json.loads((tmp_path / "m.json").read_text())
    for key in ("format", "duration_s", "message_rates_hz", "modes", "events", "rms_error_m"):
        assert key in m
    pngs = {p.stem: p for p in (tmp_path / "plots").glob("*.png")}
    assert set(pngs) == ALL_PLOTS
    for p in pngs.values():
        raw = p.read_bytes()
        assert raw.startswith(PNG) and len(raw) > 15_000, p  # a real figure, not an empty canvas
    html = (tmp_path / "r.html").read_text()
    imgs = re.findall(r"src='data:image/png;base64,([A-Za-z0-9+/=]+)'", html)
    assert len(imgs) == len(ALL_PLOTS)
    assert all(base64.b64decode(b).startswith(PNG) for b in imgs)
    assert "http://" not in html and "https://" not in html  # self-contained
    assert "telemetry stale" in html and "climb" in html


def test_compare_mode(tmp_path: Path, capsys) -> None:
    make_record(tmp_path / "gpio.hfr", seed=1, gain=1.0)
    make_record(tmp_path / "do.hfr", seed=2, gain=2.0)
    rc = cli_main(["analyze", str(tmp_path / "gpio.hfr"), str(tmp_path / "do.hfr"),
                   "--json", str(tmp_path / "c.json"), "--plots", str(tmp_path / "p"), "--html", str(tmp_path / "c.html")])
    assert rc == 0
    out = capsys.readouterr().out
    header = out.splitlines()[0]
    assert "gpio.hfr" in header and "do.hfr" in header
    doc = json.loads((tmp_path / "c.json").read_text())
    assert doc["compare"] is True and [x["controller"] for x in doc["logs"]] == ["bbs-gpio", "bbs-do"]
    assert doc["logs"][1]["rms_error_m"]["z"] == pytest.approx(2 * doc["logs"][0]["rms_error_m"]["z"])
    assert {p.stem for p in (tmp_path / "p").glob("*.png")} == ALL_PLOTS
    assert (tmp_path / "c.html").read_text().count("data:image/png;base64,") == len(ALL_PLOTS)


def test_truncated_record_gives_partial_results(tmp_path: Path, capsys) -> None:
    data = make_record(tmp_path / "a.hfr")
    raw = (tmp_path / "a.hfr").read_bytes()
    (tmp_path / "cut.hfr").write_bytes(raw[: len(raw) * 3 // 5])
    rc = cli_main(["analyze", str(tmp_path / "cut.hfr"), "--json", str(tmp_path / "m.json")])
    assert rc == 0
    err = capsys.readouterr().err
    assert "warning:" in err and "cut.hfr" in err and "recovered" in err and "truncated frame" in err
    m = json.loads((tmp_path / "m.json").read_text())
    assert m["complete"] is False and "truncated frame" in m["problem"]
    n = m["message_counts"]["cycle"]
    assert 1000 < n < 1400
    e = col(data, "est.pos_ned_m.x")[:n] - col(data, "ref.pos_ned_m.x")[:n]
    assert m["rms_error_m"]["x"] == pytest.approx(np.sqrt(np.mean(e ** 2)))
    assert f"up to t={data[n - 1, 0]:.3f} s" in m["recovered"]


@pytest.mark.parametrize("content", [b"", b"not a log at all, just text\n" * 20, b"\x89HFR\r\n\x1a\n\xa5Z\x01\xff"])
def test_bad_files_give_one_line_error(tmp_path: Path, capsys, content: bytes) -> None:
    p = tmp_path / "bad.bin"
    p.write_bytes(content)
    assert cli_main(["analyze", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "Traceback" not in err and str(p) in err and "error:" in err


def test_missing_file(tmp_path: Path, capsys) -> None:
    assert cli_main(["analyze", str(tmp_path / "nope.tlog")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_progress_bar_only_after_delay() -> None:
    import io

    from heliflight.analysis.series import Progress

    quiet = io.StringIO()
    p = Progress("reading x", 100, force=True, delay_s=10.0, stream=quiet)
    p(50)
    p.close()
    assert quiet.getvalue() == ""  # fast reads show nothing
    shown = io.StringIO()
    p = Progress("reading x", 100, force=True, delay_s=0.0, stream=shown)
    p(50)
    p.close()
    assert "reading x" in shown.getvalue() and "50.0 %" in shown.getvalue()
    assert not Progress("x", 1, stream=io.StringIO()).enabled  # not a TTY, not forced
