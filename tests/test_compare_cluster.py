"""``heliflight compare --scheduler``: a real Dask scheduler and worker (subprocesses bound to
127.0.0.1) run the campaign; the tables equal the local pool's for the same seeds."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from heliflight.cli import main

distributed = pytest.importorskip("distributed", reason="needs dask.distributed: pip install heliflight[cluster]")
ROOT = Path(__file__).resolve().parent.parent
ARGS = ["compare", "--laws", "bbs-gpio,bbs-do", "--profiles", "xcell60_wang2019", "--seeds", "2", "--duration", "34",
        "--sweep", "wind_m_s=0,4"]  # the wind's gusts are seeded per run: same tables on either path


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A scheduler and one single-threaded worker on 127.0.0.1; yields the scheduler address."""
    d = tmp_path_factory.mktemp("dask")
    sched_file = d / "scheduler.json"
    env = dict(os.environ, PYTHONPATH=f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", "0", "--no-dashboard", "--scheduler-file", str(sched_file)],
                              cwd=d, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 30.0
        while not sched_file.exists() or not sched_file.read_text().strip():
            if time.monotonic() > deadline or procs[0].poll() is not None:
                pytest.fail("the Dask scheduler did not start within 30 s")
            time.sleep(0.1)
        time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address,
                                       "--host", "127.0.0.1", "--nthreads", "1", "--nworkers", "1",
                                       "--no-dashboard", "--local-directory", str(d)],
                                      cwd=d, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with distributed.Client(address, timeout="10s") as c:
            c.wait_for_workers(1, timeout=60)
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=5)


def test_cluster_tables_equal_local_ones(cluster, tmp_path, capsys):
    assert main([*ARGS, "--scheduler", cluster, "--out", str(tmp_path / "dask")]) == 0
    bar = capsys.readouterr().err
    assert "[##############################] 8/8" in bar  # progress bar on the cluster path too
    assert main([*ARGS, "--jobs", "1", "--out", str(tmp_path / "local")]) == 0
    for name in ("compare.csv", "runs.csv", "compare.md"):
        assert (tmp_path / "dask" / name).read_text() == (tmp_path / "local" / name).read_text(), name
    assert {r.split(",")[6] for r in (tmp_path / "dask" / "compare.csv").read_text().splitlines()[1:]} == {"0.0", "4.0"}


def test_unreachable_scheduler_is_one_line(capsys):
    rc = main([*ARGS, "--seeds", "1", "--scheduler", "tcp://127.0.0.1:9"])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "--scheduler tcp://127.0.0.1:9" in err and "Traceback" not in err
