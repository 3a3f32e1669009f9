"""QP back-ends compared on the problems of a closed-loop run.

1. Record: the QP controller (DAQP) plays a behaviour in MuJoCo through ``wbc.runner``
   (default ``one_foot``: double support, the CoM shift against the contact conditions, the
   break ramp, single support); every problem handed to the back-end is copied.
2. Reference: each problem solved by quadprog (Goldfarb-Idnani, an exact dual active-set
   method), cross-checked with native DAQP at tight settings.
3. Replay: each back-end × settings group solves the recorded sequence in order with one
   solver object, warm-started from step to step as in the loop. Per back-end: solve time
   (the back-end call, conversions included) median and p99, iterations (where the back-end
   reports them), failures (not solved), and the deviation from the reference: contact
   wrenches [N, N·m] and torques [N·m], max and p99 over the solved problems.

    python benchmarks/bench_solvers.py [--task one_foot] [--every 1] [--solvers all]
                                       [--formulation reduced|eliminated] [--out FILE]

Writes JSON to benchmarks/results/solvers.json (problems with the equalities kept; with
``--formulation eliminated --out benchmarks/results/solvers_eliminated.json``, the
eliminated problems that the controller's default form hands to every back-end but OSQP).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

import wbc  # noqa: F401  (sets the BLAS thread limit before anything is timed)
from wbc.controllers.base import Controller, register
from wbc.controllers.qp import QpController, new_solver
from wbc.runner import RunConfig, run
from wbc.solvers import QpProblem, available_solvers, make_solver

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import load_average, machine, stats, write_json  # noqa: E402

wbc.set_thread_limits()  # one BLAS and OpenMP thread, before anything is timed

RESULTS = Path(__file__).resolve().parent / "results"
ENTRANTS = [
    ("daqp-native", "default"), ("proxsuite", "default"), ("proxsuite", "tight"), ("proxsuite", "loose"),
    ("daqp", "default"), ("quadprog", "default"), ("proxqp", "default"), ("clarabel", "default"),
    ("osqp", "default"),
]


@register("qp_recorded")
class RecordingQp(Controller):
    """The QP controller, which also hands every ``EVERY``-th step's problem (and the map of
    its variables) to ``RECORDED``, through the public ``QpController.build``."""

    def __init__(self, **options) -> None:
        super().__init__()
        self.qp = QpController(**options)
        self.calls = 0

    def _step(self, robot, contacts, motion, force):
        if self.calls % EVERY[0] == 0:
            p, var = self.qp.build(robot, contacts, [*motion, *force])
            RECORDED.append({"p": QpProblem.unchecked(p.H.copy(), p.g.copy(), p.A.copy(), p.b.copy(), p.C.copy(),
                                                      p.l.copy(), p.u.copy()), "var": var})
        self.calls += 1
        return self.qp.compute(robot, contacts, [*motion, *force])


RECORDED: list = []
EVERY = [1]


def _torque(rec, y):
    """τ of a recorded problem's solution y (z for an eliminated problem)."""
    var = rec["var"]
    return var.torque(var.expand(y))


def _forces(rec, y):
    """The stacked contact wrenches of a recorded problem's solution y."""
    var = rec["var"]
    x = var.expand(y)
    return np.concatenate([x[s] for s in var.forces]) if var.forces else np.zeros(0)


