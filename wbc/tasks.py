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

Every task means the same to every controller:

* ``role`` says what a task constrains: ``"motion"`` (an acceleration, the three methods
  above) or ``"force"`` (:class:`ContactForceTask`, a contact wrench). Controllers split
  the tasks by role, never by type.
* ``priority`` alone decides strict levels (0 highest, equal priorities stacked); ``weight``
  weighs the rows of a weighted combination. docs/priorities.md says how each controller
  reads them.
* One reference type, :class:`Reference` (position, velocity, acceleration, as a trajectory
  sample), and one signature ``set_reference(position, velocity=None, acceleration=None)``,
  which also takes a :class:`Reference`. What "position" is depends on the task: a point
  [m], joint angles [rad], a frame pose (``pin.SE3``), a wrench.
* ``validate(robot)`` checks the task against a robot once (the controllers call it the
  first time they see the task): the default evaluates the three methods and checks their
  shapes against (dim, nv).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from .contacts import TERM_COM, TERM_FORCE, TERM_FRAME, TERM_POSTURE, CompiledTerms, Contact
from .errors import ConfigError, UnknownNameError
from .task_references import _F64, _gain, _put, _store, _store_rate

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
#: ``PostureTask``'s default priority. The analytic controller treats priorities from this
#: one on as null-space posture levels (the paper's (32)-(34)), all lower numbers as strict
#: levels; for the QP's hierarchy it is one more level (docs/priorities.md).
POSTURE_PRIORITY = 100


@dataclass
class TaskTerms:
    """One task's contribution at one step."""

    J: np.ndarray  # (dim, nv)
    drift: np.ndarray  # (dim,)
    f_star: np.ndarray  # (dim,) desired acceleration
    weight: np.ndarray  # (dim,) per-row weight (QP cost); >= 0


class Reference(NamedTuple):
    """One sample of a task's reference trajectory (immutable).

    Attributes:
        position: the task's reference value: (dim,) or the task's own form (a ``pin.SE3``
            placement or a (3,) position or (3, 3) rotation for a frame, a wrench for a
            contact-force task).
        velocity: its rate, or None for zero.
        acceleration: its second rate (the feed-forward ẍ_ref), or None for zero.
    """

    position: object
    velocity: object = None
    acceleration: object = None


