"""Full runs of every behaviour with every controller; writes benchmarks/results/behaviours.json.

CI runs the full `stand` and `walk` (tests/); the other behaviours' full runs live here.

    python benchmarks/run_behaviours.py [--tasks jump climb_ladder ...] [--controllers analytic qp]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from datetime import UTC, datetime

import wbc
from wbc.behaviour import discover
from wbc.controllers.base import OWN
from wbc.report import cpu_name
from wbc.runner import RunConfig, run

wbc.set_thread_limits()  # one BLAS and OpenMP thread, before anything is timed

HERE = os.path.dirname(os.path.abspath(__file__))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--tasks", nargs="+", default=None)
    p.add_argument("--controllers", nargs="+", default=None,
                   help="default: this project's controllers (analytic, analytic_plain, qp)")
    p.add_argument("--out", default=os.path.join(HERE, "results", "behaviours.json"))
    args = p.parse_args()
    tasks = args.tasks or sorted(discover())
    controllers = args.controllers or list(OWN)  # the peers (tsid, placo) only when asked for
    load0 = os.getloadavg()
    results = []
    if os.path.exists(args.out):  # keep the other cells of an earlier run
        with open(args.out) as fh:
            results = [r for r in json.load(fh)["runs"]
                       if not (r["task"] in tasks and r["controller"] in controllers)]
    for task in tasks:
        for ctrl in controllers:
            t0 = time.perf_counter()
            res = run(RunConfig(task=task, controller=ctrl))
            s = res.summary()
            s["wall_time_s"] = time.perf_counter() - t0
            results.append(s)
            verdict = "success" if s["success"] else f"FAILED: {s['failure']}"
            print(f"{task:13s} {ctrl:9s} {verdict}  ({s['wall_time_s']:.0f} s wall, "
                  f"step median {s['step_time_us']['median']:.0f} µs)", flush=True)
    results.sort(key=lambda r: (r["task"], r["controller"]))
    doc = {
        "generated": datetime.now(UTC).isoformat(timespec="seconds"),
        "wbc": wbc.__version__, "python": platform.python_version(), "machine": platform.machine(),
        "cpu": cpu_name(), "load_average_before": list(load0), "load_average_after": list(os.getloadavg()),
        "runs": results,
    }
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out, "w") as fh:
        json.dump(doc, fh, indent=1, default=lambda o: o.item() if hasattr(o, "item") else str(o))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
