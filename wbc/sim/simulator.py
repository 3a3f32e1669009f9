"""The MuJoCo world: a scene stepped with torques, read in pinocchio conventions (:class:`World`)."""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from ..errors import ConfigError, SimulationError
from . import contact_readout, step_kernels
from .contact_readout import ReadoutTables
from .contact_sensing import ContactSensing, _cross, _StepPlan
from .grasps import Grasping
from .scene import Scene, build_scene
from .step_kernels import pin_state, step_inputs
from .world import World

_BAD_STATE_WARNINGS = (
    int(mujoco.mjtWarning.mjWARN_BADQPOS),
    int(mujoco.mjtWarning.mjWARN_BADQVEL),
    int(mujoco.mjtWarning.mjWARN_BADQACC),
)


@dataclass
class _Push:
    t0: float
    t1: float
    body: int
    force: np.ndarray


class Simulator(Grasping, ContactSensing, World):
    """A robot in a MuJoCo scene, driven by joint torques: the :class:`World` with true contact physics.

    All inputs and outputs use pinocchio's conventions (see ``DESIGN.md``): q with the base
    quaternion (x, y, z, w), v with the base linear and angular velocity in the base frame,
    joints in ``robot.joint_names`` order; wrenches are [f (3), m (3)] applied BY the
    environment ON the robot.

    Timing of what is read: :meth:`state` and :meth:`frame_placement` refer to the current
    state (after the last step). Contact quantities (:meth:`contact_wrench`,
    :meth:`in_contact`, :meth:`ground_contacts`) are the ones MuJoCo solved during the last
    step, i.e. the forces that acted over it, computed at the state at the step's start
    with the torque applied in it; they are expressed at the frame's pose at that same
    instant. After :meth:`reset` they are those of a zero-torque forward pass.

    The simulator works on its own copy of the scene's model (grasps edit ``eq_data``), so
    one :class:`Scene` can back several simulators.

    Args:
        scene: a :class:`Scene`, or a :class:`~wbc.robot.RobotModel` (then
            :func:`build_scene` is called with ``**build_kwargs``).
    """

    def __init__(self, scene, **build_kwargs) -> None:
        if not isinstance(scene, Scene):
            scene = build_scene(scene, **build_kwargs)
        elif build_kwargs:
            raise ConfigError("build options go to build_scene, not to a Simulator of an already built Scene")
        self.scene = scene
        self.robot = scene.robot
        self.model = copy.deepcopy(scene.model)
        self.data = mujoco.MjData(self.model)
        self._kin = mujoco.MjData(self.model)  # kinematics of the current state
        # MjData's arrays are fixed buffers: their views, read every step, taken once
        d, k = self.data, self._kin
        self._qpos, self._qvel, self._ctrl = d.qpos, d.qvel, d.ctrl
        self._quat = d.qpos[3:7]  # the base's orientation (w, x, y, z)
        self._site_xpos, self._site_xmat = d.site_xpos, d.site_xmat
        self._cdof, self._subtree_com = d.cdof, d.subtree_com
        self._kin_qpos, self._kin_site_xpos, self._kin_site_xmat = k.qpos, k.site_xpos, k.site_xmat
        m = self.model
        self.dt = float(m.opt.timestep)
        self.na = len(scene.qpos_adr)
        self._qadr = scene.qpos_adr
        self._dadr = scene.dof_adr
        # pinocchio's q and v[3:] read from qpos and qvel
        self._q_from = np.concatenate(([0, 1, 2, 4, 5, 6, 3], scene.qpos_adr)).astype(np.intp)
        self._v_from = np.concatenate(([3, 4, 5], scene.dof_adr)).astype(np.intp)
        self._tau_lo = m.actuator_ctrlrange[:, 0].copy()
        self._tau_hi = m.actuator_ctrlrange[:, 1].copy()
        self._tau_shape = (self.na,)
        self._R9 = np.empty(9)
        self._nq_pin, self._nv_pin = self.robot.nq, self.robot.nv
        self._qvel_prev = np.zeros(m.nv)  # state at the start of the last step
        self._qpos_start = np.zeros(m.nq)
        self._qpos_start[3] = 1.0
        # MuJoCo's data holds the kinematics of a step's start state after the step, but for
        # RK4 (its later stages) and several steps in one call (_start_kin: the last call's)
        self.keeps_step_start = int(m.opt.integrator) != int(mujoco.mjtIntegrator.mjINT_RK4)
        self._elliptic = int(m.opt.cone) == int(mujoco.mjtCone.mjCONE_ELLIPTIC)  # contact forces: efc rows
        self._start_kin = False
        self._geom_body = m.geom_bodyid.copy()  # (a robot geom's body is not the world, 0)
        # body -> its parent, to test subtree membership
        self._pushes: list[_Push] = []
        self._pushed_bodies: set[int] = set()
        self._grasps: dict[str, tuple[str, str]] = {}  # hand frame -> (target geom, kind)
        self._grasp_version = 0  # counts the grasps made and released
        self._grasp_tables: dict[tuple[str, ...], tuple] = {}  # frames -> their grasps' (Grasping)
        self._f6n = np.empty((0, 6))  # per-contact buffers, grown by _contacts
        self._con_F = self._f6n  # the last step's contact forces (n, 6): a view of _f6n
        self._nstep = 0
        self._kin_step = -1
        self._contact_step = -1
        self._body_sets: dict[tuple[str, bool], np.ndarray] = {}  # (frame, subtree) -> (nbody,) bool
        self._masks: dict[tuple[str, bool], np.ndarray] = {}  # the last step's contact masks
        self._con_Cbuf, self._con_fnbuf = np.empty((0, 6)), np.empty(0)
        self._con_bodybuf, self._con_otherbuf = np.empty(0, dtype=np.intp), np.empty(0, dtype=np.intp)
        self._con_body, self._con_other = self._con_bodybuf, self._con_otherbuf
        self._con_pos, self._con_C, self._con_fn = np.empty((0, 3)), self._con_Cbuf, self._con_fnbuf
        # the per-contact buffers in the order the kernels take them
        self._con_bufs = (self._con_F, self._con_C, self._con_fn, self._con_body, self._con_other)
        self._site_ids: dict[tuple[str, ...], np.ndarray] = {}  # frames -> their site ids
        self._readouts: dict[tuple, ReadoutTables] = {}  # (frames, subtree) -> the kernel's tables
        self._outside: dict[frozenset, np.ndarray] = {}  # allowed body names -> (nbody,) not allowed
        self._plans: dict[tuple, _StepPlan] = {}  # (frames, allowed) -> step_measurements' tables
        self._plan: _StepPlan | None = None  # the last one asked for
        contact_readout.warm_up()
        step_kernels.warm_up()
        self._bad_count = 0
        self.reset(self.robot.q_nominal)

    # ------------------------------------------------------------------ properties
    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return float(self.data.time)

    @property
    def foot_frames(self) -> tuple[str, ...]:
        return self.scene.foot_frames

    @property
    def applied_torque(self) -> np.ndarray:
        """(na,) joint torques applied in the last step, after clipping [N·m], pinocchio order."""
        return self.data.actuator_force.copy()

    @property
    def tau_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) torque limits [N·m], pinocchio order (copies)."""
        return self._tau_lo.copy(), self._tau_hi.copy()

    # ------------------------------------------------------------------ conversions
    def q_pin_to_mj(self, q: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        return self.scene.q_pin_to_mj(q, out)

    def q_mj_to_pin(self, qpos: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        return self.scene.q_mj_to_pin(qpos, out)

    def v_pin_to_mj(self, v: np.ndarray, q: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        return self.scene.v_pin_to_mj(v, q, out)

    def v_mj_to_pin(self, qvel: np.ndarray, qpos: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        return self.scene.v_mj_to_pin(qvel, qpos, out)

    # ------------------------------------------------------------------ state
    def reset(self, q: np.ndarray | None = None, v: np.ndarray | None = None, t: float = 0.0) -> None:
        """Reset to pinocchio state (q, v) at time t [s]; clears pushes and grasps.

        ``q`` defaults to the robot's nominal posture (soles on the ground), ``v`` to zero.
        The base quaternion must be normalised (it is checked to 1e-6).
        """
        r = self.robot
        q = r.q_nominal if q is None else r.check_q(q)
        v = np.zeros(r.nv) if v is None else r.check_v(v)
        if abs(float(np.linalg.norm(q[3:7])) - 1.0) > 1e-6:
            raise ConfigError(f"the base quaternion of q must be normalised, its norm is {np.linalg.norm(q[3:7])}")
        d = self.data
        mujoco.mj_resetData(self.model, d)
        self._clear_pushes()
        self._pushes.clear()
        for hand in list(self._grasps):
            self.release(hand)
        self.scene.q_pin_to_mj(q, d.qpos)
        self.scene.v_pin_to_mj(v, q, d.qvel)
        d.time = float(t)
        self._after_external_write()

    def set_state_mj(self, qpos: np.ndarray, qvel: np.ndarray | None = None, t: float | None = None) -> None:
        """Write a MuJoCo-convention state (qpos with (w,x,y,z), qvel linear part in world)."""
        m, d = self.model, self.data
        qpos = np.asarray(qpos, dtype=float)
        if qpos.shape != (m.nq,) or not np.all(np.isfinite(qpos)):
            raise ConfigError(f"qpos must be ({m.nq},) finite numbers")
        d.qpos[:] = qpos
        if qvel is not None:
            qvel = np.asarray(qvel, dtype=float)
            if qvel.shape != (m.nv,) or not np.all(np.isfinite(qvel)):
                raise ConfigError(f"qvel must be ({m.nv},) finite numbers")
            d.qvel[:] = qvel
        if t is not None:
            d.time = float(t)
        self._after_external_write()

    def _after_external_write(self) -> None:
        """After writing the state: a zero-torque forward pass, so that contact quantities and
        :meth:`acceleration` are those of the new state."""
        d = self.data
        d.ctrl[:] = 0.0
        d.qacc_warmstart[:] = 0.0
        mujoco.mj_forward(self.model, d)
        self._qvel_prev[:] = d.qvel
        self._qpos_start[:] = d.qpos
        self._start_kin = False
        self._bad_count = self._bad_warnings()
        self._nstep += 1  # invalidates the caches

    def state(
        self, q_out: np.ndarray | None = None, v_out: np.ndarray | None = None
    ) -> tuple[float, np.ndarray, np.ndarray]:
        """(t [s], q, v) in pinocchio conventions (new arrays unless ``q_out``/``v_out`` given)."""
        d = self.data
        qpos, qvel = self._qpos, self._qvel
        q = np.empty(self._nq_pin) if q_out is None else q_out
        v = np.empty(self._nv_pin) if v_out is None else v_out
        mujoco.mju_quat2Mat(self._R9, self._quat)
        # q: base position, quaternion (x, y, z, w), joints; v: R^T v_world, base angular rate
        # (body axes), joint rates
        pin_state(qpos, qvel, self._R9, self._q_from, self._v_from, q, v)
        return float(d.time), q, v

    def state_mj(self) -> tuple[float, np.ndarray, np.ndarray]:
        """(t, qpos, qvel) in MuJoCo conventions (copies)."""
        d = self.data
        return float(d.time), d.qpos.copy(), d.qvel.copy()

    # ------------------------------------------------------------------ stepping
    def step(self, tau: np.ndarray, nstep: int = 1) -> None:
        """Apply joint torques ``tau`` (na,) [N·m] (pinocchio joint order) for ``nstep``
        MuJoCo steps of ``dt`` each. MuJoCo clips them to the effort limits (the motors'
        ``ctrlrange``); :attr:`applied_torque` is what was applied.

        Pushes are switched on and off at the start of each call.

        Raises:
            ConfigError: tau of the wrong shape or not finite.
            SimulationError: MuJoCo found the state diverging (it resets its data then).
        """
        tau = np.asarray(tau, dtype=float)
        if tau.shape != self._tau_shape:
            raise ConfigError(f"tau must have shape ({self.na},), got {tau.shape}")
        if nstep != 1 and not (isinstance(nstep, (int, np.integer)) and nstep >= 1):
            raise ConfigError(f"nstep must be a positive integer, got {nstep!r}")
        d, ctrl = self.data, self._ctrl
        if not step_inputs(tau, ctrl, self._qpos, self._qvel, self._qpos_start, self._qvel_prev):
            ctrl[:] = 0.0  # (the start state is kept)
            raise ConfigError("tau is not finite")
        if self._pushes or self._pushed_bodies:
            self._apply_pushes()
        self._start_kin = False
        t_expected = d.time + (nstep - 0.5) * self.dt
        if nstep == 1:
            mujoco.mj_step(self.model, d)
        else:
            mujoco.mj_step(self.model, d, int(nstep))
        self._nstep += 1
        # MuJoCo resets the data (time too) when the state diverges
        if d.time < t_expected or t_expected < self.dt:
            bad = self._bad_warnings()
            if bad != self._bad_count:
                self._bad_count = bad
                raise SimulationError(
                    f"the MuJoCo simulation diverged near t = {t_expected:.4f} s (bad qpos/qvel/qacc); "
                    "MuJoCo reset its data"
                )
        self._start_kin = nstep == 1 and self.keeps_step_start

    def acceleration(self) -> np.ndarray:
        """(nv,) q̈ [m/s², rad/s²] of the last step in pinocchio's convention: the derivative
        of v at the step's start state (MuJoCo's qacc, mapped back).

        With ``v_mj = T v_pin`` the linear part needs d/dt(R v) = R(ω × v + v̇):
        ``v̇_lin = Rᵀ qacc_lin − ω × v_lin``. Exact for the implicitfast / Euler integrators
        (for RK4, MuJoCo's qacc is that of the first stage only).
        """
        d = self.data
        a = np.empty(self._nv_pin)
        R9 = np.empty(9)
        mujoco.mju_quat2Mat(R9, self._qpos_start[3:7])
        R = R9.reshape(3, 3)
        qv = self._qvel_prev
        v_lin = qv[0:3] @ R
        w = qv[3:6]
        a[0:3] = d.qacc[0:3] @ R - _cross(w, v_lin)
        a[3:6] = d.qacc[3:6]
        a[6:] = d.qacc[self._dadr]
        return a

    def _bad_warnings(self) -> int:
        w = self.data.warning
        return sum(int(w[i].number) for i in _BAD_STATE_WARNINGS)

    # ------------------------------------------------------------------ pushes
    def push(self, body: str, force, duration: float) -> None:
        """Push ``body`` with ``force`` (3,) [N] in the world frame, at its centre of mass,
        for ``duration`` [s] starting now. ``body`` is a MuJoCo body or a frame with a site."""
        self.schedule_push(self.time, body, force, duration)

    def schedule_push(self, t0: float, body: str, force, duration: float) -> None:
        """Push ``body`` with world ``force`` (3,) [N] at its CoM during [t0, t0 + duration) [s]."""
        f = self.check_push(force, duration)
        bid = self.scene.body_id(body)
        self._pushes.append(_Push(float(t0), float(t0) + float(duration), bid, f))

    def _apply_pushes(self) -> None:
        d = self.data
        # a push is on during the steps whose start time lies in [t0, t1); half a step of slack
        t = d.time + 0.5 * self.dt
        self._clear_pushes()
        keep: list[_Push] = []
        for p in self._pushes:
            if t >= p.t1:
                continue
            keep.append(p)
            if t >= p.t0:
                d.xfrc_applied[p.body, 0:3] += p.force
                self._pushed_bodies.add(p.body)
        self._pushes = keep

    def _clear_pushes(self) -> None:
        for b in self._pushed_bodies:
            self.data.xfrc_applied[b, :] = 0.0
        self._pushed_bodies.clear()

    # ------------------------------------------------------------------ kinematics
    def frame_placement(self, frame: str) -> tuple[np.ndarray, np.ndarray]:
        """(R (3, 3), p (3,) [m]) of ``frame`` in the world at the current state, from its site."""
        sid = self.scene.site_id(frame)
        kd = self._kinematics()
        return kd.site_xmat[sid].reshape(3, 3).copy(), kd.site_xpos[sid].copy()

    def frame_placements(self, frames: Sequence[str], R_out: np.ndarray, p_out: np.ndarray) -> None:
        """:meth:`frame_placement` of each of the k ``frames`` into ``R_out`` (k, 3, 3) and
        ``p_out`` (k, 3) [m], from one kinematics pass."""
        sids = self._sites(frames)
        self._kinematics()
        R_out[:] = self._kin_site_xmat[sids].reshape(-1, 3, 3)
        p_out[:] = self._kin_site_xpos[sids]

    def step_start_placements(self, frames: Sequence[str], R_out: np.ndarray, p_out: np.ndarray) -> None:
        """:meth:`frame_placements` of the state the last step started from: MuJoCo's own
        kinematics of it, which the step computed (the same numbers), else (RK4, several
        steps in one call, a diverged step, a reset) a kinematics pass of that state."""
        sids = self._sites(frames)
        if self._start_kin:
            xmat, xpos = self._site_xmat, self._site_xpos
        else:
            self._kin_qpos[:] = self._qpos_start
            mujoco.mj_kinematics(self.model, self._kin)
            self._kin_step = -1  # the kinematics data no longer holds the current state
            xmat, xpos = self._kin_site_xmat, self._kin_site_xpos
        R_out[:] = xmat[sids].reshape(-1, 3, 3)
        p_out[:] = xpos[sids]

    def _sites(self, frames: Sequence[str]) -> np.ndarray:
        """(k,) site ids of ``frames`` (cached per tuple of frames)."""
        key = frames if isinstance(frames, tuple) else tuple(frames)
        sids = self._site_ids.get(key)
        if sids is None:
            sids = self._site_ids[key] = np.array([self.scene.site_id(f) for f in key], dtype=np.intp)
        return sids

    def _kinematics(self) -> mujoco.MjData:
        if self._kin_step != self._nstep:
            self._kin_qpos[:] = self._qpos
            mujoco.mj_kinematics(self.model, self._kin)
            self._kin_step = self._nstep
        return self._kin
