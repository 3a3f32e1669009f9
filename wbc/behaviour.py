"""The behaviour API: a benchmark task (a whole behaviour) that any controller plays.

A behaviour declares its robot, scene props, initial state, a timeline of phases
(which contacts are active, with make/break ramps, and the task references and gains
over time), its disturbances and its success criteria. The runner
(:func:`wbc.runner.run`) plays it identically for every controller and world: each step it calls
:meth:`Behaviour.update` with the time and the controller's robot model, and hands the
returned contacts and tasks to the controller.

Built-in behaviours live in the top-level ``tasks/`` folder of a checkout (installed
under ``<prefix>/share/wbc/tasks`` by a wheel); a user's own file runs by path. A file
defines one or more :class:`Behaviour` subclasses with a ``name``.
"""

from __future__ import annotations

import importlib.util
import math
import os
import sys
import sysconfig
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .contacts import Contact
from .errors import ConfigError, UnknownNameError

if TYPE_CHECKING:
    from .tasks import ComTask


@dataclass
class Push:
    """An external force on a body: ``force`` (3,) [N] in the world, from ``t`` for ``duration`` [s]."""

    t: float
    body: str
    force: tuple[float, float, float]
    duration: float


@dataclass
class Outcome:
    """A behaviour's verdict on a run, from the simulator's measurements."""

    success: bool
    failure: str | None = None
    metrics: dict = field(default_factory=dict)


class ContactSchedule:
    """When each contact is active, with the section IV transition ramps.

    A contact made at ``t_make`` ramps its normal-force upper bound from 0 to full over
    ``transition``; a contact broken at ``t_break`` ramps it down to 0 over the
    ``transition`` before ``t_break`` and is dropped at ``t_break``. A contact is anchored
    (its placement recorded for drift stabilisation) when it becomes active.
    """

    def __init__(self, transition: float = 0.1) -> None:
        if not transition >= 0:
            raise ConfigError(f"transition must be >= 0 [s], got {transition}")
        self.transition = float(transition)
        self._windows: list[tuple[Contact, float, float, bool]] = []  # (contact, make, break, ramp_in)
        self._active: set[int] = set()
        # the windows active over [t_lo, t_hi), where no window opens or closes (:meth:`_span`)
        self._span_lo, self._span_hi = math.inf, -math.inf
        self._span_on: list[tuple[Contact, float, float, bool]] = []

    def add(self, contact: Contact, make: float = 0.0, brk: float = math.inf, *, ramp_in: bool = True) -> None:
        """Activate ``contact`` on [make, brk). ``ramp_in=False``: fully loaded at once (initial contacts)."""
        if brk <= make:
            raise ConfigError(f"contact {contact.name!r}: break time {brk} must follow make time {make}")
        self._windows.append((contact, float(make), float(brk), bool(ramp_in)))
        self._span_lo, self._span_hi = math.inf, -math.inf  # the active set is found again

    def _span(self, t: float, robot) -> None:
        """The windows active at t (in the order they were added) and the span [t_lo, t_hi) of
        times around t where no window opens or closes, so where that set holds; newly active
        windows' contacts anchored."""
        lo, hi = -math.inf, math.inf
        on, now = [], set()
        for i, w in enumerate(self._windows):
            t0, t1 = w[1], w[2]
            for b in (t0, t1):
                if b <= t:
                    lo = max(lo, b)
                else:
                    hi = min(hi, b)
            if t0 <= t < t1:
                on.append(w)
                now.add(i)
                if i not in self._active:
                    w[0].anchor(robot)
        self._active = now
        self._span_lo, self._span_hi, self._span_on = lo, hi, on

    def active(self, t: float, robot) -> list[Contact]:
        """The contacts active at t, each with its ramp (section IV) set for t; a contact is
        anchored at ``robot``'s current state when its window opens. The active set is looked
        up again only when t leaves the span where it holds."""
        if not (self._span_lo <= t < self._span_hi):
            self._span(t, robot)
        out: list[Contact] = []
        T = self.transition
        for c, t0, t1, ramp_in in self._span_on:
            # max(0, min(up, down)) of up = min(1, (t - t0) / T) (ramped in) and down = min(1, (t1 - t) / T)
            # (a break ahead), by comparisons (what min and max return, without their calls)
            ramp = 1.0
            if T != 0:
                if ramp_in:
                    up = (t - t0) / T
                    if up < 1.0:
                        ramp = up
                if t1 != math.inf:
                    down = (t1 - t) / T
                    if down < ramp:
                        ramp = down
                if not ramp > 0.0:
                    ramp = 0.0
            if c.ramp != ramp:  # (mostly 1.0 step after step: the test costs less than the assignment)
                c.ramp = ramp
            out.append(c)
        return out

    def is_active(self, contact: Contact, t: float) -> bool:
        return any(c is contact and t0 <= t < t1 for c, t0, t1, _ in self._windows)


