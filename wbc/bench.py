"""The benchmark harness: every controller on every behaviour, robot, condition and seed.

``wbc bench`` runs the matrix controller × behaviour × robot × condition × seed, one
MuJoCo run per cell, and writes into ``--out``:

- ``results.csv``: a flat table, one row per run, appended as runs finish. It is
  resumable: a cell whose row exists is skipped unless ``--rerun``. A run that raises,
  crashes its worker or exceeds its time budget is a row with its ``failure``.
- ``traces/``: a small ``.npz`` per run (CoM, contact wrenches, step times) for the plots.
- ``report.md`` and ``plots/*.png``, rebuilt from the table by ``wbc report DIR``.

Runs go to local worker processes (``--workers``) or to a Dask cluster
(``--scheduler tcp://…``), both through the ``concurrent.futures`` executor interface.
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
from collections.abc import Iterable
from concurrent.futures import FIRST_COMPLETED, Executor, ProcessPoolExecutor, wait
from dataclasses import dataclass, field

import numpy as np

from .errors import ConfigError, UnknownNameError

# ---------------------------------------------------------------------- conditions


@dataclass(frozen=True)
class Condition:
    """A named set of run conditions (keyword arguments of :class:`wbc.runner.RunConfig`)."""

    name: str
    params: tuple[tuple[str, float], ...] = ()

    @property
    def kwargs(self) -> dict:
        return dict(self.params)


def parse_condition(text: str) -> Condition:
    """``nominal``, ``mu=0.3``, ``push=150``, ``mass=+10%``, ``vnoise=0.05``, ``latency=1``."""
    if text == "nominal":
        return Condition("nominal")
    key, sep, val = text.partition("=")
    keys = {"mu": "mu", "push": "push", "mass": "mass_scale", "vnoise": "velocity_noise", "latency": "latency_steps"}
    if not sep or key not in keys:
        raise ConfigError(f"unknown condition {text!r}; valid forms: nominal, " + ", ".join(f"{k}=VALUE" for k in keys))
    try:
        if key == "mass":
            x = 1.0 + float(val.rstrip("%")) / 100.0 if val.endswith("%") else float(val)
        elif key == "latency":
            x = int(val)
        else:
            x = float(val)
    except ValueError:
        raise ConfigError(f"condition {text!r}: {val!r} is not a number") from None
    return Condition(text, ((keys[key], x),))


FRICTIONS = (1.0, 0.5, 0.3)
PUSHES = (0, 50, 100, 150, 200, 300)


def default_conditions(task: str, quick: bool) -> list[Condition]:
    """The conditions of a behaviour in the full matrix, or in ``--quick``."""
    if quick:
        if task == "stand":
            return [parse_condition(f"push={p}") for p in (0, 100, 200, 300)]
        return [Condition("nominal")]
    out = [Condition("nominal")]
    out += [parse_condition(f"mu={m}") for m in FRICTIONS]
    if task == "stand":
        out += [parse_condition(f"push={p}") for p in PUSHES]
    out += [parse_condition("mass=+10%"), parse_condition("mass=-10%"),
            parse_condition("vnoise=0.05"), parse_condition("latency=1")]
    return out


#: behaviour -> {robot: conditions} run by --quick beside the behaviour's default robot
QUICK_ROBOTS = {"stand": {"g1": ("push=0", "push=50")}}
QUICK_TASKS = ("stand", "walk", "one_foot", "jump", "climb_ladder", "wipe_window")


@dataclass(frozen=True)
class Cell:
    task: str
    controller: str
    robot: str
    condition: Condition
    seed: int = 0

    @property
    def key(self) -> tuple[str, str, str, str, str]:
        return (self.task, self.controller, self.robot, self.condition.name, str(self.seed))

    @property
    def slug(self) -> str:
        c = self.condition.name.replace("=", "").replace("%", "pc").replace("+", "p").replace("-", "m")
        return f"{self.task}__{self.controller}__{self.robot}__{c}__s{self.seed}"


# ---------------------------------------------------------------------- one run

COLUMNS = [
    "task", "controller", "robot", "condition", "seed", "success", "fell", "failure", "time_to_fall_s",
    "duration_s", "com_rms_m", "com_max_m", "feet_rms_m", "feet_max_m", "hands_rms_m", "hands_max_m",
    "friction_ratio_max", "cop_margin_min_m", "violation_fraction", "slip_mm_max", "tilt_deg_max",
    "force_rms_error_n", "torque_rms", "saturated_fraction", "dtau_switch_max", "step_us_median", "step_us_p99",
    "controller_failures", "wall_time_s", "extra",
]
KEY_COLUMNS = COLUMNS[:5]


def _row(cell: Cell, summary: dict | None, failure: str | None, wall: float) -> dict:
    row = dict(zip(KEY_COLUMNS, cell.key, strict=True))
    m = dict(summary["metrics"]) if summary else {}
    row["success"] = bool(summary["success"]) if summary else False
    row["fell"] = bool(summary["fell"]) if summary else False
    row["failure"] = (summary["failure"] if summary else failure) or ""
    for key, group in (("feet", "foot_"), ("hands", "hand_")):
        rms = [v for k, v in m.items() if k.startswith(group) and k.endswith("_rms_m") and _finite(v)]
        mx = [v for k, v in m.items() if k.startswith(group) and k.endswith("_max_m") and _finite(v)]
        row[f"{key}_rms_m"] = max(rms) if rms else ""
        row[f"{key}_max_m"] = max(mx) if mx else ""
    row["force_rms_error_n"] = m.get("normal_force_rms_error_n", "")
    for c in COLUMNS[8:-1]:
        if c not in row:
            v = m.get(c, "")
            row[c] = "" if v is None else v
    row["wall_time_s"] = round(wall, 3)
    extra = {k: v for k, v in m.items() if k not in row and _jsonable(v)}
    row["extra"] = json.dumps(extra, sort_keys=True)
    return row


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)


def _jsonable(v) -> bool:
    return v is None or isinstance(v, (bool, int, str)) or (isinstance(v, float) and math.isfinite(v))


def run_cell(cell: Cell, trace_dir: str | None = None, timeout_s: float | None = None,
             duration: float | None = None) -> dict:
    """Run one cell and return its table row. Never raises: a failure is a row."""
    t0 = time.perf_counter()
    try:
        from .runner import RunConfig, run

        cfg = RunConfig(task=cell.task, controller=cell.controller, robot=cell.robot, seed=cell.seed,
                        timeout_s=timeout_s, duration=duration, **cell.condition.kwargs)
        res = run(cfg)
        summary = res.summary()
        if trace_dir:
            save_trace(os.path.join(trace_dir, cell.slug + ".npz"), res.log)
        return _row(cell, summary, None, time.perf_counter() - t0)
    except Exception as exc:  # the sweep goes on: this cell is a failed row
        return _row(cell, None, f"exception: {type(exc).__name__}: {exc}", time.perf_counter() - t0)


def save_trace(path: str, log, every: int = 10) -> None:
    """A down-sampled trace of a run: what the plots need."""
    sl = slice(None, None, every)
    data = {"t": log.t[sl], "com": log.com[sl], "com_ref": log.com_ref[sl], "step_time": log.step_time}
    for key in log.frames:
        if log.planned[key].any():
            data[f"wrench_{key}"] = log.wrench[key][sl]
            data[f"planned_{key}"] = log.planned[key][sl]
            p = log.contact_params.get(key, {})
            data[f"params_{key}"] = np.array([p.get("mu", np.nan), p.get("lx", 0.0), p.get("ly", 0.0)])
    np.savez_compressed(path, **data)


# ---------------------------------------------------------------------- the table


def read_table(path: str) -> list[dict]:
    if not os.path.exists(path):
        return []
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


class Table:
    """The flat, resumable results table: rows appended and flushed as runs finish."""

    def __init__(self, path: str) -> None:
        self.path = path
        self.rows = read_table(path)
        new = not self.rows and not os.path.exists(path)
        self._fh = open(path, "a", newline="")  # noqa: SIM115  (kept open for the sweep)
        self._writer = csv.DictWriter(self._fh, fieldnames=COLUMNS, extrasaction="ignore")
        if new or os.path.getsize(path) == 0:
            self._writer.writeheader()
            self._fh.flush()

    def done(self) -> set[tuple]:
        return {tuple(r[k] for k in KEY_COLUMNS) for r in self.rows}

    def append(self, row: dict) -> None:
        self._writer.writerow(row)
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self.rows.append({k: str(row.get(k, "")) for k in COLUMNS})

    def drop(self, keys: set[tuple]) -> None:
        """Remove rows (for ``--rerun``): rewrite the file without them."""
        self._fh.close()
        self.rows = [r for r in self.rows if tuple(r[k] for k in KEY_COLUMNS) not in keys]
        with open(self.path, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=COLUMNS, extrasaction="ignore")
            w.writeheader()
            w.writerows(self.rows)
        self._fh = open(self.path, "a", newline="")  # noqa: SIM115
        self._writer = csv.DictWriter(self._fh, fieldnames=COLUMNS, extrasaction="ignore")

    def close(self) -> None:
        self._fh.close()


# ---------------------------------------------------------------------- the sweep


@dataclass
class BenchConfig:
    tasks: list[str] | None = None
    controllers: list[str] | None = None
    robots: list[str] | None = None
    conditions: list[str] | None = None
    seeds: list[int] = field(default_factory=lambda: [0])
    quick: bool = False
    out: str = "bench-out"
    workers: int = 1
    scheduler: str | None = None
    rerun: bool = False
    timeout_s: float = 900.0
    duration: float | None = None  # cap every run's simulated time [s] (smoke tests)
    progress: bool = True


def build_matrix(cfg: BenchConfig) -> list[Cell]:
    from .behaviour import discover
    from .controllers import available_controllers
    from .robot import available_robots

    known_tasks = discover()
    tasks = cfg.tasks or [t for t in (QUICK_TASKS if cfg.quick else sorted(known_tasks)) if t in known_tasks]
    for t in tasks:
        if t not in known_tasks:
            raise UnknownNameError("behaviour", t, known_tasks)
    controllers = cfg.controllers or available_controllers()
    for c in controllers:
        if c not in available_controllers():
            raise UnknownNameError("controller", c, available_controllers())
    robots_known = available_robots()
    for r in cfg.robots or []:
        if r not in robots_known:
            raise UnknownNameError("robot", r, robots_known)
    conds_given = [parse_condition(c) for c in cfg.conditions] if cfg.conditions else None
    cells = []
    extra = QUICK_ROBOTS if (cfg.quick and not cfg.robots and not cfg.conditions) else {}
    for task in tasks:
        robots = cfg.robots or [known_tasks[task].default_robot]
        for robot, conds in extra.get(task, {}).items():  # the robot axis of the quick matrix
            for cond in conds:
                for ctrl in controllers:
                    for seed in cfg.seeds:
                        cells.append(Cell(task, ctrl, robot, parse_condition(cond), seed))
        for robot in robots:
            for cond in conds_given or default_conditions(task, cfg.quick):
                for ctrl in controllers:
                    for seed in cfg.seeds:
                        cells.append(Cell(task, ctrl, robot, cond, seed))
    return cells


def _executor(cfg: BenchConfig) -> tuple[Executor, object]:
    if cfg.scheduler:
        try:
            from dask.distributed import Client
        except ImportError as exc:
            raise ConfigError("--scheduler needs dask: pip install 'wbc[dask]'") from exc
        client = Client(cfg.scheduler)
        return client.get_executor(pure=False), client
    import multiprocessing as mp

    return ProcessPoolExecutor(max_workers=max(1, cfg.workers), mp_context=mp.get_context("spawn")), None


class Progress:
    """A one-line progress bar with an ETA, on stderr."""

    def __init__(self, total: int, enabled: bool = True) -> None:
        self.total, self.done, self.t0 = total, 0, time.perf_counter()
        self.enabled = enabled and total > 0

    def update(self, label: str) -> None:
        self.done += 1
        if not self.enabled:
            return
        el = time.perf_counter() - self.t0
        eta = el / self.done * (self.total - self.done)
        n = 30
        fill = int(n * self.done / self.total)
        sys.stderr.write(f"\r[{'#' * fill}{'.' * (n - fill)}] {self.done}/{self.total} "
                         f"elapsed {el:5.0f} s, ETA {eta:5.0f} s  {label[:60]:60s}")
        sys.stderr.flush()
        if self.done == self.total:
            sys.stderr.write("\n")


def run_bench(cfg: BenchConfig, executor: Executor | None = None) -> list[dict]:
    """Run the matrix, append rows to ``<out>/results.csv``, then write the report."""
    os.makedirs(cfg.out, exist_ok=True)
    trace_dir = os.path.join(cfg.out, "traces")
    os.makedirs(trace_dir, exist_ok=True)
    cells = build_matrix(cfg)
    table = Table(os.path.join(cfg.out, "results.csv"))
    if cfg.rerun:
        table.drop({c.key for c in cells})
    done = table.done()
    todo = [c for c in cells if c.key not in done]
    _write_settings(cfg, cells)
    prog = Progress(len(todo), cfg.progress)
    own = executor is None
    client = None
    if todo:
        if own:
            executor, client = _executor(cfg)
        try:
            _sweep(executor, todo, table, trace_dir, cfg, prog)
        finally:
            if own:
                if client is None:
                    executor.shutdown(wait=True, cancel_futures=True)
                else:  # Dask's executor has no cancel_futures
                    executor.shutdown(wait=True)
                if client is not None:
                    client.close()
    table.close()
    from .report import write_report

    write_report(cfg.out)
    return table.rows


def _sweep(executor, todo, table, trace_dir, cfg, prog) -> None:
    from concurrent.futures.process import BrokenProcessPool

    pending = {}
    queue = list(todo)
    limit = max(1, cfg.workers) * 2 if not cfg.scheduler else len(queue)
    while queue or pending:
        while queue and len(pending) < limit:
            cell = queue.pop(0)
            try:
                fut = executor.submit(run_cell, cell, trace_dir, cfg.timeout_s, cfg.duration)
            except BrokenProcessPool:
                table.append(_row(cell, None, "crash: worker pool broken", 0.0))
                prog.update(cell.slug)
                continue
            pending[fut] = (cell, time.perf_counter())
        finished, _ = wait(list(pending), timeout=5.0, return_when=FIRST_COMPLETED)
        for fut in finished:
            cell, t0 = pending.pop(fut)
            try:
                row = fut.result()
            except Exception as exc:  # the worker died (segfault, OOM) or Dask lost it
                row = _row(cell, None, f"crash: {type(exc).__name__}: {exc}", time.perf_counter() - t0)
            table.append(row)
            prog.update(f"{cell.slug}: {'ok' if str(row['success']) == 'True' else row['failure'] or 'failed'}")


def _write_settings(cfg: BenchConfig, cells: Iterable[Cell]) -> None:
    path = os.path.join(cfg.out, "settings.json")
    cells = list(cells)
    info = {
        "quick": cfg.quick, "duration": cfg.duration, "workers": cfg.workers, "scheduler": cfg.scheduler,
        "timeout_s": cfg.timeout_s,
        "tasks": sorted({c.task for c in cells}), "controllers": sorted({c.controller for c in cells}),
        "robots": sorted({c.robot for c in cells}), "conditions": sorted({c.condition.name for c in cells}),
        "seeds": sorted({c.seed for c in cells}), "command": " ".join(["wbc", *sys.argv[1:]]) if sys.argv else "",
    }
    old = {}
    if os.path.exists(path):
        with open(path) as fh:
            old = json.load(fh)
    for k in ("tasks", "controllers", "robots", "conditions", "seeds"):  # resumed sweeps accumulate
        info[k] = sorted(set(info[k]) | set(old.get(k, [])), key=str)
    info["commands"] = [*old.get("commands", []), info["command"]]
    with open(path, "w") as fh:
        json.dump(info, fh, indent=2)


# ---------------------------------------------------------------------- CLI


def add_bench_parsers(sub) -> None:
    p = sub.add_parser("bench", help="run the controller comparison matrix")
    p.add_argument("--quick", action="store_true", help="a subset that runs in a few minutes")
    p.add_argument("--tasks", nargs="+", default=None, metavar="TASK")
    p.add_argument("--controllers", nargs="+", default=None, metavar="NAME")
    p.add_argument("--robots", nargs="+", default=None, metavar="NAME")
    p.add_argument("--conditions", nargs="+", default=None, metavar="COND",
                   help="nominal, mu=0.3, push=150, mass=+10%%, vnoise=0.05, latency=1")
    p.add_argument("--seeds", nargs="+", type=int, default=[0])
    p.add_argument("--out", default="bench-out")
    p.add_argument("--workers", type=int, default=max(1, (os.cpu_count() or 1)))
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="a Dask scheduler, tcp://host:port")
    p.add_argument("--rerun", action="store_true", help="redo cells already in the table")
    p.add_argument("--timeout", type=float, default=900.0, help="wall-clock budget per run [s]")
    p.add_argument("--duration", type=float, default=None, help="cap each run's simulated time [s]")
    p.set_defaults(func=cmd_bench)
    p = sub.add_parser("report", help="rebuild report.md and the plots from a results table")
    p.add_argument("dir")
    p.set_defaults(func=cmd_report)


def cmd_bench(args) -> int:
    if args.workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {args.workers}")
    cfg = BenchConfig(tasks=args.tasks, controllers=args.controllers, robots=args.robots,
                      conditions=args.conditions, seeds=args.seeds, quick=args.quick, out=args.out,
                      workers=args.workers, scheduler=args.scheduler, rerun=args.rerun, timeout_s=args.timeout,
                      duration=args.duration)
    t0 = time.perf_counter()
    rows = run_bench(cfg)
    n_ok = sum(1 for r in rows if r["success"] == "True")
    print(f"{len(rows)} runs in the table ({n_ok} succeeded); this sweep took {time.perf_counter() - t0:.0f} s")
    print(f"report: {os.path.join(cfg.out, 'report.md')}")
    from .report import summary_table

    print(summary_table(rows))
    return 0


def cmd_report(args) -> int:
    from .report import write_report

    if not os.path.exists(os.path.join(args.dir, "results.csv")):
        raise ConfigError(f"no results.csv in {args.dir}")
    path = write_report(args.dir)
    print(f"report: {path}")
    return 0
