"""Per-step cost of the analytic controller: Talos standing in double support.

Each step: a state near the nominal posture (nominal q, v = ``--noise`` · N(0, 1)), then
``robot.update(q, v)`` (timed here: the model update), then ``controller.compute`` (its own
``cmd.timings``: ``build`` = contact and task dynamics, ``solve`` = the torques, internal forces,
reaction-force control). Tasks: CoM, torso orientation, posture; the default controller
(reaction-force control and internal forces on).

    python benchmarks/bench_analytic_step.py [--steps 5000] [--warmup 200] [--out PATH]

Writes JSON (median, p99, mean, max per part, in µs) to benchmarks/results/analytic_step.json.
The BLAS thread count, the load average and the CPU are recorded with the numbers: on the shared
machines these were measured on, other jobs' load changes them more than anything in the code.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pinocchio as pin
from threadpoolctl import threadpool_info, threadpool_limits

import wbc  # imported before anything is timed; the BLAS limit is (re)applied in main()
from wbc.controllers.analytic import AnalyticController
from wbc.report import cpu_name

RESULTS = Path(__file__).resolve().parent / "results"


def _stats(samples_s: list[float]) -> dict[str, float]:
    a = np.asarray(samples_s) * 1e6
    return {
        "median_us": float(np.median(a)),
        "p99_us": float(np.percentile(a, 99)),
        "mean_us": float(a.mean()),
        "max_us": float(a.max()),
    }



def run(steps: int, warmup: int, noise: float, seed: int) -> dict:
    robot = wbc.load_robot("talos")
    lx, ly = robot.sole_size
    q = robot.q_nominal.copy()
    robot.update(q, np.zeros(robot.nv))
    contacts = [wbc.PlaneContact(robot.foot(side), lx, ly) for side in ("left", "right")]
    com = wbc.ComTask()
    com.set_reference(robot.com)
    torso = wbc.FrameTask(robot.profile.torso, "orientation", kp=50.0)
    torso.set_reference(robot.placement(robot.profile.torso))
    tasks = [com, torso, wbc.PostureTask(robot)]
    controller = AnalyticController()
    rng = np.random.default_rng(seed)
    vs = noise * rng.standard_normal((warmup + steps, robot.nv))

    t_update, t_build, t_solve, t_compute, t_step = [], [], [], [], []
    statuses: Counter[str] = Counter()
    clamped_rows = 0
    for i in range(warmup + steps):
        t0 = time.perf_counter()
        robot.update(q, vs[i])
        t1 = time.perf_counter()
        cmd = controller.compute(robot, contacts, tasks)
        t2 = time.perf_counter()
        if i < warmup:
            continue
        t_update.append(t1 - t0)
        t_compute.append(t2 - t1)
        t_step.append(t2 - t0)
        t_build.append(cmd.timings["build"])
        t_solve.append(cmd.timings["solve"])
        statuses[cmd.status] += 1
        clamped_rows += cmd.info.get("clamped_rows", 0)

    return {
        "benchmark": "analytic controller step, Talos standing (double support)",
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "steps": steps,
        "warmup": warmup,
        "velocity_noise": noise,
        "seed": seed,
        "tasks": [t.name for t in tasks],
        "contacts": [c.name for c in contacts],
        "controller": {
            "reaction_force_control": controller.reaction_force_control,
            "internal_forces": controller.internal_forces,
            "rank_tol": controller.rank_tol,
        },
        "timings": {
            "model_update": _stats(t_update),
            "build": _stats(t_build),
            "solve": _stats(t_solve),
            "compute_wall": _stats(t_compute),
            "step_total": _stats(t_step),
        },
        "statuses": dict(statuses),
        "clamped_rows_total": clamped_rows,
        "machine": {
            "cpu": cpu_name(),
            "cpu_count": os.cpu_count(),
            "load_average_1_5_15": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
            "python": platform.python_version(),
            "numpy": np.__version__,
            "pinocchio": pin.__version__,
            "wbc": wbc.__version__,
            "blas": [
                {"api": i.get("internal_api"), "threads": i.get("num_threads"), "lib": Path(i.get("filepath", "")).name}
                for i in threadpool_info()
            ],
        },
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--warmup", type=int, default=200)
    ap.add_argument("--noise", type=float, default=0.01, help="velocity noise std [m/s, rad/s]")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--blas-threads",
        type=int,
        default=int(os.environ.get("WBC_BLAS_THREADS", "1")),
        help="BLAS threads for the run (applied again here, after numpy and scipy are loaded)",
    )
    ap.add_argument("--out", type=Path, default=RESULTS / "analytic_step.json")
    args = ap.parse_args(argv)
    if args.steps < 1:
        ap.error("--steps must be >= 1")
    # wbc's own limit is applied before numpy/scipy load their BLAS (a no-op then, as of this
    # writing); applying it here, with every BLAS loaded, makes the run what the docstring says.
    import scipy.linalg  # noqa: F401  (loads scipy's OpenBLAS so that the limit reaches it)

    with threadpool_limits(args.blas_threads, user_api="blas"):
        result = run(args.steps, args.warmup, args.noise, args.seed)
    result["blas_threads_requested"] = args.blas_threads
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    tm = result["timings"]
    print(f"{args.steps} steps -> {args.out}")
    for part in ("model_update", "build", "solve", "compute_wall", "step_total"):
        print(f"  {part:13s} median {tm[part]['median_us']:8.1f} µs   p99 {tm[part]['p99_us']:8.1f} µs")
    print(f"  statuses {result['statuses']}; load average {result['machine']['load_average_1_5_15']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