def set_active(task, on: bool) -> None:
    """``task.active = on``, assigned only where it changes: a behaviour that switches its tasks at
    every step pays for a change only (the test costs less than the assignment)."""
    if task.active is not on:
        task.active = on


class Behaviour:
    """Base class of benchmark behaviours. Subclasses set ``name`` and override the hooks.

    Constructor arguments are the run's conditions; a behaviour reads what it needs. Every hook
    the runner calls is declared here with its default, so a behaviour overrides only what it
    changes: the scene (:meth:`props`, :meth:`initial_state`), the timeline (:meth:`setup`,
    :meth:`references`, :meth:`update`), the disturbances (:meth:`disturbances`, and
    :attr:`default_push` for the CLI), the scene actions (:meth:`on_step`), what is logged
    (:meth:`logged_frames`, :meth:`com_reference`, :meth:`frame_references`), which bodies may
    touch the environment (:meth:`contact_frames`, :meth:`allowed_contact_bodies`) and the
    verdict (:meth:`evaluate`).

    A behaviour that the robot cannot do raises :class:`~wbc.errors.BehaviourRefused` with a
    one-line reason from its construction (:meth:`fit_to_robot` or :meth:`setup`), before any
    simulation. ``duration`` is the class's default run length [s]; an instance may set its
    own (a timeline scaled to its robot), which the runner plays.

    Args:
        robot: the controller's RobotModel.
        push: push size [N] for behaviours that take one.
        mu: ground friction, also given to the contacts.
        seed: seed of any randomness in the behaviour.
        size_of: the robot model whose size (:func:`wbc.body_size.body_size`) the constants scale
            to (None: ``robot``). The runner gives the world's robot, so that a model mismatch in
            the controller's model does not rescale the behaviour.
    """

    name = ""
    description = ""
    default_robot = "talos"
    duration = 10.0
    tags: tuple[str, ...] = ()
    #: push size [N] the CLI uses when none is given
    default_push: float = 0.0

    def __init__(self, robot, *, push: float = 0.0, mu: float = 0.7, seed: int = 0, size_of=None) -> None:
        self.robot = robot
        self.size_of = robot if size_of is None else size_of
        self.push = float(push)
        self.mu = float(mu)
        self.seed = int(seed)
        self.rng = np.random.default_rng(seed)
        self._task_gains: dict[object, float | tuple[float, ...]] = {}  # task -> kp (set_task_gains)
        self.schedule = ContactSchedule()
        self.tasks: list = []
        #: the centre-of-mass task whose reference is logged (None: no CoM reference)
        self.com_task: ComTask | None = None
        #: log key (e.g. ``"foot_left"``) -> frame task whose reference position is logged
        self.frame_refs: dict = {}
        self.fit_to_robot()
        self.setup()

    # ---- hooks
    def fit_to_robot(self) -> None:
        """Adapt the behaviour's constants to ``self.robot`` before :meth:`setup` (default: none);
        raise :class:`~wbc.errors.BehaviourRefused` for a robot that cannot do it."""

    def setup(self) -> None:
        """Create contacts (add them to ``self.schedule``) and tasks (``self.tasks``)."""

    def props(self) -> list:
        """Scene props (``wbc.sim`` props)."""
        return []

    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        r = self.robot
        return r.q_nominal.copy(), np.zeros(r.nv)

    def references(self, t: float) -> None:
        """Set the tasks' references and gains for time t."""

    def update(self, t: float) -> tuple[list[Contact], list]:
        """Active contacts and tasks at time t (the robot model is updated at the current state)."""
        self.references(t)
        return self.schedule.active(t, self.robot), [tk for tk in self.tasks if tk.active]

    def set_task_gains(self, task, kp: float | tuple[float, ...]) -> None:
        """``task.set_gains(kp)`` (kd = 2√kp) unless ``kp`` (a number, or a tuple of one per
        coordinate [1/s²]) is what this method last gave that task: a behaviour that sets a
        task's gains at every step pays for a change only. Gains given to the task by other
        means in between are not seen: a task's gains go through one of the two."""
        if self._task_gains.get(task) != kp:
            task.set_gains(np.array(kp) if isinstance(kp, tuple) else kp)
            self._task_gains[task] = kp

    def disturbances(self) -> list[Push]:
        return []

    def on_step(self, t: float, world) -> None:
        """Act on the world (a :class:`wbc.sim.World`) at time t: grasp equality constraints
        and the like (MuJoCo's :class:`wbc.sim.Simulator` only)."""

    def evaluate(self, log) -> Outcome:
        """Success criteria, from the simulator's measurements in ``log``."""
        return Outcome(success=not log.fell, failure="fell" if log.fell else None)

    def contact_frames(self) -> list[str]:
        """Frames whose bodies may touch the environment without it counting as a fall."""
        prof = self.robot.profile
        return list(prof.feet.values()) if prof else []

    def allowed_contact_bodies(self) -> tuple[str, ...]:
        """Further world bodies (as :meth:`wbc.sim.World.body_of` names them) that may touch."""
        return ()

    def logged_frames(self) -> dict[str, str]:
        """Log key -> frame: the frames whose placement, true wrench and planned contact the
        runner records. Default: the profile's feet as ``foot_<side>``, then its hands as
        ``hand_<side>``; a behaviour may log a hand at another frame (a fingertip)."""
        prof = self.robot.profile
        out = {f"foot_{k}": f for k, f in (prof.feet.items() if prof else ())}
        out.update({f"hand_{k}": f for k, f in (prof.hands.items() if prof else ())})
        return out

    def com_reference(self) -> np.ndarray | None:
        """(3,) the CoM reference [m] logged beside the true CoM, or None (not logged)."""
        return None if self.com_task is None else self.com_task.ref_pos

    def frame_references(self) -> dict[str, np.ndarray]:
        """Log key -> (3,) reference position [m] of the frame tasks in :attr:`frame_refs`: views
        of the tasks' own reference placements (``task.ref.translation``, which pinocchio makes
        afresh at each read), kept while :attr:`frame_refs` holds the same tasks and each task the
        same placement object; the caller only reads them."""
        kept = self.__dict__.get("_ref_views")
        refs = self.frame_refs
        if kept is not None and len(kept[0]) == len(refs):
            for key, task, held in kept[0]:
                if task.ref is not held or refs.get(key) is not task:
                    break
            else:
                return kept[1]
        tasks = [(key, task, task.ref) for key, task in refs.items()]
        views = {key: task.ref.translation for key, task in refs.items()}
        self._ref_views = (tasks, views)
        return views


