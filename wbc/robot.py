"""RobotModel: the controller's belief of the robot, built on pinocchio.

The floating base is pinocchio's free-flyer joint: the paper's six virtual joints
(section II). ``q = [p_base (3), quat_base (x, y, z, w), joints]`` and
``v = [v_base (3), w_base (3) in the base's LOCAL frame, joint rates]``.

One call to :meth:`RobotModel.update` per control step computes, once, every term a
controller needs: A, b, g, frame placements, joint Jacobians (frame Jacobians and
drifts are read from them on demand and cached for the step), CoM, its Jacobian and
its drift.

Two paths give the frame terms, selected by :meth:`RobotModel.use_compiled_frames`:

- pinocchio's: ``updateFramePlacements`` for every frame at each update; a frame's Jacobian and
  drift by pinocchio's ``getFrameJacobian`` / ``getFrameClassicalAcceleration`` on demand,
  cached for the step;
- compiled (``wbc.frames``, the default where the model allows it): the frames in use are
  registered at their first request, and one compiled call per update composes exactly those
  from what ``computeAllTerms`` leaves (placements into ``data.oMf``, Jacobians and drifts into
  preallocated buffers), with the CoM drift, and copies A, nle, g, b, Jcom and com into the same
  buffer; no pinocchio frame function and no allocation in the step.
"""

from __future__ import annotations

import math
from typing import NoReturn

import numpy as np
import pinocchio as pin

from .errors import ConfigError, ModelError, UnknownNameError
from .frames import FrameKernel, compose, se3_table
from .robots import Description, RobotProfile
from .robots.loading import available_robots, from_urdf, load_robot  # noqa: F401  (re-exported)

