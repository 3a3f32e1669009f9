"""Cost of the analytic controller's compiled first solve (``analytic_kernel.first_solve``) and of
each kernel it runs, on captured arguments: Talos standing in double support, and on its left
foot in single support (the tasks of ``bench_analytic_step.py``).

States: nominal q, v = ``--noise`` · N(0, 1) (seeded); at each, ``AnalyticController().compute``
runs once with ``first_solve`` wrapped to keep its arguments. Then, on those arguments, each
variant is called from Python (as the controller calls it; numba's argument and result
conversion included), interleaved state by state in blocks (``_timing.interleave``):

* ``first_solve``: steps 1-5 in one call;
* its parts alone: ``contact_terms``, ``level_terms`` (the first strict level), ``null_basis``,
  ``pinv_null``, ``motion_torque``, ``clamp`` (each on the arguments first_solve passes it).

Per state and variant, ``--repeat`` calls back to back between two clock reads (the clocks' own
cost spread over them): the mean call's wall and thread CPU time [µs], its median and p99 over
the states. The captured states' torques are
compared with the reference path (``fast=False``): max |Δτ| [N·m]. CPU, cores and load average
are recorded.

    python benchmarks/bench_analytic_kernel.py [--states 200] [--repeat 20] [--out PATH]

Writes JSON to benchmarks/results/analytic_kernel.json.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

import wbc
from wbc.controllers import analytic_kernel as K
from wbc.controllers import analytic_terms
from wbc.controllers.analytic import AnalyticController
from wbc.controllers.analytic_pass import step_arrays, unpack_ints

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import interleave, load_average, machine, stats, write_json  # noqa: E402
from bench_analytic_step import _scene  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"


def _solve_args(args: tuple, n_ci: int) -> tuple:
    """first_solve's arguments in a first_step call of these arguments (its address table, q, v,
    tau_max), which made n_ci V.A rows."""
    pt, _, _, tau_max = args
    _, _, A, b, g, Jc, dJc, Jt, rt, Cf, tf, _, _, ci, C, d, fz, ip, fp, tree = step_arrays(pt)
    lev, post, iprm = unpack_ints(ip)[:3]
    return (A, b, g, Jc, dJc, int(ip[1]), Jt, rt, lev, post, Cf, tf, np.ascontiguousarray(ci[:n_ci]), C, d, fz,
            float(fp[0]), fp[1:], iprm, tau_max, tree)


def capture(support: str, states: int, noise: float, seed: int) -> tuple[list[tuple], float]:
    """(first_solve's arguments at each state, max |τ_fast − τ_ref| over them [N·m])."""
    robot = wbc.load_robot("talos")
    q = robot.q_nominal.copy()
    robot.update(q, np.zeros(robot.nv))
    contacts, tasks = _scene(robot, support)
    fast, ref = AnalyticController(), AnalyticController(fast=False)
    rng = np.random.default_rng(seed)
    kept: list[tuple] = []
    step = analytic_terms.first_step

    def keep(*args):  # first_step's arguments -> first_solve's (the terms it filled, the V.A rows it made)
        out = step(*args)
        kept.append(tuple(a.copy() if isinstance(a, np.ndarray) else a for a in _solve_args(args, out[9])))
        return out

    worst = 0.0
    analytic_terms.first_step = keep
    try:
        for _ in range(states):
            robot.update(q, noise * rng.standard_normal(robot.nv))
            tau = fast.compute(robot, contacts, tasks).tau
            worst = max(worst, float(np.max(np.abs(tau - ref.compute(robot, contacts, tasks).tau))))
    finally:
        analytic_terms.first_step = step
    return kept, worst


def parts(args: tuple) -> dict[str, tuple]:
    """Each variant's (function, arguments) at one state's first_solve arguments."""
    A, b, g, Jc, dJc, nb, Jt, rt, lev, post, Cf, tf, Ci, C, d, fz, rank_tol, rcond, iprm, tau_max, tree = args
    nv, k, rs = A.shape[0], A.shape[0] - nb, int(lev[-1])
    _, Phi, AJ, Lc, JcbarT, mu_c, p_c, qdd0 = K.contact_terms(A, b, g, Jc, dJc, nb, tree)
    out = K.first_solve(*args)
    W, PhiS, X, F, _, Z, G, f0, _, _ = K.unpack_terms(out[8], nv, k, Jc.shape[0], rs, out[7])
    _, Wp = K.pinv_null(W, Z, rank_tol)
    mt = (Wp, Z, X, F, lev, PhiS, qdd0, Jt, np.zeros(rt.shape[0]), rt, post, G, f0, Cf, tf, Ci, rcond[0],
          rcond[1], rcond[2])
    tau = K.motion_torque(*mt)
    s = slice(int(lev[0]), int(lev[1]))
    return {
        "first_solve": (K.first_solve, args),
        "contact_terms": (K.contact_terms, (A, b, g, Jc, dJc, nb, tree)),
        "level_terms": (K.level_terms, (Phi, AJ, Lc, dJc, b, g, np.ascontiguousarray(Jt[s]), np.zeros(s.stop - s.start),
                                        rt[s], nb)),
        "null_basis": (K.null_basis, (Jc, nb)),
        "pinv_null": (K.pinv_null, (W, Z, rank_tol)),
        "motion_torque": (K.motion_torque, mt),
        "clamp": (K.clamp, (C, d, fz, G, f0, W, tau, X, rcond[4], rcond[5], iprm[1], rcond[6], rcond[7], rcond[3])),
    }


def run_support(support: str, states: int, repeat: int, noise: float, seed: int) -> dict:
    kept, worst = capture(support, states, noise, seed)
    calls = [parts(a) for a in kept]
    names = list(calls[0])
    n = len(calls)

    def variant(name: str):
        def step(i: int) -> None:
            f, a = calls[i][name]
            for _ in range(repeat):
                f(*a)
        return step

    times = {k: v / repeat for k, v in interleave({name: variant(name) for name in names}, n, block=25,
                                                  seed=seed).items()}
    statuses = [int(K.first_solve(*a)[0]) for a in kept]
    a = kept[0]
    return {
        "support": support, "states": n, "calls_per_state": repeat,
        "shapes": {"nv": int(a[0].shape[0]), "m": int(a[3].shape[0]), "k": int(a[0].shape[0] - a[5]),
                   "strict_rows": int(a[8][-1]), "posture_rows": int(a[7].shape[0] - a[8][-1]),
                   "internal_rows": int(a[12].shape[0]), "condition_rows": int(a[13].shape[0])},
        "first_solve_statuses": {str(s): statuses.count(s) for s in sorted(set(statuses))},
        "wall": {k: stats(v[:, 0]) for k, v in times.items()},
        "thread_time": {k: stats(v[:, 1]) for k, v in times.items()},
        "max_abs_dtau_fast_vs_reference_Nm": worst,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--states", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=20, help="calls per state and variant, timed together")
    ap.add_argument("--noise", type=float, default=0.01, help="velocity noise std [m/s, rad/s]")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--blas-threads", type=int, default=int(os.environ.get("WBC_BLAS_THREADS", "1")))
    ap.add_argument("--out", type=Path, default=RESULTS / "analytic_kernel.json")
    args = ap.parse_args(argv)
    if args.states < 1 or args.repeat < 1:
        ap.error("--states and --repeat must be >= 1")
    import scipy.linalg  # noqa: F401  (loads scipy's OpenBLAS so that the limit reaches it)

    load_before = load_average()
    with threadpool_limits(args.blas_threads, user_api="blas"):
        runs = [run_support(s, args.states, args.repeat, args.noise, args.seed) for s in ("double", "single")]
    write_json(args.out, {
        "benchmark": "analytic_kernel.first_solve and its parts, Talos, captured arguments, called from Python",
        "states": args.states, "repeat": args.repeat, "velocity_noise": args.noise, "seed": args.seed,
        "runs": runs, "machine": machine(load_before, blas_threads_requested=args.blas_threads),
    })
    for r in runs:
        for k, w in r["wall"].items():
            c = r["thread_time"][k]
            print(f"  {r['support']:6s} {k:14s} wall median {w['median_us']:6.1f} p99 {w['p99_us']:6.1f} µs   "
                  f"thread median {c['median_us']:6.1f} p99 {c['p99_us']:6.1f} µs")
        print(f"  {r['support']:6s} max |τ_fast − τ_ref| {r['max_abs_dtau_fast_vs_reference_Nm']:.2e} N·m, "
              f"statuses {r['first_solve_statuses']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
