"""Filmstrips of the behaviours: key frames of each behaviour with each controller, one PNG per behaviour.

    MUJOCO_GL=egl python benchmarks/make_filmstrips.py [--out benchmarks/results/quick/plots]
        [--tasks stand walk ...] [--controllers analytic qp ...] [--frames 6]

``wbc bench`` makes the same filmstrips from the key frames of its own runs (``--no-filmstrips``
turns that off); this script makes them without a sweep. Each behaviour runs once per controller
on its default robot, in the condition a filmstrip shows (``wbc.sim.filmstrip.SHOWN_CONDITION``:
stand with a 150 N push, so that something happens; the others nominal), for its full duration.
Key times, camera, labels and title are ``wbc.sim.filmstrip``'s (:func:`frame_times`,
:func:`camera`, ...). The PNGs are written as ``filmstrip_<task>.png`` into ``--out``;
``wbc report`` lists the filmstrips it finds in a report's ``plots/`` folder.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from wbc.behaviour import discover
from wbc.controllers.base import OWN
from wbc.matrix import parse_condition
from wbc.runner import RunConfig, run
from wbc.sim.filmstrip import (
    FRAME_SIZE,
    N_FRAMES,
    SHOWN_CONDITION,
    KeyFrames,
    camera,
    compose,
    frame_times,
    strip_label,
    strip_title,
)
from wbc.sim.video import OffscreenRenderer

HERE = os.path.dirname(os.path.abspath(__file__))
TASKS = ("stand", "walk", "one_foot", "jump", "climb_ladder", "wipe_window")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=os.path.join(HERE, "results", "quick", "plots"))
    p.add_argument("--tasks", nargs="+", default=list(TASKS))
    p.add_argument("--controllers", nargs="+", default=None,
                   help="default: this project's controllers (analytic, analytic_plain, qp)")
    p.add_argument("--frames", type=int, default=N_FRAMES)
    p.add_argument("--width", type=int, default=FRAME_SIZE[0])
    p.add_argument("--height", type=int, default=FRAME_SIZE[1])
    args = p.parse_args(argv)
    known = discover()
    controllers = args.controllers or list(OWN)  # the peers (tsid, placo) only when asked for
    renderer = OffscreenRenderer(args.width, args.height)
    os.makedirs(args.out, exist_ok=True)
    for task in args.tasks:
        bcls = known[task]
        view = camera(task)
        renderer.azimuth, renderer.distance = view["azimuth"], view["distance"]
        cond = SHOWN_CONDITION.get(task, "nominal")
        strips = []
        for ctrl in controllers:
            t0 = time.perf_counter()
            hook = KeyFrames(frame_times(task, bcls, args.frames), renderer=renderer)
            res = run(RunConfig(task=task, controller=ctrl, **parse_condition(cond).kwargs), behaviour_cls=bcls,
                      on_step=hook)
            s = res.summary()
            label = strip_label(ctrl, bool(s["success"]), s["failure"])
            strips.append((label, hook.close()))
            print(f"{task} × {ctrl}: {label.splitlines()[1]} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
        path = compose(strips, os.path.join(args.out, f"filmstrip_{task}.png"),
                       title=strip_title(task, bcls.default_robot, cond))
        print(path)
    renderer.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
