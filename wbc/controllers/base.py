"""The controller contract shared by every whole-body controller, and its registry.

``Controller.compute(robot, contacts, tasks)`` is a template, written once here:

1. **validate** each task and contact the controller has not seen before (its declared role,
   its shapes against the robot, the frames it names). A programming error (a string where a
   task belongs, a Jacobian of the wrong width, a contact on a frame the robot lacks) raises a
   :class:`~wbc.errors.WbcError` naming what is wrong. Seen objects are remembered, so a
   control loop pays one set lookup per object and step.
2. **step**: the controller's own ``_step(robot, contacts, motion, force)``, which returns a
   :class:`Command`. ``motion`` are the active tasks whose role is ``"motion"``, ``force`` the
   active ``"force"`` tasks of the active contacts.
3. **fallback**: only a documented numerical failure, raised in the step as
   :class:`NumericalFailure` (a failed or infeasible solve, a singular factorisation, a
   non-finite torque), becomes a failure status with the safe command of :class:`FallbackPolicy`,
   the same policy for every controller. Any other exception propagates: a programming error is
   never turned into zero or gravity torques.

A loop that passes the same contact and task objects step after step (the usual case) pays for
steps 1 and the split once: :meth:`Controller.compute` keeps the last step's lists and split,
and reuses them while the objects are the same ones (by identity), with the same tasks'
``active`` flags and ``revision`` counts (a task's role or contact replaced bumps its revision).
"""

from __future__ import annotations

import time
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..contacts import Contact
from ..errors import ConfigError, UnknownNameError, WbcError
from ..tasks import Task

#: Command statuses. ``ok``: solved as asked. ``clamped``: solved with contact
#: conditions enforced at a cost to the tasks (analytic reaction-force control).
#: ``degraded``: the tasks could not all be met (a lower level failed, a hierarchy
#: level was dropped, torque limits bound: the analytic controller says ``degraded`` then,
#: also when it clamped). ``infeasible`` / ``failed``: no solution; the command is the
#: controller's documented safe fallback.
STATUSES = ("ok", "clamped", "degraded", "infeasible", "failed")
GRAVITY = 9.81  # [m/s²], the weight the reference split shares between the contacts


@dataclass
class Command:
    """What a controller returns at one step.

    Attributes:
        tau: (na,) actuated torques [N·m].
        qdd: (nv,) the acceleration the controller expects.
        wrenches: expected contact wrenches, one array per contact (environment on robot,
            contact frame axes).
        status: one of :data:`STATUSES`.
        timings: seconds spent per part (``build``, ``solve``, ...).
        info: controller-specific diagnostics (iterations, active clamps, which path built the
            step, the fallback taken, ...).
    """

    tau: np.ndarray
    qdd: np.ndarray
    wrenches: list[np.ndarray]
    status: str = "ok"
    timings: dict[str, float] = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status in ("ok", "clamped", "degraded")


class NumericalFailure(WbcError):
    """A documented numerical failure inside a control step (raised by ``_step`` only).

    ``Controller.compute`` turns it into a command with ``status`` (``"failed"`` or
    ``"infeasible"``) and the safe fallback; ``info`` joins the command's diagnostics.
    """

    def __init__(self, message: str, *, status: str = "failed", info: dict | None = None,
                 timings: dict[str, float] | None = None) -> None:
        if status not in ("failed", "infeasible"):
            raise ConfigError(f"a numerical failure's status is 'failed' or 'infeasible', got {status!r}")
        super().__init__(message)
        self.status = status
        self.info = dict(info or {})
        self.timings = dict(timings or {})


def reference_split(robot, contacts: Sequence) -> np.ndarray:
    """(m,) stacked reference wrenches: the robot's weight shared between the contacts by the
    CoM position (linear along the axis of two contacts, inverse squared horizontal distance
    for more), scaled by each contact's ramp; normal force in each contact frame, no moments."""
    oMf = [robot.world_placement(c.fid(robot)) for c in contacts]
    k = len(contacts)
    pos = np.array([M.translation for M in oMf])
    com = robot.com
    if k == 1:
        share = np.ones(1)
    elif k == 2:
        a = pos[0, :2] - pos[1, :2]
        den = float(a @ a)
        s0 = float(np.clip((com[:2] - pos[1, :2]) @ a / den, 0.0, 1.0)) if den > 1e-12 else 0.5
        share = np.array([s0, 1.0 - s0])
    else:
        d2 = np.sum((pos[:, :2] - com[:2]) ** 2, axis=1) + 1e-4
        share = 1.0 / d2
    ramp = np.array([0.0 if c.bilateral else min(max(c.ramp, 0.0), 1.0) for c in contacts])
    share = share * ramp
    tot = share.sum()
    share = share / tot if tot > 1e-12 else share
    weight = robot.mass * GRAVITY
    out = np.zeros(sum(c.dim for c in contacts))
    o = 0
    for i, c in enumerate(contacts):
        f_world = np.array([0.0, 0.0, share[i] * weight])
        f_local = oMf[i].rotation.T @ f_world
        out[o : o + c.dim][:3] = f_local  # every contact type starts with (fx, fy, fz)
        o += c.dim
    return out