# ---------------------------------------------------------------------- discovery
def builtin_dirs() -> list[str]:
    """Folders searched for built-in behaviours: the checkout's ``tasks/``, then the install's."""
    here = os.path.dirname(os.path.abspath(__file__))
    root = os.path.dirname(here)
    # a checkout: the package sits beside pyproject.toml and tasks/ (in site-packages it does not)
    dirs = [os.path.join(root, "tasks")] if os.path.exists(os.path.join(root, "pyproject.toml")) else []
    dirs.append(os.path.join(sysconfig.get_path("data"), "share", "wbc", "tasks"))
    env = os.environ.get("WBC_TASKS_PATH")
    if env:
        dirs = env.split(os.pathsep) + dirs
    return [d for d in dirs if os.path.isdir(d)]


def _load_file(path: str) -> list[type[Behaviour]]:
    modname = "wbc_behaviour_" + os.path.splitext(os.path.basename(path))[0]
    spec = importlib.util.spec_from_file_location(modname, path)
    if spec is None or spec.loader is None:
        raise ConfigError(f"cannot load behaviour file {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[modname] = module
    spec.loader.exec_module(module)
    found = [
        obj for obj in vars(module).values()
        if isinstance(obj, type) and issubclass(obj, Behaviour) and obj is not Behaviour and obj.name
        and obj.__module__ == modname
    ]
    return found


def discover() -> dict[str, type[Behaviour]]:
    """Every built-in behaviour by name (first found wins)."""
    out: dict[str, type[Behaviour]] = {}
    for d in builtin_dirs():
        for fn in sorted(os.listdir(d)):
            if fn.endswith(".py") and not fn.startswith("_"):
                for cls in _load_file(os.path.join(d, fn)):
                    out.setdefault(cls.name, cls)
    return out


def behaviours_tagged(tag: str) -> list[str]:
    """Names (sorted) of the built-in behaviours whose ``tags`` hold ``tag`` (e.g. ``"quick"``);
    a tag no behaviour carries raises UnknownNameError listing the tags there are."""
    known = discover()
    names = sorted(n for n, cls in known.items() if tag in cls.tags)
    if not names:
        raise UnknownNameError("behaviour tag", tag, {t for cls in known.values() for t in cls.tags})
    return names


def load_behaviour(name_or_path: str) -> type[Behaviour]:
    """A behaviour class by built-in name, or from a file path (``path.py`` or ``path.py:Name``)."""
    target, _, cls_name = name_or_path.partition(":")
    if target.endswith(".py") or os.sep in target:
        if not os.path.isfile(target):
            raise ConfigError(f"behaviour file not found: {target}")
        classes = _load_file(target)
        if cls_name:
            classes = [c for c in classes if c.name == cls_name or c.__name__ == cls_name]
        if not classes:
            raise ConfigError(f"{name_or_path}: no Behaviour subclass with a name found")
        return classes[0]
    known = discover()
    if name_or_path not in known:
        raise UnknownNameError("behaviour", name_or_path, known, hint="A file path to a behaviour also works.")
    return known[name_or_path]
