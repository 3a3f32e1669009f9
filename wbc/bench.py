"""The benchmark harness: every controller on every behaviour, robot, condition and seed.

``wbc bench`` runs the matrix controller × behaviour × robot × condition × seed, one
MuJoCo run per cell, and writes into ``--out``:

- ``results.csv`` (:mod:`wbc.results`): a flat table, one row per run, appended as runs
  finish, each row carrying the settings that made it. A resume reuses a row only if its
  settings match today's; rows made under other settings make the sweep refuse with a
  one-line message (``--rerun`` runs them again). A run that raises or crashes its worker
  is a failed row; a run past its wall-clock budget is a ``timeout`` row, retried on resume.
- ``traces/``: a small ``.npz`` per run (CoM, contact wrenches, step times) for the plots.
- ``frames/``: the key frames of the runs a filmstrip can show (:func:`filmed_cells`;
  :class:`~wbc.sim.filmstrip.RunFrames`, six 320 × 240 renders each), which the report
  composes into one filmstrip per behaviour; off with ``--no-filmstrips``. A by-product:
  not among a row's settings, never a failed row.
- ``settings.json``, ``report.md`` and ``plots/*.png``, rebuilt from the table by ``wbc report DIR``.

The whole matrix is validated before anything is written (names, conditions, durations,
budgets): a bad value is a :class:`~wbc.errors.ConfigError`. The default wall-clock budget
of a run scales with its simulated time and with the machine's speed measured at the
start of the sweep (:func:`machine_slowness`), so a slow machine does not turn slowness
into failures.

Runs go to local worker processes (``--workers``) or to a Dask cluster
(``--scheduler tcp://…``), both through the ``concurrent.futures`` executor interface.
SIGINT and SIGTERM stop a sweep: the local workers are terminated, the runs in flight
are discarded, finished rows stay, and :class:`SweepInterrupted` says how to resume.
"""

from __future__ import annotations

import inspect
import json
import os
import signal
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from dataclasses import asdict
from typing import Any

import numpy as np

from .errors import BehaviourRefused, ConfigError, WbcError
from .matrix import (
    CONDITION_KEYS,
    QUICK_TASKS,
    BenchConfig,
    Cell,
    Condition,
    behaviour_load_error,
    build_matrix,
    default_conditions,
    discover_behaviours,
    parse_condition,
    select_tasks,
)
from .results import (
    COLUMNS,
    KEY_COLUMNS,
    Table,
    is_timeout,
    make_row,
    read_table,
    row_key,
    row_settings,
    settings_difference,
    settings_id,
)

__all__ = [
    "COLUMNS", "CONDITION_KEYS", "KEY_COLUMNS", "QUICK_TASKS", "BenchConfig", "Cell", "Condition", "SweepInterrupted",
    "behaviour_load_error", "build_matrix", "default_budget", "default_conditions", "machine_slowness",
    "parse_condition", "plan", "read_table", "run_bench", "run_cell", "select_tasks",
]

# ---------------------------------------------------------------------- settings and budgets

#: RunConfig fields that name the cell or are recorded apart, not among its run settings
_CELL_FIELDS = ("task", "controller", "robot", "seed", "duration", "timeout_s")


def cell_settings(cell: Cell, cfg: BenchConfig, bcls) -> dict:
    """What shapes the row of ``cell`` (see :mod:`wbc.results`); ``timeout_s`` is added when it runs."""
    import pinocchio as pin

    from . import __version__
    from .controllers.peers import peer_version
    from .runner import RunConfig

    run = {k: v for k, v in asdict(RunConfig(**cell.condition.kwargs)).items() if k not in _CELL_FIELDS}
    # duration_s: the cap, or the behaviour's nominal duration (its default robot's); an uncapped run
    # plays the behaviour's own, scaled to the robot, so a cap or another robot is part of the key
    out = {
        "wbc": __version__,
        "behaviour_sha": _file_sha(inspect.getfile(bcls)),
        "duration_s": float(cfg.duration if cfg.duration is not None else bcls.duration),
        "run": json.loads(json.dumps(run, default=str)),
        "pinocchio": pin.__version__,  # recorded, not keyed (wbc.results.UNKEYED_SETTINGS)
    }
    if cfg.duration is not None:
        out["duration_capped"] = True
    elif cell.robot != bcls.default_robot:  # a robot of another size plays another duration
        out["duration_scaled_to"] = cell.robot
    peer = peer_version(cell.controller)
    if peer is not None:
        out["peer"] = peer
    return out


