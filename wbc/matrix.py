"""The benchmark matrix: behaviour × controller × robot × condition × seed, validated up front.

A sweep is described by a :class:`BenchConfig`; :func:`build_matrix` turns it into
:class:`Cell` s and refuses, with a :class:`~wbc.errors.ConfigError` naming the valid
choices, any unknown name (behaviour, tag, controller, robot, condition form) or any
value a run would refuse (a condition's value, the duration, the budget). Behaviours are
chosen by name, by tag (``--tags``), or by the ``"quick"`` tag for ``--quick``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

from .errors import ConfigError, UnknownNameError, WbcError
from .runner.config import parse_push

# ---------------------------------------------------------------------- conditions

CONDITION_KEYS = {"mu": "mu", "push": "push", "mass": "mass_scale", "vnoise": "velocity_noise",
                  "latency": "latency_steps"}


@dataclass(frozen=True)
class Condition:
    """A named set of run conditions (keyword arguments of :class:`wbc.runner.RunConfig`)."""

    name: str
    params: tuple[tuple[str, float], ...] = ()

    @property
    def kwargs(self) -> dict:
        return dict(self.params)


def parse_condition(text: str) -> Condition:
    """``nominal``, ``mu=0.3``, ``push=150``, ``push=0.3bw`` (body weights), ``mass=+10%``,
    ``vnoise=0.05``, ``latency=1``.

    Only the form is checked here; the value's range is checked by :func:`build_matrix`
    (through :meth:`wbc.runner.RunConfig.validate`).
    """
    if text == "nominal":
        return Condition("nominal")
    key, sep, val = text.partition("=")
    if not sep or key not in CONDITION_KEYS:
        raise ConfigError(f"unknown condition {text!r}; valid forms: nominal, "
                          + ", ".join(f"{k}=VALUE" for k in CONDITION_KEYS))
    if key == "push" and val.strip().lower().endswith("bw"):
        try:
            _, bw = parse_push(val)
        except ConfigError as exc:
            raise ConfigError(f"condition {text!r}: {exc}") from None
        assert bw is not None  # a value ending in 'bw'
        return Condition(text, (("push_bw", bw),))
    try:
        if key == "mass":
            x = 1.0 + float(val.rstrip("%")) / 100.0 if val.endswith("%") else float(val)
        elif key == "latency":
            x = int(val)
        else:
            x = float(val)
    except ValueError:
        kind = "an integer number of steps" if key == "latency" else "a number"
        raise ConfigError(f"condition {text!r}: {val!r} is not {kind}") from None
    if not math.isfinite(x):
        raise ConfigError(f"condition {text!r}: the value must be finite")
    return Condition(text, ((CONDITION_KEYS[key], x),))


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
#: the quick set while no behaviour carries the ``"quick"`` tag
QUICK_TASKS = ("stand", "walk", "one_foot", "jump", "climb_ladder", "wipe_window")
QUICK_TAG = "quick"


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
        robot = os.path.splitext(os.path.basename(self.robot))[0]  # a URDF path: its file's name
        return f"{self.task}__{self.controller}__{robot}__{c}__s{self.seed}"


# ---------------------------------------------------------------------- the sweep's matrix


@dataclass
class BenchConfig:
    """A sweep: the matrix (None: every known name, or the quick set) and how to run it.

    ``timeout_s`` is each run's wall-clock budget [s]; None scales it with the run's
    simulated time and the machine's speed (:func:`default_budget`). ``duration`` caps
    every run's simulated time [s] (None: each behaviour's own).
    """

    tasks: list[str] | None = None
    controllers: list[str] | None = None
    robots: list[str] | None = None
    conditions: list[str] | None = None
    seeds: list[int] = field(default_factory=lambda: [0])
    quick: bool = False
    tags: list[str] | None = None
    out: str = "bench-out"
    workers: int = 1
    scheduler: str | None = None
    rerun: bool = False
    timeout_s: float | None = None
    duration: float | None = None
    progress: bool = True
    filmstrips: bool = True  # record each run's key frames; the report composes them (wbc.sim.filmstrip)

    def validate(self) -> None:
        for name, x in (("duration", self.duration), ("timeout", self.timeout_s)):
            if x is not None and not (isinstance(x, (int, float)) and x > 0 and math.isfinite(x)):
                raise ConfigError(f"--{name} must be a positive number of seconds, got {x}")
        if int(self.workers) != self.workers or self.workers < 1:
            raise ConfigError(f"--workers must be an integer >= 1, got {self.workers}")
        if not self.seeds:
            raise ConfigError("--seeds needs at least one seed")


def behaviour_load_error(exc: Exception, what: str = "a behaviour file") -> ConfigError:
    """A one-line error for a behaviour file that raised while loading (syntax, import, any error)."""
    import traceback

    if isinstance(exc, SyntaxError):
        where = f"{exc.filename}, line {exc.lineno}"
    else:
        frames = [f for f in traceback.extract_tb(exc.__traceback__) if not f.filename.startswith("<")]
        where = f"{frames[-1].filename}, line {frames[-1].lineno}" if frames else ""
    text = exc.msg if isinstance(exc, SyntaxError) else str(exc)
    return ConfigError(f"{what} does not load: {type(exc).__name__}: {text}" + (f" ({where})" if where else ""))


def discover_behaviours() -> dict:
    """:func:`wbc.behaviour.discover`, with a broken behaviour file as a one-line ConfigError."""
    from .behaviour import discover

    try:
        return discover()
    except WbcError:
        raise
    except Exception as exc:  # a broken behaviour file (syntax, import, ...): name it, no traceback
        raise behaviour_load_error(exc) from None


def select_tasks(cfg: BenchConfig, known: dict) -> list[str]:
    """The behaviours of a sweep: named ones, those with one of ``cfg.tags``, the quick set, or all."""
    if cfg.tasks:
        for t in cfg.tasks:
            if t not in known:
                raise UnknownNameError("behaviour", t, known)
        return list(cfg.tasks)
    if cfg.tags:
        tags = set(cfg.tags)
        out = [n for n, c in sorted(known.items()) if tags & set(c.tags)]
        if not out:
            raise UnknownNameError("behaviour tag", " ".join(cfg.tags), {t for c in known.values() for t in c.tags})
        return out
    if cfg.quick:
        tagged = [n for n, c in sorted(known.items()) if QUICK_TAG in c.tags]
        return tagged or [t for t in QUICK_TASKS if t in known]
    return sorted(known)


def build_matrix(cfg: BenchConfig) -> list[Cell]:
    """Every cell of the sweep, each validated (names and the run's values) before anything runs."""
    from .controllers.base import OWN, check_controller
    from .robots.loading import check_robot
    from .runner import RunConfig

    cfg.validate()
    known_tasks = discover_behaviours()
    tasks = select_tasks(cfg, known_tasks)
    controllers = cfg.controllers or list(OWN)  # the peers are asked by name (--controllers tsid)
    for c in controllers:
        check_controller(c)  # a peer not installed here: how to install it
    for r in cfg.robots or []:
        check_robot(r)
    conds_given = [parse_condition(c) for c in cfg.conditions] if cfg.conditions else None
    cells = []
    extra = QUICK_ROBOTS if (cfg.quick and not cfg.robots and not cfg.conditions) else {}
    for task in tasks:
        robots = cfg.robots or [known_tasks[task].default_robot]
        for robot, conds in extra.get(task, {}).items():  # the robot axis of the quick matrix
            for spec in conds:
                for ctrl in controllers:
                    for seed in cfg.seeds:
                        cells.append(Cell(task, ctrl, robot, parse_condition(spec), seed))
        for robot in robots:
            for cond in conds_given or default_conditions(task, cfg.quick):
                for ctrl in controllers:
                    for seed in cfg.seeds:
                        cells.append(Cell(task, ctrl, robot, cond, seed))
    for cond in {c.condition for c in cells}:
        try:
            RunConfig(duration=cfg.duration, timeout_s=cfg.timeout_s, **cond.kwargs).validate()
        except ConfigError as exc:
            raise ConfigError(f"condition {cond.name!r}: {exc}") from None
    return cells
