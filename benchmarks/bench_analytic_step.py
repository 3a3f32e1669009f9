"""Per-step cost of the analytic controller's fast path, its reference path and the QP step, on
the same states, interleaved in one process: Talos standing in double support, and on its left
foot in single support, on three sets of states.

* ``nominal``: nominal q, v = ``--noise`` · N(0, 1) (seeded), the scene's tasks at the nominal
  placements: CoM, torso orientation, posture (+ the right foot's pose in single support). On one
  foot the nominal CoM is beside the stance foot: most steps clamp the contact conditions and
  some saturate the torque limits (step 6's re-solve passes), a worst case more than a behaviour.
* ``balanced`` (single support only): the same scene and noise at the posture of the QP
  controller's ``one_foot`` loop 0.1 s after the right foot lifts (the first state of the
  ``replayed`` single-support set), where the CoM is over the stance foot: the scene's tasks at
  that state's placements.
* ``replayed``: the states of the QP controller's closed loops (``benchmarks/_replay.py``:
  ``stand``, and ``one_foot`` from 0.1 s after the right foot lifts), their tasks and contacts as
  the behaviour set them, replayed in order.

At each state, after ``robot.update(q, v)`` (not timed here), ``compute`` of each variant in an
order drawn afresh per state:

* ``analytic_fast``: ``AnalyticController()`` (the compiled terms, ``fast=True``, the default);
* ``analytic_reference``: ``AnalyticController(fast=False)`` (``wbc.dynamics`` and eigh W⁺);
* ``qp``: ``make_controller("qp")``, as it is on this tree.

Each call is timed on the wall clock and on the thread's CPU clock (``time.thread_time``); medians
and p99 per variant (and of each command's own ``build`` and ``solve`` timings), the medians'
ratios to the QP's and the median of the per-state ratios, the statuses and the steps whose
torque limits bound (``saturated``), and the fast path's steps split by it (medians, p99 and their
ratio, saturated over unsaturated; max |Δτ| on the saturated ones). The torques of the two analytic
paths are compared (max |Δτ| [N·m]). CPU and load average are recorded.

A pass of step 6 kernel by kernel (``--pass-breakdown``, on captured inputs of the nominal
single-support passes, each kernel timed alone; ``pass_breakdown`` in the JSON).

    python benchmarks/bench_analytic_step.py [--steps 3000] [--warmup 200] [--states nominal,balanced,replayed]
                                             [--pass-breakdown 40] [--out PATH]

Writes JSON to benchmarks/results/analytic_step.json.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pinocchio as pin
from threadpoolctl import threadpool_info, threadpool_limits

import wbc  # imported before anything is timed; the BLAS limit is (re)applied in main()
from wbc.controllers import analytic_kernel as K
from wbc.controllers import analytic_saturation as AS
from wbc.controllers import make_controller
from wbc.controllers.analytic import AnalyticController
from wbc.controllers.analytic_pass import resolve_pass, restrict, restricted_posture
from wbc.report import cpu_name

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _replay import live, record  # noqa: E402
from _timing import stats  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
VARIANTS = ("analytic_fast", "analytic_reference", "qp")
#: the state sets and the supports each is run in
STATE_SETS = {"nominal": ("double", "single"), "balanced": ("single",), "replayed": ("double", "single")}


def _scene(robot, support: str) -> tuple[list, list]:
    lx, ly = robot.sole_size
    sides = ("left", "right") if support == "double" else ("left",)
    contacts = [wbc.PlaneContact(robot.foot(side), lx, ly) for side in sides]
    com = wbc.ComTask()
    com.set_reference(robot.com)
    torso = wbc.FrameTask(robot.profile.torso, "orientation", kp=50.0)
    torso.set_reference(robot.placement(robot.profile.torso))
    tasks = [com, torso, wbc.PostureTask(robot)]
    if support == "single":
        foot = wbc.FrameTask(robot.foot("right"), "pose")
        foot.set_reference(robot.placement(robot.foot("right")))
        tasks.append(foot)
    return contacts, tasks


def _nominal(support: str, steps: int, noise: float, seed: int, balanced: bool = False):
    """(robot, a function of the state index giving (q, v, contacts, tasks)) of the nominal states
    (``balanced``: at the first recorded ``one_foot`` state's q instead of the nominal q)."""
    robot = wbc.load_robot("talos")
    q = record(support, 1).states[0][0].copy() if balanced else robot.q_nominal.copy()
    robot.update(q, np.zeros(robot.nv))
    contacts, tasks = _scene(robot, support)
    rng = np.random.default_rng(seed)
    vs = noise * rng.standard_normal((steps, robot.nv))
    return robot, lambda i: (q, vs[i], contacts, tasks)


def _replayed(support: str, steps: int):
    """(robot, a function of the state index giving (q, v, contacts, tasks)) of a recorded closed loop."""
    rec = record(support, steps)
    load = live(rec.states)

    def state(i):
        contacts, tasks = load(i)
        return rec.states[i][0], rec.states[i][1], contacts, tasks

    return wbc.load_robot("talos"), state


def run_support(support: str, steps: int, warmup: int, noise: float, seed: int, states: str = "nominal") -> dict:
    robot, state = (_replayed(support, warmup + steps) if states == "replayed"
                    else _nominal(support, warmup + steps, noise, seed, balanced=states == "balanced"))
    ctrl = {"analytic_fast": AnalyticController(), "analytic_reference": AnalyticController(fast=False),
            "qp": make_controller("qp")}
    rng = np.random.default_rng(seed)
    wall: dict[str, list[float]] = {k: [] for k in VARIANTS}
    cpu: dict[str, list[float]] = {k: [] for k in VARIANTS}
    statuses: dict[str, Counter] = {k: Counter() for k in VARIANTS}
    parts: dict[str, dict[str, list[float]]] = {k: {"build": [], "solve": []} for k in VARIANTS}
    paths: Counter[str] = Counter()
    dtau = []
    saturated = 0
    sat_steps: list[bool] = []  # per timed state: did the fast path's torque limits bind
    for i in range(warmup + steps):
        q, v, contacts, tasks = state(i)
        robot.update(q, v)
        cmds = {}
        for k in rng.permutation(VARIANTS):
            c0, t0 = time.thread_time(), time.perf_counter()
            cmds[k] = ctrl[k].compute(robot, contacts, tasks)
            t1, c1 = time.perf_counter(), time.thread_time()
            if i >= warmup:
                wall[k].append(t1 - t0)
                cpu[k].append(c1 - c0)
        if i < warmup:
            continue
        for k in VARIANTS:
            statuses[k][cmds[k].status] += 1
            for part in ("build", "solve"):
                parts[k][part].append(cmds[k].timings.get(part, np.nan))
        paths[cmds["analytic_fast"].info.get("path", "?")] += 1
        sat_steps.append(cmds["analytic_fast"].info.get("saturated", 0) > 0)
        saturated += sat_steps[-1]
        dtau.append(float(np.max(np.abs(cmds["analytic_fast"].tau - cmds["analytic_reference"].tau))))
    qp_w, qp_c = np.asarray(wall["qp"]), np.asarray(cpu["qp"])
    sat = np.asarray(sat_steps, dtype=bool)
    fw, fc, dt = np.asarray(wall["analytic_fast"]), np.asarray(cpu["analytic_fast"]), np.asarray(dtau)
    out = {
        "states": states,
        "support": support,
        "contacts": [c.name for c in contacts],
        "tasks": [t.name for t in tasks],
        "wall": {k: stats(wall[k]) for k in VARIANTS},
        "thread_time": {k: stats(cpu[k]) for k in VARIANTS},
        "parts_wall": {k: {p: stats(v) for p, v in parts[k].items()} for k in VARIANTS},
        "ratio_to_qp": {},
        "statuses": {k: dict(v) for k, v in statuses.items()},
        "fast_paths": dict(paths),
        "analytic_fast_saturated_steps": saturated,
        "max_abs_dtau_fast_vs_reference_Nm": float(max(dtau)),
        "median_abs_dtau_fast_vs_reference_Nm": float(np.median(dtau)),
        # the fast path's steps split by whether its torque limits bound (step 6's passes ran)
        "analytic_fast_by_saturation": {
            "unsaturated": {"wall": stats(fw[~sat]), "thread_time": stats(fc[~sat])} if (~sat).any() else None,
            "saturated": {"wall": stats(fw[sat]), "thread_time": stats(fc[sat]),
                          "max_abs_dtau_fast_vs_reference_Nm": float(dt[sat].max())} if sat.any() else None,
            "saturated_over_unsaturated_median_wall": (float(np.median(fw[sat]) / np.median(fw[~sat]))
                                                       if sat.any() and (~sat).any() else None),
            "saturated_over_unsaturated_median_thread_time": (float(np.median(fc[sat]) / np.median(fc[~sat]))
                                                              if sat.any() and (~sat).any() else None),
        },
    }
    for k in ("analytic_fast", "analytic_reference"):
        w, c = np.asarray(wall[k]), np.asarray(cpu[k])
        out["ratio_to_qp"][k] = {
            "median_wall": float(np.median(w) / np.median(qp_w)),
            "median_thread_time": float(np.median(c) / np.median(qp_c)),
            "per_state_median_wall": float(np.median(w / qp_w)),
            "p99_over_own_median_wall": float(np.percentile(w, 99) / np.median(w)),
        }
    return out


def _median_us(f, args: tuple, repeats: int) -> float:
    """Median thread CPU time [µs] of ``f(*args)`` over ``repeats`` calls (after one untimed)."""
    f(*args)
    ts = []
    for _ in range(repeats):
        c0 = time.thread_time()
        f(*args)
        ts.append(time.thread_time() - c0)
    return float(np.median(ts) * 1e6)


def pass_breakdown(steps: int, noise: float, seed: int, n_pass: int, repeats: int = 30) -> dict:
    """Step 6's compiled passes on the nominal single-support states: the passes per saturated step,
    and, on ``n_pass`` of the passes' captured inputs (evenly spaced), each kernel of a pass timed
    alone (median thread CPU [µs] per pass): the whole pass (``resolve_pass``), the free-joint terms
    (``restrict``), null(W_f) (``restricted_null``), W_f⁺ (``pinv_null``), the motion torque
    (``motion_torque``; ``motion_torque_without_posture`` the same without the null-space posture
    levels: the difference is the posture's least squares (33)) and the reaction-force control
    (``clamp``)."""
    robot, state = _nominal("single", steps, noise, seed)
    ctrl = AnalyticController()
    captured: list[tuple] = []

    def capture(*a):
        captured.append(tuple(x.copy() if isinstance(x, np.ndarray) else x for x in a))
        return resolve_pass(*a)

    saturated = 0
    AS.resolve_pass = capture
    try:
        for i in range(steps):
            q, v, contacts, tasks = state(i)
            robot.update(q, v)
            saturated += ctrl.compute(robot, contacts, tasks).info["saturated"] > 0
    finally:
        AS.resolve_pass = resolve_pass
    rows: dict[str, list[float]] = {}
    for args in captured[:: max(1, len(captured) // max(n_pass, 1))][:n_pass]:
        (W, PhiS, G, f0, qdd0, X, F, lev, Jp, dJp, fsp, post, Z, free, tau_fixed, Cf, tf, Ci, C, d, fz, clamp_on,
         rank_tol, rcond, iters) = args
        Wf, PhiSf, Gf, f0f, qdd0f, Xf, Ff = restrict(W, PhiS, G, f0, qdd0, X, F, free, tau_fixed)
        st, Zf = K.restricted_null(Z, free)
        st2, Wpf = K.pinv_null(Wf, Zf, rank_tol) if not st else (st, Wf)
        if st or st2:
            continue
        pf = restricted_posture(post, Wf.shape[0])  # as resolve_pass marks them
        m_args = (Wpf, Zf, Xf, Ff, lev, PhiSf, qdd0f, Jp, dJp, fsp, pf, Gf, f0f, Cf, tf, Ci, rcond[0], rcond[1],
                  rcond[2], None, np.flatnonzero(~free))
        m_bare = (*m_args[:7], Jp[:0], dJp[:0], fsp[:0], pf[:0], *m_args[11:])
        tau_f = K.motion_torque(*m_args)
        timed = {
            "resolve_pass": (resolve_pass, args),
            "restrict": (restrict, (W, PhiS, G, f0, qdd0, X, F, free, tau_fixed)),
            "restricted_null": (K.restricted_null, (Z, free)),
            "pinv_null": (K.pinv_null, (Wf, Zf, rank_tol)),
            "motion_torque": (K.motion_torque, m_args),
            "motion_torque_without_posture": (K.motion_torque, m_bare),
            "clamp": (K.clamp, (C, d, fz, Gf, f0f, Wf, tau_f, Xf, rcond[4], rcond[5], iters, rcond[6], rcond[7],
                                rcond[3])),
        }
        for name, (f, a) in timed.items():
            if name == "clamp" and not clamp_on:
                continue
            rows.setdefault(name, []).append(_median_us(f, a, repeats))
    return {
        "states": "nominal", "support": "single", "steps": steps,
        "saturated_steps": saturated, "passes": len(captured),
        "passes_per_saturated_step": len(captured) / saturated if saturated else None,
        "passes_timed": len(rows.get("resolve_pass", [])),
        "median_thread_time_us": {k: float(np.median(v)) for k, v in rows.items()},
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--warmup", type=int, default=200)
    ap.add_argument("--noise", type=float, default=0.01, help="velocity noise std [m/s, rad/s]")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--states", default="nominal,balanced,replayed",
                    help="comma list of nominal, balanced (single support only), replayed")
    ap.add_argument("--blas-threads", type=int, default=int(os.environ.get("WBC_BLAS_THREADS", "1")),
                    help="BLAS threads for the run (applied again here, after numpy and scipy are loaded)")
    ap.add_argument("--pass-breakdown", type=int, default=40,
                    help="step 6's passes timed kernel by kernel (nominal single support; 0: none)")
    ap.add_argument("--out", type=Path, default=RESULTS / "analytic_step.json")
    args = ap.parse_args(argv)
    if args.steps < 1:
        ap.error("--steps must be >= 1")
    sets = [x for x in args.states.split(",") if x]
    bad = [x for x in sets if x not in STATE_SETS]
    if bad or not sets:
        ap.error(f"--states: unknown {bad or args.states!r}; choose from {', '.join(STATE_SETS)}")
    import scipy.linalg  # noqa: F401  (loads scipy's OpenBLAS so that the limit reaches it)

    load_before = list(os.getloadavg())
    with threadpool_limits(args.blas_threads, user_api="blas"):
        runs = [run_support(s, args.steps, args.warmup, args.noise, args.seed, st) for st in sets
                for s in STATE_SETS[st]]
        breakdown = (pass_breakdown(min(args.steps, 1000), args.noise, args.seed, args.pass_breakdown)
                     if args.pass_breakdown > 0 else None)
        pools = threadpool_info()  # inside the limit: the thread counts the runs had
    result = {
        "benchmark": "analytic controller step (fast and reference paths) and the QP step, Talos, same states "
                     "(nominal, balanced and replayed)",
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "steps": args.steps, "warmup": args.warmup, "velocity_noise": args.noise, "seed": args.seed,
        "runs": runs,
        "pass_breakdown": breakdown,
        "machine": {
            "cpu": cpu_name(), "cpu_count": os.cpu_count(),
            "load_average_1_5_15_before": load_before, "load_average_1_5_15_after": list(os.getloadavg()),
            "python": platform.python_version(), "numpy": np.__version__, "pinocchio": pin.__version__,
            "wbc": wbc.__version__, "blas_threads_requested": args.blas_threads,
            "blas": [{"api": i.get("internal_api"), "threads": i.get("num_threads"),
                      "lib": Path(i.get("filepath", "")).name} for i in pools],
        },
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    print(f"{args.steps} states per support -> {args.out}; load {result['machine']['load_average_1_5_15_after']}")
    for r in runs:
        for k in VARIANTS:
            w, c = r["wall"][k], r["thread_time"][k]
            print(f"  {r['states']:8s} {r['support']:6s} {k:18s} wall median {w['median_us']:7.1f} "
                  f"p99 {w['p99_us']:7.1f} µs   thread median {c['median_us']:7.1f} p99 {c['p99_us']:7.1f} µs")
        for k, v in r["ratio_to_qp"].items():
            print(f"  {r['states']:8s} {r['support']:6s} {k:18s} / qp: median wall {v['median_wall']:.2f}, thread "
                  f"{v['median_thread_time']:.2f}, per state {v['per_state_median_wall']:.2f}; "
                  f"p99/median {v['p99_over_own_median_wall']:.2f}")
        print(f"  {r['states']:8s} {r['support']:6s} max |τ_fast − τ_ref| {r['max_abs_dtau_fast_vs_reference_Nm']:.2e} "
              f"N·m; paths {r['fast_paths']}; saturated steps {r['analytic_fast_saturated_steps']}")
        bs = r["analytic_fast_by_saturation"]
        if bs["saturated"] and bs["unsaturated"]:
            sat_w, unsat_w = bs["saturated"]["wall"]["median_us"], bs["unsaturated"]["wall"]["median_us"]
            print(f"  {r['states']:8s} {r['support']:6s} analytic_fast saturated median {sat_w:7.1f} µs, unsaturated "
                  f"{unsat_w:7.1f} µs: ×{bs['saturated_over_unsaturated_median_wall']:.2f} (thread time "
                  f"×{bs['saturated_over_unsaturated_median_thread_time']:.2f}); max |Δτ| on saturated steps "
                  f"{bs['saturated']['max_abs_dtau_fast_vs_reference_Nm']:.2e} N·m")
    if breakdown:
        per = ", ".join(f"{k} {v:.1f}" for k, v in breakdown["median_thread_time_us"].items())
        print(f"  step 6 passes: {breakdown['passes_per_saturated_step']:.2f} per saturated step; per pass (µs, "
              f"thread, median of {breakdown['passes_timed']}): {per}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