def _stats(a) -> dict:
    """A unitless sample's statistics (iterations, deviations)."""
    return stats(a, scale=1.0, suffix="")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--task", default="one_foot")
    ap.add_argument("--mu", type=float, default=0.7)
    ap.add_argument("--every", type=int, default=1, help="record every k-th problem")
    ap.add_argument("--formulation", default="reduced", choices=("reduced", "eliminated"),
                    help="the problems to record: equalities kept ('reduced': OSQP's default form; "
                         "solvers.json) or eliminated (the other back-ends' default form; "
                         "solvers_eliminated.json)")
    ap.add_argument("--solvers", default="all", help="'all' or a comma list of name[/settings]")
    ap.add_argument("--out", type=Path, default=RESULTS / "solvers.json")
    args = ap.parse_args()
    EVERY[0] = args.every
    entrants = ENTRANTS if args.solvers == "all" else [
        (s.split("/")[0], s.split("/")[1] if "/" in s else "default") for s in args.solvers.split(",")]
    load0 = load_average()
    t0 = time.time()
    res = run(RunConfig(task=args.task, controller="qp_recorded", mu=args.mu,
                        controller_options={"solver": "daqp-native", "formulation": args.formulation}))
    recs = RECORDED
    print(f"recorded {len(recs)} problems from {args.task} (success {res.outcome.success}) in {time.time() - t0:.0f} s")
    # reference
    ref_solver = make_solver("quadprog")
    chk_solver = make_solver("daqp-native", "tight")
    refs, cross = [], []
    for rec in recs:
        s = ref_solver.solve(rec["p"])
        c = chk_solver.solve(rec["p"])
        refs.append(s.x if s.found else None)
        if s.found and c.found:
            cross.append(float(np.max(np.abs(s.x - c.x))))
    print(f"reference: {sum(r is not None for r in refs)}/{len(recs)} solved; quadprog vs DAQP tight max |Δx| "
          f"{max(cross):.2e}")
    rows = []
    avail = available_solvers()
    for name, settings in entrants:
        if name not in avail:
            rows.append({"solver": name, "settings": settings, "skipped": "not installed"})
            continue
        # the back-end as the QP controller builds it (its default options and arguments)
        solver = new_solver(name, settings, eliminated=args.formulation == "eliminated")
        times, iters, fails, df, dt_ = [], [], 0, [], []
        t_start = time.time()
        for rec, xr in zip(recs, refs, strict=True):
            t = time.perf_counter()
            sol = solver.solve(rec["p"])
            times.append(time.perf_counter() - t)
            if not sol.found:
                fails += 1
                continue
            if sol.iterations >= 0:
                iters.append(sol.iterations)
            if xr is not None:
                df.append(float(np.max(np.abs(_forces(rec, sol.x) - _forces(rec, xr)), initial=0.0)))
                dt_.append(float(np.max(np.abs(_torque(rec, sol.x) - _torque(rec, xr)))))
        row = {
            "solver": name, "settings": settings, "problems": len(recs),
            "time_us": stats(times, suffix=""),
            "iterations": _stats(iters) if iters else "not reported",
            "failures": fails,
            "force_deviation_N": _stats(df),
            "torque_deviation_Nm": _stats(dt_),
            "wall_s": time.time() - t_start,
        }
        rows.append(row)
        it = row["iterations"]
        it_s = f"{it['median']:.0f}/{it['max']:.0f}" if isinstance(it, dict) else "-"
        print(f"{name:12s} {settings:8s} median {row['time_us']['median']:8.1f} µs  p99 {row['time_us']['p99']:9.1f}"
              f"  it {it_s:>9s}  fail {fails:4d}  dF max {row['force_deviation_N']['max']:.2e} N"
              f"  dτ max {row['torque_deviation_Nm']['max']:.2e} N·m")
    doc = {
        "benchmark": "QP back-ends on the problems of a closed-loop run",
        "task": args.task, "mu": args.mu, "formulation": args.formulation, "problems": len(recs), "every": args.every,
        "recording_run_success": bool(res.outcome.success),
        "problem_sizes": sorted({(r["p"].n, r["p"].n_eq, r["p"].n_in) for r in recs}),
        "reference": {"solver": "quadprog", "cross_check": "daqp-native/tight",
                      "cross_check_max_abs_dx": max(cross) if cross else None},
        "results": rows,
        "machine": machine(load0),
    }
    write_json(args.out, doc)



if __name__ == "__main__":
    main()
