"""jump: squat, leap, a flight with both feet off the ground, a compliant landing, 2 s stand (the paper, V.C).

The operational coordinates are those of walking: the centre of mass, the torso and pelvis
orientations, the feet, a low-gain posture in the null space. The vertical CoM follows a
:class:`wbc.trajectories.JumpProfile` (squat, push, ballistic flight, landing absorb, recover);
the CoM x-y stays where it stands.

Timeline (all timed from the plan; nothing is read from MuJoCo):

* ``stand``, ``squat``: both soles in contact, CoM down by ``squat_depth``. The torso and pelvis
  lean forward with the squat by the zero-angular-momentum map of :func:`lean_map` (≈ 0.1 rad at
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
ground) and both soles in contact at the end. Metrics (:func:`jump_metrics`): the measured flight
time, take-off and touch-down times, bounce time after the touch-down, the peak base- and
CoM-height gains, the landing impact (largest true sum of the soles' normal forces after the
touch-down, in N and body weights), the time to settle after the touch-down, the largest base pitch.

Take-off feasibility (:func:`push_feasibility`): a flight of T needs v = g T / 2 at take-off
(0.29 m/s for 60 ms; the 0.5 m/s used gives 102 ms planned). The quasi-static leg torques of the
push (vertical sole forces m (g + z̈) / 2 through the sole centres, the legs' gravity, the squat
posture by inverse kinematics) stay inside the Talos limits (knee 300 N·m, hip/ankle
100–160 N·m): the knee, the binding joint, needs ≈ 140 N·m at the push's peak (0.47 of its
limit), and a push at the torque limits over the same 8 cm squat would reach ≈ 2.1 m/s.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from wbc.behaviour import ContactSchedule, Outcome
from wbc.errors import ConfigError
from wbc.humanoid import HumanoidBehaviour
from wbc.trajectories import JumpProfile, min_jerk, swing_trajectory

G = 9.81


class Jump(HumanoidBehaviour):
    name = "jump"
    description = ("squat, leap (v_takeoff 0.5 m/s), ~0.1 s flight with both feet off the ground, "
                   "compliant landing with ramped contacts and low gains, 2 s stand")
    tags = ("dynamic", "contact_transitions")

    # ---- CoM profile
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

    @classmethod
    def timeline(cls) -> float:
        """The run's duration [s]: profile end (for the class parameters) plus ``t_final``."""
        flight = 2.0 * cls.takeoff_velocity / G
        return (cls.t_start + cls.t_squat + cls.t_push + flight + cls.t_land_absorb + cls.t_recover
                + cls.t_final)

    def build(self) -> None:
        r = self.robot
        z0 = float(self.com0[2])
        self.profile = JumpProfile(
            z0, self.squat_depth, self.t_squat, self.t_push, self.takeoff_velocity, t0=self.t_start, g=G,
            landing_depth=self.landing_depth, t_land_absorb=self.t_land_absorb, t_recover=self.t_recover,
        )
        p = self.profile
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
        self.com_xy = np.array(self.com0[:2], dtype=float)  # the CoM stays where it stands
        z_low = min(z0 - self.squat_depth, z0 - self.landing_depth) - 0.03  # with the push's undershoot
        self.lean = lean_map(r, z0, z_low) if self.balance_lean else np.zeros(3)
        self.torso_R0 = self.torso_task.ref.rotation.copy()
        self.pelvis_R0 = self.pelvis_task.ref.rotation.copy()
        self._gains_standing = self._gains_now = (self.com_kp, self.torso_kp, self.posture_kp)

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
        z, vz, az = self.profile(t)
        com = np.array([self.com_xy[0], self.com_xy[1], z])
        self.com_task.set_reference(com, np.array([0.0, 0.0, vz]), np.array([0.0, 0.0, az]))
        if self.balance_lean:
            th, dth, ddth = _lean_at(self.lean, z - self.profile.z_stand, vz, az)
            Ry = _rot_y(th)
            w, dw = np.array([0.0, 0.0, 0.0, 0.0, dth, 0.0]), np.array([0.0, 0.0, 0.0, 0.0, ddth, 0.0])
            self.torso_task.set_reference(Ry @ self.torso_R0, velocity=w, acceleration=dw)
            self.pelvis_task.set_reference(Ry @ self.pelvis_R0, velocity=w, acceleration=dw)
        flight = self.t_takeoff <= t < self.t_touchdown
        self.com_task.active = not flight
        self.torso_task.active = self.pelvis_task.active = self.flight_orientation or not flight
        for s in ("left", "right"):
            self.set_swing(s, flight)
            c = self.feet[s]
            c.ramp_force = self.break_force if t < self.t_takeoff else self.land_force
            if flight:
                pos, vel, acc = self.swing[s](t)
                self.foot_tasks[s].set_reference(pin.SE3(self.sole0[s].rotation, pos),
                                                 velocity=np.r_[vel, 0.0, 0.0, 0.0],
                                                 acceleration=np.r_[acc, 0.0, 0.0, 0.0])
        # landing compliance: low gains at touch-down, min-jerk back to standing
        if t >= self.t_touchdown:
            s = min(max((t - self.t_touchdown) / self.gain_recover, 0.0), 1.0)
            kc, kt, kq = (float(min_jerk(lo, hi, s)) for lo, hi in
                          zip((self.com_kp_land, self.torso_kp_land, self.posture_kp_land), self._gains_standing,
                              strict=True))
        else:
            kc, kt, kq = self._gains_standing
        if (kc, kt, kq) != self._gains_now:
            self._gains_now = (kc, kt, kq)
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