def gravity_command(robot, contacts: Sequence) -> tuple[np.ndarray, list[np.ndarray]]:
    """Gravity compensation of the static contact solution: the contact wrenches nearest the
    reference split that balance gravity at q̈ = 0 (least squares on the floating-base rows),
    τ = g_u − Jc,uᵀ f, clipped to the torque limits; with no contact, τ = g_u clipped.
    Returns (τ (na,), wrenches)."""
    nb = robot.n_base
    g = robot.g
    if not contacts or nb == 0:
        tau = g[nb:].copy()
        wr = [np.zeros(c.dim) for c in contacts]
    else:
        Jc = np.vstack([c.jacobian(robot) for c in contacts])
        f_ref = reference_split(robot, contacts)
        B = Jc[:, :nb].T  # (6, m): base wrench of the contact wrenches
        f = f_ref + np.linalg.lstsq(B, g[:nb] - B @ f_ref, rcond=None)[0]
        tau = g[nb:] - Jc[:, nb:].T @ f
        wr, o = [], 0
        for c in contacts:
            wr.append(f[o : o + c.dim].copy())
            o += c.dim
    tau = np.clip(np.nan_to_num(tau), -robot.tau_max, robot.tau_max)
    return tau, wr


@dataclass(frozen=True)
class FallbackPolicy:
    """What a failed step commands, the same for every controller.

    * the previous successful command (τ, q̈, wrenches), while the failures in a row are at
      most ``hold_steps`` and the contact set is the one it was computed for (a few missed
      steps of a 1 kHz loop change the state far less than a fresh torque would);
    * otherwise :func:`gravity_command`, the gravity compensation of the static contact
      solution (``info["fallback"] = "gravity"``); should that itself fail on a broken
      model, zero torque (``"zero"``).

    Args:
        hold_steps: failures in a row for which the previous command is held [steps], >= 0.
    """

    hold_steps: int = 20

    def __post_init__(self) -> None:
        if int(self.hold_steps) != self.hold_steps or self.hold_steps < 0:
            raise ConfigError(f"hold_steps must be an integer >= 0, got {self.hold_steps}")


