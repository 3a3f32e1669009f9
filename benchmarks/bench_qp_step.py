"""Per-step cost of the QP controller in a closed loop: Talos in double and single support.

Each variant (back-end × formulation; the default's build compiled, as it runs, or with numpy,
``compiled=False``) runs the closed loop of ``wbc.runner`` (MuJoCo, 1 kHz):

* double support: the ``stand`` behaviour, ``--steps`` steps;
* single support: the ``one_foot`` behaviour, lengthened so that its single-support phase
  (after the right contact is broken) holds ``--steps`` steps; only those steps are counted.

Per step it records the model update (``robot.update``, timed by the runner), the build and
the solve (the controller's ``cmd.timings``: build = task and contact terms, problem
assembly; solve = the back-end call), their sum (the step), and, in the same run and on the
same states, pinocchio's ``computeAllTerms`` (the floor of any model update): the step's
ratio to it is reported. The first ``--warmup`` steps of each run are dropped.

Runs one after the other differ by up to 2× on a shared machine, so the variants are also
compared on the same states, interleaved (``same_states``): in one double-support loop,
every variant and the analytic controller compute a command at each state, in an order
drawn afresh at each step (the first variant's command is applied); per variant, the
compute time (build + solve) and its step-by-step ratio to the first variant's. And the
states of a double-support loop are recorded and replayed in order with no simulator step
in between (``replay``): against the closed-loop step, what the simulator's use of the
caches between control steps costs.

    python benchmarks/bench_qp_step.py [--steps 5000] [--warmup 200] [--variants all|default]
                                       [--same-states-steps 3000]

Writes JSON (median, p99, mean per part, in µs) to benchmarks/results/qp_step.json. The load
average and the CPU are recorded beside the numbers: on the shared machines these were
measured on, other jobs change them more than anything in the code does.
"""

from __future__ import annotations

import argparse
import copy
import datetime as _dt
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

import wbc
from wbc.controllers import make_controller
from wbc.controllers.base import Controller, register
from wbc.report import cpu_name
from wbc.runner import RunConfig, run

wbc.set_thread_limits()  # one BLAS and OpenMP thread, before anything is timed

RESULTS = Path(__file__).resolve().parent / "results"
TARGET_US = 100.0

VARIANTS = {  # the first is the controller's default (the target is judged on it)
    "daqp-native/eliminated": {"solver": "daqp-native"},  # formulation "auto": eliminated here
    "daqp-native/eliminated/numpy": {"solver": "daqp-native", "compiled": False},  # the same, built with numpy
    "proxsuite/eliminated": {"solver": "proxsuite"},
    "daqp-native/reduced": {"solver": "daqp-native", "formulation": "reduced"},
    "proxsuite/reduced": {"solver": "proxsuite", "formulation": "reduced"},
    "daqp-native/full": {"solver": "daqp-native", "formulation": "full"},
    "proxsuite/full": {"solver": "proxsuite", "formulation": "full"},
}


def _stats(a_s: np.ndarray) -> dict[str, float]:
    a = np.asarray(a_s) * 1e6
    return {"median_us": float(np.median(a)), "p99_us": float(np.percentile(a, 99)), "mean_us": float(a.mean()),
            "n": int(a.size)}



def measure(support: str, options: dict, steps: int, warmup: int) -> dict:
    """One closed-loop run; the timing statistics of its counted steps."""
    if support == "double":
        cfg = RunConfig(task="stand", controller="qp", duration=(steps + warmup) * 1e-3, controller_options=options)
        t_from = warmup * 1e-3
    else:
        t_break = 2.3  # tasks/one_foot.py: the right contact is broken at 2.3 s
        t_from = t_break + 0.1 + warmup * 1e-3
        cfg = RunConfig(task="one_foot", controller="qp", duration=t_from + steps * 1e-3, controller_options=options)
    robot = wbc.load_robot("talos")
    model, data = robot.model, robot.model.createData()
    cat: list[float] = []

    def on_step(i, t, sim, cmd):
        _, q, v = sim.state()
        t0 = time.perf_counter()
        pin.computeAllTerms(model, data, q, v)
        cat.append(time.perf_counter() - t0)

    res = run(cfg, on_step=on_step)
    log = res.log
    keep = log.t >= t_from - 1e-9
    if support == "single":
        keep &= ~log.planned["foot_right"]
    cat_a = np.asarray(cat[: log.n])[keep]
    step = log.time_update + log.time_build + log.time_solve
    out = {
        "task": cfg.task,
        "success": bool(res.outcome.success),
        "failure": res.outcome.failure,
        "controller_failures": int(res.controller_failures),
        "statuses": {s: int(np.count_nonzero(log.status[keep] == c)) for s, c in
                     (("ok", 0), ("clamped", 1), ("degraded", 2), ("infeasible", 3), ("failed", 4))},
        "timings": {
            "model_update": _stats(log.time_update[keep]),
            "build": _stats(log.time_build[keep]),
            "solve": _stats(log.time_solve[keep]),
            "step": _stats(step[keep]),
            "pinocchio_computeAllTerms": _stats(cat_a),
        },
    }
    out["step_over_computeAllTerms_median"] = out["timings"]["step"]["median_us"] / out["timings"][
        "pinocchio_computeAllTerms"]["median_us"]
    return out


