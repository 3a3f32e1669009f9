"""Building blocks shared by the humanoid behaviours: foot contacts, the usual tasks, the swing foot.

The paper's walking set (section V.B): the centre of mass, the orientation of the torso
(chest) and pelvis (hip), the swing foot, with a low-gain posture in the null space. The feet
and frames come from the robot's profile (``robot.foot(side)``, ``robot.profile.torso``).

Written relative to the robot: a behaviour's class constants are Talos's numbers, and those it
names in ``scaled`` (attribute -> kind of :data:`wbc.body_size.SCALES`) are scaled, on the
instance, to the robot's size (:class:`wbc.body_size.BodySize`, ``self.size``) before
:meth:`~wbc.behaviour.Behaviour.setup`: on Talos each stays the number written. A
footstep plan is scheduled as contact windows (:meth:`HumanoidBehaviour.schedule_footsteps`) and
its swings followed by the feet's pose tasks (:meth:`HumanoidBehaviour.follow_footsteps`), with
the compliant approach of section IV (:meth:`HumanoidBehaviour.swing_position_kp`).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from .behaviour import Behaviour, Outcome, set_active
from .body_size import BodySize, body_size
from .contacts import PlaneContact
from .errors import BehaviourRefused
from .tasks import ComTask, FrameTask, PostureTask
from .trajectories import SwingTrajectory, swing_trajectory


class HumanoidBehaviour(Behaviour):
    """A behaviour on two feet: sole plane contacts, CoM, torso/pelvis orientation, feet, posture.

    Class attributes set the gains; subclasses schedule contacts and references. ``scaled``
    names the class constants (Talos's values) that :meth:`fit_to_robot` scales to the robot;
    a subclass's table adds to its bases'.
    """

    #: attribute -> scaling kind (wbc.body_size.SCALES); merged along the class hierarchy
    scaled: dict[str, str] = {"transition": "time", "sole_torsion": "length"}

    com_kp = 100.0
    torso_kp = 100.0
    foot_kp = 400.0
    posture_kp = 10.0
    approach_fraction = 0.3  # last fraction of a swing with the lowered position gain (section IV)
    approach_kp = 40.0  # the swing foot's position gain at touch-down [1/s²]
    contact_kp = 100.0
    contact_kd = 20.0
    transition = 0.1  # contact make/break ramps [s]
    sole_torsion = 0.01  # the soles' torsional friction μ' [m]

    def fit_to_robot(self) -> None:
        """``self.size`` (the :class:`~wbc.body_size.BodySize` of ``self.size_of``, the robot by
        default), and every constant named in the ``scaled`` tables set on the instance to its
        class value (Talos's) scaled to it. A robot without a stance within its joint limits
        (``description.stance``) is refused, and so is a robot without hands by a behaviour
        whose constants scale with the reach."""
        if self.robot.description.stance:
            raise BehaviourRefused(f"{self.name}: {self.robot.name} {self.robot.description.stance}")
        self.size: BodySize = body_size(self.size_of)
        table = self.scaled_constants()
        if not self.size.has_arms and {"reach", "shoulder"} & set(table.values()):
            raise BehaviourRefused(f"{self.name}: {self.robot.name} has no hands (its constants scale with the reach)")
        for name, kind in table.items():
            setattr(self, name, self.size.scale(getattr(type(self), name), kind))

    @classmethod
    def scaled_constants(cls) -> dict[str, str]:
        """The ``scaled`` tables of the class and its bases merged (the subclass's entries win)."""
        out: dict[str, str] = {}
        for c in reversed(cls.__mro__):
            out.update(c.__dict__.get("scaled", {}))
        return out

    def setup(self) -> None:
        r = self.robot
        lx, ly = r.sole_size
        self.schedule.transition = self.transition
        self.feet = {
            side: PlaneContact(
                r.foot(side), lx, ly, mu=self.mu, mu_torsion=self.sole_torsion, kp=self.contact_kp, kd=self.contact_kd,
                name=f"{side}_foot",
            )
            for side in ("left", "right")
        }
        self.com_task = ComTask(kp=self.com_kp, name="com")
        self.com_task.set_reference(r.com.copy())  # (r.com is overwritten at each update)
        self.torso_task = FrameTask(r.profile.torso, "orientation", kp=self.torso_kp, weight=0.1, name="torso")
        self.torso_task.set_reference(r.placement(r.profile.torso))
        root = r.base_frame
        self.pelvis_task = FrameTask(root, "orientation", kp=self.torso_kp, weight=0.1, name="pelvis")
        self.pelvis_task.set_reference(pin_se3_identity_like(r.placement(root)))
        self.foot_tasks = {
            side: FrameTask(r.foot(side), "pose", kp=self.foot_kp, weight=1.0, name=f"{side}_foot_task")
            for side in ("left", "right")
        }
        for side, task in self.foot_tasks.items():
            task.set_reference(r.placement(r.foot(side)))
            task.active = False
        self.posture_task = PostureTask(r, kp=self.posture_kp)
        self.tasks = [self.com_task, self.torso_task, self.pelvis_task, *self.foot_tasks.values(), self.posture_task]
        self.frame_refs = {f"foot_{s}": t for s, t in self.foot_tasks.items()}
        self.com0 = r.com.copy()
        self.sole0 = {s: r.placement(r.foot(s)) for s in ("left", "right")}
        # the swing under way (follow_footsteps): its (plan key, step index) and trajectory
        self._swing_key: tuple[object, int] | None = None
        self._swing: SwingTrajectory | None = None
        self.build()

    def build(self) -> None:
        """Subclasses: add contact windows and trajectories."""

    def schedule_footsteps(self, *plans) -> dict[str, list[tuple[float, float]]]:
        """Add the feet's contact windows of footstep plans to the schedule; return them.

        Each foot is in contact from t = 0 to its first lift-off, then from each touch-down
        to its next lift-off; the last window stays open. The initial contacts are loaded at
        once, every later one is made with the schedule's ramp (section IV).
        """
        windows: dict[str, list[tuple[float, float]]] = {"left": [], "right": []}
        make = {"left": 0.0, "right": 0.0}
        for plan in plans:
            for st in plan.steps:
                windows[st.side].append((make[st.side], st.t_start))
                make[st.side] = st.t_end
        for side in ("left", "right"):
            windows[side].append((make[side], math.inf))
            for k, (t0, t1) in enumerate(windows[side]):
                self.schedule.add(self.feet[side], t0, t1, ramp_in=k > 0)
        return windows

    def swing_position_kp(self, s: float) -> float:
        """The swing foot's position gain at swing phase s in [0, 1]: ``foot_kp``, falling
        smoothly (smoothstep) to ``approach_kp`` over the last ``approach_fraction`` of the
        swing, so the foot approaches the ground compliantly (section IV)."""
        s0 = 1.0 - self.approach_fraction
        if s <= s0:
            return self.foot_kp
        w = min(1.0, (s - s0) / max(self.approach_fraction, 1e-9))
        w = w * w * (3.0 - 2.0 * w)
        return (1.0 - w) * self.foot_kp + w * self.approach_kp

    def track_swing(self, task, trajectory, t: float, t_start: float, t_end: float, rotation,
                    rot_kp: float | None = None) -> None:
        """Point the swing foot's pose task along ``trajectory`` (a
        :class:`~wbc.trajectories.Trajectory`: t -> position, velocity, acceleration) at time t,
        holding ``rotation`` (:meth:`wbc.tasks.FrameTask.follow`): the position gain follows
        :meth:`swing_position_kp` over [t_start, t_end] (compliant approach), the rotation
        gain is ``rot_kp`` (default ``foot_kp``)."""
        kp = self.swing_position_kp((t - t_start) / (t_end - t_start))
        kr = self.foot_kp if rot_kp is None else rot_kp
        self.set_task_gains(task, (kp, kp, kp, kr, kr, kr))
        task.follow(trajectory, t, rotation)

    def follow_footsteps(self, plan, t: float, rotation, *, height: float, key=0, rot_kp: float | None = None,
                         depth: float = 0.0):
        """Drive the swing foot of footstep ``plan`` at time t; returns the plan's contact phase.

        At each lift-off (a new step of the plan, ``key`` telling plans apart) the swing runs
        from where the foot is (the robot model's sole placement) to the planned foothold,
        ``depth`` [m] below it, with apex ``height`` [m] (:func:`wbc.trajectories.swing_trajectory`);
        :meth:`track_swing` points the foot's pose task along it, holding ``rotation``. Feet
        not swinging have their pose task off.
        """
        ph = plan.phase(t)
        for side in ("left", "right"):
            if side != ph.swing:
                self.set_swing(side, False)
        if ph.swing is None:
            self._swing_key = None
            return ph
        side, i = ph.swing, ph.step_index
        if (key, i) != self._swing_key:
            st = plan.steps[i]
            p0 = self.robot.placement(self.robot.foot(side)).translation.copy()
            target = np.array(st.position, dtype=float)
            target[2] -= depth
            self._swing = swing_trajectory(p0, target, st.t_start, st.duration, height)
            self._swing_key = (key, i)
            self.set_swing(side, True)
        self.track_swing(self.foot_tasks[side], self._swing, t, ph.t_start, ph.t_end, rotation, rot_kp=rot_kp)
        return ph

    def set_swing(self, side: str, active: bool) -> None:
        """Switch the foot's pose task on (a swing) or off."""
        set_active(self.foot_tasks[side], active)

    def set_com_xy(self, cx: float, cy: float, vx: float, vy: float, ax: float, ay: float) -> None:
        """The CoM task's reference in x-y: at (cx, cy) [m], moving at (vx, vy) [m/s] and (ax, ay)
        [m/s²] (floats, e.g. a plan's :meth:`~wbc.trajectories.ZmpPreviewCoM.sample`); z as it is
        (setup's: the start height, at rest). Written into the task's own reference arrays, in
        place as its ``set_reference`` stores them (its revision stays): six numbers, no checks."""
        task = self.com_task
        assert task is not None  # (setup made it)
        p, v, a = task.ref_pos, task.ref_vel, task.ref_acc
        p[0], p[1], v[0], v[1], a[0], a[1] = cx, cy, vx, vy, ax, ay

    def track_com(self, traj, t: float) -> None:
        """The CoM task's reference at time t from ``traj`` (a :class:`~wbc.trajectories.Trajectory`
        of (3,) samples [m, m/s, m/s²]), written in place (:meth:`wbc.tasks.ComTask.follow`)."""
        task = self.com_task
        assert task is not None  # (setup made it)
        task.follow(traj, t)

    def evaluate(self, log) -> Outcome:
        if log.fell:
            return Outcome(False, f"fell at t = {log.t_fall:.2f} s")
        if log.other_ground_contact.any():
            i = int(np.argmax(log.other_ground_contact))
            return Outcome(False, f"a body other than the feet touched the ground at t = {log.t[i]:.2f} s")
        return Outcome(True)


def pin_se3_identity_like(M):
    """An upright (yaw-only) copy of placement M: the pelvis reference keeps its heading."""
    R = M.rotation
    yaw = np.arctan2(R[1, 0], R[0, 0])
    return pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, yaw), M.translation.copy())