_SHA: dict[str, str] = {}


def _file_sha(path: str) -> str:
    import hashlib

    if path not in _SHA:
        with open(path, "rb") as fh:
            _SHA[path] = hashlib.sha256(fh.read()).hexdigest()[:12]
    return _SHA[path]


#: machine_slowness's workload takes about this long on one idle core of the reference machine [s]
REFERENCE_S = 0.05


def machine_slowness(reps: int = 3) -> float:
    """How much slower than the reference machine this one runs now (>= 1).

    Times a small control-loop-like workload (40 × 40 solves and Python arithmetic) and
    takes the median of ``reps``; load from other processes counts as slowness.
    """
    rng = np.random.default_rng(0)
    A = rng.standard_normal((40, 40))
    A = A @ A.T + 40.0 * np.eye(40)
    times = []
    for _ in range(reps):
        b, s = np.ones(40), 0.0
        t0 = time.perf_counter()
        for _ in range(500):
            x = np.linalg.solve(A, b)
            b = b + 1e-3 * x
            for j in range(20):
                s += j * 0.5
        times.append(time.perf_counter() - t0)
    return max(1.0, float(np.median(times)) / REFERENCE_S)


def default_budget(sim_s: float, slowness: float, workers: int = 1) -> float:
    """A run's wall-clock budget [s]: 300 s + 30 × simulated seconds × slowness × oversubscription.

    The 300 s cover a first compilation of the QP kernel (numba, cached after) on a slow machine.
    """
    over = max(1.0, workers / (os.cpu_count() or 1))
    return round(300.0 + 30.0 * sim_s * slowness * over)


# ---------------------------------------------------------------------- the plan


def plan(cells: list[Cell], rows: list[dict], settings: dict[Cell, dict], rerun: bool, path: str = "results.csv"):
    """Which cells to run and which rows to drop first: ``(todo, drop_keys)``.

    A cell runs when it has no row, when ``rerun``, or when its row is a timeout made under
    the same settings. A row made under other settings makes the plan refuse.

    Raises:
        ConfigError: some rows were made under other settings; the message names the
            difference and ``--rerun``.
    """
    by_key = {row_key(r): r for r in rows}
    todo, drop = [], set()
    stale: dict[str, list[Cell]] = {}  # settings difference -> the cells made under it
    for c in cells:
        r = by_key.get(c.key)
        if r is None:
            todo.append(c)
        elif rerun or (r["settings_id"] == settings_id(settings[c]) and is_timeout(r)):
            todo.append(c)
            drop.add(c.key)
        elif r["settings_id"] != settings_id(settings[c]):
            stale.setdefault(settings_difference(row_settings(r), settings[c]), []).append(c)
    if stale:
        n = sum(len(v) for v in stale.values())
        diff, cs = next(iter(stale.items()))
        more = f" (and {len(stale) - 1} other difference{'s' * (len(stale) > 2)})" if len(stale) > 1 else ""
        were = "rows were" if n > 1 else "row was"
        raise ConfigError(f"{n} {were} made under other settings in {path}, e.g. "
                          f"{cs[0].task} × {cs[0].controller} × {cs[0].condition.name}: {diff}{more}; "
                          "pass --rerun to run them again under these settings, or choose another --out")
    return todo, drop


# ---------------------------------------------------------------------- one run


def run_cell(cell: Cell, settings: dict, trace_dir: str | None = None, frame_dir: str | None = None) -> dict:
    """Run one cell under ``settings`` (:func:`cell_settings` with ``timeout_s``); return its row.

    With ``frame_dir``, the run's key frames go to ``<frame_dir>/<slug>.npz``, or, when
    they cannot be rendered, the reason to ``<frame_dir>/<slug>.error``; pictures never
    change the row. Never raises: a failure is a row.
    """
    t0 = time.perf_counter()
    try:
        from . import set_thread_limits
        from .behaviour import load_behaviour
        from .runner import RunConfig, run

        set_thread_limits()
        cfg = RunConfig(task=cell.task, controller=cell.controller, robot=cell.robot, seed=cell.seed,
                        timeout_s=settings.get("timeout_s"),
                        duration=settings["duration_s"] if settings.get("duration_capped") else None,
                        **cell.condition.kwargs)
        bcls = load_behaviour(cell.task)
        film = _start_frames(cell, bcls, settings["duration_s"], frame_dir) if frame_dir else None
        res = run(cfg, behaviour_cls=bcls, on_step=film)
        summary = res.summary()
        if trace_dir:
            save_trace(os.path.join(trace_dir, cell.slug + ".npz"), res.log)
        if film is not None and frame_dir:
            _save_frames(film, os.path.join(frame_dir, cell.slug))
        return make_row(cell.key, settings, summary, None, time.perf_counter() - t0)
    except BehaviourRefused as exc:  # the robot cannot do the behaviour: a failed row with the reason
        return make_row(cell.key, settings, None, f"refused: {exc}", time.perf_counter() - t0)
    except Exception as exc:  # the sweep goes on: this cell is a failed row
        return make_row(cell.key, settings, None, f"exception: {type(exc).__name__}: {exc}",
                        time.perf_counter() - t0)


