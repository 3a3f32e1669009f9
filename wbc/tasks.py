"""Operational-space tasks, shared by every controller.

A task is an objective x the controller tracks with the desired acceleration

    f* = ẍ_ref + Kd ė + Kp e,        e = x_ref - x,  ė = ẋ_ref - ẋ   (kd = 2√kp by default)

To plug in a task of your own, subclass :class:`Task` and implement three methods:

* ``jacobian(robot) -> (dim, nv)``   J, with ẋ = J v
* ``drift(robot) -> (dim,)``          J̇ v, so that ẍ = J q̈ + J̇ v
* ``error(robot) -> (e, ė)``          the position and velocity errors, reference minus current

The base class turns them into :class:`TaskTerms` (J, J̇v, f*, weight), which is all a
controller reads: the analytic controller builds F = Λ f* + μ + p (21) from them, the QP
the cost w ‖J q̈ + J̇v - f*‖². See docs/custom_tasks.md for a worked example.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .errors import ConfigError

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass
class TaskTerms:
    """One task's contribution at one step."""

    J: np.ndarray  # (dim, nv)
    drift: np.ndarray  # (dim,)
    f_star: np.ndarray  # (dim,) desired acceleration
    weight: np.ndarray  # (dim,) per-row weight (QP cost); >= 0


def _gain(name: str, value, dim: int) -> np.ndarray:
    g = np.broadcast_to(np.asarray(value, dtype=float), (dim,)).copy()
    if not np.all(np.isfinite(g)) or np.any(g < 0):
        raise ConfigError(f"{name} must be finite and >= 0, got {value}")
    return g


class Task(ABC):
    """Base of every motion task.

    Args:
        dim: number of task coordinates.
        kp: proportional gain [1/s²] (scalar or per coordinate).
        kd: derivative gain [1/s]; default 2√kp (critical damping).
        weight: weight in a weighted (stacked) combination; scalar or per coordinate.
        priority: 0 is the highest; tasks of equal priority are stacked.
        name: label used in logs and errors.
    """

    def __init__(self, dim: int, *, kp=100.0, kd=None, weight=1.0, priority: int = 0, name: str = "task") -> None:
        self.dim = int(dim)
        self.name = name
        self.set_gains(kp, kd)
        self.weight = _gain("weight", weight, self.dim)
        if int(priority) != priority or priority < 0:
            raise ConfigError(f"priority must be an integer >= 0, got {priority}")
        self.priority = int(priority)
        self.ref_acc = np.zeros(self.dim)
        self.active = True

    role = "motion"  # merge shim (the contract branch defines role and validate)

    def validate(self, robot) -> None:
        """Merge shim: the contract branch's check of the task against ``robot``."""

    def set_gains(self, kp, kd=None) -> None:
        self.kp = _gain("kp", kp, self.dim)
        self.kd = np.sqrt(self.kp) * 2.0 if kd is None else _gain("kd", kd, self.dim)

    # ---- the protocol a user implements
    @abstractmethod
    def jacobian(self, robot) -> np.ndarray:
        """J (dim, nv)."""

    @abstractmethod
    def drift(self, robot) -> np.ndarray:
        """J̇ v (dim,)."""

    @abstractmethod
    def error(self, robot) -> tuple[np.ndarray, np.ndarray]:
        """(e, ė): reference minus current, position and velocity, each (dim,)."""

    # ---- built on it
    def desired_acceleration(self, robot) -> np.ndarray:
        e, de = self.error(robot)
        # ẍ_ref + Kd ė + Kp e, summed in place in that order (the same rounding as the
        # expression, one temporary fewer)
        f = self.kd * de
        f += self.ref_acc
        f += self.kp * e
        return f

    def terms(self, robot) -> TaskTerms:
        return TaskTerms(self.jacobian(robot), self.drift(robot), self.desired_acceleration(robot), self.weight)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, kp={self.kp[0]:g}, priority={self.priority})"


def _selector(idx: np.ndarray) -> slice | np.ndarray:
    """``idx`` as an index expression: a slice where the indices are contiguous and
    increasing (indexing with it gives views, no copies), else the index array itself."""
    if len(idx) and np.all(np.diff(idx) == 1):
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


def _axes_mask(axes: str | None, dim: int = 3) -> np.ndarray:
    if axes is None:
        return np.arange(dim)
    bad = set(axes) - set("xyz")
    if bad or not axes or len(set(axes)) != len(axes):
        raise ConfigError(f"axes must be a subset of 'xyz' without repeats, got {axes!r}")
    return np.array(["xyz".index(a) for a in axes])


