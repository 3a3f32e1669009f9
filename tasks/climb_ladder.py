"""climb_ladder: the hands grasp the rungs of an inclined ladder and the feet climb it (the paper, V.D).

The scene is a stair-ladder (:class:`wbc.sim.props.Ladder`) inclined 0.5 rad (28.6°) from the
vertical, i.e. 61° from the ground, with rungs every 0.22 m along the rails (0.19 m rise). The
robot starts on the ground at the ladder's foot, leaning toward it, with both hands already
on rung 5 (grasped at t = 0; the initial posture is solved by two-level inverse kinematics,
:func:`wbc.motion.ik.multi_contact_posture`). The climbing cycle is designed from the foot and
hand positions at the ladder contacts (the paper: "the climbing cycle is produced by designing
the foot and hand positions at the ladder contacts"; :class:`wbc.motion.ladder.ClimbPlan`) and
repeats per rung level, one limb moving at a time:

1. CoM over the left sole; the right foot's contact is broken with a force ramp, the foot
   swings (up and back, over the rung, onto it: the rung under the ball of the foot) and the
   rung contact is made with a ramp after an approach at low position gains (section IV);
2. CoM over the right foot and a little up; the left foot is broken and swings up to the
   same rung while the CoM rises the rest of the rung's height over the right foot (the
   hands "control the ascent of the centre of mass");
3. CoM back to the middle; then each hand in turn is released (force ramp), moved one rung
   up (off the ladder plane and back) and grasped again (ramp up).

Three cycles take both feet from the ground to rung 2 (and the hands from rung 5 to rung 8).
Tasks: CoM, torso and pelvis orientation, the swinging foot or hand (pose), the feet's pitch
about the rung they stand on, the grasping hands' orientation, a low-gain posture, and the
contact-wrench targets below.

Contact models:

* Grasp: in MuJoCo a weld equality constraint switched on at grasp and off at release
  (:meth:`Simulator.grasp` / :meth:`Simulator.release`, called from :meth:`on_step`); in the
  controllers a bilateral :class:`PointContact` at the wrist centre (``bilateral=True``,
  |f_i| <= ``hand_f_max``) and a task holding the hand's orientation. Talos' wrists hold
  only 3-6.6 N·m and the hand frame is 9 cm beyond the wrist centre, so the controllers plan
  the grasps to transmit forces but no moment about the wrist. The transition ramp of a
  grasp scales its f_max, in ``ramp_levels`` steps (the QP keys its constant bilateral rows
  by f_max, so a continuous ramp would rebuild its problem every step).
* Foot on a rung: a :class:`LineContact` along the rung. The sole box touches the capsule
  along a line, so the contact transmits no pitch moment about the rung: a line contact (5
  constrained DOF, rotation about the rung free, the CoP along it within the sole width) is
  the model that matches; a thin plane contact would promise a pitch moment the rung cannot
  give. Its frame is added on the sole, ``ball`` = 8 cm ahead of the sole centre (the rung
  under the ball of the foot keeps the shins and knees behind the rungs above). MuJoCo's
  box-capsule collision gives one contact point (at one end of the line), i.e. no torsional
  friction: the line contact's μ' is set small (``rung_torsion``). The free pitch of the foot
  about the rung is a stiff orientation task (light DOF: a few N·m of CoP error would tip it).
* Internal forces: every contact's wrench gets a target (:class:`ContactForceTask`): the static
  wrench distribution that holds the robot with the least torque relative to each joint's
  limit (:meth:`contact_wrench_targets`, :func:`wbc.motion.forces.least_torque_wrenches`). The
  controllers' own least-2-norm choice weighs a 3 N·m wrist like a 300 N·m knee and loads the
  arms; with the targets the feet carry the weight and the hands balance (about 45 N each on
  the ground, pitch balance on the rungs).

Success (from MuJoCo): no fall; at the end both soles touch rung 2 or higher (sole-rung geom
contacts) and rest on it (sole height within 3 cm of the rung top), both hands grasp; no grasp
was missed (hand farther than ``grasp_distance`` from its rung); no robot body other than
the soles and hands touched the ladder or the ground. Measured: the highest rung each foot
reached and held (0.3 s), the grasps, the hands' largest force, the feet's slip on the rungs,
the cause of a failure.

Relative to the robot (``scaled``; the numbers written are Talos's): the rung spacing and the
ladder's distance scale with the leg length, the other lengths (CoM height and offsets, limb
spacing on the rungs, swing clearances, the ladder's width) with the CoM height, every duration
with the pendulum time √(h/g), the grasp force bound with the body weight. The rung grasped at
t = 0 is the one nearest Talos's grasp height (rung 5 of Talos's ladder) scaled by the shoulder
height (g1: rung 4). The grasp frames sit at the wrist centre, the origin of the hand chain's
last joint. The initial posture (standing on the ground, hands on ``hand_rung0``) is solved by
inverse kinematics from a seed with the arms reaching forward (Talos's angles), retried with
joints blocked at their limits and level 2 damped, then with the CoM lowered step by step
(:meth:`_initial_posture`; g1: 0.646 m instead of the scaled 0.673 m); a robot for which every
try misses by more than ``reach_tol`` is refused at setup, before any simulation.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from wbc.behaviour import Outcome, set_active
from wbc.contacts import LineContact, PointContact
from wbc.errors import BehaviourRefused, ConfigError, SimulationError
from wbc.humanoid import HumanoidBehaviour
from wbc.motion import forces
from wbc.motion.forces import stepped_bound
from wbc.motion.ik import add_frame, arm_joints, multi_contact_posture
from wbc.motion.ladder import ActiveWindow, ActiveWindows, ClimbPlan, LadderGeometry
from wbc.motion.measure import longest_run
from wbc.sim.props import Ladder
from wbc.tasks import ContactForceTask, FrameTask

_SIDES = ("left", "right")


class ClimbLadder(HumanoidBehaviour):
    name = "climb_ladder"
    description = "grasp the rungs of a 61° ladder and climb: both feet from the ground to rung 2, one limb at a time"
    tags = ("quick", "multi-contact", "grasp")

    scaled = {
        **{k: "time" for k in ("t_settle", "transition", "t_com_shift", "t_com_centre", "t_swing", "t_hand",
                               "t_final", "duration")},
        "rung_spacing": "leg", "ladder_x": "leg",
        **{k: "length" for k in ("rung_radius", "ladder_width", "hand_y", "foot_y", "ball", "com_height",
                                 "com_side", "com_dx", "com_rise_ds", "grasp_distance", "rung_torsion",
                                 "foot_clearance", "foot_back", "hover", "press", "hand_clearance", "reach_tol")},
        "hand_f_max": "force",
    }
    # ---- ladder (Talos's numbers, scaled to the robot by ``scaled``)
    incline = 0.5  # from the vertical [rad] (28.6°: 61.4° from the ground)
    rung_spacing = 0.22
    rung_radius = 0.02
    ladder_width = 0.6
    ladder_x = 0.05  # foot of the ladder [m]; the soles start centred at x = 0
    n_rungs = 10
    # ---- plan
    hand_rung0 = 5  # rung grasped at t = 0
    hand_y = 0.2  # lateral hand position on the rungs [m]
    foot_y = 0.085
    ball = 0.08  # rung under the ball of the foot: contact line this far ahead of the sole centre [m]
    target_rung = 2  # both feet end on this rung
    com_height = 0.88  # CoM above the feet's level [m]
    stance_com_height: float  # the one climbed with [m]: com_height, or lower (set by _initial_posture)
    ik_base_pitch = 0.3  # initial posture: pelvis and torso pitch toward the ladder [rad]
    ik_torso_pitch = 0.55
    com_rise_ds = 0.05  # part of the ascent done in double support (upper foot bent, lower leg extended)
    com_side = 0.085  # lateral CoM shift toward the support foot [m]: over its sole
    com_dx = -0.03  # CoM behind the rung line the feet stand on (the hands pull) [m]
    # swing waypoints (wbc.motion.ladder.ClimbPlan) [m]
    foot_clearance, foot_back, hover, press = 0.06, 0.05, 0.012, 0.004
    hand_clearance = 0.08
    reach_tol = 0.005  # refused when the initial posture misses a hand or foot target by more [m]
    com_drop_step, com_drop_steps = 0.02, 5  # the initial posture's CoM lowered by 2 % at a time, 10 % at most
    # ---- timing [s]
    t_settle = 0.5
    transition = 0.3  # contact make/break force ramps
    t_com_shift = 1.0
    t_com_centre = 0.8
    t_swing = (0.35, 0.6, 0.35, 0.3)  # lift / over / above / press
    t_hand = (0.5, 0.4, 0.3)  # away / to the rung / press
    t_final = 1.5
    # ---- gains and limits
    com_kp = 100.0
    foot_kp = 400.0
    approach_kp = 25.0  # foot/hand gains in the last swing segment (section IV: soft approach)
    hand_kp = 200.0
    grasp_orient_kp = 50.0
    foot_pitch_kp = 2000.0  # a foot on a rung pivots about it: a light DOF, a stiff task
    hand_f_max = 80.0  # grasp force bound per component [N]
    grasp_distance = 0.05  # a grasp is made only with the hand frame this close to the rung [m]
    rung_torsion = 0.002  # μ' of the sole on a rung [m]: MuJoCo's box-capsule contact is one point (no torsion)
    force_task_weight = 1e-6  # QP weight of the contact-wrench targets [1/N²]: below the motion tasks
    ramp_levels = 10

    duration = 34.5  # >= the plan's length (34.4 s); checked in build()

    # ------------------------------------------------------------------ setup
    def setup(self) -> None:
        r = self.robot
        forces.warm_up()  # the compiled solve of contact_wrench_targets, loaded before the loop
        self.least_torque = forces.LeastTorqueWrenches(r)
        self.ladder = Ladder(
            (self.ladder_x, 0.0, 0.0), self.n_rungs, rung_spacing=self.rung_spacing, rung_radius=self.rung_radius,
            width=self.ladder_width, incline=self.incline, name="ladder",
        )
        self.geometry = LadderGeometry(self.ladder, self.rung_radius, self.ball, self.foot_y, self.hand_y, self.com_dx)
        self.rung_frames = {s: add_frame(r, f"{s}_rung_contact", r.foot(s), (self.ball, 0.0, 0.0)) for s in _SIDES}
        self.hand_rung0 = self._hand_rung()
        self.q0 = self._initial_posture()
        r.update(self.q0, np.zeros(r.nv))
        # grasp contact frames: at the wrist centre (the origin of the hand chain's last joint: its
        # joint frame), world-aligned at q0
        wrist = {s: r.joint_names[arm_joints(r, s)[-1]] for s in _SIDES}
        R0 = {s: r.placement(wrist[s]).rotation.copy() for s in _SIDES}
        self.grasp_frames = {
            s: add_frame(r, f"{s}_grasp_wrist", wrist[s], (0.0, 0.0, 0.0), R0[s].T) for s in _SIDES
        }
        r.update(self.q0, np.zeros(r.nv))
        super().setup()  # feet, CoM/torso/pelvis/foot/posture tasks at the initial posture; calls build()

    def props(self) -> list:
        return [self.ladder]

    def initial_state(self):
        return self.q0.copy(), np.zeros(self.robot.nv)

    def contact_frames(self) -> list[str]:
        prof = self.robot.profile
        return [*prof.feet.values(), *prof.hands.values()]

    # ------------------------------------------------------------------ geometry
    def rung_top(self, i: int) -> np.ndarray:
        """Top line centre of rung i (the sole frame's height on it) [m]."""
        return self.geometry.rung_top(i)

    def sole_target(self, side: str, level: int) -> np.ndarray:
        """Sole-centre position of ``side`` at ``level`` (-1: the ground)."""
        return self.geometry.sole_target(side, level)

    def hand_target(self, side: str, rung: int) -> np.ndarray:
        return self.geometry.hand_target(side, rung)

    def _hand_rung(self) -> int:
        """The rung the hands grasp at t = 0: the one nearest the height of Talos's
        (``hand_rung0`` of the class on the class's ladder) scaled by the shoulder height."""
        cls = type(self)
        talos = Ladder((cls.ladder_x, 0.0, 0.0), cls.n_rungs, rung_spacing=cls.rung_spacing, incline=cls.incline)
        z = float(talos.rung_position(cls.hand_rung0)[2]) * self.size.factor("shoulder")
        return self.geometry.nearest_rung(z)

    def _initial_posture(self) -> np.ndarray:
        """Standing on the ground, soles flat at x = 0, hands on ``hand_rung0``, the CoM
        ``stance_com_height`` (set here: ``com_height``, or lower) over the soles' centre.

        The inverse kinematics (:meth:`posture_at`) is tried as written first (Talos's posture),
        then with joints blocked at their limits and level 2 damped (``ik_robust``); if both
        miss by more than ``reach_tol``, the CoM is lowered by ``com_drop_step`` of ``com_height``
        and both tried again, ``com_drop_steps`` times at most (the legs straighten as the body
        leans to the rungs: g1's knees reach their limit at Talos's relative CoM height). The
        CoM height found is kept for the climb. Refused (:class:`BehaviourRefused`) when none
        reaches.
        """
        h0 = self.com_height
        best = (math.inf, 0.0)
        for k in range(self.com_drop_steps + 1):
            h = h0 * (1.0 - k * self.com_drop_step)
            for robust in (False, True):
                q = self.posture_at(-1, self.hand_rung0, np.array([0.0, 0.0, h]), ik_robust=robust)
                if self.ik_residual <= self.reach_tol:
                    self.stance_com_height = h
                    return q
                best = min(best, (self.ik_residual, h))
        raise BehaviourRefused(
            f"climb_ladder: no posture of {self.robot.name} standing at the ladder's foot with its hands on rung "
            f"{self.hand_rung0} and the CoM {h:.2f}-{h0:.2f} m high (inverse kinematics misses by at least "
            f"{best[0] * 1e3:.0f} mm > {self.reach_tol * 1e3:.0f} mm: out of reach)")

    def posture_at(self, level, hand_rung: int, com_ref: np.ndarray, q_start=None, *,
                   ik_robust: bool = False) -> np.ndarray:
        """A static posture by two-level inverse kinematics (damped, joint limits by clamping).

        Level 1 (exact): soles flat at ``level`` (an int, or a dict side -> level), hands on
        ``hand_rung``, the CoM at ``com_ref``. Level 2, in level 1's null space: pelvis and
        torso pitched by ``ik_base_pitch`` / ``ik_torso_pitch`` and the joints near the seed.
        ``ik_robust``: joints blocked at their limits and level 2 damped 1e-2
        (:func:`~wbc.motion.ik.multi_contact_posture`). ``self.ik_residual`` is the largest
        level-1 error [m or rad].
        """
        r = self.robot
        if q_start is None:  # arms reaching forward (a seed away from the sideways nominal arms)
            q_start = r.q_nominal.copy()
            nb = r.nq - r.na
            for s, sg in (("left", 1.0), ("right", -1.0)):
                arm = arm_joints(r, s)  # shoulder (3 joints), elbow, ...
                for j, a in ((1, -0.9), (2, 0.5), (3, 0.1), (4, -1.0)):
                    q_start[nb + arm[j - 1]] = a * (sg if j < 4 else 1.0)
        hard = []
        for s in _SIDES:
            lev = level[s] if isinstance(level, dict) else level
            hard.append((r.foot(s), pin.SE3(np.eye(3), self.sole_target(s, lev)), True))
            hard.append((r.hand(s), pin.SE3(np.eye(3), self.hand_target(s, hand_rung)), False))
        soft = [
            (f, pin.rpy.rpyToMatrix(0.0, pitch, 0.0))
            for f, pitch in ((r.base_frame, self.ik_base_pitch), (r.profile.torso, self.ik_torso_pitch))
        ]
        opts = {"level2_damping": 1e-2, "block_limits": True} if ik_robust else {}
        q, self.ik_residual = multi_contact_posture(r, hard, com_ref, soft, q_start, **opts)
        return q

    # ------------------------------------------------------------------ the plan
    def build(self) -> None:
        r = self.robot
        self.schedule.transition = self.transition
        lx, ly = r.sole_size
        self.rung_contacts = {
            s: LineContact(self.rung_frames[s], ly, mu=self.mu, mu_torsion=self.rung_torsion, kp=self.contact_kp,
                           kd=self.contact_kd, name=f"{s}_rung")
            for s in _SIDES
        }
        self.hand_contacts = {
            s: PointContact(self.grasp_frames[s], mu=self.mu, bilateral=True, f_max=self.hand_f_max,
                            kp=self.contact_kp, kd=self.contact_kd, name=f"{s}_grasp")
            for s in _SIDES
        }
        # while grasped, the hand's orientation (locked by the weld in MuJoCo) is a task the
        # wrist holds: the grasp transmits no moment in the controllers' model
        self.grasp_orient_tasks = {
            s: FrameTask(r.hand(s), "orientation", kp=self.grasp_orient_kp, weight=0.1, name=f"{s}_hand_orientation")
            for s in _SIDES
        }
        # the internal forces: every contact's wrench is asked for the static distribution of
        # least torque relative to the joint limits (see contact_wrench_targets)
        every = [*self.feet.values(), *self.rung_contacts.values(), *self.hand_contacts.values()]
        self.force_tasks = {
            id(c): ContactForceTask(c, np.zeros(c.dim), weight=self.force_task_weight, name=f"{c.name}_force")
            for c in every
        }
        self.hand_tasks = {
            s: FrameTask(r.hand(s), "pose", kp=self.hand_kp, weight=1.0, name=f"{s}_hand_task") for s in _SIDES
        }
        self.pitch_tasks = {
            s: FrameTask(self.rung_frames[s], "orientation", axes="y", kp=self.foot_pitch_kp, weight=0.1,
                         name=f"{s}_foot_pitch")
            for s in _SIDES
        }
        for s in _SIDES:
            self.grasp_orient_tasks[s].set_reference(r.placement(r.hand(s)))
            self.hand_tasks[s].set_reference(r.placement(r.hand(s)))
            self.hand_tasks[s].active = False
            self.pitch_tasks[s].set_reference(np.eye(3))
            self.pitch_tasks[s].active = False
        self.tasks = [*self.tasks[:-1], *self.hand_tasks.values(), *self.grasp_orient_tasks.values(),
                      *self.pitch_tasks.values(), self.tasks[-1],
                      *self.force_tasks.values()]
        self.frame_refs.update({f"hand_{s}": t for s, t in self.hand_tasks.items()})
        self.pelvis_task.set_reference(r.placement(r.base_frame))  # the IK posture leans forward
        self.hand_rot0 = {s: r.placement(r.hand(s)).rotation.copy() for s in _SIDES}
        self.foot_rot0 = {s: r.placement(r.foot(s)).rotation.copy() for s in _SIDES}
        # approach (section IV): soft in position, the orientation held (a foot touching down on one
        # end of a rung is otherwise turned about it)
        self._approach_gains = (self.approach_kp,) * 3 + (self.foot_kp,) * 3
        self.posture_task.set_reference(self.q0[7:])

        # timeline: the climbing cycle per rung level (wbc.motion.ladder)
        plan = ClimbPlan(
            self.geometry, self.com0, com_height=self.stance_com_height, com_side=self.com_side,
            com_rise_ds=self.com_rise_ds, hand_rung0=self.hand_rung0, target_rung=self.target_rung,
            t_settle=self.t_settle, transition=self.transition, t_com_shift=self.t_com_shift,
            t_com_centre=self.t_com_centre, t_swing=self.t_swing, t_hand=self.t_hand,
            foot_clearance=self.foot_clearance, foot_back=self.foot_back, hover=self.hover, press=self.press,
            hand_clearance=self.hand_clearance,
        )
        self.plan = plan
        self.foot_holds, self.hand_holds = plan.foot_holds, plan.hand_holds
        self.foot_swings, self.hand_swings = plan.foot_swings, plan.hand_swings
        # ClimbPlan.holding / moving of each limb, looked up again only when a window opens or closes
        self._foot_hold = {s: ActiveWindow([(h.make, h.brk, h) for h in self.foot_holds[s]]) for s in _SIDES}
        self._hand_hold = {s: ActiveWindow([(h.make, h.brk, h) for h in self.hand_holds[s]]) for s in _SIDES}
        self._foot_swing = {s: ActiveWindow([(x.t0, x.t1, x) for x in self.foot_swings[s]]) for s in _SIDES}
        self._hand_swing = {s: ActiveWindow([(x.t0, x.t1, x) for x in self.hand_swings[s]]) for s in _SIDES}
        # all of them per side (foot swing, foot hold, hand swing, hand hold): the tasks switch when it changes
        self._limbs = ActiveWindows([w[s] for s in _SIDES for w in (self._foot_swing, self._foot_hold, self._hand_swing,
                                                                    self._hand_hold)])
        self._limbs_now: tuple | None = None
        self._hands = ActiveWindows([self._hand_hold[s] for s in _SIDES])  # the grasps on_step makes: (left, right)
        self._moving: list[tuple] = []  # the swinging limbs' (task, swing, rotation, gain): _switch_tasks
        self.t_end_plan = plan.t_end
        self.t_check = plan.t_end + self.t_final
        self.final_hand_rung = plan.final_hand_rung
        if self.t_check > self.duration + 1e-9:
            raise ConfigError(f"climb_ladder plan lasts {self.t_check:.2f} s > duration {self.duration} s")
        self.com_traj = plan.com_traj
        for s in _SIDES:  # a foot on the ground (index -1) or on a rung; a hand on a rung
            for h in self.foot_holds[s]:
                self.schedule.add(self.feet[s] if h.index < 0 else self.rung_contacts[s], h.make, h.brk,
                                  ramp_in=h.make > 0.0)
        for s in _SIDES:
            for h in self.hand_holds[s]:
                self.schedule.add(self.hand_contacts[s], h.make, h.brk, ramp_in=h.make > 0.0)

    # ------------------------------------------------------------------ per step
    def references(self, t: float) -> None:
        self.track_com(self.com_traj, t)
        now = self._limbs(t)
        if now is not self._limbs_now:  # a limb's window opened or closed
            self._limbs_now = now
            self._switch_tasks(now)
        for task, sw, rotation, kp in self._moving:  # a swing: soft in position on its approach
            self.set_task_gains(task, self._approach_gains if t >= sw.t_approach else kp)
            task.follow(sw.traj, t, rotation)

    def _switch_tasks(self, now: tuple) -> None:
        """The tasks of the limbs' windows ``now`` (:attr:`_limbs`' tuple: per side the foot's swing
        and hold, the hand's swing and hold, None where none is active): a swinging foot or hand
        follows its pose task (listed in :attr:`_moving`), a foot on a rung holds its pitch, a
        grasping hand its orientation."""
        self._moving = []
        for k, s in enumerate(_SIDES):
            foot_swing, foot_hold, hand_swing, hand_hold = now[4 * k: 4 * k + 4]
            self.set_swing(s, foot_swing is not None)
            if foot_swing is not None:
                self._moving.append((self.foot_tasks[s], foot_swing, self.foot_rot0[s], self.foot_kp))
            set_active(self.pitch_tasks[s], foot_hold is not None and foot_hold.index >= 0)
            set_active(self.hand_tasks[s], hand_swing is not None)
            set_active(self.grasp_orient_tasks[s], hand_hold is not None)
            if hand_swing is not None:
                self._moving.append((self.hand_tasks[s], hand_swing, self.hand_rot0[s], self.hand_kp))

    def update(self, t: float):
        self.references(t)
        contacts = self.schedule.active(t, self.robot)
        n = self.ramp_levels
        for c in contacts:
            if c.bilateral:  # the schedule's ramp scales a grasp's force bound, in n steps
                f_max = stepped_bound(self.hand_f_max, c.ramp, n)
                if c.f_max != f_max:  # an assignment makes the controllers re-read the contact
                    c.f_max = f_max
        self.contact_wrench_targets(contacts)
        return contacts, [tk for tk in self.tasks if tk.active]

    def contact_wrench_targets(self, contacts) -> None:
        """Targets of the contact wrenches: the static distribution that holds the robot against
        gravity with the least torque relative to each joint's limit
        (:func:`wbc.motion.forces.least_torque_wrenches`). The controllers meet these targets
        with the internal forces (the analytic controller exactly where the null space of W
        allows, the QP as a weighted cost); the controller's own least-norm choice would treat
        a 3 N·m wrist like a 300 N·m knee and load the hands.
        """
        if not contacts:
            return
        for c, w in zip(contacts, self.least_torque(contacts), strict=True):
            # into the task's own (dim,) array, where set_reference would store it (a step's
            # solution has the contacts' shapes: nothing to check)
            self.force_tasks[id(c)].wrench[...] = w

    def on_step(self, t: float, sim) -> None:
        if not hasattr(self, "_grasped"):
            self._grasped = {}
            self._rec_t, self._rec = [], {s: [] for s in _SIDES}
            self._rec_other = []
            sc = sim.scene
            self._rung_ids = {name: i for i, name in enumerate(self.ladder.rung_names)}
            self._sole_body = {s: sc.body_name(sc.frame_body[self.robot.foot(s)]) for s in _SIDES}
            self._grasp_log = []
            self._missed = []  # grasps that failed: (t, side, rung, reason)
            allowed = {sc.body_name(sc.frame_body[f]) for f in self.contact_frames()}
            self._allowed = allowed
            self._other_contacts = []  # (t, robot body, environment geom) of unplanned touches
            self._hand_holds_seen = (_SIDES, _SIDES)  # (left, right) the holds the last step saw (sentinels first)
        holds = self._hands(t)
        if holds is not self._hand_holds_seen:  # a hand's hold began or ended (not step after step)
            seen, self._hand_holds_seen = self._hand_holds_seen, holds
            for s, h, h_seen in zip(_SIDES, holds, seen, strict=True):
                if h is not h_seen:  # (the same hold: the same want)
                    self._grasp_for(sim, t, s, h)
        # measurements (MuJoCo): which rungs each sole touches; other robot-ladder contacts
        if int(round(t * 1000)) % 10 == 0:
            pairs = sim.contact_pairs()
            self._rec_t.append(t)
            for s in _SIDES:
                idx = [self._rung_ids[g] for b, g in pairs if b == self._sole_body[s] and g in self._rung_ids]
                on_ground = any(b == self._sole_body[s] and g == "ground" for b, g in pairs)
                self._rec[s].append(max(idx) if idx else (-1 if on_ground else -2))
            for b, g in pairs:
                if b not in self._allowed and len(self._other_contacts) < 50:
                    self._other_contacts.append((round(t, 3), b, g))

    def _grasp_for(self, sim, t: float, side: str, hold) -> None:
        """The grasp of hand ``side`` that ``hold`` (a hand hold, None: none) asks for, made in
        ``sim`` at time t [s] where the hand holds another rung or none: released, then welded to
        the hold's rung (a miss, the hand too far from it, recorded instead)."""
        hand = self.robot.hand(side)
        want = None if hold is None else self.ladder.rung_name(hold.index)
        if self._grasped.get(side) != want:
            if self._grasped.get(side) is not None:
                sim.release(hand)
            if want is not None:
                try:
                    sim.grasp(hand, want, kind="weld", max_distance=self.grasp_distance)
                except SimulationError as exc:  # the hand is not at the rung: record, do not grasp
                    self._missed.append((round(t, 3), side, want, str(exc)))
            self._grasped[side] = want
            self._grasp_log.append((t, side, want))

    # ------------------------------------------------------------------ verdict
    def evaluate(self, log) -> Outcome:
        out = super().evaluate(log)
        m = out.metrics
        t_end = float(log.t[-1]) if log.n else 0.0
        m["t_end_s"] = t_end
        rec_t = np.array(getattr(self, "_rec_t", []))
        reached = {}
        final = {}
        for s in _SIDES:
            rr = np.array(self._rec[s]) if rec_t.size else np.zeros(0, int)
            # highest rung touched continuously for >= 0.3 s
            best = -1
            for i in range(self.n_rungs):
                on = rr >= i
                if longest_run(on) * 0.01 >= 0.3:
                    best = i
            reached[s] = best
            tail = rr[rec_t >= t_end - 0.5] if rr.size else rr
            final[s] = int(tail.min()) if tail.size else -2
            m[f"{s}_foot_highest_rung_held"] = best
            m[f"{s}_foot_final_rung"] = final[s]
        m["grasps"] = len([g for g in getattr(self, "_grasp_log", []) if g[2] is not None])
        # rest on the rung: sole height at the rung top at the end
        z_ok = True
        for s in _SIDES:
            if final[s] >= 0:
                z = float(log.pos[f"foot_{s}"][-1, 2])
                dz = z - float(self.rung_top(final[s])[2])
                m[f"{s}_sole_height_error_m"] = dz
                z_ok &= abs(dz) < 0.03
        # the hands' largest force (MuJoCo: the weld's), the feet's slip on their rungs
        for s in _SIDES:
            key = f"hand_{s}"
            if key in log.wrench and log.n:
                m[f"{s}_hand_force_max_N"] = float(np.max(np.linalg.norm(log.wrench[key][:, :3], axis=1)))
        slip = 0.0
        T = self.transition
        for s in _SIDES:
            for h in self.foot_holds[s]:
                if h.index < 0:
                    continue
                sel = (log.t >= h.make + T) & (log.t < min(h.brk - T, t_end))
                if sel.any():
                    p = log.pos[f"foot_{s}"][sel]
                    slip = max(slip, float(np.max(np.linalg.norm(p - p[0], axis=1))))
        m["rung_slip_max_mm"] = 1e3 * slip
        arms = sorted(arm_joints(self.robot, "left") + arm_joints(self.robot, "right"))
        if log.n:
            sat = np.abs(log.tau[:, arms]) >= self.robot.tau_max[arms] - 1e-6
            m["arm_saturated_fraction"] = float(np.mean(sat.any(axis=1)))
        grasped = getattr(self, "_grasped", {})
        m["final_grasps"] = {s: grasped.get(s) for s in _SIDES}
        missed = getattr(self, "_missed", [])
        if missed:
            m["missed_grasps"] = [list(x[:3]) for x in missed]
        others = getattr(self, "_other_contacts", [])
        if others:
            m["unplanned_contacts"] = sorted({f"{b}-{g}" for _, b, g in others})
            m["first_unplanned_contact"] = list(others[0])
        if not out.success:
            if others and out.failure.startswith("a body other"):
                out.failure = f"{others[0][1]} touched {others[0][2]} at t = {others[0][0]:.2f} s"
            out.failure = f"{out.failure}; feet reached rungs L{reached['left']} / R{reached['right']}"
            return out
        if missed:
            t_m, side, rung = missed[0][:3]
            out.success, out.failure = False, f"the {side} hand missed {rung} at t = {t_m:.2f} s"
            return out
        if t_end < self.t_check - 0.01:
            out.success, out.failure = False, f"run ended at {t_end:.2f} s, before the climb's end {self.t_check:.2f} s"
            return out
        if min(final.values()) < self.target_rung:
            out.success = False
            out.failure = (f"feet end on rungs L{final['left']} / R{final['right']} (< {self.target_rung}); "
                           f"highest held L{reached['left']} / R{reached['right']}")
        elif not z_ok:
            out.success, out.failure = False, "a foot does not rest on its rung (sole height off by > 3 cm)"
        elif any(grasped.get(s) is None for s in _SIDES):
            out.success, out.failure = False, f"the hands do not both grasp a rung at the end: {m['final_grasps']}"
        return out