def filmed_cells(cells: list[Cell]) -> set[Cell]:
    """The cells whose key frames a filmstrip can show, the only ones a sweep films.

    Per behaviour: one robot (Talos when it is in the matrix), the lowest seed, and the
    condition a filmstrip shows (:data:`~wbc.sim.filmstrip.SHOWN_CONDITION`, else nominal)
    when it is in the matrix, else every condition (the report picks among them).
    """
    from .sim.filmstrip import SHOWN_CONDITION

    out = set()
    for task in {c.task for c in cells}:
        cs = [c for c in cells if c.task == task]
        robot = min({c.robot for c in cs}, key=lambda r: (r != "talos", r))
        seed = min(c.seed for c in cs)
        cs = [c for c in cs if c.robot == robot and c.seed == seed]
        names = {c.condition.name for c in cs}
        shown = next((n for n in (SHOWN_CONDITION.get(task, "nominal"), "nominal") if n in names), None)
        out |= {c for c in cs if shown is None or c.condition.name == shown}
    return out


def _start_frames(cell: Cell, bcls, duration: float, frame_dir: str):
    """The key-frame hook of a run (:class:`~wbc.sim.filmstrip.RunFrames`), last run's files removed."""
    from .sim.filmstrip import RunFrames

    for ext in (".npz", ".error"):
        path = os.path.join(frame_dir, cell.slug + ext)
        if os.path.exists(path):
            os.remove(path)
    return RunFrames(cell.task, bcls, duration)


def _save_frames(film, stem: str) -> None:
    """``stem.npz`` with the frames of ``film``, or ``stem.error`` with why there are none."""
    from .sim.filmstrip import save_frames

    frames = film.frames()
    try:
        if frames:
            save_frames(stem + ".npz", frames)
            return
    except OSError as exc:
        film.error = f"{type(exc).__name__}: {exc}"
    with open(stem + ".error.tmp", "w") as fh:
        fh.write((film.error or "no frame was rendered") + "\n")
    os.replace(stem + ".error.tmp", stem + ".error")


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


# ---------------------------------------------------------------------- progress


class Progress:
    """A progress bar with an ETA on stderr, redrawn each second from the start.

    Off a terminal it prints one line per finished run instead of redrawing.
    """

    def __init__(self, total: int, enabled: bool = True, stream=None) -> None:
        self.stream = stream or sys.stderr
        self.total, self.done, self.t0 = total, 0, time.perf_counter()
        self.enabled = enabled and total > 0
        self.tty = self.stream.isatty()
        self.label = "starting the workers"
        self._last = 0.0

    def say(self, text: str) -> None:
        if self.enabled:
            self.stream.write(text + "\n")
            self.stream.flush()

    def update(self, label: str) -> None:
        self.done += 1
        self.label = label
        if self.enabled and not self.tty:
            self.say(f"[{self.done}/{self.total}] {label} ({time.perf_counter() - self.t0:.0f} s)")
        self.draw(force=True)

    def draw(self, force: bool = False) -> None:
        now = time.perf_counter()
        if not (self.enabled and self.tty) or (not force and now - self._last < 1.0):
            return
        self._last = now
        el = now - self.t0
        eta = f"{el / self.done * (self.total - self.done):5.0f} s" if self.done else "    ? s"
        n = 30
        fill = int(n * self.done / self.total)
        self.stream.write(f"\r[{'#' * fill}{'.' * (n - fill)}] {self.done}/{self.total} "
                          f"elapsed {el:5.0f} s, ETA {eta}  {self.label[:60]:60s}")
        if self.done == self.total:
            self.stream.write("\n")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty and self.done < self.total:
            self.stream.write("\n")
            self.stream.flush()


# ---------------------------------------------------------------------- the sweep


