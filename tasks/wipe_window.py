"""wipe_window: walking with manipulation (the paper, V.E): hybrid motion/force control of a
hand on a window while walking.

The robot walks two steps (plus the closing step) to a wall, raises its right hand in front
of the window pane, brings the fingertips to the pane with low gains (section IV), makes the
contact, ramps the normal force to 20 N and wipes: the fingertips trace horizontal strokes on
the pane (0 -> +0.1 -> -0.1 -> 0 m: 0.4 m of path in 5 s) pressing 20 N. Then it side-steps
along the wall (two side steps of 0.1 m, four footsteps, the left foot leading) with the
hand pressing and sliding along with it, 0.2 m.

Design
------
* Hand contact: a :class:`~wbc.contacts.PlaneContact` on a hand with fingertip pads (a
  profile frame on them), else (``hand_contact = "point"``, chosen by ``"auto"``) a
  :class:`~wbc.contacts.PointContact` plus an orientation task, on the hand's tip frame
  (:func:`wbc.motion.ik.hand_tip_frame`): on Talos ``gripper_right_fingertips``, a profile
  frame on the plane of the three fingertip pads, centred between them, z axis from the tips
  back into the hand: with the fingers pointing at the wall (+x) its z is the pane's normal
  into the robot (−x); on a robot without such a frame, one at the hand frame's origin with its
  z axis back toward the wrist. The patch
  (``hand_patch``, 3 × 6 cm) lies inside the pads' support. The runner logs the hand at
  that frame (``log_hand_frames``): ``log.wrench['hand_right']`` is the true MuJoCo wrench of
  the pane on the hand, at the fingertips, in the contact frame, and
  ``log.planned['hand_right']`` the controller's contact set.
* Sliding: option (a) of the issue, a moving contact reference
  (:meth:`Contact.set_reference`): every step the contact's reference is the wiping path
  on the pane (tangential position, velocity, feed-forward acceleration), so the constraint
  is Jc q̈ + J̇c v = a_ref − kp e − kd (ė − v_ref) instead of a fixed placement. Along the
  normal the reference is the hand's own position (no position servo): the normal is force
  controlled, the plane motion controlled, the hybrid split. Chosen over a normal-only
  contact because it needs no new contact kind: both controllers, the internal-force code
  and the metrics work unchanged, and the model stays consistent (the contact moves where
  its reference says).
* Forces: a :class:`~wbc.tasks.ContactForceTask` sets the hand's whole wrench: the normal
  force (ramped to 20 N after the contact is made), the kinetic friction the sliding
  fingertips drag along, −μ_w f_n v̂ (μ_w the pane's friction, v̂ the reference sliding
  direction, smoothed near rest), and zero moments (the CoP at the fingertips' centre).
  Feet + hand are a redundant contact set: the analytic controller meets the targets with
  internal forces (null space of W), the QP adds them to its cost. The hand takes no part
  in the section V.A choice (``internal_force_choice = False``): with it, the feet's V.A
  axis pointed at the centroid of the other foot AND the hand, which freed the feet's yaw
  moments (measured ±100 N·m in the unclamped solution). The contact's model μ
  (``hand_mu``) is above the pane's: a sliding contact's tangential force is the friction
  it drags, not a stiction condition, and its cone must contain that target.
* Double support: the lighter foot's whole wrench is set too (its share of the feet's total
  force, no moment; ``_split``): left to the least-norm torque, the squeeze and the twist
  between the feet grew to tens of N and N·m on the foot about to lift off, the
  reaction-force control clamped them, and its correction (which does not keep force tasks)
  dropped the hand's force to 0 for up to 0.16 s at each foot transition.
* Balance: the CoM follows ZMP preview control of each walking plan (forward, then
  sideways), shifted forward by f_n z_hand / (m g) while pressing, so that the feet's centre
  of pressure stays where the plan puts it despite the push of the wall.
* Approach (section IV): the hand pose task brings the fingertips 4 cm in front of the pane
  at normal gains, then moves its target 5 mm past the surface with low position gains; the
  contact is made when the model's fingertips reach the pane (the wall's position is part
  of the scene, as the ground's is), with a ramp-up of its normal-force bound, then the
  force target ramps to 20 N. The arm's posture reference moves to an inverse-kinematics
  posture of the wiping pose.
* QP weights (the analytic controller meets force tasks exactly and keeps the posture in
  the null space, so none of them matters to it): hand wrench 0.1 /N², feet split 1e-4 /N²
  (a tie-break), posture 1e-2 (with the default 1e-3 the QP swung the free left arm by up to
  1.6 rad to fine-tune the contact wrenches, and it hit the wall).

Measuring the force: MuJoCo's soft contact model makes a SLIDING contact chatter. Its convex
relaxation of friction lifts the surfaces micrometres apart, so the per-step normal force
alternates between 0 and about twice its mean (a bare box pressed on a wall with a constant
20 N and dragged at 0.1 m/s, μ = 0.25: per-step RMS error 22 N around a mean of 20.00 N;
frictionless: 0). The force is therefore judged as a force sensor of 50 Hz bandwidth would
see it: its mean over the last ``force_window`` = 20 ms (the impulse over 20 steps). The
raw per-step figures are reported beside (``normal_force_rms_error_raw_n``,
``raw_zero_force_fraction``, ``raw_zero_force_longest_s``).

Relative to the robot (``scaled``; the numbers written are Talos's): the wall's distance is the
walked distance plus ``wall_gap``, which scales with the arm reach, as do the hand's lateral
place, the window's width and the wiping strokes; the hand's and the window's heights scale with
the shoulder height; the steps with the CoM height; every duration with the pendulum time
√(h/g); the forces (contact ramps, the pressing force, its RMS limit) with the body weight. A
robot without a right hand, or whose hand cannot reach the wiping point from the planned stance
(inverse kinematics missing it by more than ``reach_tol``), is refused at setup.

Success (MuJoCo): no fall and no body but the feet and the right hand touching anything;
normal-force RMS error ≤ 5 N while wiping (``normal_force_rms_error_n``); the normal force >
0 at every step of the wiping and side-stepping phases (the contact kept); ≥ 0.3 m traced by
the fingertips on the pane while wiping (``traced_distance_m``); both feet ≥ 80 % of the
planned 0.2 m along the wall.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from wbc.behaviour import Outcome, set_active
from wbc.contacts import PlaneContact, PointContact
from wbc.errors import BehaviourRefused, ConfigError
from wbc.humanoid import HumanoidBehaviour
from wbc.motion.forces import double_support_split, sliding_friction
from wbc.motion.gait import side_step_plan
from wbc.motion.ik import arm_joints, hand_tip_frame, reach_ik
from wbc.motion.measure import longest_run, path_length
from wbc.motion.pose import PoseMinJerk, linear6
from wbc.sim.props import Wall
from wbc.tasks import ContactForceTask, FrameTask
from wbc.trajectories import FootstepPlan, MinJerk, PiecewiseMinJerk, ZmpPreviewCoM

GRAVITY = 9.81
HAND_CONTACTS = ("auto", "plane", "point")


class WipeWindow(HumanoidBehaviour):
    name = "wipe_window"
    description = ("walk 2 steps to a wall, press the right fingertips on the window with 20 N while tracing 0.4 m "
                   "of strokes, then side-step 2 steps along the wall keeping the sliding contact")
    tags = ("quick", "manipulation", "locomotion", "force")

    scaled = {
        **{k: "time" for k in ("t_ss", "t_ds", "t_ds_initial", "t_ds_final", "t_raise", "raise_time",
                               "approach_time", "t_make_latest", "force_delay", "force_ramp", "t_wipe", "wipe_times",
                               "side_pause", "side_t_ss", "side_t_ds", "side_t_ds_initial", "side_t_ds_final",
                               "t_hold")},
        **{k: "length" for k in ("step_length", "swing_height", "side_step")},
        **{k: "reach" for k in ("wall_gap", "window_y", "window_width", "hand_y", "pre_gap", "approach_depth",
                                "contact_tol", "wipe_offsets", "min_trace", "reach_tol")},
        **{k: "shoulder" for k in ("window_z", "window_height", "hand_z")},
        **{k: "force" for k in ("ramp_force", "hand_ramp_force", "normal_force", "force_rms_limit")},
    }
    # scene (Talos's numbers, scaled to the robot by ``scaled``)
    wall_gap = 0.48  # the wall's front face this far ahead of the walked distance [m] (Talos: x = 0.78 m)
    window_y, window_z = -0.15, 1.05  # window centre [m]
    window_width, window_height = 1.1, 0.5  # [m]
    window_friction = 0.2
    # forward walk
    n_steps = 2
    step_length = 0.15
    t_ss = 0.6
    t_ds = 0.25
    t_ds_initial = 0.7
    t_ds_final = 0.6
    swing_height = 0.05
    transition = 0.1
    ramp_force = 1000.0
    foot_kp = 400.0
    approach_fraction = 0.3
    approach_kp = 40.0
    # hand
    hand_side = "right"  # the hand whose tip frame (``hand_frame``, set at setup) wipes
    hand_y = -0.25  # wiping centre on the pane [m]
    hand_z = 1.05
    t_raise, raise_time = 3.0, 1.5  # to the pre-contact pose
    pre_gap = 0.04  # [m] in front of the pane at the end of the raise
    approach_time = 1.2
    approach_depth = 0.005  # the low-gain target this far past the surface [m]
    approach_kp_hand = 25.0
    hand_kp = 100.0
    hand_rot_kp = 100.0
    contact_tol = 0.002  # fingertips within this of the pane: the contact is made [m]
    t_make_latest = 5.6  # the contact is made by then at the latest [s]
    hand_contact_kp = 100.0
    hand_contact_kd = 20.0
    hand_mu = 0.6  # model μ of the sliding contact (> the pane's; see the docstring)
    # "plane" (the three fingertips flat on the pane), "point", or "auto": "plane" on a hand whose
    # profile fixes a fingertip-pad frame (Talos), else "point" (see fit_to_robot)
    hand_contact = "auto"
    hand_patch = (0.03, 0.06)  # plane contact l_x × l_y [m], inside the fingertips' support
    hand_mu_torsion = 0.02  # [m]
    hand_ramp_force = 60.0  # the normal-force bound ramps 0 -> this over ``transition``, then off [N]
    force_delay, force_ramp = 0.1, 0.5
    normal_force = 20.0
    hand_force_weight = 0.1  # [1/N²] QP cost weight of the hand wrench task (analytic: exact)
    posture_weight = 1e-2  # QP cost weight of the posture (default 1e-3)
    split_weight = 1e-4  # [1/N²] QP cost weight of the feet's split (a tie-break; analytic: exact)
    friction_v0 = 0.02  # [m/s] smoothing of the friction direction near zero speed
    friction_feedforward = True
    # wiping: horizontal strokes (offsets along y [m]) at these times after t_wipe
    t_wipe = 6.3
    wipe_offsets = (0.0, 0.1, -0.1, 0.0)
    wipe_times = (0.0, 1.25, 3.75, 5.0)
    # side steps (along +y, the left foot leading)
    side_pause = 0.3
    n_side = 2
    side_step = 0.1
    side_t_ss = 0.7
    side_t_ds = 0.3
    side_t_ds_initial = 0.8
    side_t_ds_final = 0.7
    t_hold = 0.5
    # success thresholds
    force_rms_limit = 5.0
    force_window = 0.02  # [s] averaging window of the measured normal force (see evaluate)
    min_trace = 0.3
    side_fraction = 0.8
    reach_tol = 0.005  # refused when the wiping pose's inverse kinematics misses by more [m]

    def __init_subclass__(cls, **kw) -> None:
        super().__init_subclass__(**kw)
        if "duration" not in cls.__dict__:  # a variant's timeline sets its duration
            cls.duration = cls.timeline(cls)["end"]  # type: ignore[arg-type]

    # ------------------------------------------------------------------ timeline
    def timeline(self) -> dict[str, float]:
        """The phases' start and end times [s] (of the class: Talos's)."""
        t_wipe_end = self.t_wipe + self.wipe_times[-1]
        t_side = t_wipe_end + self.side_pause
        n = 2 * self.n_side
        t_side_end = (t_side + self.side_t_ds_initial + n * self.side_t_ss + (n - 1) * self.side_t_ds
                      + self.side_t_ds_final)
        return {"wipe": self.t_wipe, "wipe_end": t_wipe_end, "side": t_side, "side_end": t_side_end,
                "end": t_side_end + self.t_hold}

    # ------------------------------------------------------------------ the robot
    def fit_to_robot(self) -> None:
        """The scaled constants (``scaled``), the wall's place, and the wiping hand's tip frame;
        a robot without that hand is refused."""
        r = self.robot
        if self.hand_side not in (r.profile.hands if r.profile else {}):
            raise BehaviourRefused(f"wipe_window: {r.name} has no {self.hand_side} hand")
        super().fit_to_robot()
        self.wall_x = self.n_steps * self.step_length + self.wall_gap  # front face of the wall [m]
        self.window_center = (self.window_y, self.window_z)
        self.window_size = (self.window_width, self.window_height)
        self.hand_frame = hand_tip_frame(r, self.hand_side)
        if self.hand_contact not in HAND_CONTACTS:
            raise ConfigError(f"wipe_window: hand_contact must be one of {HAND_CONTACTS}, got {self.hand_contact!r}")
        if self.hand_contact == "auto":
            # a hand without a pad frame presses with whatever its collision geometry offers at
            # the hand frame (g1: the wrist link's mesh; its rubber hand has none): a point or an
            # edge, no patch; a plane contact would promise moments the pane does not give, and
            # the 5 N·m wrist, its rotation held by nothing, wound the arm to its joint limits
            self.hand_contact = "plane" if self.hand_frame in {f.name for f in r.profile.extra_frames} else "point"
        r.update(r.q, r.v)  # a frame added renews the model's data
        self.log_hand_frames = {self.hand_side: self.hand_frame}
        self.duration = self.timeline()["end"]

    # ------------------------------------------------------------------ scene
    def props(self) -> list:
        return [Wall(x=self.wall_x, window_center=self.window_center, window_size=self.window_size,
                     friction=self.window_friction, window_friction=self.window_friction)]

    def contact_frames(self) -> list[str]:
        return [*super().contact_frames(), self.hand_frame]

    def logged_frames(self) -> dict[str, str]:
        return {**super().logged_frames(), **{f"hand_{k}": f for k, f in self.log_hand_frames.items()}}

    # ------------------------------------------------------------------ build
    def build(self) -> None:
        r = self.robot
        tl = self.timeline()
        self.tl = tl
        self.schedule.transition = self.transition
        for c in self.feet.values():
            c.ramp_force = self.ramp_force
        self.mass = float(sum(I.mass for I in r.model.inertias))
        sl, sr = self.sole0["left"].translation.copy(), self.sole0["right"].translation.copy()
        width = float(sl[1] - sr[1])
        ground = 0.5 * (sl[2] + sr[2])
        self.com_height = float(self.com0[2] - ground)
        # forward walk
        self.plan_a = FootstepPlan.straight(
            self.n_steps, self.step_length, width, self.t_ss, self.t_ds, first_side="right", start_left=sl,
            start_right=sr, t0=0.0, t_ds_initial=self.t_ds_initial, t_ds_final=self.t_ds_final)
        self.com_a = ZmpPreviewCoM(self.plan_a, self.com_height, 1e-3, com0=self.com0[:2])
        # side steps along +y: left leads, right follows, n_side times
        fl, fr = self.plan_a.final_left.copy(), self.plan_a.final_right.copy()
        self.plan_b = side_step_plan(self.n_side, self.side_step, self.side_t_ss, self.side_t_ds, fl, fr, tl["side"],
                                     self.side_t_ds_initial, self.side_t_ds_final, lead="left")
        com_a_end = np.asarray(self.com_a(tl["side"])[0]).copy()
        self.com_b = ZmpPreviewCoM(self.plan_b, self.com_height, 1e-3, com0=com_a_end)
        self.plans = (self.plan_a, self.plan_b)
        self.windows = self.schedule_footsteps(*self.plans)  # foot contact windows over both plans
        self.flat = pin.rpy.rpyToMatrix(0.0, 0.0, 0.0)
        # QP only (the analytic controller puts the posture in the null space, where its weight
        # plays no part): a posture weight above the default keeps the free arm from being
        # swung to fine-tune the contact wrenches
        self.posture_task.weight = np.full(self.posture_task.dim, self.posture_weight)
        # double support: the lighter foot's whole wrench is set (see _split)
        self.split_tasks = {
            side: ContactForceTask(self.feet[side], np.zeros(6), weight=self.split_weight, name=f"{side}_foot_split")
            for side in ("left", "right")
        }
        for ft in self.split_tasks.values():
            ft.active = False
            self.tasks.append(ft)
        # hand: contact, tasks, force task
        gains = dict(kp=self.hand_contact_kp, kd=self.hand_contact_kd, name="right_hand")
        if self.hand_contact == "plane":
            self.hand = PlaneContact(self.hand_frame, *self.hand_patch, mu=self.hand_mu,
                                     mu_torsion=self.hand_mu_torsion, **gains)
        else:
            self.hand = PointContact(self.hand_frame, mu=self.hand_mu, **gains)
        self.hand.ramp_force = self.hand_ramp_force
        # the force task sets the hand's whole wrench (forces; zero moments: the CoP at the
        # fingertips' centre); the section V.A choice stays between the feet
        self.hand.internal_force_choice = False
        self.hand_pose = FrameTask(self.hand_frame, "pose", kp=self.hand_kp, weight=1.0, name="hand_pose")
        self.hand_rot = FrameTask(self.hand_frame, "orientation", kp=self.hand_rot_kp, weight=0.1, name="hand_rot")
        self.hand_pose.active = self.hand_rot.active = False
        self._hand_rot_set = False  # whether hand_rot holds R_hand (set in contact, _hand)
        self.hand_force = ContactForceTask(self.hand, np.zeros(self.hand.dim), weight=self.hand_force_weight,
                                           name="hand_force")
        self.hand_force.active = False
        self.tasks.extend([self.hand_pose, self.hand_rot, self.hand_force])
        self.frame_refs[f"hand_{self.hand_side}"] = self.hand_pose
        self.normal = np.array([-1.0, 0.0, 0.0])  # the pane's normal into the robot
        # the wiping pose: arm posture reference by IK at the planned standing place
        q_stand = r.q_nominal.copy()
        q_stand[:2] += 0.5 * (fl[:2] + fr[:2]) - 0.5 * (sl[:2] + sr[:2])
        self.p_center = np.array([self.wall_x, self.hand_y, self.hand_z])
        names = r.joint_names
        arm = [names[i] for i in arm_joints(r, self.hand_side, self.hand_frame)]
        q_ik, self.R_hand = reach_ik(r, q_stand, self.hand_frame, self.p_center, self.normal, arm)
        miss = float(np.linalg.norm(_frame_position(r, q_ik, self.hand_frame) - self.p_center))
        if miss > self.reach_tol:
            raise BehaviourRefused(
                f"wipe_window: {r.name}'s {self.hand_side} hand cannot reach the window from the planned stance "
                f"(misses by {miss * 1e3:.0f} mm > {self.reach_tol * 1e3:.0f} mm)")
        self.arm_idx = np.array([names.index(j) for j in arm])
        self.arm_nominal = self.posture_task.ref_pos[self.arm_idx].copy()
        iq = np.array([r.model.joints[r.model.getJointId(j)].idx_q for j in arm])
        self.arm_wipe = q_ik[iq].copy()
        self.arm_traj = MinJerk(self.arm_nominal, self.arm_wipe, self.t_raise, self.raise_time)
        # wiping path on the pane (y offsets), and the side-step slide
        self.wipe = PiecewiseMinJerk(np.array(self.wipe_times) + tl["wipe"], np.array(self.wipe_offsets)[:, None])
        t_first = self.plan_b.steps[0].t_start
        self.slide = MinJerk(0.0, self.n_side * self.side_step, t_first, self.plan_b.steps[-1].t_end - t_first)
        self.p_pre = self.p_center + self.pre_gap * self.normal
        self.p_in = self.p_center - self.approach_depth * self.normal
        self.t_approach = self.t_raise + self.raise_time
        self._approach = PoseMinJerk(self.p_pre, self.R_hand, self.p_in, self.R_hand, self.t_approach,
                                      self.approach_time)
        self._raise = None  # built at t_raise from where the hand is
        self.t_contact: float | None = None
        self._force_traj = None

    # ------------------------------------------------------------------ references
    def _com(self, t: float) -> tuple[float, float]:
        """Set the CoM reference at t: the plan's, leaning into the wall while pressing; returns
        its acceleration (x, y) [m/s²]."""
        plan = self.com_a if t < self.tl["side"] else self.com_b
        cx, cy, vx, vy, ax, ay = plan.sample(t)
        self._plan_zmp = (plan.zmp_of(cx, ax), plan.zmp_of(cy, ay))  # the plan's ZMP at t, for the split
        # lean into the wall: the push f_n at height z_hand moves the CoP back by f_n z / (m g)
        fn, dfn, ddfn = self._fn(t)
        k = self.hand_z / (self.mass * GRAVITY)
        ax_lean = ax + k * ddfn
        self.set_com_xy(cx + k * fn, cy, vx + k * dfn, vy, ax_lean, ay)
        return ax_lean, ay

    def _fn(self, t: float):
        if self._force_traj is None:
            return 0.0, 0.0, 0.0
        f, df, ddf = self._force_traj(t)
        return float(f), float(df), float(ddf)

    def references(self, t: float) -> None:
        ax, ay = self._com(t)
        double = self._feet(t).swing is None
        self._hand(t)
        self._split(double, ax, ay)

    def _split(self, double: bool, ax: float, ay: float) -> None:
        """Double support (``double``: the plan's phase at t has no swing): the internal forces
        between the feet, set explicitly.

        The lighter foot (by the planned ZMP between the soles, as in the walk behaviour)
        carries its share of the feet's total force, m (c̈ + g) (c̈ = (ax, ay, 0) [m/s²]) minus
        the hand's target force, with no moment about its centre; the other foot takes the
        rest. Without it the squeeze along and the twist about the axis joining the feet are
        left to the least-norm torque, and with the hand pushing they grow to tens of N and
        N·m on the foot about to lift off: the reaction-force control then clamps them, and
        its correction (which does not keep the force tasks) drops the hand's force to 0.
        """
        side = None
        if double:
            r = self.robot
            zmp = self._plan_zmp  # the plan's zmp_at(t), from _com
            f = self.mass * np.array((ax, ay, GRAVITY))
            if self.hand_force.active:
                f = f - r.world_rotation(self.hand_frame) @ self.hand_force.wrench[:3]
            side, w = double_support_split(r, zmp, f)
            self.split_tasks[side].set_reference(w)
        for s, ft in self.split_tasks.items():
            set_active(ft, s == side)

    def _feet(self, t: float):
        """The swing foot of the plan at t (compliant approach); returns the plan's contact phase."""
        k = 0 if t < self.tl["side"] else 1
        return self.follow_footsteps(self.plans[k], t, self.flat, height=self.swing_height, key=k)

    def _hand(self, t: float) -> None:
        r = self.robot
        if t < self.t_raise:
            return
        # posture reference of the arm toward the wiping posture
        qa, dqa, ddqa = self.arm_traj(t)
        self.posture_task.ref_pos[self.arm_idx] = qa
        self.posture_task.ref_vel[self.arm_idx] = dqa
        self.posture_task.ref_acc[self.arm_idx] = ddqa
        p_now, R_now = r.world_position(self.hand_frame), r.world_rotation(self.hand_frame)  # this step's (views)
        if self.t_contact is None:
            if self._raise is None:
                self._raise = PoseMinJerk(p_now, R_now, self.p_pre, self.R_hand, self.t_raise, self.raise_time)
            reached = p_now @ -self.normal >= self.wall_x - self.contact_tol
            if t >= self.t_approach and (reached or t >= self.t_make_latest):
                self._make_contact(t)
            else:
                task = self.hand_pose
                task.active = True
                if t < self.t_approach:
                    p, R, v, a = self._raise(t)
                    kp = self.hand_kp
                else:  # section IV: low gains on approach
                    p, R, v, a = self._approach(t)
                    kp = self.approach_kp_hand
                kr = self.hand_rot_kp
                self.set_task_gains(task, (kp, kp, kp, kr, kr, kr))
                task.set_reference(pin.SE3(R, p), velocity=v, acceleration=a)
                return
        # in contact: moving contact reference, force targets (a point contact leaves the
        # rotations free: an orientation task holds them)
        self.hand_pose.active = False
        point = self.hand.kind == "point"
        self.hand_rot.active = point
        if not self._hand_rot_set:  # a constant reference: set once
            self.hand_rot.set_reference(self.R_hand)
            self._hand_rot_set = True
        p0 = self.p_touch
        dy_w, vy_w, ay_w = self.wipe(t)
        dy_s, vy_s, ay_s = self.slide(t)
        p_ref = p0 + np.array([0.0, float(dy_w[0]) + float(dy_s), 0.0])
        v_ref = np.array([0.0, float(vy_w[0]) + float(vy_s), 0.0])
        a_ref = np.array([0.0, float(ay_w[0]) + float(ay_s), 0.0])
        p_ref[0] = p_now[0]  # along the normal: force control, no position servo
        R_ref = R_now if point else self.R_hand
        self.hand.set_reference(pin.SE3(R_ref, p_ref), linear6(v_ref), linear6(a_ref))
        fn = self._fn(t)[0]
        f = np.zeros(self.hand.dim)
        f[2] = fn
        if self.friction_feedforward:
            ft_world = sliding_friction(v_ref, self.normal, self.window_friction, fn, self.friction_v0)
            f[:2] = (R_now.T @ ft_world)[:2]
        self.hand_force.set_reference(f)
        self.hand_force.active = True

    def _make_contact(self, t: float) -> None:
        self.t_contact = t
        self.schedule.add(self.hand, t)
        M = self.robot.placement(self.hand_frame)
        self.p_touch = np.array([self.wall_x, M.translation[1], M.translation[2]])
        self._force_traj = MinJerk(0.0, self.normal_force, t + self.force_delay, self.force_ramp)

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, log) -> Outcome:
        out = super().evaluate(log)
        m = out.metrics
        key = f"hand_{self.hand_side}"
        tl = self.tl
        if log.n == 0:
            return Outcome(False, out.failure or "no step recorded", m)
        # true normal force of the pane on the hand: world force along the pane's normal
        f_world = np.einsum("nij,nj->ni", log.rot[key], log.wrench[key][:, :3])
        fn_raw = f_world @ self.normal
        # MuJoCo's soft contact model makes a SLIDING contact chatter: its convex relaxation
        # of friction lifts the surfaces apart by micrometres, so the per-step force
        # alternates between 0 and about twice its mean (measured on a bare box pressed with
        # a constant 20 N and dragged at 0.1 m/s: per-step RMS error 22 N, mean 20.00 N). The
        # force is judged at a sensor's bandwidth: its mean over the last ``force_window``
        # (the impulse over 20 steps / 20 ms); the raw per-step figures are reported too.
        n_win = max(1, int(round(self.force_window / log.dt)))
        fn = np.convolve(fn_raw, np.ones(n_win) / n_win)[: len(fn_raw)]
        t = log.t
        wiping = (t >= tl["wipe"]) & (t < tl["wipe_end"])
        side = (t >= tl["side"]) & (t < tl["side_end"])
        kept = (t >= tl["wipe"]) & (t < tl["side_end"])
        m["t_contact_s"] = self.t_contact
        if wiping.any():
            err = fn[wiping] - self.normal_force
            m["normal_force_rms_error_n"] = float(np.sqrt(np.mean(err**2)))
            m["normal_force_max_error_n"] = float(np.max(np.abs(err)))
            m["normal_force_rms_error_raw_n"] = float(np.sqrt(np.mean((fn_raw[wiping] - self.normal_force) ** 2)))
            m["normal_force_mean_n"] = float(np.mean(fn_raw[wiping]))
            m["traced_distance_m"] = path_length(log.pos[key][wiping][:, 1:], 10)
        else:
            m["normal_force_rms_error_n"] = math.nan
            m["traced_distance_m"] = 0.0
        if side.any():
            m["normal_force_rms_error_side_n"] = float(np.sqrt(np.mean((fn[side] - self.normal_force) ** 2)))
            m["slide_distance_m"] = path_length(log.pos[key][side][:, 1:], 10)
        if kept.any():
            m["normal_force_min_n"] = float(fn[kept].min())
            m["contact_lost_steps"] = int(np.count_nonzero(~(fn[kept] > 0)))
            m["raw_zero_force_fraction"] = float(np.mean(~(fn_raw[kept] > 0)))
            m["raw_zero_force_longest_s"] = longest_run(~(fn_raw[kept] > 0)) * log.dt
            expected_steps = int(round((tl["side_end"] - tl["wipe"]) / log.dt))
            m["contact_phase_complete"] = bool(np.count_nonzero(kept) >= expected_steps - 1)
        lateral = {s: float(log.pos[f"foot_{s}"][-1, 1] - log.pos[f"foot_{s}"][0, 1]) for s in ("left", "right")}
        m["side_step_min_m"] = min(lateral.values())
        m["side_step_planned_m"] = self.n_side * self.side_step
        m["walk_forward_m"] = float(min(log.pos[f"foot_{s}"][-1, 0] - log.pos[f"foot_{s}"][0, 0]
                                        for s in ("left", "right")))
        if not out.success:
            return out
        fails = []
        if self.t_contact is None or not m.get("contact_phase_complete", False):
            fails.append("the hand contact phase was not completed")
        else:
            if not m["normal_force_rms_error_n"] <= self.force_rms_limit:
                fails.append(f"normal-force RMS error {m['normal_force_rms_error_n']:.2f} N > "
                             f"{round(self.force_rms_limit, 3)} N")
            if m["contact_lost_steps"]:
                i = int(np.flatnonzero(kept & ~(fn > 0))[0])
                fails.append(f"hand contact lost ({m['contact_lost_steps']} steps, first at t = {t[i]:.3f} s)")
            if m["traced_distance_m"] < self.min_trace:
                fails.append(f"traced {m['traced_distance_m']:.3f} m < {round(self.min_trace, 3)} m")
        if m["side_step_min_m"] < self.side_fraction * m["side_step_planned_m"]:
            fails.append(f"side-stepped only {m['side_step_min_m']:.3f} m of {m['side_step_planned_m']:.2f} m")
        if fails:
            out.success, out.failure = False, "; ".join(fails)
        return out



def _frame_position(robot, q: np.ndarray, frame: str) -> np.ndarray:
    """(3,) world position [m] of ``frame`` at configuration q (the robot model's state untouched)."""
    d = robot.model.createData()
    pin.framesForwardKinematics(robot.model, d, q)
    return d.oMf[robot.frame_id(frame)].translation.copy()


WipeWindow.duration = WipeWindow.timeline(WipeWindow)["end"]  # type: ignore[arg-type]  # Talos's timeline
