"""The step's cost against the model's size, and the cost of a custom task: the QP and the analytic
controller on G1 (nv 35), Talos (38) and Talos with hands (talos_full, 50).

Per robot, the states of a ``stand`` closed loop (double support, the QP controller applied,
MuJoCo at 1 kHz) are recorded, then replayed with no simulator step in between by four variants.
Every robot's variants are interleaved in blocks of ``--block`` states (warm, as in a replay),
the order of the twelve drawn afresh per block (seeded), so that a slow phase of a shared machine
falls on every robot alike and the growth factors are ratios measured over the same time:

* ``qp``, ``analytic``: the controller on the stand task set (CoM, torso and pelvis
  orientation, posture; both soles in contact);
* ``qp+custom``, ``analytic+custom``: the same with the custom task of docs/custom_tasks.md
  (``examples/hands_midpoint.py``: the midpoint of the two hands, held where it is at the first
  state) added.

Each variant has its own robot model and task objects; its whole step is timed: the model
update and the command (``robot.update`` + ``compute``), on the wall clock and on the thread's
CPU clock; loading the state's task references into the live task objects (what a behaviour
does before the step) runs before the clock starts. Both controllers' robots are on the compiled
frame path (the default build; the analytic controller reads the QP's compiled task terms there).
Reported per robot and variant: median, p99, mean, min, max; the custom task's cost (the
variants' difference of medians); and, per variant, the growth with nv: each robot's median
over G1's and the exponent of a power law fitted through the three (log t against log nv).

    python benchmarks/bench_scaling.py [--steps 1000] [--warmup 100] [--block 25]
                                       [--robots g1,talos,talos_full]

Writes benchmarks/results/scaling.json (with the CPU and the load average).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

import wbc
from wbc.controllers import make_controller
from wbc.runner import RunConfig, run

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "examples"))
from _replay import Recorder, live  # noqa: E402
from _timing import interleave, load_average, machine, stats, write_json  # noqa: E402
from hands_midpoint import HandsMidpointTask  # noqa: E402

RESULTS = HERE / "results"
ROBOTS = ("g1", "talos", "talos_full")
CONTROLLERS = ("qp", "analytic")
#: whether each controller's robot is on the compiled frame path (both read the compiled task terms there)
COMPILED_FRAMES = {"qp": True, "analytic": True}
VARIANTS = tuple(f"{c}{s}" for s in ("", "+custom") for c in CONTROLLERS)


def record_stand(robot: str, steps: int) -> list:
    """``steps`` states of a ``stand`` closed loop of ``robot`` under the QP controller: (q, v,
    (contacts, tasks)) as the controller was asked at each."""
    run(RunConfig(task="stand", robot=robot, controller="bench-recorder", duration=steps * 1e-3,
                  controller_options={"options": {}}))
    return Recorder.last.states[-steps:]


def _variant(name: str, robot_name: str, states: list):
    """A variant's step on state i (model update + compute), the untimed loading of state i's
    task references into its live objects, and the statuses it returns."""
    ctrl_name, custom = name.split("+")[0], name.endswith("+custom")
    robot = wbc.load_robot(robot_name, compiled_frames=COMPILED_FRAMES[ctrl_name])
    ctrl = make_controller(ctrl_name)
    load = live(states)
    q0, v0, _ = states[0]
    robot.update(q0, v0)
    extra = [HandsMidpointTask(robot)] if custom else []
    statuses: list[str] = [""] * len(states)

    def step(i: int, live_objects: tuple) -> None:
        q, v, _ = states[i]
        contacts, tasks = live_objects
        robot.update(q, v)
        statuses[i] = ctrl.compute(robot, contacts, [*tasks, *extra]).status

    return step, load, statuses


def growth(nv: dict[str, int], median: dict[str, float]) -> dict:
    """Each robot's median over the smallest robot's, the nv ratio beside it, and the exponent
    p of t ∝ nv^p fitted (least squares in log-log) through the robots."""
    names = sorted(nv, key=nv.get)
    base = names[0]
    x, y = np.log([nv[n] for n in names]), np.log([median[n] for n in names])
    p = float(np.polyfit(x, y, 1)[0]) if len(names) > 1 else float("nan")
    return {"relative_to": base, "time_ratio": {n: median[n] / median[base] for n in names},
            "nv_ratio": {n: nv[n] / nv[base] for n in names}, "power_law_exponent": p}


def measure(robots: list[str], steps: int, warmup: int, block: int) -> dict:
    """Every variant of every robot on its robot's recorded states, all interleaved in blocks
    (see the module docstring): robot -> its results."""
    states = {r: record_stand(r, steps + warmup) for r in robots}
    steppers = {(r, n): _variant(n, r, states[r]) for r in robots for n in VARIANTS}
    t = interleave({f"{r}/{n}": s for (r, n), (s, _, _) in steppers.items()}, steps + warmup, block,
                   prepare={f"{r}/{n}": load for (r, n), (_, load, _) in steppers.items()})
    return {r: _results(r, {n: t[f"{r}/{n}"] for n in VARIANTS}, {n: steppers[(r, n)][2] for n in VARIANTS},
                        warmup) for r in robots}


def _results(robot_name: str, t: dict, statuses: dict, warmup: int) -> dict:
    """One robot's variants' step statistics and the custom task's cost."""
    out: dict = {"nv": int(wbc.load_robot(robot_name).nv), "steps": t[VARIANTS[0]].shape[0] - warmup,
                 "variants": {}}
    for n in VARIANTS:
        wall, cpu = t[n][warmup:, 0], t[n][warmup:, 1]
        st = statuses[n][warmup:]
        out["variants"][n] = {"step_wall": stats(wall), "step_cpu": stats(cpu),
                              "ok_steps": sum(s in ("ok", "clamped") for s in st)}
    out["custom_task_cost_us"] = {}
    for c in CONTROLLERS:
        a, b = out["variants"][f"{c}+custom"], out["variants"][c]
        out["custom_task_cost_us"][c] = {clock: a[f"step_{clock}"]["median_us"] - b[f"step_{clock}"]["median_us"]
                                         for clock in ("wall", "cpu")}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--warmup", type=int, default=100)
    ap.add_argument("--block", type=int, default=25)
    ap.add_argument("--robots", default=",".join(ROBOTS))
    ap.add_argument("--out", type=Path, default=RESULTS / "scaling.json")
    args = ap.parse_args()
    wbc.set_thread_limits()
    load0 = load_average()
    t0 = time.time()
    per = measure(args.robots.split(","), args.steps, args.warmup, args.block)
    for name, r in per.items():
        for v, s in r["variants"].items():
            w, c = s["step_wall"], s["step_cpu"]
            print(f"{name:10s} nv {r['nv']:2d} {v:16s} step median {w['median_us']:7.1f} µs p99 {w['p99_us']:8.1f}"
                  f" | CPU median {c['median_us']:7.1f} p99 {c['p99_us']:8.1f} | ok {s['ok_steps']}/{r['steps']}")
        print(f"{name:10s} custom task: " + ", ".join(
            f"{c} +{d['cpu']:.1f} µs (CPU; wall +{d['wall']:.1f})" for c, d in r["custom_task_cost_us"].items()))
    print(f"({time.time() - t0:.0f} s)")
    nv = {n: r["nv"] for n, r in per.items()}
    grow = {v: {clock: growth(nv, {n: r["variants"][v][f"step_{clock}"]["median_us"] for n, r in per.items()})
                for clock in ("wall", "cpu")} for v in VARIANTS}
    for v, g in grow.items():
        cg = g["cpu"]
        print(f"growth {v:16s} (CPU): " + ", ".join(f"{n} {cg['time_ratio'][n]:.2f}× (nv {cg['nv_ratio'][n]:.2f}×)"
                                                  for n in cg["time_ratio"])
              + f" | t ∝ nv^{cg['power_law_exponent']:.2f}")
    doc = {
        "benchmark": "the QP and analytic step against the model's size, and a custom task's cost "
                     "(stand, double support, recorded closed-loop states replayed)",
        "steps": args.steps, "warmup": args.warmup, "block": args.block,
        "compiled_frames": COMPILED_FRAMES, "custom_task": "examples/hands_midpoint.py: HandsMidpointTask",
        "robots": per, "growth": grow, "machine": machine(load0),
    }
    write_json(args.out, doc)


if __name__ == "__main__":
    main()