@register("bench-same-states")
class SameStates(Controller):
    """Every variant computes a command at each state of one closed loop; the first one's
    command is applied. The order is drawn afresh at each step (seeded): a variant's time
    depends on what ran just before it (the simulator step, or the analytic controller,
    leave the caches cold), and a rotation would keep each variant's predecessor fixed."""

    last: SameStates | None = None

    def __init__(self, variants: dict[str, dict]) -> None:
        super().__init__()
        self.names = list(variants)
        self.ctrls = [make_controller(o.get("controller", "qp"), **{k: v for k, v in o.items() if k != "controller"})
                      for o in variants.values()]
        self.times: dict[str, list[tuple[float, float, float]]] = {n: [] for n in self.names}
        self.statuses: dict[str, list[str]] = {n: [] for n in self.names}
        self._rng = np.random.default_rng(0)
        SameStates.last = self  # the runner builds it: the benchmark reads it back here

    def compute(self, robot, contacts, tasks):
        out = None
        for i in self._rng.permutation(len(self.ctrls)):
            t0 = time.perf_counter()
            cmd = self.ctrls[i].compute(robot, contacts, tasks)
            wall = time.perf_counter() - t0
            self.times[self.names[i]].append((wall, cmd.timings.get("build", 0.0), cmd.timings.get("solve", 0.0)))
            self.statuses[self.names[i]].append(cmd.status)
            if i == 0:
                out = cmd
        return out


def measure_same_states(names: list[str], steps: int, warmup: int) -> dict:
    """Double support (stand): every variant (and the analytic controller) on the same
    states, interleaved; per variant the compute time (build + solve, and its wall time) and
    its ratio to the first variant's, step by step."""
    variants = {n: VARIANTS[n] for n in names} | {"analytic": {"controller": "analytic"}}
    cfg = RunConfig(task="stand", controller="bench-same-states", duration=(steps + warmup) * 1e-3,
                    controller_options={"variants": variants})
    res = run(cfg)
    ctrl = SameStates.last
    base = np.asarray(ctrl.times[names[0]])[warmup:, 0]
    out = {"task": "stand", "success": bool(res.outcome.success), "steps": int(base.size), "variants": {}}
    for name in ctrl.names:
        t = np.asarray(ctrl.times[name])[warmup:]
        ok = sum(s in ("ok", "clamped") for s in ctrl.statuses[name][warmup:])
        out["variants"][name] = {
            "compute": _stats(t[:, 0]), "build": _stats(t[:, 1]), "solve": _stats(t[:, 2]),
            "ratio_to_first_median": float(np.median(t[:, 0] / base)), "ok_steps": int(ok),
        }
    return out


@register("bench-recorder")
class Recorder(Controller):
    """The QP controller (``options``), keeping a copy of every state it is asked about:
    (q, v) and the contacts and tasks as they were at that step."""

    last: Recorder | None = None

    def __init__(self, options: dict) -> None:
        super().__init__()
        self.ctrl = make_controller("qp", **options)
        self.states: list = []
        self.taus: list[np.ndarray] = []
        Recorder.last = self

    def compute(self, robot, contacts, tasks):
        self.states.append((robot.q.copy(), robot.v.copy(), copy.deepcopy((contacts, tasks))))
        cmd = self.ctrl.compute(robot, contacts, tasks)
        self.taus.append(cmd.tau.copy())
        return cmd


def record_stand(steps: int, options: dict | None = None) -> Recorder:
    """A ``stand`` closed loop of ``steps`` steps under the QP controller (``options``), every
    state it was asked about recorded (:class:`Recorder`)."""
    run(RunConfig(task="stand", controller="bench-recorder", duration=steps * 1e-3,
                  controller_options={"options": options or {}}))
    return Recorder.last