class Controller:
    """A whole-body controller: ``compute(robot, contacts, tasks) -> Command``.

    ``robot`` has been updated at the current state; ``contacts`` are the active contacts
    (with their ramps); ``tasks`` are tasks of either role (``"motion"`` or ``"force"``).
    Subclasses implement :meth:`_step`; see the module docstring for the template.

    Attributes:
        failures: failed steps since construction or :meth:`reset`.
        fallback: the :class:`FallbackPolicy`.
    """

    name = "base"

    def __init__(self, fallback: FallbackPolicy | None = None) -> None:
        if fallback is not None and not isinstance(fallback, FallbackPolicy):
            raise ConfigError(f"fallback must be a FallbackPolicy, got {type(fallback).__name__}")
        self.fallback = fallback or FallbackPolicy()
        self.failures = 0
        self._streak = 0
        self._last: tuple[list, Command] | None = None
        self._seen: weakref.WeakSet = weakref.WeakSet()
        self._seen_robot: int | None = None
        #: the last step's (robot, contacts, tasks, the tasks' (active, revision), motion, force),
        #: and whether this step kept it (the same objects, unchanged: a subclass's step may keep
        #: what it derived from them too)
        self._split: tuple | None = None
        self._split_kept = False

    # ------------------------------------------------------------------ the template
    def compute(self, robot, contacts, tasks) -> Command:
        """The command at the robot's current state (see the module docstring)."""
        t0 = time.perf_counter()
        contacts, motion, force = self._split_step(robot, contacts, tasks)
        try:
            cmd = self._step(robot, contacts, motion, force)
        except NumericalFailure as exc:
            return self._failed(robot, contacts, exc, time.perf_counter() - t0)
        self._streak = 0
        self._last = (contacts, cmd)
        return cmd

    def _split_step(self, robot, contacts, tasks) -> tuple[list, list, list]:
        """(contacts, motion, force) of this step, validated: the last step's lists where the
        objects are the same (identity; a list compares its items by identity first) and the
        tasks' ``active`` flags and revisions unchanged, else validated and split afresh."""
        contacts = list(contacts)
        tasks = list(tasks)
        try:
            flags = [(t.active, t.revision) for t in tasks]
        except AttributeError:  # not a task: validate names it
            flags = None
        last = self._split
        if (flags is not None and last is not None and last[0] is robot and last[1] == contacts
                and last[2] == tasks and last[3] == flags):
            self._split_kept = True
            return last[1], last[4], last[5]
        self._split_kept = False
        self.validate(robot, contacts, tasks)
        motion = [t for t in tasks if t.active and t.role == "motion"]
        active = {id(c) for c in contacts}
        force = [t for t in tasks if t.active and t.role == "force" and id(t.contact) in active]
        self._split = (robot, contacts, tasks, flags, motion, force)
        return contacts, motion, force

    def _step(self, robot, contacts: list, motion: list, force: list) -> Command:
        """One step: the command, or :class:`NumericalFailure` for a documented failure."""
        raise NotImplementedError(f"{type(self).__name__} must implement _step")

    def validate(self, robot, contacts: Sequence, tasks: Sequence) -> None:
        """Check each object not seen before against ``robot``; raise a WbcError if one is bad."""
        if self._seen_robot != id(robot):
            self._seen = weakref.WeakSet()
            self._seen_robot = id(robot)
        seen = self._seen
        for c in contacts:
            if c in seen:
                continue
            if not isinstance(c, Contact):
                raise ConfigError(f"a contact must be a wbc Contact, got {type(c).__name__} ({c!r})")
            c.validate(robot)
            seen.add(c)
        for t in tasks:
            if t in seen:
                continue
            if not isinstance(t, Task) or t.role not in ("motion", "force"):
                raise ConfigError(f"a task must be a wbc Task (role 'motion' or 'force'), got "
                                  f"{type(t).__name__} ({t!r})")
            t.validate(robot)
            seen.add(t)

    # ------------------------------------------------------------------ failures
    def _failed(self, robot, contacts: list, exc: NumericalFailure, elapsed: float) -> Command:
        self.failures += 1
        self._streak += 1
        info = {"error": str(exc), **exc.info, "failures": self.failures}
        timings = {"build": elapsed, "solve": 0.0, **exc.timings}
        last = self._last
        if last is not None and self._streak <= self.fallback.hold_steps and \
                [id(c) for c in last[0]] == [id(c) for c in contacts]:
            prev = last[1]
            tau, qdd, wr = prev.tau.copy(), prev.qdd.copy(), [w.copy() for w in prev.wrenches]
            info["fallback"] = "hold"
        else:
            try:
                tau, wr = gravity_command(robot, contacts)
                info["fallback"] = "gravity"
            except (np.linalg.LinAlgError, FloatingPointError, ValueError) as err:  # a broken model
                tau, wr = np.zeros(robot.na), [np.zeros(c.dim) for c in contacts]
                info["fallback"] = "zero"
                info["fallback_error"] = repr(err)
            qdd = np.zeros(robot.nv)
        return Command(tau, qdd, wr, exc.status, timings, info)

    def approximations(self) -> list[str]:
        """What the controller approximated of the tasks and contacts it was given so far, one
        sentence each ([] for our own controllers, which take every wbc task and contact as it
        is; the peers' adapters list what their library cannot express). The runner stores it
        with the run."""
        return []

    def reset(self) -> None:
        """Forget any state kept between steps (warm starts, previous commands, failure counts)."""
        self.failures = 0
        self._streak = 0
        self._last = None
        self._split = None
        self._split_kept = False

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


_REGISTRY: dict[str, Callable[..., Controller]] = {}
#: the modules whose import registers the built-in controllers; ``peers`` registers the other
#: libraries' controllers that can run here (:mod:`wbc.controllers.peers`)
_BUILTIN = ("analytic", "qp", "peers")
#: our own controllers, the default set of a benchmark (the peers are asked by name)
OWN = ("analytic", "analytic_plain", "qp")
#: name -> how to install it, for a known controller that cannot run here
_UNAVAILABLE: dict[str, str] = {}


def register(name: str):
    """Class decorator: make a controller available by ``name``."""

    def deco(cls):
        cls.name = name
        _REGISTRY[name] = cls
        return cls

    return deco


def unavailable(name: str, hint: str) -> None:
    """Record ``name`` as a known controller that cannot run here, and how to install it."""
    _UNAVAILABLE[name] = hint


def available_controllers() -> list[str]:
    import importlib

    for mod in _BUILTIN:  # importing a module registers its controller
        importlib.import_module(f"{__package__}.{mod}")
    return sorted(_REGISTRY)


def check_controller(name: str) -> None:
    """Raise :class:`~wbc.errors.UnknownNameError` unless ``name`` is a controller that can run
    here; for a peer whose library is missing, the message ends with how to install it."""
    known = available_controllers()
    if name not in _REGISTRY:
        raise UnknownNameError("controller", name, known, hint=_UNAVAILABLE.get(name, ""))


def make_controller(name: str, **options) -> Controller:
    """The controller registered as ``name``, built with ``options``."""
    check_controller(name)
    return _REGISTRY[name](**options)
