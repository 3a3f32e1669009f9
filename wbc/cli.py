"""The ``wbc`` command: list behaviours, run one in MuJoCo, run the benchmark matrix, rebuild a report.

Every parser lives here. A bad input (an unknown name, a value out of range, a behaviour
file that does not load, an output path that cannot be written) is one line on stderr
and exit status 2, before anything runs; Ctrl-C is one line and status 130.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time
from typing import Protocol

from .errors import ConfigError, UnknownNameError, WbcError

# ---------------------------------------------------------------------- argument types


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


def _push_arg(text: str) -> tuple[float, float | None]:
    """``--push``: newtons (``150``) or body weights (``0.3bw``), as :func:`wbc.runner.config.parse_push`."""
    from .runner.config import parse_push

    try:
        return parse_push(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(f"--push: {exc}") from None


def _positive_int(name):
    def parse(text: str) -> int:
        try:
            x = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None
        if x < 1:
            raise argparse.ArgumentTypeError(f"{name} must be >= 1, got {text}")
        return x

    return parse


# ---------------------------------------------------------------------- wbc list


LISTS = ("behaviours", "controllers", "robots")


def cmd_list(args) -> int:
    from .controllers import available_controllers
    from .matrix import discover_behaviours

    if args.what is not None and args.what not in LISTS:
        raise UnknownNameError("list", args.what, LISTS)
    if args.what == "robots":
        from .robots.loading import HUMANOIDS, describe_robots

        print("robots (example-robot-data humanoids; or give a URDF path: --robot my.urdf [--srdf F] [--profile F]):")
        for name, how, changes in describe_robots():
            print(f"  {name:16s} {how:24s} {changes}")
            print(f"  {'':16s} {HUMANOIDS[name]}")
        return 0
    if args.what == "controllers":
        print("controllers: " + ", ".join(available_controllers()))
        return 0
    print("behaviours:")
    for name, cls in sorted(discover_behaviours().items()):
        tags = f"  [{', '.join(cls.tags)}]" if cls.tags else ""
        print(f"  {name:14s} {cls.description}{tags}")
    if args.what is None:
        print("controllers: " + ", ".join(available_controllers()))
        print("robots: `wbc list robots`")
    return 0


# ---------------------------------------------------------------------- wbc run


def _load_behaviour(name: str):
    from .behaviour import load_behaviour
    from .matrix import behaviour_load_error

    try:
        return load_behaviour(name)
    except WbcError:
        raise
    except Exception as exc:  # the user's file raised while loading: one line, not a traceback
        raise behaviour_load_error(exc, f"behaviour {name!r}") from None


def check_video(path: str) -> None:
    """Refuse a ``--video`` that cannot be written, before anything is simulated.

    Checks the extension, the folder, imageio for ``.mp4``, and that MuJoCo renders
    offscreen (``MUJOCO_GL``, ``egl`` when unset). Must run before MuJoCo is imported.
    """
    from .sim.video import FORMATS, check_output_path, mp4_writer  # imports no MuJoCo

    if os.path.splitext(path)[1].lower() not in FORMATS:
        raise ConfigError(f"--video {path}: the file must end in {' or '.join(FORMATS)}")
    try:
        ext = check_output_path(path, FORMATS)
        if ext == ".mp4":
            mp4_writer()
    except ConfigError as exc:
        raise ConfigError(f"--video {path}: {exc}") from None
    was_set = "MUJOCO_GL" in os.environ
    os.environ.setdefault("MUJOCO_GL", "egl")
    gl = os.environ["MUJOCO_GL"]
    try:
        import mujoco

        renderer = mujoco.Renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 8, 8)
        renderer.close()
    except Exception as exc:  # no GL platform: say which was tried and what to set
        tried = f"MUJOCO_GL={gl}" if was_set else f"MUJOCO_GL unset, tried {gl}"
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ConfigError(f"--video renders offscreen, which fails here ({tried}): {first}; "
                          "set MUJOCO_GL=egl (EGL driver) or MUJOCO_GL=osmesa (OSMesa installed)") from None


class StepHook(Protocol):
    """An ``on_step(i, t, world, cmd)`` hook of ``wbc run`` that holds something to release at the end."""

    def __call__(self, i: int, t: float, sim, cmd) -> None: ...

    def close(self) -> None: ...


class RunProgress:
    """An ``on_step`` hook drawing a progress bar of simulated time on stderr (a terminal only)."""

    def __init__(self, duration: float, stream=None) -> None:
        self.duration = float(duration)
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter()
        self._last = -1.0
        self._drawn = False

    def __call__(self, i: int, t: float, sim, cmd) -> None:
        if i & 63:
            return
        now = time.perf_counter()
        if now - self._last < 0.2:
            return
        self._last = now
        n = 30
        fill = min(n, int(n * t / self.duration)) if self.duration > 0 else n
        self.stream.write(f"\r[{'#' * fill}{'.' * (n - fill)}] t = {t:6.2f} / {self.duration:.2f} s "
                          f"simulated, {now - self.t0:5.0f} s elapsed")
        self.stream.flush()
        self._drawn = True

    def close(self) -> None:
        if self._drawn:
            self.stream.write("\n")
            self.stream.flush()


class Hooks:
    """Several ``on_step`` hooks as one."""

    def __init__(self, hooks: list[StepHook]) -> None:
        self.hooks = hooks

    def __call__(self, i: int, t: float, sim, cmd) -> None:
        for h in self.hooks:
            h(i, t, sim, cmd)

    def close(self) -> None:
        for h in self.hooks:
            h.close()


#: metric name suffix -> (scale, unit, format) for the text summary of ``wbc run``
_UNITS = [
    ("_mm_max", 1.0, "mm", "{:.1f}"), ("_mm", 1.0, "mm", "{:.1f}"), ("_m", 1e3, "mm", "{:.1f}"),
    ("_s", 1.0, "s", "{:.2f}"), ("_deg_max", 1.0, "°", "{:.1f}"), ("_deg", 1.0, "°", "{:.1f}"),
    ("_n", 1.0, "N", "{:.1f}"), ("fraction", 100.0, "%", "{:.1f}"), ("torque_rms", 1.0, "N·m", "{:.1f}"),
    ("ratio_max", 1.0, "(of μ)", "{:.2f}"),
]
_RUN_METRICS = ("duration_s", "time_to_fall_s", "com_rms_m", "com_max_m", "friction_ratio_max",
                "cop_margin_min_m", "slip_mm_max", "tilt_deg_max", "violation_fraction", "torque_rms",
                "saturated_fraction", "controller_failures")


def format_metric(key: str, value) -> str:
    """A metric with its unit and a sensible precision: ``com_rms_m`` 0.00123 -> ``1.2 mm``."""
    if value is None or isinstance(value, str):
        return "–" if value is None else value
    if isinstance(value, (bool, int)):
        return str(value)
    v = float(value)
    if not math.isfinite(v):
        return "–"
    for suffix, scale, unit, fmt in _UNITS:
        if key.endswith(suffix):
            return f"{fmt.format(v * scale)} {unit}"
    return f"{v:.4g}"


def _label(key: str) -> str:
    for suffix in ("_mm_max", "_deg_max", "_m", "_s", "_n"):
        if key.endswith(suffix):
            return key[: -len(suffix)] + ("_max" if suffix.endswith("_max") else "")
    return key


def cmd_run(args) -> int:
    from .controllers.base import check_controller
    from .robots.loading import check_robot

    if args.video:
        check_video(args.video)  # before anything imports MuJoCo or simulates
    if args.viewer and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise ConfigError("--viewer needs a display (DISPLAY is not set); use --video FILE to render offscreen")
    bcls = _load_behaviour(args.task)
    check_controller(args.controller)  # a peer not installed here: how to install it
    if args.robot is None and (args.srdf or args.profile):
        raise ConfigError("--srdf and --profile go with --robot")
    if args.robot is not None:
        check_robot(args.robot, args.srdf, args.profile)
    from .runner import RunConfig, run

    cfg = RunConfig(task=bcls.name if ":" not in args.task and not args.task.endswith(".py") else args.task,
                    controller=args.controller, robot=args.robot, duration=args.duration,
                    push=args.push[0] if args.push is not None else bcls.default_push,
                    push_bw=args.push[1] if args.push is not None else None,
                    mu=args.mu, seed=args.seed, robot_srdf=args.srdf, robot_profile=args.profile)
    cfg.validate()
    hooks: list[StepHook] = []
    if args.video:
        from .sim.video import VideoRecorder

        hooks.append(VideoRecorder(args.video))
    if args.viewer:
        from .sim.viewer import PassiveViewer

        hooks.append(PassiveViewer())
    if not args.json and sys.stderr.isatty():
        hooks.append(RunProgress(cfg.duration or bcls.duration))
    on_step = Hooks(hooks) if hooks else None
    try:
        res = run(cfg, behaviour_cls=bcls, on_step=on_step)
    finally:
        if on_step is not None:
            on_step.close()
    summary = res.summary()
    if args.json:
        print(json.dumps(summary, default=_json_default))
        return 0
    verdict = "SUCCESS" if summary["success"] else f"FAILURE ({summary['failure']})"
    print(f"{summary['task']} × {summary['controller']} on {summary['robot']}: {verdict}")
    m = summary["metrics"]
    for k in _RUN_METRICS:
        if k in m and m[k] is not None:
            print(f"  {_label(k):22s} {format_metric(k, m[k])}")
    st = summary["step_time_us"]
    if st["median"] is not None:
        print(f"  {'step time':22s} median {st['median']:.0f} µs, p99 {st['p99']:.0f} µs")
    for note in res.approximations:  # what a peer library could not express
        print(f"  {'approximation':22s} {note}")
    if args.video:
        print(f"  video: {args.video}")
    return 0


def _json_default(o):
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


# ---------------------------------------------------------------------- wbc bench / report


def add_bench_parsers(sub) -> None:
    p = sub.add_parser("bench", help="run the controller comparison matrix")
    p.add_argument("--quick", action="store_true", help="the behaviours tagged 'quick': a few minutes")
    p.add_argument("--tags", nargs="+", default=None, metavar="TAG", help="the behaviours with one of these tags")
    p.add_argument("--tasks", nargs="+", default=None, metavar="TASK")
    p.add_argument("--controllers", nargs="+", default=None, metavar="NAME",
                   help="default: analytic analytic_plain qp; the peers by name (tsid, placo) where installed")
    p.add_argument("--robots", nargs="+", default=None, metavar="NAME",
                   help="example-robot-data names (`wbc list robots`) or URDF paths")
    p.add_argument("--conditions", nargs="+", default=None, metavar="COND",
                   help="nominal, mu=0.3, push=150, mass=+10%%, vnoise=0.05, latency=1")
    p.add_argument("--seeds", nargs="+", type=int, default=[0])
    p.add_argument("--out", default="bench-out", help="results folder (resumed when it holds a table)")
    p.add_argument("--workers", type=_positive_int("--workers"), default=max(1, (os.cpu_count() or 1)))
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="a Dask scheduler, tcp://host:port")
    p.add_argument("--rerun", action="store_true", help="redo the cells of this matrix already in the table")
    p.add_argument("--timeout", type=_positive_float("--timeout"), default=None,
                   help="wall-clock budget per run [s] (default: scaled with simulated time and machine speed)")
    p.add_argument("--duration", type=_positive_float("--duration"), default=None,
                   help="cap each run's simulated time [s]")
    p.add_argument("--no-filmstrips", dest="filmstrips", action="store_false",
                   help="record no key frames (the report then composes no filmstrips)")
    p.set_defaults(func=cmd_bench)
    p = sub.add_parser("report", help="rebuild report.md and the plots from a results table")
    p.add_argument("dir")
    p.set_defaults(func=cmd_report)


def cmd_bench(args) -> int:
    from .bench import BenchConfig, run_bench
    from .report import summary_table

    cfg = BenchConfig(tasks=args.tasks, controllers=args.controllers, robots=args.robots,
                      conditions=args.conditions, seeds=args.seeds, quick=args.quick, tags=args.tags, out=args.out,
                      workers=args.workers, scheduler=args.scheduler, rerun=args.rerun, timeout_s=args.timeout,
                      duration=args.duration, filmstrips=args.filmstrips)
    t0 = time.perf_counter()
    rows = run_bench(cfg)
    n_ok = sum(1 for r in rows if r["success"] == "True")
    print(f"{len(rows)} runs in the table ({n_ok} succeeded); this sweep took {time.perf_counter() - t0:.0f} s")
    print(f"report: {os.path.join(cfg.out, 'report.md')}")
    print(summary_table(rows))
    return 0


def cmd_report(args) -> int:
    from .report import write_report
    from .results import read_table

    path = os.path.join(args.dir, "results.csv")
    if not os.path.isfile(path):
        raise ConfigError(f"no results.csv in {args.dir}")
    read_table(path)  # a damaged table: one line, before the plots start
    print(f"report: {write_report(args.dir)}")
    return 0


# ---------------------------------------------------------------------- main


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="wbc", description="Whole-body control: Park & Khatib 2006 and a QP controller.")
    sub = p.add_subparsers(dest="command", required=True)
    sp = sub.add_parser("list", help="list behaviours and controllers, or `wbc list robots`")
    sp.add_argument("what", nargs="?", default=None, help="behaviours, controllers or robots")
    sp.set_defaults(func=cmd_list)
    sp = sub.add_parser("run", help="play a behaviour in MuJoCo")
    sp.add_argument("task", help="behaviour name (see `wbc list`) or path to a behaviour file")
    sp.add_argument("--controller", default="analytic")
    sp.add_argument("--robot", default=None, help="example-robot-data name (`wbc list robots`) or a URDF path")
    sp.add_argument("--srdf", default=None, metavar="FILE", help="an SRDF for a URDF path")
    sp.add_argument("--profile", default=None, metavar="FILE",
                    help="a TOML profile file (fields not given are derived), or 'derived'")
    sp.add_argument("--duration", type=_positive_float("--duration"), default=None, help="[s]")
    sp.add_argument("--push", type=_push_arg, default=None, metavar="PUSH",
                    help="push size: newtons (150) or body weights (0.3bw); default the behaviour's")
    sp.add_argument("--mu", type=_positive_float("--mu"), default=0.7, help="ground friction")
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    sp.add_argument("--viewer", action="store_true", help="MuJoCo's passive viewer (needs a display)")
    sp.add_argument("--video", default=None, metavar="FILE",
                    help="render offscreen to FILE.gif or FILE.mp4 (MUJOCO_GL=egl by default)")
    sp.set_defaults(func=cmd_run)
    add_bench_parsers(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    from . import set_thread_limits
    from .bench import SweepInterrupted

    parser = build_parser()
    args = parser.parse_args(argv)
    set_thread_limits()
    try:
        return args.func(args)
    except SweepInterrupted as exc:
        print(f"wbc: {exc}", file=sys.stderr)
        return 128 + exc.signum
    except WbcError as exc:
        print(f"wbc: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("\nwbc: interrupted", file=sys.stderr)
        return 128 + signal.SIGINT
    except BrokenPipeError:  # `wbc list | head`: the reader left; stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
