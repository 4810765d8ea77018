"""Without numba the compiled kernels run as plain Python (heliflight/jit.py) with the same outputs:
every law's offline closed loop (the BBS chain and GPIO, the DO, the seed-001/003 chains, the ESO,
the seed-000 plant kernel) recorded with numba and with ``HELIFLIGHT_NO_NUMBA=1``, equal within
1e-9 on every column."""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np

from heliflight.recorder import read_record

LAWS = ("bbs-gpio", "bbs-do", "zouhuo", "aadrc", "ppc")


def _sim(tmp_path, tag: str, no_numba: bool) -> dict:
    env = dict(os.environ, HELIFLIGHT_NO_NUMBA="1" if no_numba else "0")
    rec = tmp_path / f"{tag}.hfr"
    cmd = [sys.executable, "-m", "heliflight", "sim", "--airframe", "xcell60_wang2019", "--scenario", "wang2019",
           "--duration", "4", "--record", str(rec)]
    for law in LAWS:
        cmd += ["--controller", law]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    # the first law's record is FILE, each other's FILE.LAW (heliflight sim --record)
    return {law: read_record(rec if k == 0 else rec.with_name(f"{rec.name}.{law}")) for k, law in enumerate(LAWS)}


def test_the_laws_and_the_plant_give_the_same_outputs_with_and_without_numba(tmp_path):
    compiled, plain = _sim(tmp_path, "numba", False), _sim(tmp_path, "plain", True)
    for law in LAWS:
        a, b = compiled[law], plain[law]
        assert a.fields == b.fields and len(a.data) == len(b.data) > 100, law
        for name in a.fields:
            x, y = a.column(name), b.column(name)
            if np.issubdtype(np.asarray(x).dtype, np.number):
                np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-9, err_msg=f"{law}: {name}")
