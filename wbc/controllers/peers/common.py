"""What the peers' adapters share: their options, a formulation kept in step with wbc's tasks and
contacts, and the controller around it.

A *formulation* is a library's own problem (TSID's ``InverseDynamicsFormulationAccForce``,
PlaCo's ``DynamicsSolver``) holding one library object per wbc task and contact. Each library
object is built once, the first time its task or contact is seen (a wbc object is recognised by
its type and name, so that a deep copy of it, as ``benchmarks/bench_reference.py`` replays, is
the same object to the formulation); afterwards a step only adds or removes the objects whose
task or contact became active or inactive, and copies the references, gains, weights, ramps and
friction in place. What the library cannot express is said once per object, in
:attr:`Formulation.approximations`; :func:`PeerController.limitations` tells it without the
library installed.
"""

from __future__ import annotations

import importlib.metadata
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ...errors import ConfigError
from ...tasks import ComTask, FrameTask, PostureTask
from ..base import Command, Controller, FallbackPolicy, NumericalFailure
from ..qp import Limits, Weights

#: the peers' regularisation weight (TSID's force regularisation, PlaCo's torque cost): our
#: QP's acceleration-energy weight, so that the regulariser does not compete with the tasks
REGULARISATION = Weights().acceleration_energy
#: the QP's default friction margin, applied to the peers' μ too: μ (1 − margin)
FRICTION_MARGIN = Limits().friction_margin
#: a normal-force bound that stands for "unbounded" where a library needs a number [N]
UNBOUNDED_FORCE = 1e6

Key = tuple[str, str]

# The wbc task types a peer has an equivalent of, by class: a library's task means a CoM, a
# frame or a posture, not rows (J, J̇v, f*), and a method on the task would put the libraries
# into wbc.tasks. Exact types only: a subclass may change what the rows are.
TASK_KINDS: dict[type, str] = {ComTask: "com", FrameTask: "frame", PostureTask: "posture"}


def dist_version(dist: str) -> str | None:
    """The installed version of distribution ``dist``, or None."""
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


@dataclass(frozen=True)
class PeerOptions:
    """How a wbc problem is translated for a peer.

    Args:
        regularisation: the peer's regulariser weight [-] (TSID: the contact-force
            regularisation toward the reference split; PlaCo: its torque cost). Default: our
            acceleration energy's weight (1e-7).
        friction_margin: fraction in [0, 1) by which μ shrinks, μ (1 − margin), as our QP's.
        hard_priority: tasks of this priority or higher (a number <= it) become hard
            constraints (TSID's level 0, PlaCo's ``"hard"``); None (the default): every task is
            weighted, as in our QP's default (``hierarchy=False``).
    """

    regularisation: float = REGULARISATION
    friction_margin: float = FRICTION_MARGIN
    hard_priority: int | None = None

    def __post_init__(self) -> None:
        if not (self.regularisation > 0 and math.isfinite(self.regularisation)):
            raise ConfigError(f"regularisation must be positive and finite, got {self.regularisation}")
        if not (0.0 <= self.friction_margin < 1.0):
            raise ConfigError(f"friction_margin must be in [0, 1), got {self.friction_margin}")
        if self.hard_priority is not None and (int(self.hard_priority) != self.hard_priority or self.hard_priority < 0):
            raise ConfigError(f"hard_priority must be None or an integer >= 0, got {self.hard_priority}")

    def is_hard(self, task) -> bool:
        return self.hard_priority is not None and task.priority <= self.hard_priority


def key_of(obj) -> Key:
    """How a formulation recognises a wbc task or contact: its type's and its own name."""
    return (type(obj).__name__, str(obj.name))


def _keys(objs: Sequence, what: str) -> list[Key]:
    keys = [key_of(o) for o in objs]
    if len(set(keys)) != len(keys):
        dup = sorted({k[1] for k in keys if keys.count(k) > 1})
        raise ConfigError(f"the peers tell {what}s apart by name: several active {what}s are named {', '.join(dup)}")
    return keys


