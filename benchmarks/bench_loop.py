"""The closed loop's real-time factor: each behaviour with the QP and the analytic controller.

Each behaviour × controller (Talos, nominal condition) runs the runner's closed loop
(``wbc.runner.run``: model update, behaviour, controller, MuJoCo at 1 kHz) for ``--duration``
simulated seconds (2 s by default; ``--full``: the behaviour's own duration), ``--repeats``
times, one after the other in this process; in each repeat the cells run in an order drawn
afresh (seeded), so that a slow phase of a shared machine does not fall on one cell. A cell's
real-time factor is the simulated time over the loop's wall time
(:func:`wbc.metrics.real_time_factor`: MuJoCo included; setup and the log's completion after
the loop, the true CoM of each state (:meth:`wbc.runner.record.Recorder.finish`; its cost per
step is in the parts), excluded); reported per cell: the median over the repeats, min and max,
the median control step (model update + compute) and the loop's CPU time per step (MuJoCo,
recording and the behaviour besides the step). Beside it, ``rtf_cpu``: the same on this thread's
CPU clock, which other jobs' preemption does not inflate (``met`` judges the wall clock's), and
``probe_us``: each run's :func:`~_timing.speed_probe` just before it (a fixed workload's time: a
shared machine's slow phase, which slows the CPU itself and so the CPU clock too, reads higher).
Before the repeats, each controller plays one short run (``--warmup`` s) so that compiled code
is loaded and no cell pays for it.

With ``--parts`` (on by default), each behaviour also plays one QP run whose loop collaborators
are timed one by one (:func:`parts`: the world's state read and step, the model update, the
behaviour, the controller, the recorder's two halves, the fall check), so that the loop's own
cost (everything but the model update, the controller and MuJoCo's step) is reported per step.

The goal (issue #14): ≥ 3× real time for every behaviour with the QP, ≥ 2× with the analytic
controller (``goal`` and ``met`` in the JSON). A short run judges the shortened behaviour
(``success`` is recorded, not a verdict on the behaviour).

    python benchmarks/bench_loop.py [--duration 2] [--full] [--repeats 3] [--tasks a,b]
                                    [--controllers qp,analytic]

Writes benchmarks/results/loop.json (with the CPU and the load average).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

import wbc
from wbc.behaviour import discover
from wbc.metrics import real_time_factor
from wbc.runner import RunConfig, run

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import load_average, machine, speed_probe, stats, write_json  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
CONTROLLERS = ("qp", "analytic")
#: issue #14's real-time goal per controller [×]
GOAL = {"qp": 3.0, "analytic": 2.0}


def play(task: str, controller: str, duration: float | None) -> dict:
    """One closed-loop run: its simulated and loop wall time, real-time factor, median step;
    the real-time factor on this thread's CPU clock (``rtf_cpu``: from the first step's
    callback to the last's, so time preempted by other jobs is not counted); and the machine's
    :func:`~_timing.speed_probe` just before the run (``probe_us``)."""
    probe = speed_probe()
    marks: list[tuple[float, float]] = []

    def on_step(i, t, world, cmd):
        marks[1:] = [(time.perf_counter(), time.thread_time())]
        if i == 0:
            marks[:1] = marks[1:]

    res = run(RunConfig(task=task, controller=controller, duration=duration), on_step=on_step)
    log = res.log
    simulated = float(log.t[-1] + log.dt) if log.n else 0.0
    between = (log.n - 1) * log.dt  # simulated time between the first step's callback and the last's
    return {"simulated_s": simulated, "loop_wall_s": float(log.wall_time),
            "rtf": real_time_factor(simulated, log.wall_time),
            "rtf_cpu": real_time_factor(between, marks[-1][1] - marks[0][1]) if log.n > 1 else float("nan"),
            "step_us_median": float(np.median(log.step_time) * 1e6) if log.n else float("nan"),
            "loop_cpu_us_per_step": (marks[-1][1] - marks[0][1]) / (log.n - 1) * 1e6 if log.n > 1 else float("nan"),
            "success": bool(res.outcome.success), "failure": res.outcome.failure, "probe_us": probe}


#: the loop's collaborators that :func:`parts` times: (label, owner in the Setup, method)
PARTS = (("world.state", "world", "state"), ("robot.update", "robot", "update"),
         ("behaviour.update", "behaviour", "update"), ("controller.compute", "controller", "compute"),
         ("behaviour.on_step", "behaviour", "on_step"), ("recorder.command", "recorder", "command"),
         ("world.set_contacts", "world", "set_contacts"), ("world.step", "world", "step"),
         ("recorder.contacts", "recorder", "contacts"))
#: the parts that are not the loop's own overhead
NOT_OWN = ("robot.update", "controller.compute", "world.step")


def parts(task: str, controller: str, duration: float) -> dict:
    """One run with each of the loop's collaborators (:data:`PARTS`, and the fall check) timed
    per call: per part the median and p99 [µs/step]; ``loop_us``: the whole step's;
    ``own_us``: the loop's own cost per step (the whole step less the model update, the
    controller and MuJoCo's step; median over steps); ``finish_us_per_step``: the log's
    completion after the loop (:meth:`~wbc.runner.record.Recorder.finish`) over the steps. The
    timers add ~0.3 µs a part."""
    import wbc.runner.loop as loop_mod
    from wbc.runner.setup import setup

    s = setup(RunConfig(task=task, controller=controller, duration=duration))
    times: dict[str, list[float]] = {}

    def timed(label, f):
        out = times[label] = []

        def g(*a, **k):
            t0 = time.perf_counter()
            r = f(*a, **k)
            out.append(time.perf_counter() - t0)
            return r
        return g

    for label, owner, meth in PARTS:
        obj = getattr(s, owner)
        setattr(obj, meth, timed(label, getattr(obj, meth)))
    fallen = loop_mod.fallen
    loop_mod.fallen = timed("fallen", fallen)
    try:
        lp = loop_mod.Loop(s)
        whole = []
        for i in range(s.n):
            t0 = time.perf_counter()
            ok = lp.step(i)
            whole.append(time.perf_counter() - t0)
            if not ok:
                break
    finally:
        loop_mod.fallen = fallen
    n = len(whole)
    t0 = time.perf_counter()
    s.recorder.finish()  # after the loop (not in its wall time): the true CoM of each state
    finish_us = (time.perf_counter() - t0) / max(n, 1) * 1e6
    full = {k: np.array(v) for k, v in times.items() if len(v) == n}
    other = np.array(whole) - sum(full[k] for k in NOT_OWN)
    out = {k: stats(v, scale=1e6, suffix="") for k, v in times.items()}
    return {"steps": n, "parts_us": out, "loop_us": stats(whole, scale=1e6, suffix=""),
            "own_us": stats(other, scale=1e6, suffix=""), "finish_us_per_step": finish_us}


def measure(tasks: list[str], controllers: list[str], duration: float | None, repeats: int, seed: int = 0) -> dict:
    """Every cell ``repeats`` times, each repeat in an order drawn afresh; per cell the runs and
    the real-time factor's statistics."""
    cells = [(t, c) for t in tasks for c in controllers]
    runs: dict[tuple[str, str], list[dict]] = {cell: [] for cell in cells}
    rng = np.random.default_rng(seed)
    for _ in range(repeats):
        for k in rng.permutation(len(cells)):
            task, ctrl = cells[k]
            runs[(task, ctrl)].append(play(task, ctrl, duration))
    out: dict = {}
    for (task, ctrl), rs in runs.items():
        rtf = [r["rtf"] for r in rs]
        out.setdefault(task, {})[ctrl] = {
            "rtf": stats(rtf, scale=1.0, suffix=""), "rtf_cpu": stats([r["rtf_cpu"] for r in rs], scale=1.0, suffix=""),
            "goal": GOAL.get(ctrl),
            "met": bool(np.median(rtf) >= GOAL[ctrl]) if ctrl in GOAL else None,
            "step_us_median": float(np.median([r["step_us_median"] for r in rs])),
            "loop_cpu_us_per_step": float(np.median([r["loop_cpu_us_per_step"] for r in rs])),
            "probe_us": stats([r["probe_us"] for r in rs], scale=1.0, suffix=""),
            "simulated_s": rs[0]["simulated_s"], "runs": rs}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=2.0, help="simulated seconds per run (default 2)")
    ap.add_argument("--full", action="store_true", help="each behaviour's own duration instead")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--warmup", type=float, default=0.05, help="simulated seconds of each controller's warm-up run")
    ap.add_argument("--tasks", default="all", help="'all' or a comma list of behaviours")
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--parts", type=float, default=1.5,
                    help="simulated seconds of each behaviour's timed-parts QP run (0: none)")
    ap.add_argument("--out", type=Path, default=RESULTS / "loop.json")
    args = ap.parse_args()
    tasks = sorted(discover()) if args.tasks == "all" else args.tasks.split(",")
    controllers = args.controllers.split(",")
    duration = None if args.full else args.duration
    wbc.set_thread_limits()
    load0 = load_average()
    t0 = time.time()
    for ctrl in controllers:
        play(tasks[0], ctrl, args.warmup)
    res = measure(tasks, controllers, duration, args.repeats)
    for task, per in res.items():
        print(f"{task:13s} " + " | ".join(
            f"{c} RTF {r['rtf']['median']:5.2f}× (min {r['rtf']['min']:5.2f}, max {r['rtf']['max']:5.2f}; "
            f"CPU clock {r['rtf_cpu']['median']:5.2f}×; "
            f"step {r['step_us_median']:6.0f} µs of {r['loop_cpu_us_per_step']:6.0f} CPU; "
            f"goal {r['goal']}× {'met' if r['met'] else 'not met'})"
            for c, r in per.items()))
    breakdown = {}
    if args.parts > 0:
        for task in tasks:
            b = breakdown[task] = parts(task, "qp", args.parts)
            each = ", ".join(f"{k} {v['median']:.1f}" for k, v in b["parts_us"].items())
            print(f"{task:13s} qp parts (median µs/step): loop {b['loop_us']['median']:.0f}, "
                  f"own {b['own_us']['median']:.0f}; {each}; after the loop {b['finish_us_per_step']:.1f}")
    print(f"({time.time() - t0:.0f} s)")
    doc = {
        "benchmark": "the closed loop's real-time factor (simulated over the loop's wall time, MuJoCo included), "
                     "each behaviour × controller, Talos, nominal",
        "duration_s": "each behaviour's own" if duration is None else duration, "repeats": args.repeats,
        "goal": GOAL, "behaviours": res, "parts_qp": breakdown, "parts_duration_s": args.parts,
        "machine": machine(load0),
    }
    write_json(args.out, doc)


if __name__ == "__main__":
    main()