class SweepInterrupted(WbcError):
    """A sweep stopped by SIGINT or SIGTERM; finished rows are in the table.

    Attributes:
        signum: the signal.
        kept: rows in the table; new: of them, rows from this sweep; dropped: runs in flight discarded.
    """

    def __init__(self, signum: int, kept: int, new: int, dropped: int, path: str) -> None:
        self.signum, self.kept, self.new, self.dropped = signum, kept, new, dropped
        super().__init__(f"interrupted by {signal.Signals(signum).name}: {kept} rows kept in {path} "
                         f"({new} from this sweep; {dropped} runs in flight discarded); "
                         "run the same command again to resume")


class _Stop:
    """SIGINT/SIGTERM handler of a sweep: records the signal; the sweep loop acts on it."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._old: dict = {}

    def __call__(self, signum, frame) -> None:
        self.signum = signum

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM):
                self._old[s] = signal.signal(s, self)
        return self

    def __exit__(self, *exc) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)


def _init_worker() -> None:
    """Local worker start: Ctrl-C is the parent's to handle (it stops us); one BLAS/OpenMP thread."""
    from . import set_thread_limits

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    set_thread_limits()


def _executor(cfg: BenchConfig) -> tuple[Executor, object]:
    if cfg.scheduler:
        try:
            from dask.distributed import Client
        except ImportError as exc:
            raise ConfigError("--scheduler needs dask: pip install 'wbc[dask]'") from exc
        try:
            client = Client(cfg.scheduler)
        except OSError as exc:
            raise ConfigError(f"cannot reach the Dask scheduler at {cfg.scheduler}: {exc}; start one with "
                              "`dask scheduler` and workers with `dask worker ADDRESS --nthreads 1`") from None
        return client.get_executor(pure=False), client
    import multiprocessing as mp

    return ProcessPoolExecutor(max_workers=max(1, cfg.workers), mp_context=mp.get_context("spawn"),
                               initializer=_init_worker), None


def _stop_executor(executor: Executor, client, interrupted: bool) -> None:
    """Shut the sweep's executor down; when interrupted, terminate the local workers first."""
    if client is not None:  # Dask's executor has no cancel_futures
        executor.shutdown(wait=not interrupted)
        client.close()
        return
    assert isinstance(executor, ProcessPoolExecutor)  # without a client: _executor's local pool
    procs = list((executor._processes or {}).values()) if interrupted else []  # the pool's only handle on them
    for p in procs:
        p.terminate()
    executor.shutdown(wait=not interrupted, cancel_futures=True)
    for p in procs:
        p.join(3.0)
        if p.is_alive():
            p.kill()
            p.join(1.0)


def prepare(cfg: BenchConfig) -> tuple[list[Cell], list[Cell], set, dict]:
    """Validate the sweep and plan it without writing anything: ``(cells, todo, drop, settings)``."""
    cells = build_matrix(cfg)
    if os.path.exists(cfg.out) and not os.path.isdir(cfg.out):
        raise ConfigError(f"--out {cfg.out} is a file; --out names a folder for results.csv, traces and the report")
    known = discover_behaviours()
    settings = {c: cell_settings(c, cfg, known[c.task]) for c in cells}
    path = os.path.join(cfg.out, "results.csv")
    rows = read_table(path)
    todo, drop = plan(cells, rows, settings, cfg.rerun, path)
    return cells, todo, drop, settings


