"""walk: straight walking on flat ground (the paper, V.B).

Ten forward steps (plus one closing step that brings the feet side by side) along +x.
The gait cycle is designed first (``FootstepPlan.straight``: footholds and timing), the CoM
motion is then composed from it by ZMP preview control of the cart-table model (Kajita et
al. 2003, ``ZmpPreviewCoM``) at the CoM height of the nominal posture, so that in double
support the CoM moves toward the next support foot and in single support it already
moves toward the next one, as the paper describes.

Control variables (the paper's walking set): the CoM position, the torso (chest) and
pelvis (hip) orientations, and in single support the swing foot pose (``swing_trajectory``
from the foot's lift-off placement to the planned foothold); a low-gain posture in the null
space. A robot without an upper body has one trunk task, the pelvis's roll and pitch: its
yaw turns to answer the swing leg's yaw reaction (:meth:`Walk._pelvis_turns`). Contact
transitions (section IV): the swing foot's contact is broken with a
ramp-down of its normal-force bound over ``transition`` before lift-off and made with a
ramp-up of the same length after touch-down; the swing foot's position gains are lowered
over the last part of the swing so that it approaches the ground compliantly.

Double support leaves the split of the horizontal force between the feet free (an internal
force: it moves nothing). Left to the controllers' default choice (least torque / the
section V.A moments), the feet squeeze each other and the unloading foot carried up to
μ f_z of tangential force before lift-off (true friction ratio 1.0, 2 mm slip with the
analytic controller, 6 mm with the QP). A contact-force task (the paper's V.E force
control, ``ContactForceTask``, in the internal-force space) therefore asks the less
loaded foot for the share of m c̈ that matches its planned share of the load.

Timing (Talos): 0.7 s initial double support, 11 swings of 0.6 s, 10 double supports of
0.25 s, 0.6 s final double support: 10.4 s at 1 kHz. Change the gait attributes in a subclass;
the instance's ``duration`` follows them (:meth:`Walk.gait_duration`).

Relative to the robot (``scaled``): the numbers below are Talos's; on another robot the step
length, swing height, touch-down depth and the distance thresholds scale with the CoM height,
the gait's timing with the pendulum time √(h/g), the contact ramp's force with the body weight.

Success (measured in MuJoCo): no fall (base above 70 % of its nominal height, no body but
the feet on the ground), every planned step completed (foot on the ground, within
``foothold_tol`` of its foothold), at least ``min_distance`` travelled by the base, the
base at the end within ``path_tol`` of the planned path, and no stance foot slipping more
than ``slip_limit``.
"""

from __future__ import annotations

import numpy as np

from wbc.behaviour import Outcome, set_active
from wbc.humanoid import HumanoidBehaviour, pin_se3_identity_like
from wbc.motion.forces import double_support_split
from wbc.tasks import ContactForceTask, FrameTask
from wbc.trajectories import FootstepPlan, ZmpPreviewCoM

MIN_FZ = 5.0  # [N] a true normal force above this counts as loaded (as wbc.metrics)