def one_value(values: np.ndarray) -> float:
    """The one value a library takes for a vector that wbc gives per coordinate (the largest)."""
    return float(np.max(values))


def scalar_weight_note(task) -> list[str]:
    """The approximation of a task whose weight differs between its rows (the libraries take one)."""
    if np.ptp(task.weight) > 0:
        return [f"task {task.name!r}: one weight for all its rows (the largest, {one_value(task.weight):g})"]
    return []


@dataclass
class _Group:
    """The library objects of one kind (contacts or tasks): every one built, by its wbc
    object's key (None: the library has none), and the keys of those in the problem now."""

    built: dict[Key, object] = field(default_factory=dict)
    added: set[Key] = field(default_factory=set)


class Formulation:
    """A library's problem kept in step with wbc's tasks and contacts (see the module docstring).

    Subclasses build, add, remove and update the library's objects (``_build_*``, ``_add_*``,
    ``_remove_*``, ``_update_*`` of a contact and a task) and solve
    (``solve``). After :meth:`solve`, ``tau`` (na,) [N·m], ``qdd`` (nv,) and ``ok`` read the
    result, :meth:`wrenches` the contact wrenches of the contacts of the last :meth:`update`.
    """

    library = ""

    def __init__(self, robot, options: PeerOptions) -> None:
        self.options = options
        self.approximations: set[str] = set()
        self._contacts = _Group()
        self._tasks = _Group()
        self._seen_force: set[Key] = set()
        self.contact_handles: list = []  # the library objects of the last update's contacts, in order
        self.tau = np.zeros(robot.na)
        self.qdd = np.zeros(robot.nv)
        self.ok = False

    # ------------------------------------------------------------------ what subclasses provide
    @classmethod
    def contact_notes(cls, contact) -> list[str]:
        """The approximations the library makes of one wbc contact (no library needed)."""
        raise NotImplementedError

    @classmethod
    def task_notes(cls, task) -> list[str]:
        """The approximations the library makes of one wbc task, of either role (no library needed)."""
        raise NotImplementedError

    def _build_contact(self, robot, contact):
        raise NotImplementedError

    def _build_task(self, robot, task):
        """The library's object for a motion task, or None when it has none (stated by :meth:`task_notes`)."""
        raise NotImplementedError

    def _add_contact(self, handle) -> None:
        raise NotImplementedError

    def _remove_contact(self, handle) -> None:
        raise NotImplementedError

    def _add_task(self, handle) -> None:
        raise NotImplementedError

    def _remove_task(self, handle) -> None:
        raise NotImplementedError

    def _resized(self) -> None:
        """Called after objects were added or removed (a solver to resize)."""

    def _update_contact(self, handle, contact, force_tasks: list) -> None:
        raise NotImplementedError

    def _update_task(self, handle, task) -> None:
        raise NotImplementedError

    def solve(self, q: np.ndarray, v: np.ndarray) -> bool:
        raise NotImplementedError

    def wrenches(self) -> list[np.ndarray]:
        """The last solve's contact wrenches, as ours: environment on robot, contact frame."""
        raise NotImplementedError

    # ------------------------------------------------------------------ kept in step
    def update(self, robot, contacts: Sequence, motion: Sequence, force: Sequence = ()) -> None:
        """Make the library's problem hold ``contacts`` and the ``motion`` tasks (active, role
        ``"motion"``), with the ``force`` tasks (role ``"force"``) on their contacts; copy
        every reference, gain, weight and bound. ``robot`` (updated) is read only to build
        an object seen for the first time."""
        ckeys = _keys(contacts, "contact")
        tkeys = _keys(motion, "task")
        changed = self._sync(robot, dict(zip(ckeys, contacts, strict=True)), self._contacts, "contact")
        changed |= self._sync(robot, dict(zip(tkeys, motion, strict=True)), self._tasks, "task")
        for t in force:
            if key_of(t) not in self._seen_force:
                self._seen_force.add(key_of(t))
                self.approximations.update(self.task_notes(t))
        if changed:
            self._resized()
        on: dict[Key, list] = {}
        for t in force:
            on.setdefault(key_of(t.contact), []).append(t)
        for k, c in zip(ckeys, contacts, strict=True):
            self._update_contact(self._contacts.built[k], c, on.get(k, []))
        for k, t in zip(tkeys, motion, strict=True):
            h = self._tasks.built[k]
            if h is not None:
                self._update_task(h, t)
        self.contact_handles = [self._contacts.built[k] for k in ckeys]

    def _sync(self, robot, wanted: dict, group: _Group, what: str) -> bool:
        """Add and remove ``group``'s library objects so that it holds ``wanted``; True if it changed."""
        contact = what == "contact"
        changed = False
        for k in [k for k in group.added if k not in wanted]:
            (self._remove_contact if contact else self._remove_task)(group.built[k])
            group.added.discard(k)
            changed = True
        for k, obj in wanted.items():
            if k not in group.built:
                self.approximations.update(self.contact_notes(obj) if contact else self.task_notes(obj))
                group.built[k] = (self._build_contact if contact else self._build_task)(robot, obj)
            if k not in group.added and group.built[k] is not None:
                (self._add_contact if contact else self._add_task)(group.built[k])
                group.added.add(k)
                changed = True
        return changed