class ComTask(Task):
    """The centre of mass position in the world [m]; ``axes`` selects coordinates ('xy', 'xyz')."""

    def __init__(self, *, axes: str | None = None, **kw) -> None:
        self.idx = _axes_mask(axes)
        self._sel = _selector(self.idx)  # views of the robot's terms where contiguous
        kw.setdefault("name", "com")
        super().__init__(len(self.idx), **kw)
        self.ref_pos = np.zeros(3)
        self.ref_vel = np.zeros(3)

    def set_reference(self, pos, vel=None, acc=None) -> None:
        """CoM reference: pos, vel, acc each (3,) in the world [m, m/s, m/s²]."""
        self.ref_pos = np.asarray(pos, dtype=float).reshape(3)
        self.ref_vel = np.zeros(3) if vel is None else np.asarray(vel, dtype=float).reshape(3)
        self.ref_acc = np.zeros(self.dim) if acc is None else np.asarray(acc, dtype=float).reshape(3)[self.idx]

    def jacobian(self, robot) -> np.ndarray:
        return robot.Jcom[self._sel]

    def drift(self, robot) -> np.ndarray:
        return robot.com_drift[self._sel]

    def error(self, robot):
        return (self.ref_pos - robot.com)[self._sel], (self.ref_vel - robot.Jcom @ robot.v)[self._sel]


