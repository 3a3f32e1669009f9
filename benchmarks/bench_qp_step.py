"""Per-step cost of the QP controller in a closed loop: Talos in double and single support.

Each variant (back-end × formulation; the build compiled or with numpy, ``compiled=False``;
and, for the default form, the trims of the compiled path: the built-in tasks' and contacts'
terms compiled, ``wbc.controllers.qp.terms``, on a robot of the compiled frame path; the raw
DAQP call; the torque rows screened) runs the closed loop of ``wbc.runner`` (MuJoCo, 1 kHz):

* double support: the ``stand`` behaviour, ``--steps`` steps;
* single support: the ``one_foot`` behaviour, lengthened so that its single-support phase
  (after the right contact is broken) holds ``--steps`` steps; only those steps are counted.

Per step it records the whole step as the loop pays it: the wall and this thread's CPU time of
``robot.update`` plus those of ``controller.compute`` (:class:`Timed`: the base template's
validation and split, the build, the solve and the command), ``step`` and ``step_cpu``; beside
it the older split, the runner's model-update time plus the controller's ``cmd.timings`` (build
= task and contact terms, problem assembly; solve = the back-end call) as ``step_split``, which
leaves out the Python around them; and, in the same run and on the same states, pinocchio's
``computeAllTerms`` (the floor of any model update): the step's ratio to it is reported. The
first ``--warmup`` steps of each run are dropped. Medians, p99 and maxima.

Runs one after the other differ by up to 2× on a shared machine, so the variants are also
compared on the same states: interleaved in one double-support loop (``same_states``: every
variant and the analytic controller compute a command at each state, in an order drawn
afresh at each step; the first variant's command is applied; compute = build + solve), and
replayed (``replay``, double and single support): the states of a closed loop recorded, then
replayed in order with no simulator step in between, every variant of :data:`TRIMS` on the
same states in blocks of 25 (warm, as in a replay), the order of the variants drawn afresh per
block; the whole step (update + compute) on the wall clock and on the thread's CPU clock, and
each variant's step-by-step ratio to the first's: what each trim buys, in the same run.

The replays also split the step (model update, build, solve), and compare Python's garbage
collector modes on the default variant (``gc`` in the JSON, :func:`gc_mode`: as it is,
``gc.freeze()`` after the setup, disabled), blocks of 100 states, the order drawn afresh: a
collection is what could cost a millisecond now and then. ``replay_alone`` replays the default
variant alone on a recording of its own (no other variant's blocks between its steps, whose
first steps after a switch start with cold caches), ``--replay-repeats`` times (the run of the
median kept, every run's median in ``runs``); each closed-loop run and each replay records the
machine's speed probe before and after it (``probe_us``, :func:`_timing.speed_probe`: a shared
machine changes phase within minutes), and ``targets`` judges issue #14's per
support on it and on the closed loop: the whole step's median <= 100 µs replayed and <= 130 µs
in the closed loop (wall clock), p99 <= 2x the median (thread CPU clock).

    python benchmarks/bench_qp_step.py [--steps 5000] [--warmup 200] [--variants all|default|a,b]
                                       [--same-states-steps 3000] [--replay-repeats 3]

Writes JSON (median, p99, max, mean per part, in µs) to benchmarks/results/qp_step.json. The
load average and the CPU are recorded beside the numbers: on the shared machines these were
measured on, other jobs change them more than anything in the code does.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import gc
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

import wbc
from wbc.controllers import make_controller
from wbc.controllers.base import Controller, register
from wbc.report import cpu_name
from wbc.runner import RunConfig, run

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _replay import T_BREAK, live, record, split_options  # noqa: E402
from _timing import speed_probe, stats  # noqa: E402

wbc.set_thread_limits()  # one BLAS and OpenMP thread, before anything is timed

RESULTS = Path(__file__).resolve().parent / "results"
TARGET_US = 100.0  # replayed
CLOSED_LOOP_TARGET_US = 130.0

#: pinocchio's frame path (``compiled_frames=False``): the tasks' Python terms
_PIN = {"compiled_frames": False}
VARIANTS = {  # the first is the controller's default on the default robot (the target is judged on it)
    # the compiled terms (wbc.controllers.qp.terms) need the robot on the compiled frame path (the default)
    "compiled-terms/raw-daqp/screened": {},
    "compiled-terms/raw-daqp": {"screen_torque_rows": False},  # every torque row
    "compiled-terms/daqp-solver": {"raw": False},  # DaqpSolver.solve, not raw
    "python-terms/compiled-frames": {"compiled_terms": False},
    # pinocchio's frame path: the tasks' Python terms (the default before the compiled frames)
    "daqp-native/eliminated": {"solver": "daqp-native", **_PIN},  # formulation "auto": eliminated here
    "daqp-native/eliminated/numpy": {"solver": "daqp-native", "compiled": False, **_PIN},  # built with numpy
    "proxsuite/eliminated": {"solver": "proxsuite", **_PIN},
    "daqp-native/reduced": {"solver": "daqp-native", "formulation": "reduced", **_PIN},
    "proxsuite/reduced": {"solver": "proxsuite", "formulation": "reduced", **_PIN},
    "daqp-native/full": {"solver": "daqp-native", "formulation": "full", **_PIN},
    "proxsuite/full": {"solver": "proxsuite", "formulation": "full", **_PIN},
}


#: the variants of the QP's default form whose replays compare the trims (the same run)
TRIMS = ("compiled-terms/raw-daqp/screened", "compiled-terms/raw-daqp", "compiled-terms/daqp-solver",
         "python-terms/compiled-frames", "daqp-native/eliminated", "daqp-native/eliminated/numpy")


def _behaviour(task: str, compiled_frames: bool, update_times: list | None = None):
    """The behaviour class of ``task``: a subclass that puts the controller's robot on the frame
    path ``compiled_frames`` selects before the behaviour builds its tasks; with
    ``update_times``, each ``robot.update`` of the loop appends its (wall, thread CPU) seconds."""
    from wbc.behaviour import load_behaviour

    bcls = load_behaviour(task)

    class OnPath(bcls):
        def __init__(self, robot, **kw):
            robot.use_compiled_frames(compiled_frames)
            if update_times is not None:
                update = robot.update
                clock, tclock = time.perf_counter_ns, time.thread_time_ns

                def timed_update(q, v):
                    c0, t0 = tclock(), clock()
                    update(q, v)
                    t1, c1 = clock(), tclock()
                    update_times.append(((t1 - t0) * 1e-9, (c1 - c0) * 1e-9))

                robot.update = timed_update  # this robot only: the loop calls it once per step
            super().__init__(robot, **kw)

    OnPath.__name__ = bcls.__name__
    return OnPath


@register("bench-timed")
class Timed(Controller):
    """The QP controller (``options``), the wall and thread-CPU time of each ``compute`` call
    recorded (``times``): with the model update's, the closed loop's whole step."""

    last: Timed | None = None

    def __init__(self, options: dict) -> None:
        super().__init__()
        self.ctrl = make_controller("qp", **options)
        self.times: list[tuple[float, float]] = []
        Timed.last = self

    def compute(self, robot, contacts, tasks):
        tclock, clock = time.thread_time_ns, time.perf_counter_ns
        c0, t0 = tclock(), clock()
        cmd = self.ctrl.compute(robot, contacts, tasks)
        t1, c1 = clock(), tclock()
        self.times.append(((t1 - t0) * 1e-9, (c1 - c0) * 1e-9))
        self.failures = self.ctrl.failures
        return cmd



def measure(support: str, options: dict, steps: int, warmup: int) -> dict:
    """One closed-loop run; the timing statistics of its counted steps."""
    cf, options = split_options(options)
    opts = {"options": options}
    if support == "double":
        cfg = RunConfig(task="stand", controller="bench-timed", duration=(steps + warmup) * 1e-3,
                        controller_options=opts)
        t_from = warmup * 1e-3
    else:
        t_from = T_BREAK + 0.1 + warmup * 1e-3
        cfg = RunConfig(task="one_foot", controller="bench-timed", duration=t_from + steps * 1e-3,
                        controller_options=opts)
    robot = wbc.load_robot("talos")
    model, data = robot.model, robot.model.createData()
    cat: list[float] = []
    probe = speed_probe()

    def on_step(i, t, sim, cmd):
        _, q, v = sim.state()
        t0 = time.perf_counter()
        pin.computeAllTerms(model, data, q, v)
        cat.append(time.perf_counter() - t0)

    updates: list[tuple[float, float]] = []
    res = run(cfg, behaviour_cls=_behaviour(cfg.task, cf, updates), on_step=on_step)
    log = res.log
    keep = log.t >= t_from - 1e-9
    if support == "single":
        keep &= ~log.planned["foot_right"]
    cat_a = np.asarray(cat[: log.n])[keep]
    timed = Timed.last
    assert timed is not None  # the run built it
    # the robot's first update (at setup) is not the loop's: the last log.n are
    upd, comp = np.asarray(updates[-log.n:]), np.asarray(timed.times[: log.n])
    whole = upd + comp  # (wall, CPU) per step
    step_split = log.time_update + log.time_build + log.time_solve
    out = {
        "task": cfg.task,
        "success": bool(res.outcome.success),
        "failure": res.outcome.failure,
        "controller_failures": int(res.controller_failures),
        "statuses": {s: int(np.count_nonzero(log.status[keep] == c)) for s, c in
                     (("ok", 0), ("clamped", 1), ("degraded", 2), ("infeasible", 3), ("failed", 4))},
        "timings": {
            "model_update": stats(log.time_update[keep]),
            "build": stats(log.time_build[keep]),
            "solve": stats(log.time_solve[keep]),
            "compute": stats(comp[keep, 0]),
            "step": stats(whole[keep, 0]),
            "step_cpu": stats(whole[keep, 1]),
            "step_split": stats(step_split[keep]),
            "pinocchio_computeAllTerms": stats(cat_a),
        },
    }
    out["step_over_computeAllTerms_median"] = out["timings"]["step"]["median_us"] / out["timings"][
        "pinocchio_computeAllTerms"]["median_us"]
    out["probe_us"] = {"before": probe, "after": speed_probe()}  # the machine's phase (_timing.speed_probe)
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
        opts = [split_options(o) for o in variants.values()]
        self.ctrls = [make_controller(o.get("controller", "qp"), **{k: v for k, v in o.items() if k != "controller"})
                      for _, o in opts]
        # each variant computes on a robot of its frame path, updated at the loop's state
        self.compiled = [cf for cf, _ in opts]
        self._robots: dict[bool, wbc.RobotModel] = {}
        self.times: dict[str, list[tuple[float, float, float]]] = {n: [] for n in self.names}
        self.statuses: dict[str, list[str]] = {n: [] for n in self.names}
        self._rng = np.random.default_rng(0)
        SameStates.last = self  # the runner builds it: the benchmark reads it back here

    def compute(self, robot, contacts, tasks):
        out = None
        for cf in set(self.compiled):
            if cf not in self._robots:
                self._robots[cf] = wbc.load_robot(robot.name, compiled_frames=cf)
            self._robots[cf].update(robot.q, robot.v)
        for i in self._rng.permutation(len(self.ctrls)):
            r = self._robots[self.compiled[i]]
            t0 = time.perf_counter()
            cmd = self.ctrls[i].compute(r, contacts, tasks)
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
            "compute": stats(t[:, 0]), "build": stats(t[:, 1]), "solve": stats(t[:, 2]),
            "ratio_to_first_median": float(np.median(t[:, 0] / base)), "ok_steps": int(ok),
        }
    return out


def measure_replay(options: dict, steps: int, warmup: int, support: str = "double") -> dict:
    """The states of a closed loop, recorded, then replayed in order (model update + compute)
    with no simulator step in between, by one controller alone (no other variant between its
    steps: issue #14's replayed whole step; wall and thread-CPU clocks). Against the closed-loop
    step, it tells what the simulator's use of the caches between control steps costs."""
    rec = record(support, steps + warmup, options)
    cf, opts = split_options(options)
    robot = wbc.load_robot("talos", compiled_frames=cf)
    ctrl = make_controller("qp", **opts)
    load = live(rec.states)
    tu, tc, cpu = [], [], []
    dtau = 0.0
    clock, tclock = time.perf_counter_ns, time.thread_time_ns
    gc.collect()  # the earlier variants' runs leave their garbage to the collector otherwise
    probe = speed_probe()
    for i, ((q, v, _), tau) in enumerate(zip(rec.states, rec.taus, strict=True)):
        contacts, tasks = load(i)
        c0, t0 = tclock(), clock()
        robot.update(q, v)
        t1 = clock()
        cmd = ctrl.compute(robot, contacts, tasks)
        t2, c2 = clock(), tclock()
        tc.append((t2 - t1) * 1e-9)
        tu.append((t1 - t0) * 1e-9)
        cpu.append((c2 - c0) * 1e-9)
        dtau = max(dtau, float(np.max(np.abs(cmd.tau - tau))))
    tu_a, tc_a, cpu_a = np.asarray(tu[warmup:]), np.asarray(tc[warmup:]), np.asarray(cpu[warmup:])
    # the replay must compute what the loop computed: its torques are the closed loop's
    return {"task": "stand" if support == "double" else "one_foot", "steps": int(tu_a.size),
            "model_update": stats(tu_a), "compute": stats(tc_a), "step": stats(tu_a + tc_a), "step_cpu": stats(cpu_a),
            "tau_max_diff_to_closed_loop": dtau, "probe_us": {"before": probe, "after": speed_probe()}}


def measure_replay_repeated(options: dict, steps: int, warmup: int, support: str, repeats: int) -> dict:
    """:func:`measure_replay` ``repeats`` times (a shared machine changes phase within minutes: each
    run carries its speed probe): the run of the median step median, with every run's median, p99
    and probe in ``runs``."""
    runs = [measure_replay(options, steps, warmup, support) for _ in range(repeats)]
    order = sorted(range(repeats), key=lambda i: runs[i]["step"]["median_us"])
    out = dict(runs[order[repeats // 2]])
    out["runs"] = [{"step_median_us": r["step"]["median_us"], "step_cpu_p99_us": r["step_cpu"]["p99_us"],
                    "compute_median_us": r["compute"]["median_us"], "probe_us": r["probe_us"]} for r in runs]
    return out


def measure_replay_variants(names: list[str], support: str, steps: int, warmup: int, block: int = 25) -> dict:
    """Every variant on the same recorded states (recorded under the first), in blocks of
    ``block`` consecutive states (warm, as in a replay), the blocks' variant order drawn afresh
    (seeded); each variant has its robot (its frame path) and its task objects. Per variant
    the whole step (update + compute) on the wall clock and on this thread's CPU clock (time
    preempted by other jobs not counted), and its step-by-step ratio to the first variant's."""
    rec = record(support, steps + warmup, VARIANTS[names[0]])
    per = {}
    for n in names:
        cf, opts = split_options(VARIANTS[n])
        per[n] = (wbc.load_robot("talos", compiled_frames=cf), make_controller("qp", **opts), live(rec.states))
    wall = {n: np.zeros(len(rec.states)) for n in names}
    cpu = {n: np.zeros(len(rec.states)) for n in names}
    parts = {n: np.zeros((len(rec.states), 3)) for n in names}  # model update, build, solve [s]
    dtau = {n: 0.0 for n in names}
    rng = np.random.default_rng(0)
    clock, tclock = time.perf_counter_ns, time.thread_time_ns
    for b0 in range(0, len(rec.states), block):
        for k in rng.permutation(len(names)):
            n = names[k]
            robot, ctrl, load = per[n]
            for i in range(b0, min(b0 + block, len(rec.states))):
                q, v, _ = rec.states[i]
                contacts, tasks = load(i)
                c0, t0 = tclock(), clock()
                robot.update(q, v)
                tu = clock()
                cmd = ctrl.compute(robot, contacts, tasks)
                t1, c1 = clock(), tclock()
                wall[n][i], cpu[n][i] = (t1 - t0) * 1e-9, (c1 - c0) * 1e-9
                parts[n][i] = (tu - t0) * 1e-9, cmd.timings["build"], cmd.timings["solve"]
                dtau[n] = max(dtau[n], float(np.max(np.abs(cmd.tau - rec.taus[i]))))
    out = {"task": "stand" if support == "double" else "one_foot", "steps": len(rec.states) - warmup,
           "block": block, "variants": {}}
    w0, c0 = wall[names[0]][warmup:], cpu[names[0]][warmup:]
    for n in names:
        w, c = wall[n][warmup:], cpu[n][warmup:]
        p = parts[n][warmup:]
        out["variants"][n] = {"step_wall": stats(w), "step_cpu": stats(c), "model_update": stats(p[:, 0]),
                              "build": stats(p[:, 1]), "solve": stats(p[:, 2]),
                              "ratio_to_first_median_wall": float(np.median(w / w0)),
                              "ratio_to_first_median_cpu": float(np.median(c / c0)),
                              "tau_max_diff_to_recording": dtau[n]}
    return out


#: the garbage collector's modes a replay compares (:func:`gc_mode`)
GC_MODES = ("default", "frozen", "disabled")


@contextlib.contextmanager
def gc_mode(mode: str):
    """Python's collector during a control loop: ``default`` (as it is), ``frozen`` (everything
    alive at the start moved out of the collector's reach, ``gc.freeze()``: a collection then
    scans only what the loop allocated) or ``disabled`` (no automatic collection)."""
    if mode not in GC_MODES:
        raise ValueError(f"unknown gc mode {mode!r}: {', '.join(GC_MODES)}")
    if mode == "frozen":
        gc.freeze()
    elif mode == "disabled":
        gc.disable()
    try:
        yield
    finally:
        if mode == "frozen":
            gc.unfreeze()
        gc.enable()


def measure_gc(support: str, steps: int, warmup: int, block: int = 100) -> dict:
    """The default variant replayed on the same recorded states under each collector mode
    (:data:`GC_MODES`), in blocks of ``block`` states, the modes' order drawn afresh per block;
    the whole step on the wall clock and the thread's CPU clock: the tail (p99, max) is what
    the collector changes."""
    name = next(iter(VARIANTS))
    rec = record(support, steps + warmup, VARIANTS[name])
    cf, opts = split_options(VARIANTS[name])
    robot, ctrl, load = wbc.load_robot("talos", compiled_frames=cf), make_controller("qp", **opts), live(rec.states)
    wall = {m: [] for m in GC_MODES}
    cpu = {m: [] for m in GC_MODES}
    rng = np.random.default_rng(1)
    clock, tclock = time.perf_counter_ns, time.thread_time_ns
    gc.collect()
    for b0 in range(0, len(rec.states), block):
        for k in rng.permutation(len(GC_MODES)):
            mode = GC_MODES[k]
            with gc_mode(mode):
                for i in range(b0, min(b0 + block, len(rec.states))):
                    q, v, _ = rec.states[i]
                    contacts, tasks = load(i)
                    c0, t0 = tclock(), clock()
                    robot.update(q, v)
                    ctrl.compute(robot, contacts, tasks)
                    t1, c1 = clock(), tclock()
                    if i >= warmup:
                        wall[mode].append((t1 - t0) * 1e-9)
                        cpu[mode].append((c1 - c0) * 1e-9)
    return {"task": "stand" if support == "double" else "one_foot", "variant": name, "block": block,
            "modes": {m: {"step_wall": stats(np.asarray(wall[m])), "step_cpu": stats(np.asarray(cpu[m]))}
                      for m in GC_MODES}}


def _targets(closed: dict, replay_double: dict | None, replay_single: dict | None) -> dict:
    """Issue #14's targets per support: the whole step's median <= 100 µs replayed (the default
    variant replayed alone, :func:`measure_replay`) and <= 130 µs in the closed loop, its p99 <= 2x
    its median on the thread's CPU clock (the wall clock's tail is other jobs' preemption); met or
    not, with the numbers."""
    out = {}
    for support, rep in (("double", replay_double), ("single", replay_single)):
        st, sc = closed[support]["timings"]["step"], closed[support]["timings"]["step_cpu"]
        # the tail judged on the thread's CPU clock: the wall clock's p99 is other jobs' preemption
        row = {"closed_loop_median_us": st["median_us"], "closed_loop_p99_us": st["p99_us"],
               "closed_loop_cpu_median_us": sc["median_us"], "closed_loop_cpu_p99_us": sc["p99_us"],
               "closed_loop_met": bool(st["median_us"] <= CLOSED_LOOP_TARGET_US
                                       and sc["p99_us"] <= 2 * sc["median_us"])}
        if rep is not None:
            w, c = rep["step"], rep["step_cpu"]
            row.update({"replay_wall_median_us": w["median_us"], "replay_wall_p99_us": w["p99_us"],
                        "replay_cpu_median_us": c["median_us"], "replay_cpu_p99_us": c["p99_us"],
                        "replay_met": bool(w["median_us"] <= TARGET_US and c["p99_us"] <= 2 * c["median_us"])})
        out[support] = row
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--warmup", type=int, default=200)
    ap.add_argument("--variants", default="all", help="'all', 'default' or a comma list of " + ", ".join(VARIANTS))
    ap.add_argument("--same-states-steps", type=int, default=3000,
                    help="steps of the interleaved comparison on the same states and of the replays (0: skip both)")
    ap.add_argument("--replay-repeats", type=int, default=3,
                    help="runs of the replay alone per support (the one of the median step median is kept)")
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
                  f" (CPU {tm['step_cpu']['median_us']:6.1f} p99 {tm['step_cpu']['p99_us']:6.1f}; split"
                  f" {tm['step_split']['median_us']:6.1f}) | update {tm['model_update']['median_us']:6.1f}"
                  f" build {tm['build']['median_us']:6.1f} solve {tm['solve']['median_us']:6.1f}"
                  f" | CAT {tm['pinocchio_computeAllTerms']['median_us']:5.1f}"
                  f" ratio {r['step_over_computeAllTerms_median']:5.1f} | probe {r['probe_us']['before']:.1f} µs"
                  f" | ok={r['success']} ({time.time() - t0:.0f} s)")
    same = replay = gcs = alone = None
    if args.same_states_steps > 0:
        alone = {}
        for support in ("double", "single"):
            alone[support] = r = measure_replay_repeated(VARIANTS[names[0]], args.same_states_steps, args.warmup,
                                                         support, args.replay_repeats)
            w, c = r["step"], r["step_cpu"]
            each = ", ".join(f"{x['step_median_us']:.1f} (probe {x['probe_us']['before']:.1f})" for x in r["runs"])
            print(f"replay of {names[0]} alone, {support} support: step median {w['median_us']:6.1f} µs p99"
                  f" {w['p99_us']:7.1f} | CPU median {c['median_us']:6.1f} p99 {c['p99_us']:7.1f} | update"
                  f" {r['model_update']['median_us']:5.1f} compute {r['compute']['median_us']:5.1f}"
                  f" | Δτ {r['tau_max_diff_to_closed_loop']:.1e} | runs: {each}")
        t0 = time.time()
        same = measure_same_states(names, args.same_states_steps, args.warmup)
        print(f"same states, interleaved (stand, {same['steps']} steps, {time.time() - t0:.0f} s):")
        for name, r in same["variants"].items():
            print(f"  {name:22s} compute median {r['compute']['median_us']:7.1f} µs p99 {r['compute']['p99_us']:8.1f}"
                  f" | build {r['build']['median_us']:6.1f} solve {r['solve']['median_us']:6.1f}"
                  f" | ratio to {names[0]} {r['ratio_to_first_median']:5.2f} | ok steps {r['ok_steps']}")
        replay = {}
        trims = [n for n in names if n in TRIMS]
        for support in ("double", "single"):
            t0 = time.time()
            replay[support] = r = measure_replay_variants(trims, support, args.same_states_steps, args.warmup)
            print(f"replay, {support} support ({r['steps']} states, blocks of {r['block']}, {time.time() - t0:.0f} s):")
            for name, v in r["variants"].items():
                w, c = v["step_wall"], v["step_cpu"]
                print(f"  {name:34s} step median {w['median_us']:6.1f} µs p99 {w['p99_us']:7.1f} max {w['max_us']:7.1f}"
                      f" | CPU median {c['median_us']:6.1f} p99 {c['p99_us']:7.1f} | update"
                      f" {v['model_update']['median_us']:5.1f} build {v['build']['median_us']:5.1f} solve"
                      f" {v['solve']['median_us']:5.1f} | ratio to first"
                      f" {v['ratio_to_first_median_wall']:4.2f} (CPU {v['ratio_to_first_median_cpu']:4.2f})"
                      f" | Δτ {v['tau_max_diff_to_recording']:.1e}")
        gcs = {}
        for support in ("double", "single"):
            t0 = time.time()
            gcs[support] = r = measure_gc(support, args.same_states_steps, args.warmup)
            print(f"collector modes, {support} support ({time.time() - t0:.0f} s):")
            for mode, v in r["modes"].items():
                w, c = v["step_wall"], v["step_cpu"]
                print(f"  {mode:10s} wall median {w['median_us']:6.1f} p99 {w['p99_us']:7.1f} max {w['max_us']:8.1f}"
                      f" | CPU median {c['median_us']:6.1f} p99 {c['p99_us']:7.1f} max {c['max_us']:8.1f}")
    default = results[names[0]]["double"]["timings"]["step"]["median_us"]
    doc = {
        "benchmark": "QP controller step in the closed loop (MuJoCo, 1 kHz), Talos",
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "steps": args.steps,
        "warmup": args.warmup,
        "target": {"what": "double support, closed loop, the wall time of robot.update + controller.compute, median",
                   "target_us": CLOSED_LOOP_TARGET_US,
                   "variant": names[0], "measured_us": default, "met": bool(default <= CLOSED_LOOP_TARGET_US)},
        "targets": _targets(results[names[0]], alone and alone.get("double"), alone and alone.get("single")),
        "variants": results,
        "same_states": same,
        "replay_alone": alone,
        "replay": replay,
        "gc": gcs,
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
