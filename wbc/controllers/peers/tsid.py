"""TSID (https://github.com/stack-of-tasks/tsid) as a wbc controller: ``tsid``.

TSID's task-space inverse dynamics ``InverseDynamicsFormulationAccForce`` over (q̈, f), solved
by ``SolverHQuadProgFast`` (eiquadprog), on our pinocchio model itself (the same inertias):

* contacts at priority 0 (hard), each with our stabilisation gains kp, kd: a plane contact is a
  ``Contact6d`` of four corner forces, each in a four-sided friction pyramid of μ_p (1 − margin)
  (μ_p: our pyramid's μ cos(π/4)), the total normal force within our [f_min, f_max]; a point
  contact is a ``ContactPoint`` in its own frame's axes. The contact ramps of section IV set the
  normal-force bound every step (``setMaxNormalForce`` from our ramped bound): TSID's own
  ``removeRigidContact(name, transition_time)`` ramps the same bound down from the force at the
  call, so the schedule would then be TSID's and not the behaviour's.
* each contact's forces are regularised (``addRigidContact``'s weight, our acceleration energy's
  1e-7) toward our reference split of the weight (:func:`~wbc.controllers.base.reference_split`,
  recomputed every step), with TSID's per-component weights; a ``ContactForceTask`` becomes part
  of that regularisation: its components get its target and the weight √(w / w_reg) that makes
  their cost w ‖f_i − target_i‖², as in our QP.
* motion tasks at priority 1 with our gains and weights (``hard_priority`` puts the highest at
  priority 0): ``ComTask`` → ``TaskComEquality``, ``FrameTask`` → ``TaskSE3Equality``
  (world-aligned errors, as ours; a mask for the mode and axes), ``PostureTask`` →
  ``TaskJointPosture`` (a mask for a subset of joints).
* torque limits: ``TaskActuationBounds`` at priority 0.

TSID keeps C++ references to its tasks, contacts and trajectory samples, so the formulation
holds every one of them for as long as it lives.

Installed apart: its PyPI wheels crash with pinocchio 4; ``python benchmarks/build_tsid.py``
builds it from source against the installed pinocchio (:data:`HINT`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from ...errors import ConfigError
from ..base import reference_split
from .common import (
    TASK_KINDS,
    UNBOUNDED_FORCE,
    Formulation,
    PeerController,
    dist_version,
    one_value,
    scalar_weight_note,
)

HINT = ("TSID is not installed (or not usable: its PyPI wheels crash with pinocchio 4). Build it from source, "
        "with its Python bindings, against this environment's pinocchio: python benchmarks/build_tsid.py")
#: half-width across a line contact of the thin rectangle that stands for it [m]
LINE_HALF_WIDTH = 1e-3
#: the smallest normal-force bound TSID's setters take (they refuse 0) [N]
TINY_FORCE = 1e-6
#: the μ of the unilateral point contact that stands for a bilateral one (TSID has none)
BILATERAL_MU = 1.0


def usable() -> bool:
    """Whether TSID can run here (without importing it): installed, and not PyPI's wheels
    under pinocchio 4 (they import, then crash in ``RobotWrapper``'s constructor)."""
    import importlib.util

    if importlib.util.find_spec("tsid") is None:
        return False
    return dist_version("tsid-local") is not None or int(pin.__version__.split(".")[0]) < 4


def library_version() -> str | None:
    """TSID's version: build_tsid.py's build (``tsid-local``) or PyPI's."""
    return dist_version("tsid-local") or dist_version("tsid")


def import_tsid():
    """The ``tsid`` module, or a :class:`~wbc.errors.ConfigError` naming how to install it."""
    try:
        import tsid
    except ImportError as exc:
        raise ConfigError(HINT) from exc
    if dist_version("tsid-local") is None and int(pin.__version__.split(".")[0]) >= 4:
        raise ConfigError(f"TSID {dist_version('tsid') or '?'} from PyPI crashes with pinocchio {pin.__version__}. "
                          + HINT)
    return tsid




@dataclass
class _Task:
    name: str
    kind: str
    task: Any  # the TSID task
    sample: Any  # its TrajectorySample
    n: int  # its dimension
    level: int
    weight: float = math.nan


def _selected(kind: str, t):
    """The rows of TSID's task that task ``t`` (of ``kind``) selects: the CoM's axes, a frame
    task's rows of its 6-D error, a posture's joints."""
    if kind == "com":
        return t.idx
    if kind == "frame":
        return t.rows
    return t.joint_idx


@dataclass
class _Contact:
    name: str
    contact: Any  # the TSID contact
    rows: np.ndarray  # our wrench's rows of TSID's 6-D (Contact6d) or 3-D (ContactPoint) wrench
    reg_weights: np.ndarray  # TSID's regularisation weights of its wrench components
    last: dict = field(default_factory=dict)  # the bounds and parameters last set


class TsidFormulation(Formulation):
    """TSID's formulation of wbc's tasks and contacts (see the module docstring)."""

    library = "tsid"

    def __init__(self, robot, options) -> None:
        super().__init__(robot, options)
        tsid = self._tsid = import_tsid()
        self.rw = rw = tsid.RobotWrapper(robot.model, False)  # free-flyer root (nv - 6 actuated)
        self.inv = inv = tsid.InverseDynamicsFormulationAccForce("wbc", rw, False)
        inv.computeProblemData(0.0, robot.q, robot.v)
        self.na = robot.na
        self.bounds = tsid.TaskActuationBounds("torque-limits", rw)
        self.bounds.setBounds(-robot.tau_max, robot.tau_max)
        inv.addActuationTask(self.bounds, 1.0, 0, 0.0)
        self.solver = tsid.SolverHQuadProgFast("eiquadprog-fast")
        self._resized()
        self.sol = None
        self._split = np.zeros(0)

    # ------------------------------------------------------------------ what TSID approximates
    @classmethod
    def contact_notes(cls, contact) -> list[str]:
        return _contact_notes(contact)

    @classmethod
    def task_notes(cls, obj) -> list[str]:
        if obj.role == "force":
            return [] if obj.contact.kind != "point" or not obj.contact.bilateral else \
                [f"force task {obj.name!r}: on a bilateral contact made unilateral"]
        kind = TASK_KINDS.get(type(obj))
        if kind is None:
            return [f"task {obj.name!r} ({type(obj).__name__}): no TSID equivalent; left out"]
        notes = scalar_weight_note(obj)
        if kind == "frame" and obj.mode == "pose":
            notes.append(f"task {obj.name!r}: pose error by TSID's log6 (ours: position and log3 apart, "
                         "equal to first order)")
        return notes

    # ------------------------------------------------------------------ building
    def _build_contact(self, robot, c) -> _Contact:
        tsid = self._tsid
        name = f"contact:{c.name}"
        mu = self._mu(c)
        f_max = c.fz_upper() if math.isfinite(c.fz_upper()) else UNBOUNDED_FORCE
        if c.kind == "point":
            tc = tsid.ContactPoint(name, self.rw, c.frame, np.array([0.0, 0.0, 1.0]), mu, c.fz_lower(), f_max)
            tc.useLocalFrame(True)  # forces in the contact frame's axes, as ours
            n, reg = 3, np.ones(3)
        else:
            X = c.lx / 2 if c.kind == "plane" else LINE_HALF_WIDTH
            Y = c.ly / 2
            corners = np.array([[X, X, -X, -X], [Y, -Y, Y, -Y], [0.0, 0.0, 0.0, 0.0]])
            tc = tsid.Contact6d(name, self.rw, c.frame, corners, np.array([0.0, 0.0, 1.0]), mu, c.fz_lower(), f_max)
            n, reg = 6, np.array([1.0, 1.0, 1e-3, 2.0, 2.0, 2.0])  # TSID's own per-component weights
        tc.setKp(c.kp * np.ones(n))
        tc.setKd(c.kd * np.ones(n))
        tc.setReference(c.oMc_ref if c.oMc_ref is not None else robot.placement(c.frame))
        return _Contact(name, tc, c.rows if n == 6 else np.arange(3), reg, {"bounds": (c.fz_lower(), f_max)})

    def _build_task(self, robot, t) -> _Task | None:
        tsid = self._tsid
        kind = TASK_KINDS.get(type(t))
        name = f"task:{t.name}"
        if kind == "com":
            tt, sample, n = tsid.TaskComEquality(name, self.rw), tsid.TrajectorySample(3), 3
        elif kind == "frame":
            tt, sample, n = tsid.TaskSE3Equality(name, self.rw, t.frame), tsid.TrajectorySample(12, 6), 6
            tt.useLocalFrame(False)  # world-aligned errors, as ours
        elif kind == "posture":
            tt, sample, n = tsid.TaskJointPosture(name, self.rw), tsid.TrajectorySample(robot.na), robot.na
        else:
            return None
        mask = np.zeros(n)
        mask[_selected(kind, t)] = 1.0
        tt.setMask(mask)
        return _Task(name, kind, tt, sample, n, 0 if self.options.is_hard(t) else 1)

    def _add_contact(self, h: _Contact) -> None:
        self.inv.addRigidContact(h.contact, self.options.regularisation)

    def _remove_contact(self, h: _Contact) -> None:
        self.inv.removeRigidContact(h.name, 0.0)

    def _add_task(self, h: _Task) -> None:
        h.weight = math.nan  # set by the next update
        self.inv.addMotionTask(h.task, 1.0, h.level, 0.0)

    def _remove_task(self, h: _Task) -> None:
        self.inv.removeTask(h.name, 0.0)

    def _resized(self) -> None:
        self.solver.resize(self.inv.nVar, self.inv.nEq, self.inv.nIn)

    # ------------------------------------------------------------------ every step
    def update(self, robot, contacts, motion, force=()) -> None:
        self._split = reference_split(robot, contacts) if contacts else np.zeros(0)
        self._offset = 0
        super().update(robot, contacts, motion, force)

    def _mu(self, c) -> float:
        if c.bilateral:
            return BILATERAL_MU
        return c.mu_pyramid * (1.0 - self.options.friction_margin)

    def _update_contact(self, h: _Contact, c, force_tasks: list) -> None:
        tc, last = h.contact, h.last
        self._bounds(h, c)
        mu = self._mu(c)
        if last.get("mu") != mu:
            tc.setFrictionCoefficient(mu)
            last["mu"] = mu
        if c.oMc_ref is not None:
            tc.setReference(c.oMc_ref)
        if last.get("gains") != (c.kp, c.kd):
            tc.setKp(c.kp * np.ones(len(h.reg_weights)))
            tc.setKd(c.kd * np.ones(len(h.reg_weights)))
            last["gains"] = (c.kp, c.kd)
        # the regularisation toward the split, the force tasks' components toward their targets
        n = len(h.reg_weights)
        ref = np.zeros(n)
        ref[h.rows] = self._split[self._offset : self._offset + c.dim]
        self._offset += c.dim
        w = h.reg_weights.copy()
        for t in force_tasks:
            comp = h.rows[t.components]
            ref[comp] = t.target
            w[comp] = np.sqrt(t.weight / self.options.regularisation)
        if last.get("reg") is None or not np.array_equal(last["reg"], w):
            tc.setRegularizationTaskWeightVector(w)
            last["reg"] = w
        tc.setForceReference(ref)  # TSID's regularisation: w_reg ‖W (G f − ref)‖², W = diag(w)

    @staticmethod
    def _bounds(h: _Contact, c) -> None:
        """The normal-force bounds [f_lower, f_upper] of the contact's ramp. TSID's setters refuse
        a zero bound (its constructor takes a zero f_min): :data:`TINY_FORCE` stands for it."""
        tc, last = h.contact, h.last
        up = c.fz_upper() if math.isfinite(c.fz_upper()) else UNBOUNDED_FORCE
        up = max(up, TINY_FORCE)
        lo = min(c.fz_lower(), up)
        cur_lo, cur_up = last["bounds"]
        if lo > 0.0 or cur_lo > 0.0:
            lo = max(lo, TINY_FORCE)
        if (lo, up) == (cur_lo, cur_up):
            return
        if up >= cur_up:  # the order keeps f_lower <= f_upper at every call
            tc.setMaxNormalForce(up)
            if lo != cur_lo:
                tc.setMinNormalForce(lo)
        else:
            if lo != cur_lo:
                tc.setMinNormalForce(lo)
            tc.setMaxNormalForce(up)
        last["bounds"] = (lo, up)

    def _update_task(self, h: _Task, t) -> None:
        tt, s = h.task, h.sample
        kp, kd = np.zeros(h.n), np.zeros(h.n)
        acc = np.zeros(h.n)
        # the rows the task selects, and its references: the CoM's and a frame's value and rate are
        # whole (the sample holds them as they are), a posture's only on the joints it selects
        sel = _selected(h.kind, t)
        if h.kind == "com":
            pos, vel = t.ref_pos, t.ref_vel
        elif h.kind == "frame":
            pos, vel = t.ref, t.ref_twist
        else:
            pos, vel = np.zeros(h.n), np.zeros(h.n)
            pos[sel], vel[sel] = t.ref_pos, t.ref_vel
        kp[sel], kd[sel], acc[sel] = t.kp, t.kd, t.ref_acc
        s.value(pos)
        s.derivative(vel)
        s.second_derivative(acc)
        tt.setKp(kp)
        tt.setKd(kd)
        tt.setReference(s)
        w = one_value(t.weight)
        if h.level == 1 and w != h.weight:
            self.inv.updateTaskWeight(h.name, w)
            h.weight = w

    def solve(self, q: np.ndarray, v: np.ndarray) -> bool:
        inv = self.inv
        self.sol = sol = self.solver.solve(inv.computeProblemData(0.0, q, v))
        self.ok = sol.status == 0
        if self.ok:
            self.tau = inv.getActuatorForces(sol)
            self.qdd = inv.getAccelerations(sol)
        return self.ok

    def wrenches(self) -> list[np.ndarray]:
        out = []
        for h in self.contact_handles:
            w = np.asarray(h.contact.getForceGeneratorMatrix @ self.inv.getContactForce(h.name, self.sol), dtype=float)
            out.append(w[h.rows] if len(w) == 6 else w)
        return out


def _contact_notes(c) -> list[str]:
    notes = []
    if c.bilateral:
        notes.append(f"contact {c.name!r}: bilateral, made a unilateral point contact along its z axis with "
                     f"μ = {BILATERAL_MU:g} (TSID has no bilateral contact with the world)")
    if c.kind == "line":
        notes.append(f"contact {c.name!r}: a line contact as a 6-D contact of a {2 * LINE_HALF_WIDTH * 1e3:g} mm "
                     "wide rectangle (the rotation about the line is held, its moment bounded to ~0)")
    if c.kind in ("line", "plane") and not c.bilateral:
        notes.append(f"contact {c.name!r}: torsion bounded by the corners' friction (no separate μ')")
    if c.n_facets != 4 and not c.bilateral:
        notes.append(f"contact {c.name!r}: a four-sided friction pyramid (ours has {c.n_facets} facets)")
    if c.ref_velocity is not None or c.ref_acceleration is not None:
        notes.append(f"contact {c.name!r}: a moving reference without its velocity and acceleration")
    return notes


class TsidController(PeerController):
    """TSID's inverse dynamics as a wbc controller (see the module docstring)."""

    formulation = TsidFormulation

    def __init__(self, **options) -> None:
        import_tsid()  # a missing or unusable TSID is the install hint, at construction
        super().__init__(**options)