class Task(ABC):
    """Base of every task (see the module docstring for the protocol).

    Attributes:
        role: ``"motion"`` (the default) or ``"force"``: what a controller reads of the task.
        active: an inactive task is ignored by every controller.

    Args:
        dim: number of task coordinates.
        kp: proportional gain [1/s²] (scalar or per coordinate).
        kd: derivative gain [1/s]; default 2√kp (critical damping).
        weight: weight in a weighted (stacked) combination; scalar or per coordinate.
        priority: 0 is the highest; tasks of equal priority are stacked.
        name: label used in logs and errors.
    """

    role = "motion"
    #: counts the assignments to the task's attributes: compiled code re-reads a task's
    #: declaration (:meth:`compiled_terms`) when it changes, not at every step
    revision = 0
    #: attributes read afresh at every step and not in :meth:`compiled_terms`' declaration
    #: (``active``, which a behaviour may assign at every step, picks the task set itself):
    #: assigning them leaves :attr:`revision` alone
    PER_STEP_ATTRIBUTES = frozenset({"active"})
    kp: np.ndarray  #: (dim,) proportional gains [1/s²] (:meth:`set_gains`)
    kd: np.ndarray  #: (dim,) derivative gains [1/s]

    def __setattr__(self, name: str, value) -> None:
        object.__setattr__(self, name, value)
        if name not in self.PER_STEP_ATTRIBUTES:
            object.__setattr__(self, "revision", self.revision + 1)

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

    def set_gains(self, kp, kd=None) -> None:
        """Set the gains kp [1/s²] and kd [1/s] (None: 2√kp), scalars or per coordinate.

        Written into the task's own arrays in place (as a reference is, :func:`_store`):
        compiled code reads them where they are, so a behaviour that changes the gains at
        every step does not make the controllers re-read the task's declaration."""
        kp = _gain("kp", kp, self.dim)
        kd = np.sqrt(kp) * 2.0 if kd is None else _gain("kd", kd, self.dim)  # both checked before either is set
        _store(self, "kp", kp)
        _store(self, "kd", kd)

    def set_reference(self, position, velocity=None, acceleration=None) -> None:
        """Set the reference: ``position``, ``velocity``, ``acceleration`` (None: zero), or
        one :class:`Reference` as ``position``. The task's :meth:`apply_reference` reads it."""
        if isinstance(position, Reference):
            if velocity is not None or acceleration is not None:
                raise ConfigError(f"task {self.name!r}: pass either a Reference or position, velocity, "
                                  "acceleration, not both")
            ref = position
        else:
            ref = Reference(position, velocity, acceleration)
        self.apply_reference(ref)

    def apply_reference(self, ref: Reference) -> None:
        """Store ``ref``. The default is a vector task's: ``ref_pos``, ``ref_vel``,
        ``ref_acc`` each (dim,), which a task's :meth:`error` reads."""
        n = self.dim
        _put(self, "ref_pos", "the reference position", ref.position, n)
        _store_rate(self, "ref_vel", "the reference velocity", ref.velocity, n)
        _store_rate(self, "ref_acc", "the reference acceleration", ref.acceleration, n)

    def validate(self, robot) -> None:
        """Raise a :class:`~wbc.errors.ConfigError` naming the task if its methods do not give
        J (dim, nv), J̇v (dim,) and (e, ė) each (dim,) for ``robot`` (evaluated once)."""
        dim, nv = self.dim, robot.nv
        checks: tuple[tuple[str, np.ndarray, tuple[int, ...]], ...] = (
            ("jacobian(robot)", self.jacobian(robot), (dim, nv)), ("drift(robot)", self.drift(robot), (dim,)))
        err = self.error(robot)
        if not isinstance(err, tuple) or len(err) != 2:
            raise ConfigError(f"task {self.name!r} ({type(self).__name__}): error(robot) must return (e, ė), "
                              f"got {type(err).__name__}")
        checks += (("error(robot)[0]", err[0], (dim,)), ("error(robot)[1]", err[1], (dim,)))
        for what, value, shape in checks:
            got = np.shape(value)
            if got != shape:
                raise ConfigError(f"task {self.name!r} ({type(self).__name__}): {what} has shape {got}, "
                                  f"expected {shape} (dim={dim}, nv={nv})")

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

    def compiled_terms(self, robot) -> CompiledTerms | None:
        """What compiled code reads to make this task's terms (``wbc.contacts.CompiledTerms``),
        or None (the default, a user's task): the controller then calls :meth:`terms`, and its
        arrays join the compiled problem as they are. Compiled code reads the declared
        objects in place and asks again when :attr:`revision` changes (an attribute replaced)."""
        return None

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, kp={self.kp[0]:g}, priority={self.priority})"


def _keeps_protocol(task: Task, cls: type[Task]) -> bool:
    """Whether ``task``'s class keeps ``cls``'s protocol methods (``jacobian``, ``drift``,
    ``error``, ``desired_acceleration``, ``terms``): a subclass that overrides one of them
    declares no compiled terms (its own methods are then used). Cached per class."""
    t = type(task)
    key = (t, cls)
    keeps = _KEEPS.get(key)
    if keeps is None:
        keeps = _KEEPS[key] = (t.jacobian is cls.jacobian and t.drift is cls.drift and t.error is cls.error
                               and t.desired_acceleration is cls.desired_acceleration and t.terms is cls.terms)
    return keeps


