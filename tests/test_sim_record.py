"""`heliflight sim --record` writes a flight record that `heliflight analyze` reads back consistently."""
import json

import pytest

from heliflight.cli import main
from heliflight.recorder import read_record


def test_sim_record_roundtrip_through_analyze(tmp_path):
    rec, sim_js, an_js = tmp_path / "gpio.hfr", tmp_path / "sim.json", tmp_path / "an.json"
    assert main(["sim", "--duration", "30", "--record", str(rec), "--json", str(sim_js)]) == 0
    r = read_record(rec)
    assert r.complete and r.meta["controller"] == "bbs-gpio" and r.meta["source"] == "sim"
    assert r.data.shape[0] == 1501
    assert main(["analyze", str(rec), "--json", str(an_js)]) == 0
    sim = json.loads(sim_js.read_text())
    an = json.loads(an_js.read_text())
    assert an["format"] == "record"
    for a in "xyz":
        assert an["rms_error_m"][a] == pytest.approx(sim["rms_error_m"][a], rel=1e-9)
