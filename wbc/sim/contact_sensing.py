"""The simulator's contact measurements: what MuJoCo's last step says touched what, with which
wrench — each frame's wrench and touch, the bodies and pairs in contact, the step's measurements
in one compiled pass (:mod:`wbc.sim.contact_readout`), the total wrench on the robot."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from ..errors import UnknownNameError
from . import contact_readout
from .contact_readout import ReadoutTables, contact_table, frame_wrenches
from .world import World

if TYPE_CHECKING:
    from .scene import Scene


class _StepPlan:
    """What :meth:`Simulator.step_measurements` passes to its kernels for one tuple of k frames
    and one set of allowed bodies: ``tables`` (geom bodies (ngeom,), the frames' masks and the
    bodies not allowed to touch (k + 1, nbody), site ids (k,), MuJoCo's site positions and
    rotations, the grasps' and the world-axes wrenches' scratch (2, k, 6)); ``can_grasp``:
    whether a frame is a hand of the scene (may grasp)."""

    def __init__(self, key: tuple[str, ...], allowed: frozenset[str],
                 tables: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
                 can_grasp: bool) -> None:
        self.key, self.frames, self.allowed = key, key, allowed
        self.tables = tables
        self.can_grasp = can_grasp


class ContactSensing(World):
    """The contact measurements of :class:`~wbc.sim.simulator.Simulator` (a mixin: it reads the
    simulator's ``model``, ``data``, ``scene``, its step count ``_nstep`` (which invalidates the
    caches), whether the step's start kinematics are MuJoCo's own (``_start_kin``) and the cone
    elliptic (``_elliptic``), MuJoCo's site and dof views, the per-contact buffers and the
    caches of tables it keeps there (``_con_*``, ``_masks``, ``_body_sets``, ``_readouts``,
    ``_outside``, ``_plans``, ``_plan``: set up by the simulator), and the grasps' wrenches
    (:class:`~wbc.sim.grasps.Grasping`))."""

    model: mujoco.MjModel
    data: mujoco.MjData
    scene: Scene
    _nstep: int
    _contact_step: int
    _start_kin: bool
    _elliptic: bool
    _geom_body: np.ndarray
    _site_xpos: np.ndarray
    _site_xmat: np.ndarray
    _cdof: np.ndarray
    _subtree_com: np.ndarray
    _f6n: np.ndarray
    _con_F: np.ndarray
    _con_C: np.ndarray
    _con_fn: np.ndarray
    _con_body: np.ndarray
    _con_other: np.ndarray
    _con_pos: np.ndarray
    _con_Cbuf: np.ndarray
    _con_fnbuf: np.ndarray
    _con_bodybuf: np.ndarray
    _con_otherbuf: np.ndarray
    _con_bufs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
    _masks: dict[tuple[str, bool], np.ndarray]
    _body_sets: dict[tuple[str, bool], np.ndarray]
    _readouts: dict[tuple, ReadoutTables]
    _outside: dict[frozenset, np.ndarray]
    _plans: dict[tuple, _StepPlan]
    _plan: _StepPlan | None
    _grasps: dict[str, tuple[str, str]]

    def _grasp_wrench_world(self, hand: str, out: np.ndarray | None = None) -> np.ndarray:
        """The grasp constraint's wrench on ``hand`` (the simulator's :class:`~wbc.sim.grasps.Grasping`)."""
        raise NotImplementedError

    def _grasp_wrenches_world(self, frames: tuple[str, ...], out: np.ndarray) -> None:
        """The grasping ``frames``' wrenches into ``out`` (the simulator's :class:`~wbc.sim.grasps.Grasping`)."""
        raise NotImplementedError

    def _grasp_table(self, frames: tuple[str, ...]) -> tuple:
        """Which ``frames`` grasp (the simulator's :class:`~wbc.sim.grasps.Grasping`)."""
        raise NotImplementedError

    def _contacts(self) -> None:
        """Cache the robot-environment contacts of the last step (world axes): per contact
        the robot body, the other geom, the position p, and C = [f, τ + p × f], the force
        and moment about the world origin ON the robot (:func:`contact_table`)."""
        if self._contact_step == self._nstep:
            return
        inputs = self._contact_inputs()
        if inputs is not None:
            F, geom, frame, pos = inputs
            contact_table(F, geom, frame, pos, self._geom_body, self._con_C, self._con_fn, self._con_body,
                          self._con_other)

    def _contact_buffers(self, n: int | None = None) -> int:
        """Start the cache of the last step's contacts (:meth:`_contacts`): the per-contact
        buffers' views for its n contacts (``data.ncon`` unless given; taken again where n
        changed, :attr:`_con_bufs` with them); returns n."""
        self._contact_step = self._nstep
        if self._masks:
            self._masks.clear()
        if n is None:
            n = self.data.ncon
        if n != self._con_F.shape[0]:
            if self._f6n.shape[0] < n:
                self._f6n = np.empty((2 * n, 6))
                self._con_Cbuf = np.empty((2 * n, 6))
                self._con_fnbuf = np.empty(2 * n)
                self._con_bodybuf = np.empty(2 * n, dtype=np.intp)
                self._con_otherbuf = np.empty(2 * n, dtype=np.intp)
            self._con_F, self._con_C, self._con_fn = self._f6n[:n], self._con_Cbuf[:n], self._con_fnbuf[:n]
            self._con_body, self._con_other = self._con_bodybuf[:n], self._con_otherbuf[:n]
            self._con_bufs = (self._con_F, self._con_C, self._con_fn, self._con_body, self._con_other)
        if n == 0:
            self._con_pos = np.empty((0, 3))
        return n

    def _contact_inputs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """:meth:`_contact_buffers`, then MuJoCo's contact forces read; (F (n, 6), geom (n, 2),
        frame (n, 9), pos (n, 3)) for :func:`contact_table`, None without contacts."""
        n = self._contact_buffers()
        if n == 0:
            return None
        m, d = self.model, self.data
        F = self._con_F
        con = d.contact
        if self._elliptic:  # mj_contactForce of each: its efc rows
            contact_readout.contact_forces(d.efc_force, con.efc_address, con.dim, F)
        else:
            for i in range(n):
                mujoco.mj_contactForce(m, d, i, F[i])  # on geom2, in the contact frame
        self._con_pos = p = con.pos
        return F, con.geom, con.frame, p

    def _frame_mask(self, frame: str, subtree: bool) -> tuple[np.ndarray, int]:
        """(mask over the last step's contacts of those on ``frame``'s bodies, the frame's site id)."""
        sid = self.scene.site_id(frame)
        self._contacts()
        key = (frame, subtree)
        mask = self._masks.get(key)
        if mask is None:
            mask = self._masks[key] = self._body_set(frame, subtree)[self._con_body]
        return mask, sid

    def _body_set(self, frame: str, subtree: bool) -> np.ndarray:
        """(nbody,) bool: the bodies whose contacts are ``frame``'s (cached Scene table)."""
        key = (frame, subtree)
        bodies = self._body_sets.get(key)
        if bodies is None:
            bodies = self._body_sets[key] = self.scene.contact_body_mask(frame, subtree)
        return bodies

    def _readout_table(self, frames: tuple[str, ...], subtree: bool, grasp: bool) -> ReadoutTables:
        """The cached tables of :func:`frame_wrenches` for ``frames``, with the grasps' wrenches
        of the last step (``grasp``)."""
        key = (frames, subtree)
        r = self._readouts.get(key)
        if r is None:
            sites = np.array([self.scene.site_id(f) for f in frames], dtype=np.intp)  # unknown frames raise
            masks = np.array([self._body_set(f, subtree) for f in frames], dtype=bool).reshape(len(frames), -1)
            r = self._readouts[key] = ReadoutTables(masks, sites, len(frames))
        if r.grasped:
            r.grasp[:] = 0.0
        r.grasped = grasp and bool(self._grasps) and not self._grasps.keys().isdisjoint(frames)
        if r.grasped:
            self._grasp_wrenches_world(frames, r.grasp)
        return r

    def _readout(self, frames: tuple[str, ...], subtree: bool, grasp: bool,
                 w_frame: np.ndarray | None = None, touch: np.ndarray | None = None) -> ReadoutTables:
        """:func:`frame_wrenches` of ``frames`` for the last step (cached tables, fresh outputs;
        the wrenches in frame axes and the touches into ``w_frame``, ``touch`` if given)."""
        r = self._readout_table(frames, subtree, grasp)
        w_frame = r.w_frame if w_frame is None else w_frame
        touch = r.touch if touch is None else touch
        outputs = (r.masks, r.sites, self._site_xpos, self._site_xmat, r.grasp, r.w_world, w_frame, touch)
        if self._contact_step != self._nstep:  # the contacts' table and the frames' sums in one call
            inputs = self._contact_inputs()
            if inputs is not None:
                F, geom, frame, pos = inputs
                contact_readout.readout(F, geom, frame, pos, self._geom_body, self._con_C, self._con_fn,
                                        self._con_body, self._con_other, *outputs)
                return r
        frame_wrenches(self._con_C, self._con_body, *outputs)
        return r

    def step_measurements(self, frames: Sequence[str], allowed: frozenset[str], wrench_out: np.ndarray,
                          touch_out: np.ndarray, R_out: np.ndarray | None = None,
                          p_out: np.ndarray | None = None) -> bool:
        """:meth:`World.step_measurements` in one compiled pass (:func:`contact_readout.measure`,
        :func:`contact_readout.measure_grasped` while a frame grasps) when the last step's
        contacts are unread, its start kinematics are MuJoCo's own and the cone is elliptic;
        else as the World does it."""
        d = self.data
        n = d.ncon
        if R_out is None or not (self._start_kin and self._elliptic) or self._contact_step == self._nstep or n == 0:
            return super().step_measurements(tuple(frames), allowed, wrench_out, touch_out, R_out, p_out)
        plan = self._plan
        if plan is None or plan.frames is not frames or plan.allowed is not allowed:
            plan = self._step_plan(frames, allowed)
        self._contact_buffers(n)
        con = d.contact
        self._con_pos = pos = con.pos
        if self._grasps and plan.can_grasp:
            grasps = self._grasp_table(plan.key)[1]
            if grasps.shape[1]:  # a frame grasps: its hand's Jacobian from MuJoCo's cdof of the start state
                return bool(contact_readout.measure_grasped(
                    d.efc_force, con.efc_address, con.dim, con.geom, con.frame, pos, *self._con_bufs, *plan.tables,
                    wrench_out, touch_out, R_out, p_out, d.efc_id, d.efc_J, d.ne, grasps, self._cdof,
                    self._subtree_com))
        return bool(contact_readout.measure(d.efc_force, con.efc_address, con.dim, con.geom, con.frame, pos,
                                            *self._con_bufs, *plan.tables, wrench_out, touch_out, R_out, p_out))

    def _step_plan(self, frames: Sequence[str], allowed: frozenset[str]) -> _StepPlan:
        """The cached :class:`_StepPlan` of ``frames`` and ``allowed`` (the last one asked for
        is tried first, by identity, in :meth:`step_measurements`)."""
        key = (tuple(frames), allowed)
        plan = self._plans.get(key)
        if plan is None:
            fs = key[0]
            sites = np.array([self.scene.site_id(f) for f in fs], dtype=np.intp)  # unknown frames raise
            tables = np.array([*(self._body_set(f, False) for f in fs), self._outside_table(allowed)], dtype=bool)
            plan = self._plans[key] = _StepPlan(fs, allowed, (
                self._geom_body, tables, sites, self._site_xpos, self._site_xmat, np.zeros((2, len(fs), 6))),
                not set(self.scene.hand_frames).isdisjoint(fs))
        # by identity next time: a tuple (a list could change in place) and the same allowed set
        plan.frames, plan.allowed = (frames if isinstance(frames, tuple) else key[0]), allowed
        self._plan = plan
        return plan

    def contact_wrenches(self, frames: Sequence[str], wrench_out: np.ndarray, touch_out: np.ndarray) -> None:
        """:meth:`contact_wrench` (frame axes) and :meth:`in_contact` of every frame of ``frames``
        (k) in one pass over the last step's contacts, into ``wrench_out`` (k, 6) and
        ``touch_out`` (k,) bool."""
        self._readout(tuple(frames), False, True, wrench_out, touch_out)

    def contact_wrench_world(self, frame: str, *, subtree: bool = False, grasp: bool = True) -> np.ndarray:
        """(6,) total wrench [f (N), m (N·m)] of the environment on the body carrying
        ``frame``, about the frame's origin, in WORLD axes (last step; see the class doc).

        Sums every contact point between the environment and the body's geoms (or the
        geoms of its whole subtree with ``subtree=True``, e.g. a hand's fingers) and, with
        ``grasp=True``, the force of an active grasp constraint on that frame.
        """
        return self._readout((frame,), subtree, grasp).w_world[0].copy()

    def contact_wrench(self, frame: str, *, subtree: bool = False, grasp: bool = True) -> np.ndarray:
        """(6,) wrench [fx fy fz mx my mz] of the environment ON the robot at ``frame``:
        about the frame's origin, in the FRAME's axes (last step; see the class doc).

        For a sole frame (z up into the leg) on the ground, fz > 0 is the normal force and
        the centre of pressure in the sole frame is (−my / fz, mx / fz).
        """
        return self._readout((frame,), subtree, grasp).w_frame[0].copy()

    def in_contact(self, frame: str, min_force: float = 0.0, *, subtree: bool = False) -> bool:
        """Whether the body of ``frame`` (or its subtree) touched the environment in the last
        step with a total normal force above ``min_force`` [N] (any contact when 0)."""
        mask, _ = self._frame_mask(frame, subtree)
        if not mask.any():
            return False
        return min_force <= 0.0 or bool(self._con_fn[mask].sum() > min_force)

    def contact_outside(self, allowed: frozenset[str]) -> bool:
        """Whether a robot body not named in ``allowed`` touched the ground or a prop in the
        last step (``set(ground_contacts()) - allowed`` is not empty)."""
        self._contacts()
        return bool(self._outside_table(allowed)[self._con_body].any())

    def _outside_table(self, allowed: frozenset[str]) -> np.ndarray:
        """(nbody,) bool: the robot bodies not named in ``allowed`` (cached per set)."""
        outside = self._outside.get(allowed)
        if outside is None:
            sc = self.scene
            outside = np.array([b > 0 and sc.body_name(b) not in allowed for b in range(self.model.nbody)])
            self._outside[allowed] = outside
        return outside

    def body_of(self, frame: str) -> str:
        """Name of the MuJoCo body that carries ``frame`` (after static links were fused)."""
        fb = self.scene.frame_body
        if frame not in fb:
            raise UnknownNameError("frame with a site", frame, list(fb))
        return self.scene.body_name(fb[frame])

    def contact_bodies(self, frame: str) -> list[str]:
        """Names of the MuJoCo bodies whose contacts are ``frame``'s: every link of a foot or a
        hand (the frame's body and its subtree) — for the foot or hand frame itself and for any
        other frame on that body (a fingertip frame on the hand) —, else the frame's body."""
        group = self.scene.contact_bodies.get(frame)
        if group is None:
            return [self.body_of(frame)]
        return [self.scene.body_name(b) for b in group]

    def ground_contacts(self) -> list[str]:
        """Sorted names of the robot bodies that touched the ground or a prop in the last step."""
        self._contacts()
        sc = self.scene
        return sorted({sc.body_name(int(b)) for b in np.unique(self._con_body) if b > 0})

    def contact_pairs(self) -> list[tuple[str, str]]:
        """Sorted unique (robot body, environment geom) pairs in contact in the last step."""
        self._contacts()
        sc = self.scene
        ids = set(zip(self._con_body.tolist(), self._con_other.tolist(), strict=True))  # each pair's names once
        return sorted({(sc.body_name(b), sc.geom_name(g)) for b, g in ids if b > 0})

    def total_contact_wrench_world(self, point) -> np.ndarray:
        """(6,) sum of every environment wrench on the robot (contacts and grasps), about
        ``point`` (3,) [m] in world axes (last step)."""
        self._contacts()
        p = np.asarray(point, dtype=float)
        w, w_frame, touch = np.empty((1, 6)), np.empty((1, 6)), np.empty(1, dtype=bool)
        robot = (np.arange(self.model.nbody) > 0).reshape(1, -1)
        frame_wrenches(self._con_C, self._con_body, robot, np.zeros(1, dtype=np.intp), p.reshape(1, 3),
                       np.eye(3).reshape(1, 9), np.zeros((1, 6)), w, w_frame, touch)
        w = w[0]
        for hand in self._grasps:
            g = self._grasp_wrench_world(hand)
            o = self.data.site_xpos[self.scene.sites[hand]]
            w[0:3] += g[0:3]
            w[3:6] += g[3:6] + _cross(o - p, g[0:3])
        return w


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b for 3-vectors (np.cross is slow on small arrays)."""
    return np.array((a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]))