_KEEPS: dict[tuple[type[Task], type[Task]], bool] = {}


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

    def apply_reference(self, ref: Reference) -> None:
        """CoM reference: position, velocity, acceleration each (3,) in the world [m, m/s, m/s²]
        (all three axes, whichever ``axes`` the task controls)."""
        _put(self, "ref_pos", "the CoM reference position", ref.position, 3)
        _store_rate(self, "ref_vel", "the CoM reference velocity", ref.velocity, 3)
        if ref.acceleration is None:
            _store_rate(self, "ref_acc", "", None, self.dim)
        else:
            _put(self, "ref_acc", "the CoM reference acceleration", ref.acceleration, 3, self._sel)

    def follow(self, traj, t: float) -> None:
        """``set_reference(*traj(t))`` for a :class:`~wbc.trajectories.Trajectory` of (3,) samples,
        written into the task's own arrays in place (:meth:`~wbc.trajectories.Trajectory.sample_into`:
        no arrays made, the revision stays) where the task controls all three axes."""
        d = self.__dict__
        p, v, a = d.get("ref_pos"), d.get("ref_vel"), d.get("ref_acc")
        if (type(p) is type(v) is type(a) is np.ndarray and p.shape == v.shape == a.shape == (3,)
                and p.dtype is v.dtype is a.dtype is _F64):
            traj.sample_into(t, p, v, a)
        else:
            self.set_reference(*traj(t))

    def jacobian(self, robot) -> np.ndarray:
        return robot.Jcom[self._sel]

    def drift(self, robot) -> np.ndarray:
        return robot.com_drift[self._sel]

    def error(self, robot):
        return (self.ref_pos - robot.com)[self._sel], (self.ref_vel - robot.Jcom @ robot.v)[self._sel]

    def compiled_terms(self, robot) -> CompiledTerms | None:
        """J = Jcom[axes], J̇v = the CoM drift[axes], e = (c_ref − c)[axes], ė = (ċ_ref − Jcom v)[axes]."""
        if not _keeps_protocol(self, ComTask):
            return None
        return CompiledTerms(TERM_COM, -1, -1, 0, (self.idx,),
                             (self.ref_pos, self.ref_vel, self.ref_acc, self.kp, self.kd, self.weight))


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
        self._esub = sub  # the error vector's rows, as indices (compiled_terms)
        kw.setdefault("name", f"{frame}:{mode}")
        super().__init__(len(self.rows), **kw)
        self.ref = pin.SE3.Identity()
        self.ref_twist = np.zeros(6)  # [linear; angular] world-aligned
        self._fid: int | None = None
        self._point = np.zeros(3)  # follow's sample of the position [m] (the placement copies it)

    def fid(self, robot) -> int:
        if self._fid is None:
            self._fid = robot.frame_id(self.frame)
        return self._fid

    def apply_reference(self, ref: Reference) -> None:
        """The frame's reference. ``position``: a placement ``pin.SE3`` (world), or a pair
        (rotation (3, 3), position (3,) [m]) of one (no SE3 made: a per-step caller's), or a
        (3,) position (the reference rotation is kept), or a (3, 3) rotation (the reference
        position is kept). ``velocity``: the twist, ``acceleration``: the classical
        acceleration of the frame origin, each (6,) [linear; angular] world-aligned."""
        pos = ref.position
        if isinstance(pos, pin.SE3):
            self._set_placement(pos.rotation, pos.translation)
        elif type(pos) is tuple and len(pos) == 2:
            R, p = np.asarray(pos[0], dtype=float), np.asarray(pos[1], dtype=float)
            if R.shape != (3, 3) or p.shape != (3,):
                raise ConfigError(f"task {self.name!r} (FrameTask): a (rotation, position) reference must be "
                                  f"(3, 3) and (3,), got {R.shape} and {p.shape}")
            self._set_placement(R, p)
        else:
            a = np.asarray(pos, dtype=float)
            if a.shape == (3,):
                self.ref.translation = a
            elif a.shape == (3, 3):
                self.ref.rotation = a
            else:
                raise ConfigError(f"task {self.name!r} (FrameTask): the reference position must be a pin.SE3, a "
                                  f"(rotation, position) pair, a (3,) position or a (3, 3) rotation, got {a.shape}")
        _store_rate(self, "ref_twist", "the reference twist", ref.velocity, 6)
        if ref.acceleration is None:
            _store_rate(self, "ref_acc", "", None, self.dim)
        else:
            _put(self, "ref_acc", "the reference acceleration", ref.acceleration, 6, self._sel)

    def follow(self, traj, t: float, rotation: np.ndarray) -> None:
        """Point the task at ``rotation`` (3, 3) and the position of ``traj`` (a
        :class:`~wbc.trajectories.Trajectory` of (3,) samples [m, m/s, m/s²]) at time t, the
        origin moving at the sample's velocity and acceleration, the rotation held (no angular
        rate): ``set_reference((rotation, p), velocity=[v; 0], acceleration=[a; 0])`` with
        ``p, v, a = traj(t)``. A pose task's reference is written into its own arrays and
        placement in place (:meth:`~wbc.trajectories.Trajectory.sample_into`: no arrays made,
        the revision stays), the same numbers."""
        d = self.__dict__
        tw, acc = d.get("ref_twist"), d.get("ref_acc")
        if (self.mode == "pose" and type(tw) is type(acc) is np.ndarray and tw.shape == acc.shape == (6,)
                and tw.dtype is acc.dtype is _F64):
            p = self._point
            traj.sample_into(t, p, tw[:3], acc[:3])
            tw[3] = tw[4] = tw[5] = acc[3] = acc[4] = acc[5] = 0.0
            self._set_placement(rotation, p)
        else:
            p, v, a = traj(t)
            zero = np.zeros(3)
            self.set_reference((rotation, p), velocity=np.concatenate((v, zero)),
                               acceleration=np.concatenate((a, zero)))

    def _set_placement(self, R: np.ndarray, p: np.ndarray) -> None:
        """The reference placement (rotation R (3, 3), position p (3,) [m]), written into the
        task's own ``pin.SE3`` (as :func:`_store` writes an array), else a new one stored."""
        held = self.__dict__.get("ref")
        if isinstance(held, pin.SE3):
            held.rotation, held.translation = R, p
        else:
            self.ref = pin.SE3(R, p)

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

    def compiled_terms(self, robot) -> CompiledTerms | None:
        """The rows of the frame's world-aligned Jacobian and drift, and :meth:`_errors`' inputs."""
        if not _keeps_protocol(self, FrameTask):
            return None
        fid = self._fid if self._fid is not None else self.fid(robot)
        return CompiledTerms(TERM_FRAME, fid, int(LWA), self.MODES.index(self.mode), (self.rows, self._esub),
                             (self.ref, self.ref_twist, self.ref_acc, self.kp, self.kd, self.weight))

    def _errors(self, robot, fid: int, J6: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(e, ė) of the task's rows, world-aligned: the position error, the rotation error
        R log₃(Rᵀ R_ref), and the twist error. Only the mode's own half of the pose error is
        computed: e is built as a 3-vector (position or orientation) or a 6-vector (pose)."""
        oMf = robot.world_placement(fid)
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
    """Joint-space posture of the actuated joints (or a subset, by name) [rad].

    Defaults: kp 10, weight 1e-3, priority :data:`POSTURE_PRIORITY` (below every task at a
    smaller number; the analytic controller's null-space posture)."""

    def __init__(self, robot, *, joints: list[str] | None = None, **kw) -> None:
        names = robot.joint_names
        if joints is None:
            self.joint_idx = np.arange(robot.na)
        else:
            for j in joints:
                if j not in names:
                    raise UnknownNameError("joint", j, names)
            self.joint_idx = np.array([names.index(j) for j in joints])
        kw.setdefault("name", "posture")
        kw.setdefault("kp", 10.0)
        kw.setdefault("weight", 1e-3)
        kw.setdefault("priority", POSTURE_PRIORITY)
        super().__init__(len(self.joint_idx), **kw)
        self.iq = robot.nq - robot.na + self.joint_idx
        self.iv = robot.n_base + self.joint_idx
        self._q_sel, self._v_sel = _selector(self.iq), _selector(self.iv)  # views where contiguous
        self._J = robot.S[self.joint_idx].copy()
        self._drift = np.zeros(self.dim)
        self._drift.setflags(write=False)  # shared by every step's terms: J̇ v = 0 always
        self.ref_pos = robot.q_nominal[self.iq].copy()
        self.ref_vel = np.zeros(self.dim)

    def jacobian(self, robot) -> np.ndarray:
        return self._J

    def drift(self, robot) -> np.ndarray:
        return self._drift

    def error(self, robot):
        return self.ref_pos - robot.q[self._q_sel], self.ref_vel - robot.v[self._v_sel]

    def compiled_terms(self, robot) -> CompiledTerms | None:
        """J = S[joints] (identity rows), J̇v = 0, e = q_ref − q[joints], ė = v_ref − v[joints]."""
        if not _keeps_protocol(self, PostureTask):
            return None
        return CompiledTerms(TERM_POSTURE, -1, -1, 0, (self.iq, self.iv),
                             (self.ref_pos, self.ref_vel, self.ref_acc, self.kp, self.kd, self.weight))


class ContactForceTask(Task):
    """A desired wrench at a contact (hybrid motion/force control, the paper's section V.E).

    A task of role ``"force"``: controllers read ``contact``, ``components``, ``target`` and
    ``weight``, not an acceleration. Its :meth:`jacobian` and :meth:`drift` are the contact's
    rows of the controlled components (the directions along which the wrench acts); it has
    no motion error.

    Args:
        contact: the contact whose wrench is controlled.
        wrench: desired wrench of the environment on the robot, (contact.dim,), contact frame
            [N, N·m] (default zero).
        components: indices of the wrench components to control (default: all).
        weight: weight in a weighted combination [1/N²] (scalar or per component).
        priority: strict level, as for every task (0 highest).
        name: label (default ``"<contact>:force"``).
    """

    role = "force"
    wrench: np.ndarray  # (contact.dim,) the desired wrench (set by set_reference)

    def __init__(self, contact: Contact, wrench=None, *, components=None, weight=1e-2, priority: int = 0,
                 name: str | None = None) -> None:
        if not isinstance(contact, Contact):
            raise ConfigError(f"a ContactForceTask needs a wbc Contact, got {type(contact).__name__} ({contact!r})")
        self.contact = contact
        self.components = np.arange(contact.dim) if components is None else np.asarray(components, dtype=int)
        if self.components.ndim != 1 or np.any(self.components < 0) or np.any(self.components >= contact.dim):
            raise ConfigError(f"components must index a {contact.dim}-vector, got {components}")
        super().__init__(len(self.components), kp=0.0, weight=weight, priority=priority,
                         name=name or f"{contact.name}:force")
        self.set_reference(np.zeros(contact.dim) if wrench is None else wrench)

    def set_reference(self, position, velocity=None, acceleration=None) -> None:
        """:meth:`Task.set_reference`; a wrench array alone (a behaviour's per-step target) is
        stored by :meth:`apply_reference`'s store at once, no :class:`Reference` made."""
        if (type(position) is np.ndarray and velocity is None and acceleration is None
                and type(self).apply_reference is ContactForceTask.apply_reference):
            _put(self, "wrench", "the wrench", position, self.contact.dim)
        else:
            super().set_reference(position, velocity, acceleration)

    def apply_reference(self, ref: Reference) -> None:
        """``position`` is the desired wrench (contact.dim,); a wrench has no rates here."""
        if ref.velocity is not None or ref.acceleration is not None:
            raise ConfigError(f"task {self.name!r} (ContactForceTask): the reference is a wrench; "
                              "velocity and acceleration must be None")
        _put(self, "wrench", "the wrench", ref.position, self.contact.dim)

    @property
    def target(self) -> np.ndarray:
        """The controlled components' desired values [N, N·m]."""
        return self.wrench[self.components]

    def jacobian(self, robot) -> np.ndarray:
        """The contact's Jacobian rows of the controlled components (dim, nv)."""
        return self.contact.jacobian(robot)[self.components]

    def drift(self, robot) -> np.ndarray:
        """The contact's J̇v rows of the controlled components (dim,)."""
        return self.contact.terms(robot).drift[self.components]

    def error(self, robot):
        raise ConfigError(f"task {self.name!r} is a force task: it has no motion error (controllers read "
                          "its target)")

    def compiled_terms(self, robot) -> CompiledTerms | None:
        """The components, weights and wrench a controller reads (``target`` is
        ``wrench[components]``); None for a subclass that redefines ``target``."""
        if type(self).target is not ContactForceTask.target:
            return None
        return CompiledTerms(TERM_FORCE, -1, -1, 0, (self.components,), (self.weight, self.wrench))

    def validate(self, robot) -> None:
        """The contact is valid for ``robot`` (its frame exists, its rows have the right shapes)."""
        self.contact.validate(robot)

    def __repr__(self) -> str:
        return f"ContactForceTask({self.contact.name!r}, target={self.target}, priority={self.priority})"
