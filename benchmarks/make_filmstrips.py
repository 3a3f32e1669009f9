"""Filmstrips of the behaviours: key frames of each behaviour with each controller, one PNG per behaviour.

    MUJOCO_GL=egl python benchmarks/make_filmstrips.py [--out benchmarks/results/quick/plots]
        [--tasks stand walk ...] [--controllers analytic qp ...] [--frames 6]

Each behaviour runs once per controller on its default robot, in its nominal condition (stand
with a 150 N push, so that something happens), for its full duration. The frames are taken at
evenly spaced times (stand: around its push; jump: squat, take-off, apex, touch-down, landing,
end), seen from the front left (from the side where a ladder or a wall stands in front of the
robot). The PNGs are written as ``filmstrip_<task>.png`` into ``--out``; ``wbc report`` lists
the filmstrips it finds in a report's ``plots/`` folder.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from wbc.behaviour import discover
from wbc.controllers import available_controllers
from wbc.runner import RunConfig, run
from wbc.sim.filmstrip import KeyFrames, compose, key_times
from wbc.sim.video import OffscreenRenderer

HERE = os.path.dirname(os.path.abspath(__file__))
TASKS = ("stand", "walk", "one_foot", "jump", "climb_ladder", "wipe_window")
PUSH = {"stand": 150.0}
#: tracking-camera overrides per behaviour: a side view where a prop stands in front of the robot
CAMERA = {"climb_ladder": {"azimuth": 60.0, "distance": 3.8}, "wipe_window": {"azimuth": 40.0, "distance": 3.0}}


def frame_times(task: str, bcls, n: int) -> tuple[float, ...]:
    """Key times [s]: evenly spaced, but around the events of stand (the push) and jump (the flight)."""
    if n == 6 and task == "stand":
        t0 = bcls.push_time
        return (0.0, t0, t0 + 0.15, t0 + 0.35, t0 + 0.8, bcls.duration)
    if n == 6 and task == "jump":
        takeoff = bcls.t_start + bcls.t_squat + bcls.t_push
        flight = 2.0 * bcls.takeoff_velocity / 9.81
        return (bcls.t_start + bcls.t_squat, takeoff, takeoff + flight / 2, takeoff + flight,
                takeoff + flight + bcls.t_land_absorb, bcls.duration)
    return key_times(bcls.duration, n)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=os.path.join(HERE, "results", "quick", "plots"))
    p.add_argument("--tasks", nargs="+", default=list(TASKS))
    p.add_argument("--controllers", nargs="+", default=None)
    p.add_argument("--frames", type=int, default=6)
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    args = p.parse_args(argv)
    known = discover()
    controllers = args.controllers or available_controllers()
    renderer = OffscreenRenderer(args.width, args.height)
    os.makedirs(args.out, exist_ok=True)
    for task in args.tasks:
        bcls = known[task]
        view = {"azimuth": 135.0, "distance": 3.2, **CAMERA.get(task, {})}
        renderer.azimuth, renderer.distance = view["azimuth"], view["distance"]
        strips = []
        for ctrl in controllers:
            t0 = time.perf_counter()
            hook = KeyFrames(frame_times(task, bcls, args.frames), renderer=renderer)
            res = run(RunConfig(task=task, controller=ctrl, push=PUSH.get(task, 0.0)), behaviour_cls=bcls,
                      on_step=hook)
            s = res.summary()
            verdict = "success" if s["success"] else "failed: " + (s["failure"] or "criteria not met")[:22]
            strips.append((f"{ctrl}\n{verdict}", hook.close()))
            print(f"{task} × {ctrl}: {verdict} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
        robot = bcls.default_robot
        cond = f", {PUSH[task]:g} N push at {bcls.push_time:g} s" if task in PUSH else ""
        path = compose(strips, os.path.join(args.out, f"filmstrip_{task}.png"),
                       title=f"{task} ({robot}{cond}): key frames with each controller")
        print(path)
    renderer.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