Jump.duration = round(Jump.timeline(), 3)


# ---------------------------------------------------------------------- measurements
def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index pairs of the True runs of a boolean array."""
    if not mask.size:
        return []
    d = np.diff(np.r_[0, mask.astype(np.int8), 0])
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def jump_metrics(log, mass: float, settle_band: float = 0.005, settle_speed: float = 0.02) -> dict:
    """Flight, height gain, landing impact and settling, measured from the simulator's log.

    ``flight_time_s``: the longest interval with neither sole in contact (MuJoCo contact flags),
    bounded by contact on both sides; ``takeoff_s``/``touchdown_s`` its ends; ``rebound_air_s``: the
    time with both soles off the ground after that touch-down (bounces); ``base_height_gain_m`` /
    ``com_height_gain_m``: highest minus initial height; ``landing_impact_N`` (and in body weights
    ``landing_impact_bw``): the largest true sum of the soles' normal forces from the touch-down on;
    ``settle_time_s``: time from the touch-down after which the CoM stays within ``settle_band`` of its
    final height and slower than ``settle_speed`` (NaN if it never does); ``base_pitch_max_rad``:
    the largest |pitch| of the base.
    """
    nan = math.nan
    out = {"flight_time_s": 0.0, "takeoff_s": nan, "touchdown_s": nan, "rebound_air_s": nan,
           "base_height_gain_m": nan, "com_height_gain_m": nan, "landing_impact_N": nan,
           "landing_impact_bw": nan, "settle_time_s": nan, "base_pitch_max_rad": nan}
    if not log.n:
        return out
    dt = log.dt
    out["base_height_gain_m"] = float(log.base_height.max() - log.base_height[0])
    out["com_height_gain_m"] = float(log.com[:, 2].max() - log.com[0, 2])
    qx, qy, qz, qw = log.q[:, 3], log.q[:, 4], log.q[:, 5], log.q[:, 6]
    pitch = np.arcsin(np.clip(2.0 * (qw * qy - qz * qx), -1.0, 1.0))
    out["base_pitch_max_rad"] = float(np.abs(pitch).max())
    air = ~(log.touch["foot_left"] | log.touch["foot_right"])
    runs = [(a, b) for a, b in _runs(air) if a > 0 and b < log.n]  # bounded by contact on both sides
    if not runs:
        return out
    a, b = max(runs, key=lambda ab: ab[1] - ab[0])
    out["flight_time_s"] = float((b - a) * dt)
    out["takeoff_s"] = float(log.t[a])
    out["touchdown_s"] = float(log.t[b])
    out["rebound_air_s"] = float(air[b:].sum() * dt)
    fz = log.wrench["foot_left"][b:, 2] + log.wrench["foot_right"][b:, 2]
    if fz.size:
        out["landing_impact_N"] = float(fz.max())
        out["landing_impact_bw"] = float(fz.max() / (mass * G))
    # settled: from some time on, the CoM height stays in a band around its final value and is slow
    com = log.com[b:]
    if com.shape[0] > 2:
        tail = max(1, int(round(0.2 / dt)))
        z_end = float(np.mean(com[-tail:, 2]))
        speed = np.linalg.norm(np.gradient(com, dt, axis=0), axis=1)
        bad = (np.abs(com[:, 2] - z_end) > settle_band) | (speed > settle_speed)
        if not bad[-1]:
            last_bad = np.flatnonzero(bad)
            k = int(last_bad[-1]) + 1 if last_bad.size else 0
            out["settle_time_s"] = float(k * dt)
    return out


# ---------------------------------------------------------------------- trunk lean
def _rot_y(th: float) -> np.ndarray:
    c, s = math.cos(th), math.sin(th)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _lean_at(coef: np.ndarray, dz: float, vz: float, az: float) -> tuple[float, float, float]:
    """θ(dz) = c1 dz + c2 dz² + c3 dz³ and its time derivatives along dz(t)."""
    c1, c2, c3 = coef
    th = dz * (c1 + dz * (c2 + dz * c3))
    d1 = c1 + dz * (2.0 * c2 + 3.0 * c3 * dz)
    d2 = 2.0 * c2 + 6.0 * c3 * dz
    return th, d1 * vz, d2 * vz * vz + d1 * az


def _stance_ik(model, data, q, cols, feet, targets, com_target, R_base, iters: int = 30) -> np.ndarray:
    """Base and legs (velocity columns ``cols``) solving: soles on ``targets``, CoM on ``com_target``,
    base rotation ``R_base``; the other joints keep their angles (Newton, 18 equations, 18 unknowns)."""
    import pinocchio as pin

    for _ in range(iters):
        pin.computeJointJacobians(model, data, q)
        pin.framesForwardKinematics(model, data, q)
        c = pin.centerOfMass(model, data, q)
        Rb = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
        e = np.concatenate([pin.log6(data.oMf[f].actInv(T)).vector for f, T in zip(feet, targets, strict=True)]
                           + [com_target - c, pin.log3(Rb.T @ R_base)])
        J = np.vstack([pin.getFrameJacobian(model, data, f, pin.ReferenceFrame.LOCAL) for f in feet]
                      + [pin.jacobianCenterOfMass(model, data, q), np.eye(3, model.nv, 3)])
        dv = np.zeros(model.nv)
        dv[cols] = np.linalg.lstsq(J[:, cols], e, rcond=None)[0]
        q = pin.integrate(model, q, dv)
        if np.linalg.norm(e) < 1e-11:
            break
    return q


def lean_map(robot, z_stand: float, z_low: float, n: int = 25) -> np.ndarray:
    """Trunk pitch θ(Δz) (pelvis and torso together, forward positive) that keeps the centroidal
    angular momentum zero while the CoM moves vertically with the soles on the ground.

    Holding the trunk upright, a vertical CoM motion swings the legs and carries pitch angular
    momentum (Talos: L_y ≈ 8 kg·m² per m/s of CoM speed at standing height, i.e. 4.4 kg·m²/s at a
    0.5 m/s take-off, measured in MuJoCo), which the flight turns into a rotation of the whole body
    (0.2–0.3 rad of base pitch by the end of the landing). With the soles fixed, the CoM x-y fixed
    and the upper-body joints fixed, L_y = a(z, θ) ż + b(z, θ) θ̇ (stance inverse kinematics and
    central differences); the lean dθ/dz = −a / b is integrated (midpoint rule) from upright at
    ``z_stand`` down to ``z_low`` and fitted by a cubic in Δz = z − z_stand (returned: its
    coefficients c1, c2, c3). The squat then leans the trunk forward (≈ 0.1 rad at 8 cm) and the
    push brings it back upright, as a person does, and the take-off carries almost no spin.
    """
    import pinocchio as pin

    model = robot.model
    data = model.createData()
    q = robot.q_nominal.copy()
    legs = [i for i, nm in enumerate(robot.joint_names) if nm.startswith("leg_")]
    cols = np.r_[np.arange(6), robot.n_base + np.array(legs)]
    feet = [robot.frame_id(robot.foot(s)) for s in ("left", "right")]
    pin.framesForwardKinematics(model, data, q)
    targets = [pin.SE3(data.oMf[f]) for f in feet]
    c0 = pin.centerOfMass(model, data, q).copy()
    R0 = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
    h = 1e-5

    def solve(z, th, q):
        return _stance_ik(model, data, q, cols, feet, targets, np.r_[c0[0], c0[1], z], _rot_y(th) @ R0)

    def slope(z, th, q):  # dθ/dz = −a / b at (z, θ)
        q = solve(z, th, q)
        L = []
        for qa, qb in ((solve(z + h, th, q), solve(z - h, th, q)), (solve(z, th + h, q), solve(z, th - h, q))):
            v = pin.difference(model, qb, qa) / (2 * h)
            L.append(pin.computeCentroidalMomentum(model, data, q, v).angular[1])
        return -L[0] / L[1], q

    zs = np.linspace(z_stand, z_low, n)
    ths, th = [0.0], 0.0
    for z0, z1 in zip(zs[:-1], zs[1:], strict=True):
        k1, q = slope(z0, th, q)
        k2, _ = slope(0.5 * (z0 + z1), th + 0.5 * (z1 - z0) * k1, q)
        th += (z1 - z0) * k2
        ths.append(th)
    dz = zs - z_stand
    return np.linalg.lstsq(np.column_stack([dz, dz**2, dz**3]), np.array(ths), rcond=None)[0]


# ---------------------------------------------------------------------- take-off feasibility
def _squat_posture(robot, com_drop: float, iters: int = 60) -> np.ndarray:
    """The nominal posture with the base lowered (orientation kept) so that the CoM drops by
    ``com_drop``, the soles kept on their nominal placements (leg inverse kinematics)."""
    import pinocchio as pin

    m, d = robot.model, robot.model.createData()
    q0 = robot.q_nominal.copy()
    feet = [robot.frame_id(robot.foot(s)) for s in ("left", "right")]
    pin.framesForwardKinematics(m, d, q0)
    targets = [pin.SE3(d.oMf[f]) for f in feet]
    z_com0 = pin.centerOfMass(m, d, q0)[2]
    q = q0.copy()
    for _ in range(iters):
        # base height: Newton on the CoM height (dz_com/dz_base ≈ 1 in the step below)
        q[2] -= pin.centerOfMass(m, d, q)[2] - (z_com0 - com_drop)
        for _ in range(3):
            pin.computeJointJacobians(m, d, q)
            pin.framesForwardKinematics(m, d, q)
            e = np.concatenate([pin.log6(d.oMf[f].actInv(T)).vector for f, T in zip(feet, targets, strict=True)])
            J = np.vstack([pin.getFrameJacobian(m, d, f, pin.ReferenceFrame.LOCAL) for f in feet])
            J[:, :6] = 0.0  # move the legs only
            q = pin.integrate(m, q, np.linalg.lstsq(J, e, rcond=None)[0])
        if abs(pin.centerOfMass(m, d, q)[2] - (z_com0 - com_drop)) < 1e-6 and np.linalg.norm(e) < 1e-9:
            break
    return q


def push_feasibility(robot, profile: JumpProfile, n: int = 40) -> dict:
    """Quasi-static leg torques of the push, against the actuator limits.

    At ``n`` instants of the squat and push, the posture is the squat of the same CoM drop
    (:func:`_squat_posture`), the soles carry m (g + z̈) / 2 each, vertically through their centres,
    and the legs' own gravity is included (velocity terms are neglected). Returns the largest
    |τ| / τ_max over the leg joints (``peak_ratio``), the joint and time where it occurs, the peak
    per-foot force, and ``v_max``: the take-off velocity of a push from the squat bottom in which
    every instant uses the largest vertical force the leg torques allow.
    """
    import pinocchio as pin

    m, d = robot.model, robot.model.createData()
    mass = float(pin.computeTotalMass(m))
    feet = [robot.frame_id(robot.foot(s)) for s in ("left", "right")]
    legs = [i for i, nm in enumerate(robot.joint_names) if nm.startswith("leg_")]
    iv = np.array([robot.n_base + i for i in legs])
    tmax = robot.tau_max[legs]

    def lever(q):
        pin.computeJointJacobians(m, d, q)
        pin.framesForwardKinematics(m, d, q)
        g = pin.computeGeneralizedGravity(m, d, q)[iv]
        a = sum(pin.getFrameJacobian(m, d, f, pin.ReferenceFrame.LOCAL)[2] for f in feet)[iv] / 2.0
        return g, a  # τ_legs(F) = g − a F, F the total vertical force

    ts = np.linspace(profile.t0, profile.t_takeoff, n)
    best = {"peak_ratio": 0.0, "joint": "", "t": 0.0, "peak_foot_force_N": 0.0}
    for t in ts:
        z, _, az = profile(t)
        F = mass * (G + az)
        g, a = lever(_squat_posture(robot, profile.z_stand - z))
        ratio = np.abs(g - a * F) / tmax
        k = int(np.argmax(ratio))
        best["peak_foot_force_N"] = max(best["peak_foot_force_N"], float(F) / 2.0)
        if ratio[k] > best["peak_ratio"]:
            best.update(peak_ratio=float(ratio[k]), joint=robot.joint_names[legs[k]], t=float(t))
    # the largest take-off speed with the torque-limited force at every height of the push
    zs = np.linspace(profile.z_stand - profile.squat_depth, profile.z_takeoff, n)
    acc = []
    for z in zs:
        g, a = lever(_squat_posture(robot, profile.z_stand - z))
        lo, hi = 0.0, 20.0 * mass * G  # bisection on the total force within the torque limits
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if np.all(np.abs(g - a * mid) <= tmax) else (lo, mid)
        acc.append(lo / mass - G)
    acc = np.maximum(acc, 0.0)
    v2 = float(np.sum((acc[1:] + acc[:-1]) * np.diff(zs)))  # 2 ∫ z̈ dz by the trapezoid rule
    best["v_max"] = float(math.sqrt(max(v2, 0.0)))
    return best
