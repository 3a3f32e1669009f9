"""Grasps in the MuJoCo world: a hand welded (or hooked) to a prop's geom through the equality
constraints the scene defines for it, switched on and off at run time, and the constraint's wrench."""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco
import numpy as np

from ..errors import SimulationError, UnknownNameError
from .contact_readout import grasp_wrenches

if TYPE_CHECKING:
    from .scene import Scene

_BOX = int(mujoco.mjtGeom.mjGEOM_BOX)
_CAPSULE = int(mujoco.mjtGeom.mjGEOM_CAPSULE)
_CYLINDER = int(mujoco.mjtGeom.mjGEOM_CYLINDER)


class Grasping:
    """The grasps of :class:`~wbc.sim.simulator.Simulator` (a mixin: it reads the simulator's
    ``model``, ``data``, ``scene``, its grasp table ``_grasps`` (hand frame -> (target geom,
    kind)) with its count of changes ``_grasp_version``, the tables of the grasping frames it
    keeps there, ``_grasp_tables`` (frames -> :meth:`_grasp_table`'s), and its
    current-state kinematics ``_kinematics()``)."""

    model: mujoco.MjModel
    data: mujoco.MjData
    scene: Scene
    _grasps: dict[str, tuple[str, str]]
    _grasp_version: int
    _grasp_tables: dict[tuple[str, ...], tuple]

    def _kinematics(self) -> mujoco.MjData:
        """The current state's kinematics (the simulator's)."""
        raise NotImplementedError

    @property
    def grasps(self) -> dict[str, tuple[str, str]]:
        """Active grasps: hand frame -> (target geom name, "weld" | "connect")."""
        return dict(self._grasps)

    def _hand(self, who: str) -> str:
        sc = self.scene
        if who in sc.hand_frames:
            return who
        bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, who)
        for hf in sc.hand_frames:
            if bid >= 0 and sc.frame_body[hf] == bid:
                return hf
        raise UnknownNameError(
            "grasping frame or body", who, [*sc.hand_frames, *(sc.body_name(sc.frame_body[h]) for h in sc.hand_frames)]
        )

    def grasp(self, who: str, target: str, *, kind: str = "weld", max_distance: float | None = 0.05) -> None:
        """Attach hand ``who`` (a hand frame, or its MuJoCo body) to the prop geom ``target``
        (e.g. ``"ladder_rung3"``) at their current relative pose.

        ``kind="weld"`` locks position and orientation (a firm grasp); ``"connect"`` locks
        only the hand frame's origin (a hook). The constraint was defined when the scene
        was built and is switched on here through ``data.eq_active``; it acts from the
        next step on (and so does :meth:`release`).

        Raises:
            UnknownNameError: unknown hand or target, or unknown kind.
            SimulationError: the hand frame is farther than ``max_distance`` [m] from the
                target's surface (None: no check).
        """
        hand = self._hand(who)
        sc = self.scene
        if target not in sc.graspable:
            raise UnknownNameError("graspable geom", target, sc.graspable)
        if kind not in ("weld", "connect"):
            raise UnknownNameError("grasp kind", kind, ("weld", "connect"))
        if hand in self._grasps:
            self.release(hand)
        m, d = self.model, self.data
        kd = self._kinematics()  # current state
        sid = sc.sites[hand]
        p = kd.site_xpos[sid].copy()
        if max_distance is not None:
            dist = _point_geom_distance(m, kd, sc.graspable[target], p)
            if dist > max_distance:
                raise SimulationError(
                    f"cannot grasp {target!r} with {hand!r}: the hand frame is {dist:.3f} m from it "
                    f"(max_distance {max_distance} m)"
                )
        b = sc.frame_body[hand]
        pb, Rb = kd.xpos[b], kd.xmat[b].reshape(3, 3)
        eq = sc.grasp_eq[(hand, kind)]
        data = m.eq_data[eq]
        if kind == "weld":
            # anchor: point in body2 (the world); then the same point in body1's frame and the
            # pose of body2 relative to body1 (orientation: conjugate of body1's quaternion)
            data[0:3] = p
            data[3:6] = Rb.T @ (p - pb)
            qb = np.empty(4)
            mujoco.mju_negQuat(qb, kd.xquat[b])
            data[6:10] = qb
        else:
            data[0:3] = Rb.T @ (p - pb)  # anchor on body1, in its frame
            data[3:6] = p  # the same point on body2 (the world)
        d.eq_active[eq] = 1
        self._grasps[hand] = (target, kind)
        self._grasp_version += 1

    def release(self, who: str) -> None:
        """Release the grasp of hand ``who`` from the next step on (no-op when it holds nothing)."""
        hand = self._hand(who)
        if hand not in self._grasps:
            return
        _, kind = self._grasps.pop(hand)
        self._grasp_version += 1
        self.data.eq_active[self.scene.grasp_eq[(hand, kind)]] = 0

    def _grasp_wrench_world(self, hand: str, out: np.ndarray | None = None) -> np.ndarray:
        """(6,) wrench of the grasp constraint on the hand's body, about the hand frame's
        origin, world axes, from the constraint rows of the last step (into ``out`` if given)."""
        w = np.empty(6) if out is None else out
        self._grasp_wrenches_world((hand,), w[np.newaxis])
        return w

    def _grasp_wrenches_world(self, frames: tuple[str, ...], out: np.ndarray) -> None:
        """:meth:`_grasp_wrench_world` of each of the k ``frames`` that grasps, into its row of
        ``out`` (k, 6) (the others' rows untouched), in one compiled call (:meth:`_grasp_table`)."""
        grasps, jacs = self._grasp_jacobians(self._grasp_table(frames))
        d = self.data
        # MuJoCo's constraint rows start with the ne equality rows
        grasp_wrenches(d.efc_id, d.efc_J, d.efc_force, d.ne, grasps[0], jacs, grasps[1], out)

    def _grasp_table(self, frames: tuple[str, ...]) -> tuple:
        """Which of the k ``frames`` grasp, by which constraints, kept per tuple of frames while
        the grasps stay (``_grasp_version``): (version, grasps (4, h) [equality constraint ids;
        rows in frames; hand site ids; their tree's root body], jacs (h, 6, nv),
        [(site id, jacs[j, :3], jacs[j, 3:])] of the h hands)."""
        held = self._grasp_tables.get(frames)
        if held is None or held[0] != self._grasp_version:
            ks = [k for k, f in enumerate(frames) if f in self._grasps]
            eqs = [self.scene.grasp_eq[(frames[k], self._grasps[frames[k]][1])] for k in ks]
            sids = [self.scene.sites[frames[k]] for k in ks]
            roots = [self.model.body_rootid[self.model.site_bodyid[sid]] for sid in sids]
            grasps = np.array([eqs, ks, sids, roots], dtype=np.intp).reshape(4, len(ks))
            jacs = np.zeros((len(ks), 6, self.model.nv))  # each hand site's Jacobian [linear; angular]
            sites = [(sid, jacs[j, :3], jacs[j, 3:]) for j, sid in enumerate(sids)]
            held = self._grasp_tables[frames] = (self._grasp_version, grasps, jacs, sites)
        return held

    def _grasp_jacobians(self, held: tuple) -> tuple[np.ndarray, np.ndarray]:
        """(grasps, jacs) of a :meth:`_grasp_table`, its hands' site Jacobians computed at the
        data's state (after a step: the state it started from)."""
        _, grasps, jacs, sites = held
        m, d = self.model, self.data
        for sid, jp, jr in sites:
            mujoco.mj_jacSite(m, d, jp, jr, sid)
        return grasps, jacs


def _point_geom_distance(m: mujoco.MjModel, d: mujoco.MjData, gid: int, p: np.ndarray) -> float:
    """Distance [m] of point p to the surface of geom gid (0 inside), for props' geom types."""
    c = d.geom_xpos[gid]
    R = d.geom_xmat[gid].reshape(3, 3)
    local = R.T @ (p - c)
    size = m.geom_size[gid]
    t = int(m.geom_type[gid])
    if t == _BOX:
        excess = np.maximum(np.abs(local) - size, 0.0)
        return float(np.linalg.norm(excess))
    if t in (_CAPSULE, _CYLINDER):
        z = float(np.clip(local[2], -size[1], size[1]))
        radial = float(np.hypot(local[0], local[1]))
        if t == _CAPSULE:
            return max(float(np.linalg.norm(local - np.array([0.0, 0.0, z]))) - size[0], 0.0)
        return float(np.hypot(max(radial - size[0], 0.0), abs(local[2]) - size[1] if abs(local[2]) > size[1] else 0.0))
    return float(np.linalg.norm(p - c))