def measure_replay(options: dict, steps: int, warmup: int) -> dict:
    """Double support (stand): the states of a closed loop, recorded, then replayed in order
    (model update + compute) with no simulator step in between. Against the closed-loop
    step, it tells what the simulator's use of the caches between control steps costs."""
    rec = record_stand(steps + warmup, options)
    robot = wbc.load_robot("talos")
    ctrl = make_controller("qp", **options)
    tu, tc = [], []
    dtau = 0.0
    for (q, v, (contacts, tasks)), tau in zip(rec.states, rec.taus, strict=True):
        t0 = time.perf_counter()
        robot.update(q, v)
        t1 = time.perf_counter()
        cmd = ctrl.compute(robot, contacts, tasks)
        tc.append(time.perf_counter() - t1)
        tu.append(t1 - t0)
        dtau = max(dtau, float(np.max(np.abs(cmd.tau - tau))))
    tu, tc = np.asarray(tu[warmup:]), np.asarray(tc[warmup:])
    # the replay must compute what the loop computed: its torques are the closed loop's
    return {"task": "stand", "steps": int(tu.size), "model_update": _stats(tu), "compute": _stats(tc),
            "step": _stats(tu + tc), "tau_max_diff_to_closed_loop": dtau}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--warmup", type=int, default=200)
    ap.add_argument("--variants", default="all", help="'all', 'default' or a comma list of " + ", ".join(VARIANTS))
    ap.add_argument("--same-states-steps", type=int, default=3000,
                    help="steps of the interleaved comparison on the same states and of the replay (0: skip both)")
    ap.add_argument("--out", type=Path, default=RESULTS / "qp_step.json")
    args = ap.parse_args()
    if args.variants == "all":
        names = list(VARIANTS)
    elif args.variants == "default":
        names = [next(iter(VARIANTS))]
    else:
        names = args.variants.split(",")
    load0 = os.getloadavg()
    results: dict = {}
    for name in names:
        for support in ("double", "single"):
            t0 = time.time()
            r = measure(support, VARIANTS[name], args.steps, args.warmup)
            results.setdefault(name, {})[support] = r
            tm = r["timings"]
            st = tm["step"]
            print(f"{name:22s} {support:6s} step median {st['median_us']:7.1f} µs p99 {st['p99_us']:8.1f}"
                  f" | update {tm['model_update']['median_us']:6.1f} build {tm['build']['median_us']:6.1f}"
                  f" solve {tm['solve']['median_us']:6.1f} | CAT {tm['pinocchio_computeAllTerms']['median_us']:5.1f}"
                  f" ratio {r['step_over_computeAllTerms_median']:5.1f} | ok={r['success']} ({time.time() - t0:.0f} s)")
    same = replay = None
    if args.same_states_steps > 0:
        t0 = time.time()
        same = measure_same_states(names, args.same_states_steps, args.warmup)
        print(f"same states, interleaved (stand, {same['steps']} steps, {time.time() - t0:.0f} s):")
        for name, r in same["variants"].items():
            print(f"  {name:22s} compute median {r['compute']['median_us']:7.1f} µs p99 {r['compute']['p99_us']:8.1f}"
                  f" | build {r['build']['median_us']:6.1f} solve {r['solve']['median_us']:6.1f}"
                  f" | ratio to {names[0]} {r['ratio_to_first_median']:5.2f} | ok steps {r['ok_steps']}")
        replay = measure_replay(VARIANTS[names[0]], args.same_states_steps, args.warmup)
        st = replay["step"]
        print(f"replay of the recorded states, no simulator between ({names[0]}): step median "
              f"{st['median_us']:.1f} µs p99 {st['p99_us']:.1f} | update {replay['model_update']['median_us']:.1f}"
              f" compute {replay['compute']['median_us']:.1f}")
    default = results[names[0]]["double"]["timings"]["step"]["median_us"]
    doc = {
        "benchmark": "QP controller step in the closed loop (MuJoCo, 1 kHz), Talos",
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "steps": args.steps,
        "warmup": args.warmup,
        "target": {"what": "double support, model update + build + solve, median", "target_us": TARGET_US,
                   "variant": names[0], "measured_us": default, "met": bool(default <= TARGET_US)},
        "variants": results,
        "same_states": same,
        "replay": replay,
        "machine": {
            "cpu": cpu_name(), "cpu_count": os.cpu_count(),
            "load_average_before": list(load0), "load_average_after": list(os.getloadavg()),
            "python": platform.python_version(), "numpy": np.__version__, "pinocchio": pin.__version__,
            "blas_threads": os.environ.get("WBC_BLAS_THREADS", "1"),
        },
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
