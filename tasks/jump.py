"""jump: squat, leap, a flight with both feet off the ground, a compliant landing, 2 s stand (the paper, V.C).

The operational coordinates are those of walking: the centre of mass, the torso and pelvis
orientations, the feet, a low-gain posture in the null space. The vertical CoM follows a
:class:`wbc.trajectories.JumpProfile` (squat, push, ballistic flight, landing absorb, recover);
the CoM x-y stays where it stands.

Timeline (all timed from the plan; nothing is read from MuJoCo):

* ``stand``, ``squat``: both soles in contact, CoM down by ``squat_depth``. The torso and pelvis
  lean forward with the squat by the zero-angular-momentum map of :func:`wbc.motion.jump.lean_map` (≈ 0.1 rad at
  the bottom) and come back upright in the push, so the take-off carries almost no spin (upright
  trunk: L_y ≈ 4.4 kg·m²/s at take-off and 0.2–0.3 rad of base pitch after the landing; with the
  lean: ≈ 0.4 kg·m²/s).
* ``push``: the CoM rises to its standing height with ``takeoff_velocity`` and acceleration −g,
  i.e. zero contact force at lift-off. The contacts are broken exactly when the push ends
  (``JumpProfile.t_takeoff``): their normal-force upper bound ramps to 0 over the last
  ``takeoff_transition`` of the push (section IV), from ``break_force`` per foot (checked at
  construction to stay above the planned per-foot force over the ramp).
* ``flight``: no contact is active; the CoM task is dropped (the CoM is ballistic) and so are the
  torso/pelvis orientation tasks (``flight_orientation``; the body's rotation is set by its
  angular momentum, which the flight conserves: holding them saturates the arms). The feet are
  pose tasks that lift each sole by ``foot_clearance`` and put it back, at rest and flat, on its
  take-off placement at the planned touch-down: the landing position.
* ``landing``: at the planned touch-down (``JumpProfile.t_touchdown``) both contacts are made
  with a normal-force ramp of ``landing_transition`` (section IV; the ramp's bound checked against
  the planned force too); the CoM task returns with a very low gain (``com_kp_land``), the
  torso/pelvis and posture gains are low too (compliance), and every gain is ramped back to its
  standing value over ``gain_recover`` (min-jerk).
* ``recover``, then ``t_final`` of standing.

Touch-down detection: the planned touch-down time; no contact sensor is read (``on_step`` is not
overridden). The soles are placed by the flight trajectory, not by the uncontrolled CoM, so the
plan's touch-down and MuJoCo's agree within a few ms.

Success (from the log, i.e. MuJoCo): a flight of ``min_flight`` or more with neither sole in
contact, no fall (base above 70 % of its nominal height, no body but the feet touching the
ground) and both soles in contact at the end. Metrics (:func:`wbc.motion.measure.jump_metrics`): the measured flight
time, take-off and touch-down times, bounce time after the touch-down, the peak base- and
CoM-height gains, the landing impact (largest true sum of the soles' normal forces after the
touch-down, in N and body weights), the time to settle after the touch-down, the largest base pitch.

Take-off feasibility (:func:`wbc.motion.jump.push_feasibility`): a flight of T needs v = g T / 2 at take-off
(0.29 m/s for 60 ms; the 0.5 m/s used gives 102 ms planned). The quasi-static leg torques of the
push (vertical sole forces m (g + z̈) / 2 through the sole centres, the legs' gravity, the squat
posture by inverse kinematics) stay inside the Talos limits (knee 300 N·m, hip/ankle
100–160 N·m): the knee, the binding joint, needs ≈ 140 N·m at the push's peak (0.47 of its
limit), and a push at the torque limits over the same 8 cm squat would reach ≈ 2.1 m/s.

Relative to the robot (``scaled``; the numbers written are Talos's): depths, the foot clearance
and the settle band scale with the CoM height, every duration with the pendulum time √(h/g), the
take-off velocity and the settle speed with √(g h), the contact ramps' forces with the body
weight. A push whose quasi-static torques pass ``max_torque_ratio`` of a leg joint's limit is
refused at setup, before any simulation: as legs too weak when even a push at the torque limits
(``v_max``) would not reach the take-off velocity, otherwise as the profile's shape (the
polynomial push, which must end at −g, concentrates its force where a push at the limits
would not).
"""