class Walk(HumanoidBehaviour):
    name = "walk"
    description = "10 forward steps of 0.16 m (1.6 m) on flat ground; CoM by ZMP preview; ramped contact changes"
    tags = ("quick", "locomotion")

    scaled = {
        "step_length": "length", "swing_height": "length", "touchdown_depth": "length", "min_distance": "length",
        "path_tol": "length", "slip_limit": "length", "foothold_tol": "length",
        "t_ss": "time", "t_ds": "time", "t_ds_initial": "time", "t_ds_final": "time", "ramp_force": "force",
    }
    # gait (seconds, metres; Talos's numbers, scaled to the robot by ``scaled``)
    n_steps = 10
    step_length = 0.16
    t_ss = 0.6
    t_ds = 0.25
    t_ds_initial = 0.7
    t_ds_final = 0.6
    swing_height = 0.05
    first_side = "right"
    transition = 0.1  # contact make/break ramp [s]
    ramp_force = 1000.0  # normal-force bound at full ramp [N] (the robot weighs 885 N)
    # swing-foot gains: position kp lowered over the last ``approach_fraction`` of the swing
    foot_kp = 400.0
    foot_rot_kp = 400.0
    approach_fraction = 0.3
    approach_kp = 40.0
    touchdown_depth = 0.0  # [m] the swing target this far below the foothold (0: on it)
    # double support: ask the less loaded foot for the share of the horizontal force that
    # matches its share of the load (no tangential "squeeze" between the feet)
    tangential_split = True
    tangential_weight = 1e-2  # [1/N²] (QP cost weight)
    # success thresholds
    min_distance = 1.5
    path_tol = 0.1
    slip_limit = 0.01
    foothold_tol = 0.05

    def gait_duration(self) -> float:
        """The run's length [s]: the gait's double supports and swings (of the class: Talos's)."""
        return self.t_ds_initial + (self.n_steps + 1) * self.t_ss + self.n_steps * self.t_ds + self.t_ds_final

    def build(self) -> None:
        r = self.robot
        self.duration = self.gait_duration()
        if r.profile.torso == r.base_frame:
            self._pelvis_turns()
        self.schedule.transition = self.transition
        for c in self.feet.values():
            c.ramp_force = self.ramp_force
        sl, sr = self.sole0["left"].translation.copy(), self.sole0["right"].translation.copy()
        width = float(sl[1] - sr[1])
        self.plan = FootstepPlan.straight(
            self.n_steps, self.step_length, width, self.t_ss, self.t_ds, first_side=self.first_side,
            start_left=sl, start_right=sr, t0=0.0, t_ds_initial=self.t_ds_initial, t_ds_final=self.t_ds_final,
        )
        ground = 0.5 * (sl[2] + sr[2])
        self.com_height = float(self.com0[2] - ground)
        self.com_plan = ZmpPreviewCoM(self.plan, self.com_height, 1e-3, com0=self.com0[:2])
        self.windows = self.schedule_footsteps(self.plan)
        # swing: the foot lands flat, heading +x
        self.flat = np.eye(3)
        self.base0 = r.q_nominal[:3].copy()
        self.mass = float(sum(I.mass for I in r.model.inertias))
        self.split_tasks = {
            side: ContactForceTask(self.feet[side], np.zeros(6), components=[0, 1], weight=self.tangential_weight,
                                   name=f"{side}_foot_tangential")
            for side in ("left", "right")
        }
        for ft in self.split_tasks.values():
            ft.active = False
        if self.tangential_split:
            self.tasks.extend(self.split_tasks.values())
        self.com_plan_xy0 = np.asarray(self.com_plan(0.0)[0]).copy()

    def _pelvis_turns(self) -> None:
        """A robot without an upper body (its torso frame is the base): one trunk task, the
        pelvis's roll and pitch; its yaw is left to the posture task. The swing leg's yaw
        reaction can exceed what the stance sole's torsional friction (μ' f_z) gives, and
        only the pelvis can turn to answer it; held in yaw as well, the trunk's weighted
        orientation error went into roll instead (the QP controller on talos_legs: roll 3° in
        the second swing, a fall in the fourth)."""
        i = self.tasks.index(self.pelvis_task)
        self.pelvis_task = FrameTask(self.robot.base_frame, "orientation", axes="xy", kp=self.torso_kp, weight=0.1,
                                     name="pelvis")
        self.pelvis_task.set_reference(pin_se3_identity_like(self.robot.placement(self.robot.base_frame)))
        self.tasks[i] = self.pelvis_task
        self.tasks.remove(self.torso_task)
        self.torso_task = self.pelvis_task

    # ------------------------------------------------------------------ references
    def references(self, t: float) -> None:
        cx, cy, vx, vy, ax, ay = self.com_plan.sample(t)
        self.set_com_xy(cx, cy, vx, vy, ax, ay)
        # the swing foot: from where it lifts off to the planned foothold, compliant approach (section IV)
        ph = self.follow_footsteps(self.plan, t, self.flat, height=self.swing_height, rot_kp=self.foot_rot_kp,
                                   depth=self.touchdown_depth)
        if ph.swing is None:
            if self.tangential_split:
                plan = self.com_plan
                self._split((plan.zmp_of(cx, ax), plan.zmp_of(cy, ay)), ax, ay)
        else:
            for ft in self.split_tasks.values():
                set_active(ft, False)

    def _split(self, zmp, ax: float, ay: float) -> None:
        """Tangential-force target in double support: the less loaded foot carries the share of
        m c̈ (c̈ = (ax, ay) [m/s²]) that its planned share of the load (the planned ZMP (x, y) [m]
        between the soles) gives it; the other foot takes the rest
        (:func:`wbc.motion.forces.double_support_split`)."""
        f = self.mass * np.array((ax, ay, 9.81))
        side, w = double_support_split(self.robot, zmp, f)
        ft = self.split_tasks[side]
        ft.set_reference(w)
        set_active(ft, True)
        set_active(self.split_tasks["left" if side == "right" else "right"], False)

    # ------------------------------------------------------------------ evaluation
    def planned_base_xy(self, t: float) -> np.ndarray:
        """The base's planned horizontal position at t: the start base moved with the planned CoM."""
        return self.base0[:2] + (np.asarray(self.com_plan(t)[0]) - self.com_plan_xy0)

    def evaluate(self, log) -> Outcome:
        out = super().evaluate(log)
        m = out.metrics
        n = log.n
        if n == 0:
            return Outcome(False, out.failure or "no step recorded", m)
        t_last = float(log.t[-1])
        base = log.q[:, :3]
        m["distance_m"] = float(base[-1, 0] - base[0, 0])
        m["planned_distance_m"] = float(self.n_steps * self.step_length)
        dev = base[-1, :2] - self.planned_base_xy(t_last)
        m["path_deviation_m"] = float(np.linalg.norm(dev))
        m["path_lateral_deviation_m"] = float(abs(dev[1]))
        # steps: a step is completed when its foot carries load (true contact, fz > MIN_FZ)
        # before its contact window closes, within foothold_tol of the planned foothold
        done = 0
        lengths = []
        nxt = {side: iter(w[1:]) for side, w in self.windows.items()}
        for i, st in enumerate(self.plan.steps):
            key = f"foot_{st.side}"
            other = f"foot_{'left' if st.side == 'right' else 'right'}"
            t0, t1 = next(nxt[st.side])
            loaded = (log.t >= t0) & (log.t < t1) & log.touch[key] & (log.wrench[key][:, 2] > MIN_FZ)
            idx = np.flatnonzero(loaded)
            if not idx.size:
                break
            k = int(idx[0])
            if float(np.linalg.norm(log.pos[key][k, :2] - np.asarray(st.position)[:2])) > self.foothold_tol:
                break
            done += 1
            if i < self.n_steps:
                lengths.append(float(log.pos[key][k, 0] - log.pos[other][k, 0]))
        m["steps_completed"] = done
        m["steps_planned"] = len(self.plan.steps)
        m["step_length_min_m"] = float(min(lengths)) if lengths else 0.0
        # stance slip: over each planned contact window, from the first loaded sample on
        slip = 0.0
        for side in ("left", "right"):
            key = f"foot_{side}"
            loaded = log.touch[key] & (log.wrench[key][:, 2] > MIN_FZ)
            for t0, t1 in self.windows[side]:
                idx = np.flatnonzero((log.t >= t0) & (log.t < t1) & loaded)
                if idx.size:
                    p = log.pos[key][idx[0] : idx[-1] + 1, :2]
                    slip = max(slip, float(np.max(np.linalg.norm(p - p[0], axis=1))))
        m["stance_slip_max_m"] = slip
        if not out.success:
            return out
        fails = []
        if done < len(self.plan.steps):
            fails.append(f"{done} of {len(self.plan.steps)} steps completed")
        if m["distance_m"] < self.min_distance:
            fails.append(f"travelled {m['distance_m']:.3f} m < {round(self.min_distance, 3)} m")
        if m["path_deviation_m"] > self.path_tol:
            fails.append(f"base {m['path_deviation_m']:.3f} m from the planned path")
        if slip > self.slip_limit:
            fails.append(f"a stance foot slipped {slip * 1000:.1f} mm")
        if fails:
            out.success, out.failure = False, "; ".join(fails)
        return out


Walk.duration = Walk.gait_duration(Walk)  # type: ignore[arg-type]  # Talos: 10.4 s