class FrameTask(Task):
    """Position, orientation or full pose of a frame, in world-aligned axes.

    Args:
        frame: frame name.
        mode: ``"pose"`` (6: [position; orientation]), ``"position"`` (3) or ``"orientation"`` (3).
        axes: for position or orientation, a subset of 'xyz' (e.g. 'z').
    """

    MODES = ("pose", "position", "orientation")

    def __init__(self, frame: str, mode: str = "pose", *, axes: str | None = None, **kw) -> None:
        if mode not in self.MODES:
            raise ConfigError(f"unknown FrameTask mode {mode!r}; valid modes: {', '.join(self.MODES)}")
        self.frame = frame
        self.mode = mode
        sub = _axes_mask(axes)
        if mode == "pose":
            if axes is not None:
                raise ConfigError("axes applies to mode 'position' or 'orientation', not 'pose'")
            self.rows = np.arange(6)
            sub = self.rows
        elif mode == "position":
            self.rows = sub
        else:
            self.rows = sub + 3
        # the task's rows of 6-vectors [linear; angular], and of the mode's own error vector
        # (3 or 6, see _errors); views, no copies, where contiguous
        self._sel = _selector(self.rows)
        self._esel = _selector(sub)
        kw.setdefault("name", f"{frame}:{mode}")
        super().__init__(len(self.rows), **kw)
        self.ref = pin.SE3.Identity()
        self.ref_twist = np.zeros(6)  # [linear; angular] world-aligned
        self._fid: int | None = None

    def fid(self, robot) -> int:
        if self._fid is None:
            self._fid = robot.frame_id(self.frame)
        return self._fid

    def set_reference(self, placement: pin.SE3 | None = None, *, position=None, rotation=None,
                      velocity=None, acceleration=None) -> None:
        """Reference placement (or position/rotation), twist and acceleration (6,) world-aligned."""
        if placement is not None:
            self.ref = pin.SE3(placement)
        if position is not None:
            self.ref.translation = np.asarray(position, dtype=float).reshape(3)
        if rotation is not None:
            self.ref.rotation = np.asarray(rotation, dtype=float).reshape(3, 3)
        self.ref_twist = np.zeros(6) if velocity is None else np.asarray(velocity, dtype=float).reshape(6)
        acc = np.zeros(6) if acceleration is None else np.asarray(acceleration, dtype=float).reshape(6)
        self.ref_acc = acc[self.rows]

    def jacobian(self, robot) -> np.ndarray:
        return robot.jacobian(self.fid(robot), LWA)[self.rows]

    def drift(self, robot) -> np.ndarray:
        return robot.drift(self.fid(robot), LWA)[self.rows]

    def terms(self, robot) -> TaskTerms:
        """The same terms as :meth:`Task.terms`, in fewer array operations (a subclass that
        overrides one of the protocol's methods gets the general path)."""
        cls = type(self)
        if cls.error is not FrameTask.error or cls.jacobian is not FrameTask.jacobian \
                or cls.drift is not FrameTask.drift:
            return super().terms(robot)
        fid = self._fid if self._fid is not None else self.fid(robot)
        sel = self._sel
        J6 = robot.jacobian(fid, LWA)
        e, de = self._errors(robot, fid, J6)
        f = self.kp * e
        f += self.kd * de
        f += self.ref_acc
        return TaskTerms(J6[sel], robot.drift(fid, LWA)[sel], f, self.weight)

    def error(self, robot):
        fid = self.fid(robot)
        return self._errors(robot, fid, robot.jacobian(fid, LWA))

    def _errors(self, robot, fid: int, J6: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(e, ė) of the task's rows, world-aligned: the position error, the rotation error
        R log₃(Rᵀ R_ref), and the twist error. Only the mode's own half of the pose error is
        computed: e is built as a 3-vector (position or orientation) or a 6-vector (pose)."""
        oMf = robot.data.oMf[fid]
        if self.mode == "position":
            e = self.ref.translation - oMf.translation
        else:
            R = oMf.rotation
            e = R @ pin.log3(R.T @ self.ref.rotation)
            if self.mode == "pose":
                e = np.concatenate((self.ref.translation - oMf.translation, e))
        de = self.ref_twist - J6 @ robot.v
        return e[self._esel], de[self._sel]


class PostureTask(Task):
    """Joint-space posture of the actuated joints (or a subset, by name) [rad]."""

    def __init__(self, robot, *, joints: list[str] | None = None, **kw) -> None:
        names = robot.joint_names
        if joints is None:
            self.joint_idx = np.arange(robot.na)
        else:
            from .errors import UnknownNameError

            for j in joints:
                if j not in names:
                    raise UnknownNameError("joint", j, names)
            self.joint_idx = np.array([names.index(j) for j in joints])
        kw.setdefault("name", "posture")
        kw.setdefault("kp", 10.0)
        kw.setdefault("weight", 1e-3)
        kw.setdefault("priority", 1)
        super().__init__(len(self.joint_idx), **kw)
        self.iq = robot.nq - robot.na + self.joint_idx
        self.iv = robot.n_base + self.joint_idx
        self._q_sel, self._v_sel = _selector(self.iq), _selector(self.iv)  # views where contiguous
        self._J = robot.S[self.joint_idx].copy()
        self._drift = np.zeros(self.dim)
        self._drift.setflags(write=False)  # shared by every step's terms: J̇ v = 0 always
        self.ref_pos = robot.q_nominal[self.iq].copy()
        self.ref_vel = np.zeros(self.dim)

    def set_reference(self, q_joints, vel=None, acc=None) -> None:
        self.ref_pos = np.asarray(q_joints, dtype=float).reshape(self.dim)
        self.ref_vel = np.zeros(self.dim) if vel is None else np.asarray(vel, dtype=float).reshape(self.dim)
        self.ref_acc = np.zeros(self.dim) if acc is None else np.asarray(acc, dtype=float).reshape(self.dim)

    def jacobian(self, robot) -> np.ndarray:
        return self._J

    def drift(self, robot) -> np.ndarray:
        return self._drift

    def error(self, robot):
        return self.ref_pos - robot.q[self._q_sel], self.ref_vel - robot.v[self._v_sel]


class ContactForceTask:
    """A desired wrench at a contact (hybrid motion/force control, the paper's section V.E).

    Args:
        contact: the contact whose wrench is controlled.
        wrench: desired wrench of the environment on the robot, (contact.dim,), contact frame.
        components: indices of the wrench components to control (default: all).
        weight: weight in the QP cost [1/N²].
    """

    def __init__(self, contact, wrench=None, *, components=None, weight: float = 1e-2, name: str | None = None) -> None:
        self.contact = contact
        self.components = np.arange(contact.dim) if components is None else np.asarray(components, dtype=int)
        if np.any(self.components < 0) or np.any(self.components >= contact.dim):
            raise ConfigError(f"components must index a {contact.dim}-vector, got {components}")
        if not (weight >= 0 and math.isfinite(weight)):
            raise ConfigError(f"weight must be >= 0, got {weight}")
        self.weight = float(weight)
        self.name = name or f"{contact.name}:force"
        self.priority = 0
        self.active = True
        self.set_reference(np.zeros(contact.dim) if wrench is None else wrench)

    def set_reference(self, wrench) -> None:
        w = np.asarray(wrench, dtype=float).reshape(-1)
        if w.shape != (self.contact.dim,):
            raise ConfigError(f"wrench must have shape ({self.contact.dim},), got {w.shape}")
        self.wrench = w

    @property
    def target(self) -> np.ndarray:
        """The controlled components' desired values."""
        return self.wrench[self.components]

    def __repr__(self) -> str:
        return f"ContactForceTask({self.contact.name!r}, target={self.target})"

    role = "force"  # merge shim (the contract branch makes ContactForceTask a Task)

    def validate(self, robot) -> None:
        """Merge shim: the contract branch's check of the task against ``robot``."""


Task.register(ContactForceTask)  # merge shim (the contract branch makes it a subclass)


def split_tasks(tasks) -> tuple[list[Task], list[ContactForceTask]]:
    """Separate motion tasks and contact-force tasks, keeping only the active ones."""
    motion = [t for t in tasks if t.active and t.role == "motion"]  # merge shim: the contract's split
    force = [t for t in tasks if t.active and t.role == "force"]
    return motion, force
