"""The model as the world: the robot model's own rigid-contact dynamics, integrated.

A :class:`World` without MuJoCo. Each step it takes the contacts the behaviour's schedule makes
active (:meth:`ModelWorld.set_contacts`), constrains the same degrees of freedom of the same
frames with contacts of its own (a point 3, a line 5, a plane 6), and computes from the
contact-consistent dynamics of :mod:`wbc.dynamics` the acceleration (10) and the contact
wrenches (9) under the applied torques (clipped to the model's limits) and any push:

    Γ = Sᵀ τ + Σ_pushes J_pᵀ F_p,   q̈ = Φ Γ + q̈₀ (10),   f = −J̄cᵀ Γ + μc + pc (9)

then integrates by semi-implicit (symplectic) Euler on the configuration manifold:

    v ← v + dt q̈,   q ← q ⊕ dt v   (``pin.integrate``).

The world's contacts are anchored where their frame is when the schedule makes them, and hold
there through a Baumgarte term Jc q̈ + J̇c v = −kp e − kd ė (gains :attr:`kp`, :attr:`kd`)
that removes the integrator's drift. They are rigid and bilateral: the model world never slips
and never lifts a foot, and it reports a pulling contact as a negative normal force (the metrics
then count it as violated). Props (ladders, walls) and grasps do not exist in it; the runner
refuses behaviours that need them. A push acts at the origin of the named frame (MuJoCo's at the
body's centre of mass).

The world owns its :class:`~wbc.robot.RobotModel` and keeps it updated at the current state;
it must not be the controller's.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..contacts import Contact, LineContact, PlaneContact, PointContact
from ..dynamics import contact_dynamics
from ..errors import ConfigError, SimulationError
from ..robot import RobotModel
from .world import World

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass
class _Push:
    t0: float
    t1: float
    fid: int
    force: np.ndarray  # (3,) [N], world axes


class ModelWorld(World):
    """The robot model's rigid-contact dynamics as the world (see the module docstring).

    Args:
        robot: the world's own robot model (not the controller's instance).
        dt: step [s] (> 0).
        kp, kd: Baumgarte gains of the contacts' drift from their anchors [1/s², 1/s] (>= 0).
    """

    def __init__(self, robot: RobotModel, *, dt: float = 1e-3, kp: float = 100.0, kd: float = 20.0) -> None:
        if not isinstance(robot, RobotModel):
            raise ConfigError(f"robot must be a RobotModel, got {type(robot).__name__}")
        if not (dt > 0 and np.isfinite(dt)):
            raise ConfigError(f"dt must be a positive number of seconds, got {dt!r}")
        if not (kp >= 0 and kd >= 0):
            raise ConfigError(f"contact gains must be >= 0, got kp={kp}, kd={kd}")
        self.robot = robot
        self.dt = float(dt)
        self.kp, self.kd = float(kp), float(kd)
        self.na = robot.na
        self._S_T = robot.S.T  # (nv, na)
        self._own: dict[tuple[str, str], Contact] = {}  # (frame, kind) -> the world's contact
        self._planned: list[Contact] = []  # the world's contacts for the next step
        self._acting: list[Contact] = []  # those of the last step
        self._wrench: dict[str, np.ndarray] = {}  # frame -> (6,) of the last step
        self._pushes: list[_Push] = []
        self._tau = np.zeros(self.na)
        self._qdd = np.zeros(robot.nv)
        self.reset()

    # ------------------------------------------------------------------ state
    @property
    def time(self) -> float:
        return self._t

    def reset(self, q: np.ndarray | None = None, v: np.ndarray | None = None, t: float = 0.0) -> None:
        r = self.robot
        q = r.q_nominal.copy() if q is None else r.check_q(q).copy()
        v = np.zeros(r.nv) if v is None else r.check_v(v).copy()
        if r.floating and abs(float(np.linalg.norm(q[3:7])) - 1.0) > 1e-6:
            raise ConfigError(f"the base quaternion of q must be normalised, its norm is {np.linalg.norm(q[3:7])}")
        self._q, self._v, self._t = q, v, float(t)
        self._pushes.clear()
        self._planned, self._acting = [], []
        self._wrench.clear()
        r.update(self._q, self._v)

    def state(self) -> tuple[float, np.ndarray, np.ndarray]:
        return self._t, self._q.copy(), self._v.copy()

    @property
    def applied_torque(self) -> np.ndarray:
        """(na,) torques applied in the last step, after clipping to ±``robot.tau_max`` [N·m]."""
        return self._tau.copy()

    def acceleration(self) -> np.ndarray:
        """(nv,) q̈ of the last step (10), pinocchio convention."""
        return self._qdd.copy()

    # ------------------------------------------------------------------ stepping
    def set_contacts(self, contacts: Sequence[Contact]) -> None:
        """Constrain, from the next step on, the frames and DOF of ``contacts``: a contact
        not active in the last step is anchored at its frame's current placement."""
        planned = []
        for c in contacts:
            if not isinstance(c, Contact):
                raise ConfigError(f"contacts must be Contact objects, got {type(c).__name__}")
            key = (c.frame, c.kind)
            own = self._own.get(key)
            if own is None:
                own = self._own[key] = self._contact_like(c)
            planned.append(own)
        self._planned = planned

    def _contact_like(self, c: Contact) -> Contact:
        self.robot.frame_id(c.frame)  # an unknown frame fails here, by name
        if isinstance(c, PlaneContact):
            return PlaneContact(c.frame, c.lx, c.ly, kp=self.kp, kd=self.kd)
        if isinstance(c, LineContact):
            return LineContact(c.frame, c.ly, kp=self.kp, kd=self.kd)
        if isinstance(c, PointContact):
            return PointContact(c.frame, kp=self.kp, kd=self.kd)
        raise ConfigError(f"the model world represents point, line and plane contacts, not {type(c).__name__}")

    def schedule_push(self, t0: float, body: str, force, duration: float) -> None:
        """Push the origin of frame ``body`` with world ``force`` (3,) [N] during [t0, t0 + duration)."""
        f = self.check_push(force, duration)
        self._pushes.append(_Push(float(t0), float(t0) + float(duration), self.robot.frame_id(body), f))

    def step(self, tau: np.ndarray) -> None:
        r = self.robot
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (self.na,):
            raise ConfigError(f"tau must have shape ({self.na},), got {tau.shape}")
        if not np.all(np.isfinite(tau)):
            raise ConfigError("tau is not finite")
        # r is updated at the current state (reset and every step leave it so)
        active_before = {id(c) for c in self._acting}
        for c in self._planned:
            if id(c) not in active_before:
                c.anchor(r)
        np.clip(tau, -r.tau_max, r.tau_max, out=self._tau)
        Gamma = self._S_T @ self._tau
        tm = self._t + 0.5 * self.dt  # a push acts in the steps whose start lies in [t0, t1)
        for p in self._pushes:
            if p.t0 <= tm < p.t1:
                Gamma += r.jacobian(p.fid, LWA)[:3].T @ p.force
        cd = contact_dynamics(r, self._planned)
        qdd = cd.qdd(Gamma)  # (10)
        f = cd.wrenches(Gamma)  # (9)
        if not (np.all(np.isfinite(qdd)) and np.all(np.isfinite(f))):
            raise SimulationError(f"the model world's dynamics are not finite at t = {self._t:.4f} s")
        self._qdd[:] = qdd
        self._wrench.clear()
        o = 0
        for c in self._planned:
            self._wrench[c.frame] = c.wrench6(f[o : o + c.dim])
            o += c.dim
        self._acting = list(self._planned)
        self._v = self._v + self.dt * qdd  # semi-implicit Euler: the new velocity moves q
        self._q = pin.integrate(r.model, self._q, self.dt * self._v)
        self._t += self.dt
        r.update(self._q, self._v)

    # ------------------------------------------------------------------ measurements
    def frame_placement(self, frame: str) -> tuple[np.ndarray, np.ndarray]:
        M = self.robot.world_placement(frame)
        return M.rotation.copy(), M.translation.copy()

    def contact_wrench(self, frame: str) -> np.ndarray:
        self.robot.frame_id(frame)
        w = self._wrench.get(frame)
        return np.zeros(6) if w is None else w.copy()

    def in_contact(self, frame: str) -> bool:
        self.robot.frame_id(frame)
        return frame in self._wrench

    def body_of(self, frame: str) -> str:
        """Name of the joint whose body carries ``frame`` (pinocchio's fused bodies)."""
        m = self.robot.model
        return m.names[m.frames[self.robot.frame_id(frame)].parentJoint]

    def ground_contacts(self) -> list[str]:
        return sorted({self.body_of(c.frame) for c in self._acting})

    def __repr__(self) -> str:
        return f"ModelWorld({self.robot!r}, dt={self.dt}, kp={self.kp}, kd={self.kd})"