def run_bench(cfg: BenchConfig, executor: Executor | None = None) -> list[dict]:
    """Run the matrix, append rows to ``<out>/results.csv``, then write the report.

    Raises:
        ConfigError: a bad value anywhere in the matrix, or rows of the table made under
            other settings (nothing is written then).
        SweepInterrupted: SIGINT or SIGTERM arrived; finished rows are kept.
    """
    cells, todo, drop, settings = prepare(cfg)
    try:
        os.makedirs(cfg.out, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out {cfg.out}: cannot create the folder: {exc.strerror}") from None
    trace_dir = os.path.join(cfg.out, "traces")
    os.makedirs(trace_dir, exist_ok=True)
    frame_dir = os.path.join(cfg.out, "frames") if cfg.filmstrips else None
    if frame_dir:
        os.makedirs(frame_dir, exist_ok=True)
    filmed = filmed_cells(cells) if frame_dir else set()
    table = Table(os.path.join(cfg.out, "results.csv"))
    table.drop(drop)
    slowness = machine_slowness() if (todo and cfg.timeout_s is None) else 1.0
    for c in todo:
        budget = cfg.timeout_s or default_budget(settings[c]["duration_s"], slowness, cfg.workers)
        settings[c] = {**settings[c], "timeout_s": float(budget)}
    _write_settings(cfg, cells, slowness)
    prog = Progress(len(todo), cfg.progress)
    where = f"a Dask cluster at {cfg.scheduler}" if cfg.scheduler else f"{cfg.workers} worker{'s' * (cfg.workers > 1)}"
    budget_text = (f"{cfg.timeout_s:g} s" if cfg.timeout_s else
                   f"300 s + 30 × simulated s × {slowness:.1f} (this machine's measured slowness)")
    prog.say(f"wbc bench: {len(todo)} runs to do ({len(cells) - len(todo)} of {len(cells)} already in the table) "
             f"on {where}; results in {table.path}, per-run budget {budget_text}")
    n_before = len(table.rows)
    own = executor is None
    client = None
    with _Stop() as stop:
        if todo and not stop.signum:
            if own:
                executor, client = _executor(cfg)
            assert executor is not None  # given, or made just above
            try:
                dropped = _sweep(executor, todo, table, (trace_dir, frame_dir, filmed), cfg, prog, settings, stop)
            finally:
                if own:
                    _stop_executor(executor, client, interrupted=stop.signum is not None)
                table.close()
                prog.close()
            if stop.signum:
                raise SweepInterrupted(stop.signum, len(table.rows), len(table.rows) - n_before, dropped, table.path)
        table.close()
    from .report import write_report

    write_report(cfg.out)
    return table.rows


def _sweep(executor, todo, table, dirs, cfg, prog, settings, stop) -> int:
    """Submit ``todo`` and append rows as they come; return how many runs were in flight at a stop.

    ``dirs``: the folders of the traces and of the key frames (None: no frames), and the cells filmed."""
    trace_dir, frame_dir, filmed = dirs
    from concurrent.futures.process import BrokenProcessPool

    pending: dict[Future, tuple[Cell, float]] = {}  # future -> (its cell, submit time [s])
    queue = list(todo)
    limit = max(1, cfg.workers) * 2 if not cfg.scheduler else len(queue)
    prog.draw(force=True)
    while (queue or pending) and stop.signum is None:
        while queue and len(pending) < limit:
            cell = queue.pop(0)
            try:
                fut = executor.submit(run_cell, cell, settings[cell], trace_dir,
                                      frame_dir if cell in filmed else None)
            except BrokenProcessPool:
                table.append(make_row(cell.key, settings[cell], None, "crash: worker pool broken", 0.0))
                prog.update(cell.slug)
                continue
            pending[fut] = (cell, time.perf_counter())
        finished, _ = wait(list(pending), timeout=0.5, return_when=FIRST_COMPLETED)
        if stop.signum is not None:
            break
        for fut in finished:
            cell, t0 = pending.pop(fut)
            try:
                row = fut.result()
            except Exception as exc:  # the worker died (segfault, OOM) or Dask lost it
                row = make_row(cell.key, settings[cell], None, f"crash: {type(exc).__name__}: {exc}",
                               time.perf_counter() - t0)
            table.append(row)
            verdict = "ok" if str(row["success"]) == "True" else row["failure"] or "failed"
            prog.update(f"{cell.slug}: {verdict}")
        prog.draw()
    for fut in pending:
        fut.cancel()
    return len(pending)


def _write_settings(cfg: BenchConfig, cells: list[Cell], slowness: float) -> None:
    path = os.path.join(cfg.out, "settings.json")
    info: dict[str, Any] = {
        "quick": cfg.quick, "duration": cfg.duration, "workers": cfg.workers, "scheduler": cfg.scheduler,
        "timeout_s": cfg.timeout_s, "machine_slowness": round(slowness, 2),
        "tasks": sorted({c.task for c in cells}), "controllers": sorted({c.controller for c in cells}),
        "robots": sorted({c.robot for c in cells}), "conditions": sorted({c.condition.name for c in cells}),
        "seeds": sorted({c.seed for c in cells}), "command": " ".join(["wbc", *sys.argv[1:]]) if sys.argv else "",
    }
    old: dict[str, Any] = {}
    if os.path.exists(path):
        try:
            with open(path) as fh:
                old = json.load(fh)
        except (OSError, json.JSONDecodeError):
            old = {}
    for k in ("tasks", "controllers", "robots", "conditions", "seeds"):  # resumed sweeps accumulate
        info[k] = sorted(set(info[k]) | set(old.get(k, [])), key=str)
    info["commands"] = [*old.get("commands", []), info["command"]]
    with open(path, "w") as fh:
        json.dump(info, fh, indent=2)
