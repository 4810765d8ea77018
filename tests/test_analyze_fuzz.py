"""Corruption fuzzer over every log format: flipped bytes, zeroed and random blocks, cuts.

Each mutated copy must give a partial result with a warning or one clear LogFormatError, never a
traceback or a hang (every case is timed)."""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from heliflight.analysis.cli import run
from heliflight.analysis.metrics import compute_metrics
from heliflight.analysis.readers import LogFormatError, load_log
from heliflight.recorder import RecordWriter

DATA = Path(__file__).parent / "data"
N_CASES = 12
MAX_S_PER_CASE = 10.0


def _record(path: Path) -> bytes:
    fields = ["t_s", "est.pos_ned_m.x", "est.pos_ned_m.y", "est.pos_ned_m.z", "ref.pos_ned_m.x",
              "ref.pos_ned_m.y", "ref.pos_ned_m.z"]
    with RecordWriter(path, fields, {"controller": "bbs-gpio"}) as w:
        for k in range(2000):
            t = k * 0.01
            w.write_cycle([t, np.sin(t), np.cos(t), -5.0, np.sin(t) + 0.1, np.cos(t), -5.0])
            if k % 500 == 0:
                w.write_event(t, "mode", "OFFBOARD", mode="OFFBOARD")
    return path.read_bytes()


def _mutate(raw: bytes, rng: np.random.Generator) -> bytes:
    b = bytearray(raw)
    kind = rng.integers(0, 4)
    if kind == 0:  # flipped bytes
        for i in rng.integers(0, len(b), size=int(rng.integers(1, 20))):
            b[i] ^= int(rng.integers(1, 256))
    elif kind == 1:  # a zeroed block (a lost flash page)
        i, n = int(rng.integers(0, len(b))), int(rng.integers(16, 4096))
        b[i:i + n] = bytes(len(b[i:i + n]))
    elif kind == 2:  # random garbage block
        i = int(rng.integers(0, len(b)))
        n = int(rng.integers(16, 4096))
        b[i:i + n] = rng.integers(0, 256, size=len(b[i:i + n]), dtype=np.uint8).tobytes()
    else:  # cut
        b = b[: int(rng.integers(0, len(b)))]
    return bytes(b)


SOURCES = {
    "record": None,
    "tlog": DATA / "ardupilot_heli_sitl_flight.tlog",
    "dataflash": DATA / "ardupilot_heli_sitl_flight.bin",
    "ulog": DATA / "px4_sample_log_small.ulg",
}


@pytest.mark.parametrize("fmt", list(SOURCES))
def test_corrupted_logs_never_crash(tmp_path: Path, fmt: str) -> None:
    if fmt == "ulog":
        pytest.importorskip("pyulog", reason="ULog needs pyulog: pip install 'heliflight[ulog]'")
    src = SOURCES[fmt]
    raw = _record(tmp_path / "src.hfr") if src is None else src.read_bytes()
    rng = np.random.default_rng(11)
    ext = {"record": ".hfr", "tlog": ".tlog", "dataflash": ".bin", "ulog": ".ulg"}[fmt]
    outcomes = {"partial": 0, "error": 0, "clean": 0}
    for i in range(N_CASES):
        path = tmp_path / f"m{i}{ext}"
        path.write_bytes(_mutate(raw, rng))
        t0 = time.monotonic()
        try:
            log = load_log(str(path))
        except LogFormatError as exc:
            msg = str(exc)
            assert str(path) in msg and "\n" not in msg
            outcomes["error"] += 1
        else:
            compute_metrics(log)
            if log.problem:
                assert log.recovered_message()
                outcomes["partial"] += 1
            else:
                outcomes["clean"] += 1  # a flip inside a payload a format cannot detect
        assert time.monotonic() - t0 < MAX_S_PER_CASE, f"case {i} took too long"
    print(fmt, outcomes)
    assert outcomes["partial"] >= 1


def test_cli_on_a_corrupt_record_warns_once(tmp_path: Path, capsys) -> None:
    raw = bytearray(_record(tmp_path / "src.hfr"))
    raw[len(raw) // 3] ^= 0x55
    (tmp_path / "c.hfr").write_bytes(bytes(raw))
    run([str(tmp_path / "c.hfr")], quiet=True)
    err = capsys.readouterr().err
    assert err.count("warning:") == 1 and "corrupt region" in err
