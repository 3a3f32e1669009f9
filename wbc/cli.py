"""The ``wbc`` command: list behaviours, run one in MuJoCo, run the benchmark matrix."""

from __future__ import annotations

import argparse
import json
import math
import sys

from .errors import WbcError


def _positive_float(name):
    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not (x > 0 and math.isfinite(x)):
            raise argparse.ArgumentTypeError(f"{name} must be positive and finite, got {text}")
        return x

    return parse


def _nonneg_float(name):
    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not (x >= 0 and math.isfinite(x)):
            raise argparse.ArgumentTypeError(f"{name} must be >= 0 and finite, got {text}")
        return x

    return parse


def cmd_list(args) -> int:
    from .behaviour import discover
    from .controllers import available_controllers

    print("behaviours:")
    for name, cls in sorted(discover().items()):
        print(f"  {name:14s} {cls.description}")
    print("controllers: " + ", ".join(available_controllers()))
    return 0


def cmd_run(args) -> int:
    from .behaviour import load_behaviour
    from .controllers import available_controllers
    from .errors import UnknownNameError
    from .robot import available_robots
    from .runner import RunConfig, run

    bcls = load_behaviour(args.task)
    if args.controller not in available_controllers():
        raise UnknownNameError("controller", args.controller, available_controllers())
    if args.robot is not None and args.robot not in available_robots():
        raise UnknownNameError("robot", args.robot, available_robots())
    cfg = RunConfig(task=bcls.name if ":" not in args.task and not args.task.endswith(".py") else args.task,
                    controller=args.controller, robot=args.robot, duration=args.duration,
                    push=args.push if args.push is not None else getattr(bcls, "default_push", 0.0),
                    mu=args.mu, seed=args.seed)
    hooks = None
    if args.video:
        from .sim.video import VideoRecorder

        hooks = VideoRecorder(args.video)
    if args.viewer:
        from .sim.viewer import PassiveViewer

        hooks = PassiveViewer()
    res = run(cfg, behaviour_cls=bcls, on_step=hooks)
    if hooks is not None and hasattr(hooks, "close"):
        hooks.close()
    summary = res.summary()
    if args.json:
        print(json.dumps(summary, default=_json_default))
    else:
        verdict = "SUCCESS" if summary["success"] else f"FAILURE ({summary['failure']})"
        print(f"{summary['task']} × {summary['controller']} on {summary['robot']}: {verdict}")
        m = summary["metrics"]
        for k in ("duration_s", "com_rms_m", "com_max_m", "friction_ratio_max", "cop_margin_min_m",
                  "slip_mm_max", "torque_rms", "controller_failures"):
            if k in m:
                print(f"  {k:22s} {m[k]}")
        st = summary["step_time_us"]
        print(f"  step time [us]         median {st['median']:.0f}, p99 {st['p99']:.0f}")
    return 0


def _json_default(o):
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="wbc", description="Whole-body control: Park & Khatib 2006 and a QP controller.")
    sub = p.add_subparsers(dest="command", required=True)
    sp = sub.add_parser("list", help="list behaviours and controllers")
    sp.set_defaults(func=cmd_list)
    sp = sub.add_parser("run", help="play a behaviour in MuJoCo")
    sp.add_argument("task", help="behaviour name (see `wbc list`) or path to a behaviour file")
    sp.add_argument("--controller", default="analytic")
    sp.add_argument("--robot", default=None)
    sp.add_argument("--duration", type=_positive_float("--duration"), default=None, help="[s]")
    sp.add_argument("--push", type=_nonneg_float("--push"), default=None, help="push size [N]")
    sp.add_argument("--mu", type=_positive_float("--mu"), default=0.7, help="ground friction")
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    sp.add_argument("--viewer", action="store_true", help="MuJoCo's passive viewer (needs a display)")
    sp.add_argument("--video", default=None, metavar="FILE", help="render offscreen to FILE (MUJOCO_GL=egl)")
    sp.set_defaults(func=cmd_run)
    try:
        from .bench import add_bench_parsers

        add_bench_parsers(sub)
    except ImportError:
        pass
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except WbcError as exc:
        print(f"wbc: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