from __future__ import annotations

import numpy as np

from wbc.behaviour import ContactSchedule, Outcome
from wbc.errors import BehaviourRefused, ConfigError
from wbc.humanoid import HumanoidBehaviour
from wbc.motion.jump import lean_at, lean_map, push_feasibility, rot_y
from wbc.motion.measure import jump_metrics
from wbc.trajectories import JumpProfile, min_jerk, swing_trajectory

G = 9.81


class Jump(HumanoidBehaviour):
    name = "jump"
    description = ("squat, leap (v_takeoff 0.5 m/s), ~0.1 s flight with both feet off the ground, "
                   "compliant landing with ramped contacts and low gains, 2 s stand")
    tags = ("quick", "dynamic", "contact_transitions")

    scaled = {
        **{k: "time" for k in ("t_start", "t_squat", "t_push", "t_land_absorb", "t_recover", "t_final",
                               "takeoff_transition", "landing_transition", "gain_recover", "min_flight")},
        **{k: "length" for k in ("squat_depth", "landing_depth", "foot_clearance", "settle_band")},
        "takeoff_velocity": "speed", "settle_speed": "speed", "break_force": "force", "land_force": "force",
    }
    # ---- CoM profile (Talos's numbers, scaled to the robot by ``scaled``)
    t_start = 0.5  # stand before the squat [s]
    squat_depth = 0.08  # [m]
    t_squat = 0.6  # [s]
    t_push = 0.35  # [s]
    takeoff_velocity = 0.5  # [m/s]: flight 2 v / g = 0.102 s
    landing_depth = 0.06  # [m]
    t_land_absorb = 0.25  # [s] (≈ 2 landing_depth / v_touchdown)
    t_recover = 0.8  # [s]
    t_final = 2.0  # stand after recovering [s]
    # ---- contact transitions (section IV)
    takeoff_transition = 0.05  # fz upper bound ramped to 0 over the end of the push [s]
    landing_transition = 0.05  # fz upper bound ramped up from 0 after touch-down [s]
    break_force = 1000.0  # [N] per foot: the bound the take-off ramp starts from
    land_force = 1000.0  # [N] per foot: the bound the landing ramp grows to
    # ---- flight
    foot_clearance = 0.006  # sole lift during the flight [m]
    flight_orientation = False  # keep the torso/pelvis orientation tasks in flight (they saturate the arms)
    # ---- trunk lean: pelvis/torso pitch as a function of the CoM height, zero angular momentum
    balance_lean = True
    # ---- landing compliance
    com_kp_land = 5.0  # CoM gain at touch-down [1/s²] (standing: com_kp)
    torso_kp_land = 20.0
    posture_kp_land = 2.0
    gain_recover = 0.8  # gains back to standing over this after touch-down [s]
    # ---- success
    min_flight = 0.06  # [s]
    settle_band = 0.005  # [m] CoM height band of "settled"
    settle_speed = 0.02  # [m/s] CoM speed of "settled"
    # ---- refusal
    max_torque_ratio = 1.0  # the push's quasi-static leg torque may reach this fraction of a limit

    def timeline(self) -> float:
        """The run's duration [s]: profile end plus ``t_final`` (of the class: Talos's)."""
        flight = 2.0 * self.takeoff_velocity / G
        return (self.t_start + self.t_squat + self.t_push + flight + self.t_land_absorb + self.t_recover
                + self.t_final)

    def build(self) -> None:
        r = self.robot
        z0 = float(self.com0[2])
        self.duration = round(self.timeline(), 3)
        self.profile = JumpProfile(
            z0, self.squat_depth, self.t_squat, self.t_push, self.takeoff_velocity, t0=self.t_start, g=G,
            landing_depth=self.landing_depth, t_land_absorb=self.t_land_absorb, t_recover=self.t_recover,
        )
        p = self.profile
        self.feasibility = push_feasibility(r, p)
        if self.feasibility["peak_ratio"] > self.max_torque_ratio:
            f = self.feasibility
            if f["v_max"] < self.takeoff_velocity:
                raise BehaviourRefused(
                    f"jump: {r.name}'s legs are too weak to push off: the push needs {f['peak_ratio']:.2f}× the torque "
                    f"limit of {f['joint']} (quasi-static, at t = {f['t']:.2f} s)")
            raise BehaviourRefused(
                f"jump: {r.name}: the planned push needs {f['peak_ratio']:.2f}× the torque limit of {f['joint']} "
                f"(quasi-static, at t = {f['t']:.2f} s), though a push at the limits from the same squat could reach "
                f"up to {f['v_max']:.2f} m/s ({self.takeoff_velocity:.2f} needed): the profile's shape, not the legs")
        self.t_takeoff, self.t_touchdown = p.t_takeoff, p.t_touchdown
        self.mass = float(r.mass)
        self._check_ramps()
        # take-off: both soles loaded from the start, broken at the end of the push
        self.schedule.transition = self.takeoff_transition
        for c in self.feet.values():
            self.schedule.add(c, 0.0, self.t_takeoff, ramp_in=False)
        # landing: made at the planned touch-down, ramped in
        self.landing = ContactSchedule(self.landing_transition)
        for c in self.feet.values():
            self.landing.add(c, self.t_touchdown)
        # feet in flight: lifted and put back, at rest, on the take-off placement at the planned touch-down
        self.swing = {
            s: swing_trajectory(self.sole0[s].translation, self.sole0[s].translation, self.t_takeoff, p.flight_time,
                                self.foot_clearance)
            for s in ("left", "right")
        }
        z_low = min(z0 - self.squat_depth, z0 - self.landing_depth) - 0.03  # with the push's undershoot
        self.lean = lean_map(r, z0, z_low) if self.balance_lean else np.zeros(3)
        self.torso_R0 = self.torso_task.ref.rotation.copy()
        self.pelvis_R0 = self.pelvis_task.ref.rotation.copy()
        self._gains_standing = self._gains_now = (self.com_kp, self.torso_kp, self.posture_kp)
        # what the references hold, so that a step changes only what moved: the profile's sample,
        # the stage (before the take-off, in flight) and the landing's recovery phase
        self._profile_now: tuple[float, float, float] | None = None
        self._stage: tuple[bool, bool] | None = None
        self._recover_now: float | None = None
        self._lean_coef = tuple(self.lean.tolist())  # (floats: lean_at reads them at no cost)
        # the trunk's lean rotation (3, 3), its rate and acceleration (6,) each (the pitch about y
        # alone): the per-step references' buffers (set_reference copies them)
        self._lean_R = rot_y(0.0)
        self._trunk_R0 = np.hstack((self.torso_R0, self.pelvis_R0))  # (3, 6): both leaned by one product
        self._lean_rates = (np.zeros(6), np.zeros(6))

    def _check_ramps(self) -> None:
        """The ramped fz bounds must stay above the planned per-foot force m (g + z̈) / 2: over the
        end of the push (take-off) and the start of the landing absorb."""
        p = self.profile
        for what, T, top, t_at, sign in (("take-off", self.takeoff_transition, self.break_force, p.t_takeoff, -1.0),
                                         ("landing", self.landing_transition, self.land_force, p.t_touchdown, 1.0)):
            for tau in np.linspace(0.0, T, 51)[1:]:
                need = self.mass * (G + p(t_at + sign * tau)[2]) / 2.0
                if top * tau / T < need:
                    raise ConfigError(
                        f"{what} ramp too steep: {tau * 1e3:.0f} ms from the switch the bound {top * tau / T:.0f} N "
                        f"is under the planned {need:.0f} N per foot; raise the force or shorten the transition")

    # ------------------------------------------------------------------ per step
    def phase(self, t: float) -> str:
        return self.profile.phase(t)

    def update(self, t: float):
        self.references(t)
        r = self.robot
        contacts = self.schedule.active(t, r) + self.landing.active(t, r)
        return contacts, [tk for tk in self.tasks if tk.active]

    def references(self, t: float) -> None:
        sample = self.profile(t)
        if sample != self._profile_now:  # the CoM and trunk references follow the profile's sample only
            self._profile_now = sample
            self._follow_profile(*sample)
        before = t < self.t_takeoff
        flight = not before and t < self.t_touchdown
        if (before, flight) != self._stage:  # the task set and the contacts' bound change at take-off and touch-down
            self._stage = (before, flight)
            self.com_task.active = not flight
            self.torso_task.active = self.pelvis_task.active = self.flight_orientation or not flight
            ramp_force = self.break_force if before else self.land_force
            for s in ("left", "right"):
                self.set_swing(s, flight)
                c = self.feet[s]
                if c.ramp_force != ramp_force:  # an assignment makes the controllers re-read the contact
                    c.ramp_force = ramp_force
        if flight:
            for s in ("left", "right"):
                self.foot_tasks[s].follow(self.swing[s], t, self.sole0[s].rotation)
        # landing compliance: low gains at touch-down, min-jerk back to standing
        s = min(max((t - self.t_touchdown) / self.gain_recover, 0.0), 1.0) if t >= self.t_touchdown else None
        if s != self._recover_now:
            self._recover_now = s
            self._set_gains(self._gains_standing if s is None else tuple(
                float(min_jerk(lo, hi, s)) for lo, hi in
                zip((self.com_kp_land, self.torso_kp_land, self.posture_kp_land), self._gains_standing, strict=True)))

    def _follow_profile(self, z: float, vz: float, az: float) -> None:
        """The CoM's references at the profile's sample (z [m], ż [m/s], z̈ [m/s²]), and the
        trunk's lean with them (:func:`wbc.motion.jump.lean_at`)."""
        # z alone moves (x-y where the CoM stands, at rest: setup's): written into the task's own
        # reference arrays, in place as its set_reference stores them (its revision stays)
        com = self.com_task
        com.ref_pos[2], com.ref_vel[2], com.ref_acc[2] = z, vz, az
        if self.balance_lean:
            th, dth, ddth = lean_at(self._lean_coef, z - self.profile.z_stand, vz, az)
            R = rot_y(th, self._lean_R) @ self._trunk_R0
            w, dw = self._lean_rates
            w[4], dw[4] = dth, ddth
            self.torso_task.set_reference(R[:, :3], velocity=w, acceleration=dw)
            self.pelvis_task.set_reference(R[:, 3:], velocity=w, acceleration=dw)

    def _set_gains(self, gains: tuple[float, float, float]) -> None:
        """The CoM, trunk (torso, pelvis) and posture gains kp [1/s²], set where they changed."""
        if gains != self._gains_now:
            self._gains_now = gains
            kc, kt, kq = gains
            self.com_task.set_gains(kc)
            self.torso_task.set_gains(kt)
            self.pelvis_task.set_gains(kt)
            self.posture_task.set_gains(kq)

    # ------------------------------------------------------------------ verdict
    def evaluate(self, log) -> Outcome:
        out = super().evaluate(log)
        m = jump_metrics(log, self.mass, self.settle_band, self.settle_speed)
        m["planned_flight_s"] = float(self.profile.flight_time)
        m["planned_takeoff_s"] = float(self.t_takeoff)
        m["planned_touchdown_s"] = float(self.t_touchdown)
        out.metrics.update(m)
        if not out.success:
            return out
        if m["flight_time_s"] < self.min_flight:
            out.success = False
            out.failure = (f"flight of {m['flight_time_s'] * 1e3:.0f} ms with both feet off the ground "
                           f"(needs {self.min_flight * 1e3:.0f} ms)")
        elif log.n and not (log.touch["foot_left"][-1] and log.touch["foot_right"][-1]):
            out.success = False
            out.failure = "not standing on both feet at the end"
        return out


Jump.duration = round(Jump.timeline(Jump), 3)  # type: ignore[arg-type]  # Talos's timeline