class PeerController(Controller):
    """A peer library's controller as a wbc :class:`~wbc.controllers.base.Controller`.

    Each step updates the formulation in place (:meth:`Formulation.update`; timed as
    ``build``) and solves it (``solve``, which includes the library's own model update at
    (q, v): it keeps its own model data). A failed solve or a non-finite result is a
    :class:`~wbc.controllers.base.NumericalFailure` (the shared fallback then).

    Args: see :class:`PeerOptions`; ``fallback``: the :class:`FallbackPolicy`.
    """

    formulation: type[Formulation] = Formulation

    def __init__(self, *, regularisation: float = REGULARISATION, friction_margin: float = FRICTION_MARGIN,
                 hard_priority: int | None = None, fallback: FallbackPolicy | None = None) -> None:
        super().__init__(fallback)
        self.options = PeerOptions(regularisation, friction_margin, hard_priority)
        self._f: Formulation | None = None
        self._robot_id: int | None = None

    def _step(self, robot, contacts: list, motion: list, force: list) -> Command:
        t0 = time.perf_counter()
        if self._f is None or self._robot_id != id(robot):
            self._f = self.formulation(robot, self.options)
            self._robot_id = id(robot)
        f = self._f
        f.update(robot, contacts, motion, force)
        t1 = time.perf_counter()
        ok = f.solve(robot.q, robot.v)
        t2 = time.perf_counter()
        timings = {"build": t1 - t0, "solve": t2 - t1}
        info = {"solver": f.library}
        if not ok:
            raise NumericalFailure(f"{f.library} found no solution", info=info, timings=timings)
        wrenches = f.wrenches()
        if not (np.all(np.isfinite(f.tau)) and np.all(np.isfinite(f.qdd))
                and all(np.all(np.isfinite(w)) for w in wrenches)):
            raise NumericalFailure(f"{f.library} returned a non-finite command", info=info, timings=timings)
        return Command(np.array(f.tau, dtype=float), np.array(f.qdd, dtype=float), wrenches, "ok", timings, info)

    @classmethod
    def limitations(cls, tasks: Sequence, contacts: Sequence) -> list[str]:
        """What the library approximates of these tasks and contacts (sorted; [] when nothing)."""
        out: set[str] = set()
        for c in contacts:
            out.update(cls.formulation.contact_notes(c))
        for t in tasks:
            out.update(cls.formulation.task_notes(t))
        return sorted(out)

    def approximations(self) -> list[str]:
        """What the library approximated of every task and contact it was given so far."""
        return sorted(self._f.approximations) if self._f is not None else []

    def reset(self) -> None:
        super().reset()
        self._f = None
        self._robot_id = None

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.options})"
