"""``heliflight demo``: the paper's headline comparison, no hardware needed.

Runs BBS+GPIO and BBS+DO on seed 000's scenario (offline plant), prints the metrics table and
writes ``--json`` and a plot report into ``--out``.
"""
from __future__ import annotations

import json
from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("demo", help="the paper's scenario with both composite laws, no hardware")
    p.add_argument("--out", default="heliflight-demo", help="folder for the plot and metrics")
    p.add_argument("--json", metavar="FILE", help="metrics JSON path (default OUT/metrics.json)")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=run)


def run(args) -> int:
    from heliflight.metrics import format_table, sim_metrics
    from heliflight.plots import plot_results
    from heliflight.profile import load_profile
    from heliflight.scenarios import make_scenario
    from heliflight.sim import simulate

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    prof = load_profile("xcell60_wang2019")
    results = [simulate(prof, c, make_scenario("wang2019"), seed=args.seed) for c in ("bbs-gpio", "bbs-do")]
    rows = [sim_metrics(r) for r in results]
    print("seed 000 scenario: climbing figure eight, +-10 % parameters, six disturbances from 20 s")
    print(format_table(rows))
    js = Path(args.json) if args.json else out / "metrics.json"
    js.write_text(json.dumps(rows, indent=2))
    png = plot_results(results, out / "demo.png")
    print(f"metrics: {js}\nplot:    {png}")
    return 1 if any(r["diverged"] for r in rows) else 0
