"""What the MuJoCo scene repeats of a robot's model clean-up, and the meshes it converts.

:func:`resolve_mesh_paths` finds the URDF's mesh files (``package://``, ``package:///``,
relative paths) and converts those MuJoCo cannot read (COLLADA, ASCII STL) to binary STL
(:func:`convert_mesh`); :func:`apply_model_edits` drops, welds and re-weighs bodies as
``robot.description.edits`` says (see :mod:`wbc.robots.cleanup`), so that MuJoCo's robot is
pinocchio's.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from ..errors import SimulationError
from ..robots.cleanup import MUJOCO_MESHES, ascii_stl

if TYPE_CHECKING:
    from ..robot import RobotModel


def static_subtree(body: mujoco.MjsBody) -> list[mujoco.MjsBody]:
    """The body and its descendants that have no joint (fused into it at compile time)."""
    return [body] + [b for child in body.bodies if not child.joints for b in static_subtree(child)]


def subtree(body: mujoco.MjsBody) -> list[mujoco.MjsBody]:
    return [body] + [b for child in body.bodies for b in subtree(child)]


def mesh_cache_dir() -> str:
    """Folder of the meshes converted for MuJoCo (``$XDG_CACHE_HOME/wbc/meshes``)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "wbc", "meshes")


def convert_mesh(path: str) -> str:
    """A binary STL copy of mesh ``path`` (COLLADA, ASCII STL, any format assimp reads, through
    coal's loader: the same vertices pinocchio's collision model has), in :func:`mesh_cache_dir`,
    made once per source file and modification time."""
    import hashlib
    import struct

    import coal

    st = os.stat(path)
    key = hashlib.sha1(f"{os.path.realpath(path)}:{st.st_mtime_ns}:{st.st_size}".encode()).hexdigest()[:16]
    out = os.path.join(mesh_cache_dir(), f"{os.path.splitext(os.path.basename(path))[0]}-{key}.stl")
    if os.path.exists(out):
        return out
    try:
        bvh = coal.MeshLoader().load(path, np.ones(3))
    except Exception as exc:
        raise SimulationError(f"mesh {path} cannot be read to convert it for MuJoCo: {exc}") from exc
    V = np.asarray(bvh.vertices(), dtype=float).reshape(-1, 3)
    tris = [bvh.tri_indices(i) for i in range(bvh.num_tris)]
    T = np.array([[t[0], t[1], t[2]] for t in tris], dtype=np.intp).reshape(-1, 3)
    os.makedirs(os.path.dirname(out), exist_ok=True)
    tmp = out + f".{os.getpid()}.tmp"
    with open(tmp, "wb") as fh:
        fh.write(b"wbc: converted from " + os.path.basename(path).encode()[:60] + b" " * 80)
        fh.seek(80)
        fh.write(struct.pack("<I", len(T)))
        for a, b, c in T:
            n = np.cross(V[b] - V[a], V[c] - V[a])
            nn = np.linalg.norm(n)
            fh.write(struct.pack("<12fH", *(n / nn if nn > 0 else n), *V[a], *V[b], *V[c], 0))
    os.replace(tmp, out)
    return out


def resolve_mesh_paths(spec: mujoco.MjSpec, package_dirs: Sequence[str], urdf_dir: str) -> list[str]:
    """Rewrite ``package://pkg/rest`` (and ``package:///pkg/rest``) mesh files to absolute paths
    under the package dirs, and the meshes MuJoCo cannot read (COLLADA, ASCII STL, ...) to their
    binary STL conversion (:func:`convert_mesh`). Returns the converted source files."""
    converted: list[str] = []
    for mesh in spec.meshes:
        f = mesh.file
        if f.startswith("package://"):
            rel = f[len("package://") :].lstrip("/")
            for base in package_dirs:
                cand = os.path.realpath(os.path.join(base, rel))
                if os.path.exists(cand):
                    mesh.file = cand
                    break
            else:
                raise SimulationError(f"mesh {f!r} not found under the package directories {list(package_dirs)}")
        elif f.startswith("file://"):
            mesh.file = f[len("file://") :]
        elif not os.path.isabs(f):
            mesh.file = os.path.realpath(os.path.join(urdf_dir, f))
        ext = os.path.splitext(mesh.file)[1].lower()
        if ext not in MUJOCO_MESHES or (ext == ".stl" and ascii_stl(mesh.file)):
            converted.append(mesh.file)
            mesh.file = convert_mesh(mesh.file)
    return converted


def apply_model_edits(spec: mujoco.MjSpec, robot: RobotModel) -> None:
    """Repeat in the MuJoCo spec what was done to the pinocchio model (``robot.description.edits``):
    drop the dropped joints' subtrees, weld the locked joints (a hinge locked away from 0 turns its
    body; mimic constraints on them go), and, when some inertia was bounded, give every moving
    body pinocchio's inertia of its joint (its fixed links' masses moved onto it, as pinocchio
    fused them: the URDF's own link inertias may be non-physical one by one)."""
    edits = robot.description.edits
    gone: set[str] = set()
    for jn in edits.dropped:
        j = spec.joint(jn)
        if j is None:
            raise SimulationError(f"dropped joint {jn!r} is not in the MuJoCo model")
        body = j.parent
        gone |= {jj.name for b in subtree(body) for jj in b.joints}
        spec.delete(body)
    for jn, angle in edits.locked.items():
        j = spec.joint(jn)
        if j is None:
            raise SimulationError(f"locked joint {jn!r} is not in the MuJoCo model")
        body = j.parent
        if angle != 0.0:
            if j.type != mujoco.mjtJoint.mjJNT_HINGE:
                raise SimulationError(f"joint {jn!r} locked at {angle} is not a hinge")
            dq = np.empty(4)
            mujoco.mju_axisAngle2Quat(dq, np.asarray(j.axis, float), float(angle))
            qb = np.empty(4)
            mujoco.mju_mulQuat(qb, np.asarray(body.quat, float), dq)
            body.quat = qb
        gone.add(jn)
        spec.delete(j)
    for eq in list(spec.equalities):
        if eq.type == mujoco.mjtEq.mjEQ_JOINT and (eq.name1 in gone or eq.name2 in gone):
            spec.delete(eq)
    if not edits.inertias:
        return
    model = robot.model
    for jid in range(1, model.njoints):
        if jid == 1 and robot.floating:
            body = spec.worldbody.first_body()  # the free-flyer's: the root link
        else:
            j = spec.joint(model.names[jid])
            if j is None:
                raise SimulationError(f"joint {model.names[jid]!r} is not in the MuJoCo model")
            body = j.parent
        for b in static_subtree(body)[1:]:
            b.mass, b.fullinertia, b.inertia, b.explicitinertial = 0.0, np.full(6, np.nan), np.zeros(3), True
        I = model.inertias[jid]
        Ic = np.asarray(I.inertia, float)
        body.mass = float(I.mass)
        body.ipos = np.asarray(I.lever, float)
        body.iquat = np.array([1.0, 0.0, 0.0, 0.0])
        body.fullinertia = np.array([Ic[0, 0], Ic[1, 1], Ic[2, 2], Ic[0, 1], Ic[0, 2], Ic[1, 2]])
        body.explicitinertial = True
