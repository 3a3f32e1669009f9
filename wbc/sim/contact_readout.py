"""The simulator's contact readout, compiled: MuJoCo's contacts of a step to per-frame wrenches.

Kernels of one pass each, called by :class:`wbc.sim.Simulator`:

- :func:`contact_forces` reads each contact's force from MuJoCo's constraint forces (what
  ``mj_contactForce`` gives for the elliptic cone, one pass instead of a call per contact);
- :func:`contact_table` turns the step's contact forces (``mj_contactForce``: [f, τ] on
  geom2 in the contact frame) into, per contact, the robot body it acts on and
  C = [f, τ + p × f], the force and moment about the world origin ON the robot (world axes);
- :func:`frame_wrenches` sums C over the contacts on each frame's bodies (a frame × body
  table, :meth:`wbc.sim.Scene.contact_body_mask`), moves the moment to the frame's origin,
  adds a grasp's wrench, and gives the result in world and frame axes;
- :func:`measure` does the three, reads the frames' placements and tells whether a body not
  allowed to touch did, in one call (the recorder's reading of a step; :func:`measure_grasped`:
  with the grasps' wrenches too);
- :func:`grasp_wrench` gives a grasp's wrench from its equality constraint's rows
  (:func:`grasp_wrenches`: several grasps' in one call; :func:`measure_grasped` makes the hands'
  Jacobians itself, as ``mj_jacSite`` does).

Shapes: n contacts, k frames, nbody bodies, ngeom geoms; wrenches are [f (N), m (N·m)].
The first call compiles (seconds; cached on disk by numba beside this module).
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from ..jit import warm
from ..linalg_compiled import solve_small


@intrinsic
def _fma(typingctx, a, b, c):  # pragma: no cover - compiled
    """a × b + c rounded once (LLVM's fma)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(d, [d, d, d]), "llvm.fma.f64")
        return builder.call(fn, args)

    return sig, codegen


@njit(cache=True, inline="always")
def _dot3(a0, a1, a2, b0, b1, b2):  # pragma: no cover - compiled
    """a · b for 3-vectors as fma(a2, b2, fma(a1, b1, a0 b0)): the rounding of numpy's matmul
    of small matrices on an FMA machine (OpenBLAS), so that the readout equals a numpy one."""
    return _fma(a2, b2, _fma(a1, b1, a0 * b0))


@njit(cache=True)
def contact_forces(efc_force, efc_address, dim, F):  # pragma: no cover - compiled
    """MuJoCo's ``mj_contactForce`` of every contact for an elliptic cone: ``F[i]`` (6,) = the
    contact's ``dim[i]`` constraint forces from ``efc_force`` at ``efc_address[i]`` (on geom2,
    contact frame: normal, tangential, torsional, rolling), zeros after them and for a contact
    without constraint rows (address < 0). F (n, 6): out."""
    for i in range(F.shape[0]):
        a, n = efc_address[i], dim[i]
        for j in range(6):
            F[i, j] = efc_force[a + j] if a >= 0 and j < n else 0.0


@njit(cache=True)
def contact_table(F, geom, frame, pos, geom_body, C, fn, body, other):  # pragma: no cover - compiled
    """Per contact i of the n in ``F`` (n, 6) (MuJoCo's [f, τ] on geom2, contact frame):
    ``C[i]`` = [f, τ + p × f] on the robot about the world origin in world axes, ``fn[i]``
    the normal force [N], ``body[i]`` the robot body (0 when the pair is not robot-environment:
    its C is zero) and ``other[i]`` the environment geom.

    Args:
        F: (n, 6) contact forces; geom: (n, 2) geom pairs; frame: (n, 9) contact frames (rows:
        normal from geom1 to geom2, tangents); pos: (n, 3) contact points [m];
        geom_body: (ngeom,) each geom's body (0: the world's, not the robot's). C (n, 6), fn (n,),
        body, other (n,): out.
    """
    for i in range(F.shape[0]):
        g1, g2 = geom[i, 0], geom[i, 1]
        on2 = geom_body[g2] > 0
        mixed = (geom_body[g1] > 0) != on2
        s = 1.0 if on2 else -1.0  # the force on geom2 -> on the robot
        for r in range(2):
            for j in range(3):
                v = 0.0
                if mixed:
                    v = _dot3(F[i, 3 * r], F[i, 3 * r + 1], F[i, 3 * r + 2],
                              frame[i, j], frame[i, 3 + j], frame[i, 6 + j])
                C[i, 3 * r + j] = v * s
        p0, p1, p2 = pos[i, 0], pos[i, 1], pos[i, 2]
        f0, f1, f2 = C[i, 0], C[i, 1], C[i, 2]
        C[i, 3] += p1 * f2 - p2 * f1
        C[i, 4] += p2 * f0 - p0 * f2
        C[i, 5] += p0 * f1 - p1 * f0
        fn[i] = abs(F[i, 0]) if mixed else 0.0
        body[i] = geom_body[g2 if on2 else g1] if mixed else 0
        other[i] = g1 if on2 else g2


@njit(cache=True)
def frame_wrenches(C, body, masks, sites, xpos, xmat, grasp, w_world, w_frame, touch):  # pragma: no cover - compiled
    """Per frame f of the k rows of ``masks`` (k, nbody): the sum of ``C`` (n, 6) over the
    contacts whose ``body`` (n,) it marks, its moment moved to the frame's origin
    ``xpos[sites[f]]`` [m] (``xpos`` (nsite, 3), ``sites`` (k,)), plus ``grasp[f]`` (k, 6)
    (world axes, about that origin): ``w_world[f]`` (k, 6); the same in the frame's axes
    (``xmat[sites[f]]``: its rotation matrix, row-major (nsite, 9); R^T f, R^T m):
    ``w_frame[f]``; ``touch[f]``: whether any contact is on the frame's bodies."""
    for f in range(masks.shape[0]):
        w = np.zeros(6)
        hit = False
        for i in range(C.shape[0]):
            if masks[f, body[i]]:
                hit = True
                for j in range(6):
                    w[j] += C[i, j]
        o = xpos[sites[f]]
        w[3] -= o[1] * w[2] - o[2] * w[1]  # about the frame's origin: m_o = m - o × f
        w[4] -= o[2] * w[0] - o[0] * w[2]
        w[5] -= o[0] * w[1] - o[1] * w[0]
        for j in range(6):
            w[j] += grasp[f, j]
            w_world[f, j] = w[j]
        R = xmat[sites[f]]
        for r in range(2):
            for j in range(3):
                w_frame[f, 3 * r + j] = _dot3(w[3 * r], w[3 * r + 1], w[3 * r + 2], R[j], R[3 + j], R[6 + j])
        touch[f] = hit


@njit(cache=True)
def readout(F, geom, frame, pos, geom_body, C, fn, body, other,
            masks, sites, xpos, xmat, grasp, w_world, w_frame, touch):  # pragma: no cover - compiled
    """:func:`contact_table` then :func:`frame_wrenches` on its table, in one call."""
    contact_table(F, geom, frame, pos, geom_body, C, fn, body, other)
    frame_wrenches(C, body, masks, sites, xpos, xmat, grasp, w_world, w_frame, touch)


@njit(cache=True, inline="always")
def _measure(efc_force, efc_address, dim, geom, frame, pos, F, C, fn, body, other, geom_body, tables, sites,
             xpos, xmat, grasp, w_world, w_frame, touch, R_out, p_out):  # pragma: no cover - compiled
    """:func:`measure`'s work, with the grasps' wrenches ``grasp`` (k, 6) given."""
    k = sites.shape[0]
    contact_forces(efc_force, efc_address, dim, F)
    contact_table(F, geom, frame, pos, geom_body, C, fn, body, other)
    frame_wrenches(C, body, tables[:k], sites, xpos, xmat, grasp, w_world, w_frame, touch)
    for f in range(k):
        s = sites[f]
        for j in range(3):
            p_out[f, j] = xpos[s, j]
            for c in range(3):
                R_out[f, j, c] = xmat[s, 3 * j + c]
    outside = tables[k]
    hit = False
    for i in range(body.shape[0]):
        hit = hit or outside[body[i]]
    return hit


@njit(cache=True)
def measure(efc_force, efc_address, dim, geom, frame, pos, F, C, fn, body, other, geom_body, tables, sites,
            xpos, xmat, gw, w_frame, touch, R_out, p_out):  # pragma: no cover - compiled
    """A step's measurements in one call: :func:`contact_forces`, :func:`contact_table`,
    :func:`frame_wrenches` (no grasp: ``gw[0]`` (k, 6) zeroed, the world-axes wrenches into
    ``gw[1]``); the k frames' placements ``R_out`` (k, 3, 3), ``p_out`` (k, 3) [m] (``xmat``,
    ``xpos`` at ``sites``); returns whether a contact is on a body that ``tables[k]`` (nbody,)
    marks (``tables`` (k + 1, nbody): the k frames' masks, then the bodies not allowed to touch)."""
    gw[0] = 0.0
    return _measure(efc_force, efc_address, dim, geom, frame, pos, F, C, fn, body, other, geom_body, tables,
                    sites, xpos, xmat, gw[0], gw[1], w_frame, touch, R_out, p_out)


@njit(cache=True)
def measure_grasped(efc_force, efc_address, dim, geom, frame, pos, F, C, fn, body, other, geom_body, tables,
                    sites, xpos, xmat, gw, w_frame, touch, R_out, p_out, efc_id, efc_J, ne, grasps, cdof,
                    subtree_com):  # pragma: no cover - compiled
    """:func:`measure` with h grasps' wrenches added to their frames': grasp j's (:func:`grasp_wrench`)
    of equality constraint ``grasps[0, j]``, into row ``grasps[1, j]`` of ``gw[0]`` (the other rows
    zero), with the Jacobian of its hand site ``grasps[2, j]`` (at ``xpos``) on the tree of root
    body ``grasps[3, j]`` from MuJoCo's ``cdof`` (nv, 6) and ``subtree_com`` (nbody, 3)
    (:func:`_free_joint_jacobian`: ``mj_jacSite``'s free-joint columns) of the step's start state."""
    gw[0] = 0.0
    jb6 = np.empty((6, 6))
    for j in range(grasps.shape[1]):
        _free_joint_jacobian(cdof, subtree_com, xpos[grasps[2, j]], grasps[3, j], jb6)
        _grasp_wrench6(efc_id, efc_J, efc_force, ne, cdof.shape[0], grasps[0, j], jb6, gw[0, grasps[1, j]])
    return _measure(efc_force, efc_address, dim, geom, frame, pos, F, C, fn, body, other, geom_body, tables,
                    sites, xpos, xmat, gw[0], gw[1], w_frame, touch, R_out, p_out)


@njit(cache=True)
def grasp_wrench(efc_id, efc_J, efc_force, ne, eq, jac, out):  # pragma: no cover - compiled
    """The wrench ``out`` (6,) [f (N), m (N·m)] on a grasping hand's body, about the hand
    frame's origin in world axes, of equality constraint ``eq``'s rows among MuJoCo's first
    ``ne`` constraint rows (``efc_id``; ``efc_J`` dense, flat (nefc nv,); ``efc_force``);
    ``jac`` (6, nv): the hand site's Jacobian [linear; angular]. False (``out`` zero) when
    the constraint has no rows.

    The rows are J = K Jb with Jb the site's Jacobian; its free-joint columns Jb6 = jac[:, :6]
    are invertible, so the generalised force of the rows on the base, g = J[:, :6]ᵀ f, is
    Jb6ᵀ w: w solves Jb6ᵀ w = g."""
    return _grasp_wrench6(efc_id, efc_J, efc_force, ne, jac.shape[1], eq, jac[:, :6], out)


@njit(cache=True, inline="always")
def _grasp_wrench6(efc_id, efc_J, efc_force, ne, nv, eq, jb6, out):  # pragma: no cover - compiled
    """:func:`grasp_wrench` with the free-joint columns Jb6 (6, 6) of the hand site's Jacobian
    given, of a model of ``nv`` dofs."""
    g = np.zeros(6)
    found = False
    for r in range(ne):
        if efc_id[r] == eq:
            found = True
            f = efc_force[r]
            for i in range(6):
                g[i] += efc_J[r * nv + i] * f
    if not found:
        out[:] = 0.0
        return False
    if not solve_small(jb6.T, g, out):  # Jb6 is invertible: a zero pivot is a broken model
        out[:] = np.nan
    return True


@njit(cache=True)
def grasp_wrenches(efc_id, efc_J, efc_force, ne, eqs, jacs, rows, out):  # pragma: no cover - compiled
    """:func:`grasp_wrench` of h grasps in one call: grasp j's, of equality constraint ``eqs[j]``
    with its hand site's Jacobian ``jacs[j]`` (6, nv), into ``out[rows[j]]`` (out (k, 6))."""
    for j in range(eqs.shape[0]):
        grasp_wrench(efc_id, efc_J, efc_force, ne, eqs[j], jacs[j], out[rows[j]])


@njit(cache=True, inline="always")
def _free_joint_jacobian(cdof, subtree_com, point, root, jb6):  # pragma: no cover - compiled
    """The free-joint columns jb6 (6, 6) [linear; angular] of the Jacobian of ``point`` (3,) [m]
    on a body of the tree rooted at body ``root`` (the base's free joint: dofs 0-5), as MuJoCo's
    ``mj_jac`` makes them (the same operations: the same bits): column i is [c_lin + c_ang × o;
    c_ang] with c = cdof[i] [angular, linear] (nv, 6) and o = point - subtree_com[root]."""
    o0 = point[0] - subtree_com[root, 0]
    o1 = point[1] - subtree_com[root, 1]
    o2 = point[2] - subtree_com[root, 2]
    for i in range(6):
        a0, a1, a2 = cdof[i, 0], cdof[i, 1], cdof[i, 2]
        jb6[0, i] = cdof[i, 3] + (a1 * o2 - a2 * o1)
        jb6[1, i] = cdof[i, 4] + (a2 * o0 - a0 * o2)
        jb6[2, i] = cdof[i, 5] + (a0 * o1 - a1 * o0)
        jb6[3, i] = a0
        jb6[4, i] = a1
        jb6[5, i] = a2


class ReadoutTables:
    """The tables and outputs of :func:`frame_wrenches` for one tuple of k frames (the simulator
    keeps one per tuple it is asked about)."""

    def __init__(self, masks: np.ndarray, sites: np.ndarray, k: int) -> None:
        self.masks, self.sites = masks, sites  # (k, nbody) bool, (k,) site ids
        self.grasp = np.zeros((k, 6))
        self.w_world, self.w_frame = np.empty((k, 6)), np.empty((k, 6))
        self.touch = np.empty(k, dtype=bool)
        self.grasped = False  # whether grasp holds a grasp's wrench


def warm_up() -> None:
    """Compile (or load) the kernels for the array layouts MuJoCo's contact fields come in (one
    contact: contiguous rows; more: strided views into its contact structs), saying so on a
    cold start."""

    def run() -> None:
        gb = np.array([0, 1], dtype=np.int32)
        masks = np.ones((1, 2), dtype=bool)
        sites, xpos, xmat = np.zeros(1, dtype=np.intp), np.zeros((1, 3)), np.eye(3).reshape(1, 9)
        outputs = (masks, sites, xpos, xmat, np.zeros((1, 6)), np.empty((1, 6)), np.empty((1, 6)),
                   np.empty(1, dtype=bool))
        step = (np.ones((2, 2), dtype=bool), sites, xpos, xmat, np.zeros((2, 1, 6)), np.empty((1, 6)),
                np.empty(1, dtype=bool), np.empty((1, 3, 3)), np.empty((1, 3)))
        ids = np.zeros(2, dtype=np.int32)
        one = np.zeros(1, dtype=np.intp)
        for n, k in ((1, 1), (2, 2)):  # k = 2: every other column, a strided view
            F = np.zeros((n, 6))
            geom = np.zeros((n, 2 * k), dtype=np.int32)[:, :2]
            geom[:, 1] = 1
            frame = np.zeros((n, 9 * k))[:, :9]
            frame[:, [0, 4, 8]] = 1.0
            pos = np.zeros((n, 3 * k))[:, :3]
            C, fn = np.empty((n, 6)), np.empty(n)
            body, other = np.empty(n, dtype=np.intp), np.empty(n, dtype=np.intp)
            ad = np.zeros((n, 2), dtype=np.int32)  # efc address and dim: strided views too
            addr, dim = ad[:, 0], ad[:, 1]
            dim[:] = 3
            contact_forces(np.zeros(6 * n), addr, dim, F)
            contact_table(F, geom, frame, pos, gb, C, fn, body, other)
            readout(F, geom, frame, pos, gb, C, fn, body, other, *outputs)
            contact = (np.zeros(6 * n), addr, dim, geom, frame, pos, F, C, fn, body, other, gb)
            measure(*contact, *step)
            measure_grasped(*contact, *step, ids, np.zeros(2 * 6), 1, np.zeros((4, 1), dtype=np.intp),
                            np.eye(6), np.zeros((1, 3)))
            frame_wrenches(C, body, *outputs)
        grasp_wrench(ids, np.zeros(2 * 6), np.zeros(2), 1, 0, np.eye(6), np.empty(6))
        grasp_wrenches(ids, np.zeros(2 * 6), np.zeros(2), 1, one, np.eye(6).reshape(1, 6, 6), one, np.empty((1, 6)))

    warm("the contact readout", run, (contact_forces, contact_table, frame_wrenches, readout, measure,
                                      measure_grasped, grasp_wrench, grasp_wrenches))
