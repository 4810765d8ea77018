"""``heliflight compare``: a small laws x plants matrix (2 seeds, short runs) through the CLI, real
files and a real process pool; tables, CSV and plots with sane numbers; "no gains" cells; bad input."""
import csv
import math
from pathlib import Path

import pytest

from heliflight.cli import main
from heliflight.compare import (WINDOW_METRICS, RunResult, RunSpec, aggregate, build_specs, interval95, run_matrix,
                                run_one, scaled_figure8)
from heliflight.profile import load_profile

DURATION = "8"


@pytest.fixture(scope="module")
def no_ppc_profile(tmp_path_factory) -> Path:
    """The T-REX profile without ppc gains (a real file), to get a 'no gains' cell."""
    text = Path(load_profile("trex250_ppc").source_path).read_text()
    head, rest = text.split("  ppc:\n", 1)
    rest = rest[rest.index("  # Seed 000 laws"):]
    path = tmp_path_factory.mktemp("prof") / "trex250_noppc.yaml"
    path.write_text((head + rest).replace("name: trex250_ppc", "name: trex250_noppc"))
    return path


@pytest.fixture(scope="module")
def compare_out(tmp_path_factory, no_ppc_profile):
    out = tmp_path_factory.mktemp("cmp")
    rc = main(["compare", "--laws", "ppc,bbs-do", "--profiles", f"trex250_ppc,xcell60_wang2019,{no_ppc_profile}",
               "--seeds", "2", "--duration", DURATION, "--jobs", "2", "--out", str(out)])
    assert rc == 0
    return out


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_tables_and_plots_are_written(compare_out):
    for name in ("compare.md", "compare.csv", "runs.csv"):
        assert (compare_out / name).stat().st_size > 0
    for metric in ("rms_err_m", "max_err_m", "max_tilt_deg", "effort_rms_rad", "sat_time_frac", "divergence_rate"):
        assert (compare_out / f"compare_{metric}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (compare_out / "compare.md").read_text()
    assert "| ppc | trex250_noppc | figure8-scaled |  | 0 |" in md and "no gains" in md


def test_numbers_are_sane(compare_out):
    rows = {(r["law"], r["plant"]): r for r in read_csv(compare_out / "compare.csv")}
    assert len(rows) == 6
    assert rows[("ppc", "trex250_noppc")]["status"] == "no gains"
    assert rows[("ppc", "trex250_noppc")]["runs"] == "0"
    flown = [r for k, r in rows.items() if k != ("ppc", "trex250_noppc")]
    for r in flown:
        assert r["status"] == "ok" and r["runs"] == "2" and float(r["divergence_rate"]) == 0.0
        rms, mx = float(r["rms_err_m"]), float(r["max_err_m"])
        assert 0.0 < rms <= mx < 0.5
        assert 0.0 < float(r["max_tilt_deg"]) < 45.0
        assert 0.0 < float(r["effort_rms_rad"]) < 0.2
        assert 0.0 <= float(r["sat_time_frac"]) <= 1.0
    # paper scenario per plant
    assert rows[("ppc", "xcell60_wang2019")]["scenario"] == "wang2019"
    assert rows[("bbs-do", "trex250_ppc")]["scenario"] == "trex-figure8"


def test_monte_carlo_seeds_differ_and_pool_matches_serial(compare_out, no_ppc_profile):
    runs = read_csv(compare_out / "runs.csv")
    cell = [r for r in runs if r["law"] == "bbs-do" and r["plant"] == "xcell60_wang2019"]
    assert [r["seed"] for r in cell] == ["0", "1"]
    assert cell[0]["rms_err_m"] != cell[1]["rms_err_m"]  # +-10 % perturbation per seed
    # the pool (jobs=2, above) and a serial run give the same numbers
    specs = build_specs(["bbs-do"], [("xcell60_wang2019", str(load_profile("xcell60_wang2019").source_path))],
                        {}, 2, float(DURATION), 0.1)
    serial = run_matrix(specs, jobs=1, stream=None)
    assert [f"{r.metrics['rms_err_m']}" for r in serial] == [r["rms_err_m"] for r in cell]


def test_progress_bar_on_stderr(tmp_path, capsys):
    rc = main(["compare", "--laws", "bbs-do", "--profiles", "trex250_ppc", "--seeds", "2",
               "--duration", "2", "--jobs", "1", "--out", str(tmp_path), "--scenario", "hover"])
    assert rc == 0
    cap = capsys.readouterr()
    assert "2/2" in cap.err and "[####" in cap.err
    assert "| bbs-do | trex250_ppc | hover | 30-60 | 2 |" in cap.out


def test_aggregate_excludes_diverged_runs_from_means():
    spec = RunSpec("law", "p.yaml", "s", 0, 1.0, 0.1)
    m = {"rms_err_m": 1.0, "max_err_m": 2.0, "max_tilt_deg": 3.0, "effort_rms_rad": 0.1, "sat_time_frac": 0.0,
         **{k: 0.5 for k in WINDOW_METRICS}, "window_s": "30-80"}
    res = [RunResult(spec, "p", "ok", m), RunResult(spec, "p", "diverged", dict(m, rms_err_m=99.0)),
           RunResult(spec, "p", "error", message="ValueError: boom")]
    (row,) = aggregate(res)
    assert row["rms_err_m"] == 1.0 and row["runs"] == 3 and row["rms_err_window_m"] == 0.5
    assert math.isnan(row["rms_err_window_m_ci95"])  # one flown run: no interval
    assert row["divergence_rate"] == pytest.approx(2 / 3)
    assert "boom" in row["status"]


def test_scaled_figure_eight_follows_airframe_size():
    small = scaled_figure8(load_profile("trex250_ppc"))
    big = scaled_figure8(load_profile("xcell60_wang2019"))
    assert big.trajectory.x_amp_m == pytest.approx(10.0)
    assert small.trajectory.x_amp_m == pytest.approx(10.0 * (0.35 / 8.2) ** (1 / 3))
    assert math.isfinite(small.duration_s)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--seeds", "0"], "--seeds must be at least 1"),
        (["--jobs", "0"], "--jobs must be at least 1"),
        (["--laws", "nope"], "unknown law 'nope'"),
        (["--scenario", "nope"], "unknown scenario 'nope'"),
        (["--scenario", "ghost=hover", "--profiles", "trex250_ppc"], "profile 'ghost' is not in the comparison"),
        (["--profiles", "/nonexistent/x.yaml"], "cannot read profile"),
        (["--duration", "-1"], "--duration must be positive"),
    ],
)
def test_bad_input_is_a_one_line_error(argv, message, tmp_path, capsys):
    assert main(["compare", "--out", str(tmp_path / "o")] + argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()  # nothing written before validation passed


def test_law_that_cannot_be_built_for_an_airframe_is_no_gains(tmp_path):
    """A pedal column of zeros makes the allocation singular: reported, not run, not a crash."""
    from heliflight.compare import run_one

    text = Path(load_profile("trex250_ppc").source_path).read_text()
    text = text.replace("[-1.23, 0.0, 0.0, 451.7]", "[-1.23, 0.0, 0.0, 0.0]")
    path = tmp_path / "trex_nopedal.yaml"
    path.write_text(text)
    r = run_one(RunSpec("ppc", str(path), "trex-figure8", 0, 1.0, 0.1))
    assert r.status == "no gains" and "singular" in r.message


def test_window_shows_seed_000_result():
    """After the disturbances set in ([30, 80] s) BBS+GPIO beats BBS+DO clearly in y, z and yaw
    (seed 000, Figs. 3-6), which the whole-run RMS hides."""
    prof = str(load_profile("xcell60_wang2019").source_path)
    gpio, do = (run_one(RunSpec(law, prof, "wang2019", 0, None, 0.1)) for law in ("bbs-gpio", "bbs-do"))
    assert gpio.status == do.status == "ok" and gpio.metrics["window_s"] == "30-80"
    for k in ("rms_err_window_y_m", "rms_err_window_z_m", "rms_err_window_yaw_rad"):
        assert do.metrics[k] > 5.0 * gpio.metrics[k], k
    assert do.metrics["rms_err_window_m"] > 1.5 * gpio.metrics["rms_err_window_m"]
    assert abs(do.metrics["rms_err_m"] / gpio.metrics["rms_err_m"] - 1.0) < 0.2  # whole run: no visible difference


def test_interval95_is_student_t():
    assert interval95([1.0, 3.0]) == pytest.approx(12.706204736 * math.sqrt(2.0) / math.sqrt(2.0))
    assert math.isnan(interval95([1.0]))


def test_sweep_grid_and_heat_maps(tmp_path, capsys):
    rc = main(["compare", "--laws", "bbs-gpio", "--profiles", "xcell60_wang2019", "--seeds", "1", "--duration", "3",
               "--jobs", "1", "--out", str(tmp_path), "--sweep", "perturb=0.1,0.2", "--sweep", "latency_ms=0,20",
               "--sweep", "noise=0,1"])
    assert rc == 0
    rows = read_csv(tmp_path / "compare.csv")
    assert sorted((float(r["perturb"]), float(r["latency_ms"]), float(r["noise"])) for r in rows) == [
        (p, lat, n) for p in (0.1, 0.2) for lat in (0.0, 20.0) for n in (0.0, 1.0)]
    assert len({r["rms_err_m"] for r in rows}) == 8  # every condition changes the flight
    for key in ("rms_err_window_m", "divergence_rate"):
        assert (tmp_path / f"sweep_{key}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_wind_sweep_columns_heat_maps_and_rms(tmp_path, capsys):
    """2 laws x 2 winds x 1 seed (hover, before its disturbances): a wind_m_s column per row, heat
    maps, the wind in the progress label, and wind raising the error of both laws."""
    rc = main(["compare", "--laws", "bbs-gpio,bbs-do", "--profiles", "xcell60_wang2019", "--scenario", "hover",
               "--seeds", "1", "--duration", "4", "--jobs", "2", "--out", str(tmp_path), "--sweep", "wind_m_s=0,6"])
    assert rc == 0
    assert "wind_m_s=6" in capsys.readouterr().err
    rows = {(r["law"], float(r["wind_m_s"])): r for r in read_csv(tmp_path / "compare.csv")}
    assert sorted(rows) == [(law, w) for law in ("bbs-do", "bbs-gpio") for w in (0.0, 6.0)]
    for law in ("bbs-do", "bbs-gpio"):
        calm, windy = rows[(law, 0.0)], rows[(law, 6.0)]
        assert calm["status"] == windy["status"] == "ok"
        assert float(windy["rms_err_m"]) > 2.0 * float(calm["rms_err_m"]), law
    runs = read_csv(tmp_path / "runs.csv")
    assert sorted(float(r["wind_m_s"]) for r in runs) == [0.0, 0.0, 6.0, 6.0]
    for key in ("rms_err_window_m", "divergence_rate"):
        assert (tmp_path / f"sweep_{key}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "| wind_m_s |" in (tmp_path / "compare.md").read_text()


@pytest.mark.parametrize("sweep, message", [
    ("gain=1,2", "--sweep gain=1,2: expected KEY=V1,V2,... with KEY one of"),
    ("perturb=0.1,x", "values must be numbers"),
    ("latency_ms=-5", "each value must be in [0, 1000]"),
    ("wind_m_s=0,30", "--sweep wind_m_s=0,30: each value must be in [0, 25]"),
])
def test_bad_sweep_is_one_line(sweep, message, capsys):
    assert main(["compare", "--laws", "bbs-gpio", "--profiles", "xcell60_wang2019", "--sweep", sweep]) == 2
    assert message in capsys.readouterr().err