LOCAL = pin.ReferenceFrame.LOCAL
_F64 = np.dtype(np.float64)
WORLD = pin.ReferenceFrame.WORLD
LOCAL_WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class RobotModel:
    """A pinocchio model with its data, profile, actuated selection and limits.

    Attributes (valid after :meth:`update`):
        A: (nv, nv) joint-space inertia matrix, symmetric (armature included).
        b: (nv,) Coriolis and centrifugal terms b(q, v).
        g: (nv,) gravity terms g(q).
        nle: (nv,) b + g.
        com: (3,) centre of mass in the world [m]; Jcom (3, nv); com_drift (3,) = J̇com v.
        On the compiled frame path these are views of one buffer, overwritten in place by the
        next update (pinocchio's path: fresh arrays at each update).
    Constant attributes:
        S: (na, nv) actuated selection (19)-(20); tau_max (na,) [N·m];
        q_min, q_max (na,) joint position limits [rad]; v_max (na,) [rad/s].

    ``compiled_frames`` selects the frame path (:meth:`use_compiled_frames`): None (the
    default) the compiled one where the model allows it (:attr:`compiled_frames_supported`),
    else pinocchio's; True the compiled one (a ModelError where the model does not allow it);
    False pinocchio's.
    On both paths, the arrays :meth:`jacobian` and :meth:`drift` return are the step's: read
    them within the step (the compiled path overwrites them in place at the next update, the
    default path drops them from its cache), copy what must outlive it.
    """

    def __init__(
        self,
        model: pin.Model,
        profile: RobotProfile | None = None,
        *,
        urdf_path: str | None = None,
        srdf_path: str | None = None,
        package_dirs: list[str] | None = None,
        q_nominal: np.ndarray | None = None,
        compiled_frames: bool | None = None,
        description: Description | None = None,
    ) -> None:
        self.model = model
        #: how the robot was described and what was changed in its model (wbc.robots.Description)
        self.description = description or Description("profile" if profile is not None else "none")
        self.urdf_path = urdf_path
        self.srdf_path = srdf_path
        self.package_dirs = package_dirs or []
        self.name = profile.name if profile else model.name
        if profile is not None:
            for fr in profile.extra_frames:
                self._add_frame(fr.name, fr.parent, fr.xyz, fr.rpy)
        self.data = model.createData()
        self.nq, self.nv = model.nq, model.nv
        self.floating = model.joints[1].shortname() == "JointModelFreeFlyer" if model.njoints > 1 else False
        self.n_base = 6 if self.floating else 0
        self.na = self.nv - self.n_base
        self.S = np.zeros((self.na, self.nv))
        self.S[:, self.n_base :] = np.eye(self.na)
        #: (2, nv) int64: each velocity row's parent row (-1 at a root), and one past the last row
        #: of its subtree (pinocchio's ``data.parents_fromRow``, ``nvSubtree_fromRow``): the
        #: sparsity of A that ``wbc.linalg_compiled.tree_inverse`` factors along
        subtree_end = np.arange(self.nv) + np.array(self.data.nvSubtree_fromRow)
        self.dof_tree = np.array([list(self.data.parents_fromRow), subtree_end], dtype=np.int64)
        self.joint_names: list[str] = [
            model.names[j] for j in range(2 if self.floating else 1, model.njoints)
        ]
        iq = model.nq - self.na
        self.tau_max = np.array(model.effortLimit[self.n_base :], dtype=float)
        self.q_min = np.array(model.lowerPositionLimit[iq:], dtype=float)
        self.q_max = np.array(model.upperPositionLimit[iq:], dtype=float)
        self.v_max = np.array(model.velocityLimit[self.n_base :], dtype=float)
        self.mass = float(pin.computeTotalMass(model))
        # for the CoM drift of update(), read once like the limits above (the model is taken
        # as fixed once built): the gravity, and the total mass data.mass[0] as computeAllTerms
        # accumulates it (computeSubtreeMasses sums in the same order; computeTotalMass does
        # not, and may differ in the last bit)
        self._gravity = np.array(model.gravity.linear, dtype=float)
        pin.computeSubtreeMasses(model, self.data)
        self._inv_mass = 1.0 / float(self.data.mass[0])
        self.profile = profile
        if profile is not None:
            for f in (*profile.feet.values(), *profile.hands.values(), profile.torso):
                self.frame_id(f)  # fail early on a profile that does not fit the model
        self.q_nominal = self._nominal(q_nominal)
        # per-step state
        self._q_shape, self._v_shape = (self.nq,), (self.nv,)
        self._zero_v = np.zeros(self.nv)
        il = np.tril_indices(self.nv, -1)
        self._strict_lower = np.zeros((self.nv, self.nv), dtype=bool)
        self._strict_lower[il] = True
        self.q = self.q_nominal.copy()
        self.v = np.zeros(self.nv)
        self._jac_cache: dict[tuple[int, int], np.ndarray] = {}
        self._drift_cache: dict[tuple[int, int], np.ndarray] = {}
        self._frames: FrameKernel | None = None
        self._oMf: tuple[pin.Data, np.ndarray | None] | None = None  # (data, its oMf viewed as (nframes, 12))
        self.update(self.q, self.v)
        if compiled_frames or (compiled_frames is None and self.compiled_frames_supported):
            self.use_compiled_frames(True)

    # ------------------------------------------------------------------ construction
    def _add_frame(self, name: str, parent: str, xyz, rpy) -> None:
        pid = self.frame_id(parent)
        pf = self.model.frames[pid]
        placement = pf.placement * pin.SE3(pin.rpy.rpyToMatrix(*rpy), np.asarray(xyz, float))
        self.model.addFrame(pin.Frame(name, pf.parentJoint, pid, placement, pin.FrameType.OP_FRAME))

    def _nominal(self, q_nominal: np.ndarray | None) -> np.ndarray:
        if q_nominal is not None:
            q = self.check_q(q_nominal)
            return q.copy()
        q = pin.neutral(self.model)
        prof = self.profile
        if prof is not None and prof.srdf_posture and self.srdf_path:
            pin.loadReferenceConfigurations(self.model, self.srdf_path, False)
            if self.model.referenceConfigurations.__contains__(prof.srdf_posture):
                q = np.array(self.model.referenceConfigurations[prof.srdf_posture])
        if prof is not None:
            for jname, angle in prof.nominal.items():
                if not self.model.existJointName(jname):
                    raise ModelError(f"profile {prof.name!r} names joint {jname!r}, not in the model")
                q[self.model.joints[self.model.getJointId(jname)].idx_q] = angle
            if self.floating and prof.feet:
                # put the soles on the ground z = 0
                pin.framesForwardKinematics(self.model, self.data, q)
                z = min(self.data.oMf[self.frame_id(f)].translation[2] for f in prof.feet.values())
                q[2] -= z
        return q

    def set_nominal(self, q) -> None:
        """Make ``q`` (nq,) the nominal posture (and the current state, at rest)."""
        self.q_nominal = self.check_q(q).copy()
        self.update(self.q_nominal.copy(), np.zeros(self.nv))

    # ------------------------------------------------------------------ lookup
    def frame_id(self, name: str) -> int:
        """Index of frame ``name`` (pinocchio's ``getFrameId``: the first frame of that name);
        an unknown name lists the closest frame names."""
        n, ids = self.__dict__.get("_frame_ids", (-1, {}))
        if n != self.model.nframes:  # the frames by name, first one kept; made again when frames are added
            frames = self.model.frames
            ids = {frames[i].name: i for i in reversed(range(len(frames)))}
            self._frame_ids = (len(frames), ids)
        fid = ids.get(name)
        if fid is None:
            raise UnknownNameError("frame", name, list(ids))
        return fid

    def foot(self, side: str) -> str:
        return self._side(self.profile.feet if self.profile else {}, side, "foot")

    def hand(self, side: str) -> str:
        return self._side(self.profile.hands if self.profile else {}, side, "hand")

    def _side(self, table: dict[str, str], side: str, what: str) -> str:
        if side not in table:
            raise UnknownNameError(f"{what} side", side, table)
        return table[side]

    @property
    def base_frame(self) -> str:
        """The body frame of the floating base (the pelvis of a humanoid)."""
        for f in self.model.frames:
            if f.parentJoint == 1 and f.type == pin.FrameType.BODY:
                return f.name
        return self.model.frames[1].name

    @property
    def sole_size(self) -> tuple[float, float]:
        if self.profile is None:
            raise ModelError(f"robot {self.name!r} has no profile, hence no sole size")
        return self.profile.sole_size

    # ------------------------------------------------------------------ validation
    def check_q(self, q) -> np.ndarray:
        """``q`` as a C-contiguous float64 (nq,) array (a copy where it is not one), finite; a
        ConfigError names what is wrong."""
        q = np.ascontiguousarray(q, dtype=float)
        if q.shape != (self.nq,):
            raise ConfigError(f"q must have shape ({self.nq},) for {self.name!r}, got {q.shape}")
        if not math.isfinite(q.sum()):  # a NaN or an infinity anywhere makes the sum non-finite
            raise ConfigError("q is not finite")
        return q

    def check_v(self, v) -> np.ndarray:
        """``v`` as a C-contiguous float64 (nv,) array (a copy where it is not one), finite."""
        v = np.ascontiguousarray(v, dtype=float)
        if v.shape != (self.nv,):
            raise ConfigError(f"v must have shape ({self.nv},) for {self.name!r}, got {v.shape}")
        if not math.isfinite(v.sum()):
            raise ConfigError("v is not finite")
        return v

    # ------------------------------------------------------------------ frame path
    def use_compiled_frames(self, on: bool = True) -> None:
        """Select the compiled frame path (``on``) or the default one, and update the terms at
        the current (q, v) with it.

        The compiled path composes, in one compiled call per :meth:`update`, the placement
        (written into ``data.oMf``), Jacobians and drifts of the frames in use, and the CoM
        drift, from ``computeAllTerms``'s results (``wbc.frames``); it is compiled, or loaded
        from numba's disk cache, here. A frame is registered when :meth:`jacobian`,
        :meth:`drift` or :meth:`placement` first asks for it (or by :meth:`register_frame`),
        and composed at every update from then on. ``data.oMf`` is then current for the
        registered frames only: read placements through :meth:`world_placement` (or
        :meth:`placement`, a copy), which registers the frame. Returned arrays are views of the
        kernel's buffer, overwritten at the next update, and so are ``A``, ``nle``, ``g``, ``b``,
        ``Jcom``, ``com`` and ``com_drift``: copy what must outlive the step.
        """
        if on and self._frames is None:
            self._frames = FrameKernel(self.model, self.data, floating=self.floating, inv_mass=self._inv_mass)
            self._follow(self._frames)
        elif not on:
            self._frames = None
        self._jac_cache.clear()
        self._drift_cache.clear()
        self.update(self.q, self.v)

    @property
    def compiled_frames_supported(self) -> bool:
        """Whether the compiled frame path handles this model (no mimic joints)."""
        return bool(self.model.nvExtended == self.model.nv)

    @property
    def compiled_frames(self) -> bool:
        """Whether the compiled frame path is selected (:meth:`use_compiled_frames`)."""
        return self._frames is not None

    def register_frame(self, frame: str | int, ref: pin.ReferenceFrame | None = None) -> None:
        """Compose ``frame`` (its placement, and its Jacobian and drift in ``ref`` if given) at
        every update of the compiled path from now on; nothing on the default path. Registering
        in advance (e.g. at setup) keeps even the first request out of the control loop."""
        if self._frames is None:
            return
        fid = frame if isinstance(frame, int) else self.frame_id(frame)
        self._register(fid, None if ref is None else int(ref))

    def _register(self, fid: int, ref: int | None) -> int:
        """Register (fid, ref) with the kernel (which composes it at once for this step)."""
        fk = self._frames
        assert fk is not None  # every caller is on the compiled path
        slot = fk.register(fid, ref)
        self._follow(fk)  # the buffer is new
        return slot

    def _follow(self, fk: FrameKernel) -> None:
        """Point the model terms at the kernel's buffer (the compiled path's update writes them
        there in place)."""
        self.A, self.nle, self.g, self.b = fk.A, fk.nle, fk.g, fk.b
        self.Jcom, self.com, self.com_drift = fk.Jcom, fk.com, fk.com_drift

    def __setstate__(self, state: dict) -> None:
        """A copy or an unpickled robot: its model terms follow its own kernel's buffer (the
        kernel is rebuilt on the copied data, ``FrameKernel.__reduce__``)."""
        self.__dict__.update(state)
        self._oMf = None  # a view of the original's data: made afresh on this robot's own
        if self._frames is not None:
            self._follow(self._frames)

    # ------------------------------------------------------------------ per step
    def update(self, q, v) -> None:
        """Compute every model term at (q, v), once for this control step: ``robot.q``, ``robot.v``
        are then (q, v) as C-contiguous float64 arrays (which compiled readers rely on). On the
        compiled frame path, such arrays of their shapes are taken as they are, their finiteness
        read from the joints' placements and velocities the compiled call composes from; anything
        else goes through :meth:`check_q` / :meth:`check_v` first. A state that is
        not finite raises a ConfigError (:meth:`check_q` / :meth:`check_v` name it) and leaves the
        robot as it was: its terms are those of the last accepted (q, v) again."""
        fk = self._frames
        if fk is None or not (type(q) is np.ndarray and type(v) is np.ndarray and q.dtype == _F64
                              and v.dtype == _F64 and q.shape == self._q_shape and v.shape == self._v_shape
                              and q.flags.c_contiguous and v.flags.c_contiguous):
            q = self.check_q(q)
            v = self.check_v(v)
        m, d = self.model, self.data
        # one pass for M (upper triangle), nle, g, the joint Jacobians, com, vcom and Jcom;
        # it also leaves in data.a the bias accelerations (q̈ = 0) that give every frame's
        # drift J̇v (measured equal to forwardKinematics(q, v, 0) to the last bit)
        if fk is not None:
            if fk.data is not d:
                # robot.data was replaced (wbc.motion.ik.add_frame does, adding a frame): the
                # kernel moves onto it with its registrations (its addresses belong to the old data)
                fk = self._frames = fk.moved_to(m, d)
                self._follow(fk)
            pin.computeAllTerms(m, d, q, v)
            # the registered frames' placements, Jacobians and drifts, the CoM drift, and A, nle,
            # g, b, Jcom, com: one compiled call (wbc.frames), into the buffer these views follow
            if not compose(*fk.at):  # not finite: a NaN or an infinity in q or v
                self._reject(q, v)
            self.q, self.v = q, v
            return
        self.q, self.v = q, v
        if not self.floating:
            # CoM drift J̇com v by its own pass at q̈ = 0, before the one below (which
            # overwrites what this pass leaves in data.a)
            pin.centerOfMass(m, d, q, v, self._zero_v, False)
            com_drift = d.acom[0].copy()
        pin.computeAllTerms(m, d, q, v)
        # a copy of M (data.M is overwritten at the next pass) in one operation: its strict
        # lower triangle holds scratch values, so take that part from the upper one
        M = d.M
        self.A = np.where(self._strict_lower, M.T, M)
        self.nle = d.nle.copy()
        self.g = d.g.copy()
        self.b = self.nle - self.g
        self.Jcom = d.Jcom.copy()
        self.com = d.com[0].copy()
        if self.floating:
            # CoM drift J̇com v from the free-flyer rows of nle: they are the whole robot's
            # momentum rate at q̈ = 0 plus its weight, in the base frame, so
            # m (c̈₀ − g) = R_base nle[:3]  (equal to centerOfMass(q, v, 0) within 1e-14)
            # (R n summed column by column, in the compiled path's order: the two agree to the bit)
            R, n = d.oMi[1].rotation, self.nle
            self.com_drift = R[:, 0] * n[0]
            self.com_drift += R[:, 1] * n[1]
            self.com_drift += R[:, 2] * n[2]
            self.com_drift *= self._inv_mass
            self.com_drift += self._gravity
        else:
            self.com_drift = com_drift
        pin.updateFramePlacements(m, d)
        self._jac_cache.clear()
        self._drift_cache.clear()

    def _reject(self, q: np.ndarray, v: np.ndarray) -> NoReturn:
        """Raise the ConfigError of a state (q, v) whose terms are not finite, after putting
        the model back at the last accepted state (the compiled path's buffers and
        ``data`` hold that state's terms again)."""
        fk = self._frames
        assert fk is not None  # the compiled path's check
        pin.computeAllTerms(self.model, self.data, self.q, self.v)
        compose(*fk.at)
        self.check_q(q)  # names a NaN or an infinity in q
        self.check_v(v)
        raise ConfigError("the model terms at this (q, v) are not finite (q and v are, but some joint's "
                          "placement or velocity overflows)")

    def placement(self, frame: str | int) -> pin.SE3:
        """oMf: placement of the frame in the world (a copy)."""
        return pin.SE3(self.world_placement(frame))

    def world_placement(self, frame: str | int) -> pin.SE3:
        """oMf: placement of the frame in the world, current on both paths (the compiled path
        registers the frame at its first request). Pinocchio's own ``data.oMf[fid]``, not a
        copy: read it within the step (:meth:`placement` copies)."""
        return self.data.oMf[self._placed(frame)]

    def world_position(self, frame: str | int) -> np.ndarray:
        """(3,) the frame's origin in the world [m]: :meth:`world_placement`'s translation as a
        read-only view of pinocchio's ``data.oMf`` (no SE3 wrapper made). Read it within the step."""
        fid = self._placed(frame)
        view = self._oMf_view()
        return view[fid, 9:] if view is not None else _read_only(self.data.oMf[fid].translation)

    def world_rotation(self, frame: str | int) -> np.ndarray:
        """(3, 3) the frame's rotation in the world: :meth:`world_placement`'s rotation as a
        read-only view of pinocchio's ``data.oMf`` (no SE3 wrapper made). Read it within the step."""
        fid = self._placed(frame)
        view = self._oMf_view()
        return view[fid, :9].reshape(3, 3).T if view is not None else _read_only(self.data.oMf[fid].rotation)

    def _placed(self, frame: str | int) -> int:
        """The frame's index, the frame registered on the compiled path (its placement composed at
        every update from now on, and at once for this step)."""
        fid = frame if isinstance(frame, int) else self.frame_id(frame)
        fk = self._frames
        if fk is not None and not fk.has_frame(fid):
            self._register(fid, None)
        return fid

    def _oMf_view(self) -> np.ndarray | None:
        """``data.oMf`` as a read-only (nframes, 12) view (:func:`~wbc.frames.se3_table`), made
        once per ``data``; None where pinocchio's layout is not that one."""
        held = self._oMf
        if held is None or held[0] is not self.data:  # (a frame added replaces the data: wbc.motion.ik)
            held = self._oMf = (self.data, se3_table(self.data.oMf))
        return held[1]

    @property
    def frame_kernel(self) -> FrameKernel | None:
        """The compiled path's frame kernel (None on the default path)."""
        return self._frames

    def frame_slot(self, fid: int, ref: pin.ReferenceFrame | int) -> int:
        """The compiled path's slot of (frame ``fid``, ``ref``) in ``frame_kernel.out``,
        registered on first use (compiled code reads the Jacobian and drift there)."""
        return self._slot(fid, ref)

    def _slot(self, fid: int, ref: pin.ReferenceFrame | int) -> int:
        """The compiled path's buffer slot of (frame, ref), registered on first use."""
        assert self._frames is not None
        r = int(ref)
        s = self._frames.slot(fid, r)
        return s if s >= 0 else self._register(fid, r)

    def jacobian(self, frame: str | int, ref: pin.ReferenceFrame = LOCAL) -> np.ndarray:
        """(6, nv) frame Jacobian [linear; angular] in reference frame ``ref``. Cached per step
        (the compiled path: a view of its buffer, overwritten at the next update)."""
        fid = frame if isinstance(frame, int) else self.frame_id(frame)
        if self._frames is not None:
            slot = self._slot(fid, ref)  # first: registering replaces the buffers
            return self._frames.jacobians[slot]
        key = (fid, int(ref))
        J = self._jac_cache.get(key)
        if J is None:
            J = pin.getFrameJacobian(self.model, self.data, fid, ref)
            self._jac_cache[key] = J
        return J

    def drift(self, frame: str | int, ref: pin.ReferenceFrame = LOCAL) -> np.ndarray:
        """(6,) J̇ v of the frame: the classical linear acceleration and the angular
        acceleration of the frame when q̈ = 0, in reference frame ``ref``.

        With this drift, the classical acceleration of the frame origin is
        ``J[:3] q̈ + drift[:3]`` and its angular acceleration ``J[3:] q̈ + drift[3:]``.
        Cached per step (the compiled path: a view of its buffer, overwritten at the next update).
        """
        fid = frame if isinstance(frame, int) else self.frame_id(frame)
        if self._frames is not None:
            slot = self._slot(fid, ref)  # first: registering replaces the buffers
            return self._frames.drifts[slot]
        key = (fid, int(ref))
        a = self._drift_cache.get(key)
        if a is None:
            # no copy needed: the array views the fresh Motion that pinocchio returns, which
            # it keeps alive (boost.python's return_internal_reference) and nothing else holds
            a = pin.getFrameClassicalAcceleration(self.model, self.data, fid, ref).vector
            self._drift_cache[key] = a
        return a

    def frame_velocity(self, frame: str | int, ref: pin.ReferenceFrame = LOCAL) -> np.ndarray:
        """(6,) spatial velocity [linear; angular] of the frame in ``ref``."""
        fid = frame if isinstance(frame, int) else self.frame_id(frame)
        return pin.getFrameVelocity(self.model, self.data, fid, ref).vector.copy()

    def com_velocity(self) -> np.ndarray:
        return self.Jcom @ self.v

    def __repr__(self) -> str:
        return f"RobotModel({self.name!r}, nq={self.nq}, nv={self.nv}, na={self.na}, mass={self.mass:.2f} kg)"


def _read_only(a: np.ndarray) -> np.ndarray:
    """A read-only view of ``a``."""
    v = a.view()
    v.flags.writeable = False
    return v
