"""Model clean-up: what makes a URDF's model simulable, done the same way for pinocchio and MuJoCo.

Each function edits a pinocchio model and returns the :class:`~wbc.robots.description.ModelChange`
it made (None when nothing was needed) with what the MuJoCo scene must repeat
(:class:`~wbc.robots.description.ModelEdits`, applied in :mod:`wbc.sim.scene`):

- :func:`keep_joints`: a model of some joints only, the others dropped with their bodies
  (example-robot-data's ``talos_legs``: the free-flyer and the legs).
- :func:`bound_inertias`: a body with a mass below ``m_min`` or a principal inertia below
  ``m r_min²`` (or violating the triangle inequality) gets the nearest physical values; zero
  inertias make the mass matrix singular (iCub: condition about 9e17).
- :func:`lock_effortless`: joints without an effort limit (no motor: 24 of romeo's hand joints)
  are locked at the angle nearest 0 within their limits (pinocchio's reduced model; MuJoCo welds
  the body).
- :func:`rotor_inertia`: the armature (gear ratio² × rotor inertia) from the SRDF's rotor
  parameters, then the profile's per-joint values.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

from ..errors import UnknownNameError
from .description import ModelChange, names_line

#: a body is non-physical below this mass [kg] or radius of gyration [m] (or off the triangle
#: inequality by more than 1 %); it is then raised to the bounds M_MIN, R_MIN
M_BAD, R_BAD = 1e-3, 1e-3
M_MIN, R_MIN = 0.01, 0.01


def keep_joints(model: pin.Model, keep: set[int]) -> tuple[pin.Model, ModelChange | None, tuple[str, ...]]:
    """A model of the joints ``keep`` (ids, with every ancestor of each) only, as
    example-robot-data's ``TalosLegsLoader`` builds it: each kept joint keeps its own body
    inertia, limits and frames; the other joints are dropped with their bodies.

    Returns (model, change, names of the dropped joints whose parent is kept).
    """
    kept = {0}
    for j in keep:
        kept |= set(model.supports[j])
    if len(kept) == model.njoints:
        return model, None, ()
    m2 = pin.Model()
    m2.name = model.name
    m2.gravity = model.gravity
    new_id = {0: 0}
    for j in range(1, model.njoints):
        if j not in kept:
            continue
        jm = model.joints[j]
        jid = m2.addJoint(new_id[model.parents[j]], jm, model.jointPlacements[j], model.names[j])
        new_id[j] = jid
        jn = m2.joints[jid]
        m2.upperPositionLimit[jn.idx_q:jn.idx_q + jm.nq] = model.upperPositionLimit[jm.idx_q:jm.idx_q + jm.nq]
        m2.lowerPositionLimit[jn.idx_q:jn.idx_q + jm.nq] = model.lowerPositionLimit[jm.idx_q:jm.idx_q + jm.nq]
        src, dst = slice(jm.idx_v, jm.idx_v + jm.nv), slice(jn.idx_v, jn.idx_v + jm.nv)
        vel, eff, arm = m2.velocityLimit, m2.effortLimit, m2.armature
        rot, gear = m2.rotorInertia, m2.rotorGearRatio
        vel[dst], eff[dst], arm[dst] = model.velocityLimit[src], model.effortLimit[src], model.armature[src]
        rot[dst], gear[dst] = model.rotorInertia[src], model.rotorGearRatio[src]
        m2.velocityLimit, m2.effortLimit, m2.armature, m2.rotorInertia, m2.rotorGearRatio = vel, eff, arm, rot, gear
        m2.appendBodyToJoint(jid, model.inertias[j], pin.SE3.Identity())
    # frames: those on kept joints, in order, their parent frames renumbered
    fmap: dict[int, int] = {}
    for fid, f in enumerate(model.frames):
        if f.parentJoint not in new_id:
            continue
        if f.name == "universe":
            fmap[fid] = 0
            continue
        pf = fmap.get(f.parentFrame, 0)
        fmap[fid] = m2.addFrame(pin.Frame(f.name, new_id[f.parentJoint], pf, f.placement, f.type, f.inertia), False)
    dropped = tuple(model.names[j] for j in range(1, model.njoints) if j not in kept and model.parents[j] in kept)
    n = model.njoints - len(kept)
    change = ModelChange("joints dropped", n, f"the model keeps {len(kept) - 1} joints; dropped with their bodies "
                         f"the subtrees of {names_line(dropped)} ({_mass(model) - _mass(m2):.1f} kg)")
    return m2, change, dropped


def _mass(model: pin.Model) -> float:
    return float(sum(model.inertias[j].mass for j in range(model.njoints)))


def bounded_inertia(I: pin.Inertia, m_min: float = M_MIN, r_min: float = R_MIN) -> pin.Inertia | None:
    """A physical inertia near ``I``, or None when ``I`` is physical already (a mass of at least
    :data:`M_BAD`, principal moments of at least ``m`` :data:`R_BAD` ², the triangle inequality
    within 1 %).

    The mass is raised to ``m_min`` [kg]; in the principal axes, each principal moment to
    ``m r_min²`` [kg·m²], then the two smaller ones so that they sum to at least the largest
    (triangle inequality). The centre of mass is kept.
    """
    m = float(I.mass)
    lam, U = np.linalg.eigh(np.asarray(I.inertia, float))
    if m >= M_BAD and lam[0] >= m * R_BAD**2 and lam[0] + lam[1] >= 0.99 * lam[2]:
        return None
    lo = max(m, m_min) * r_min**2
    m = max(m, m_min)
    lam = np.maximum(lam, lo)
    gap = lam[2] - lam[0] - lam[1]
    if gap > 0:
        lam[:2] += gap / 2
    return pin.Inertia(m, np.asarray(I.lever, float), U @ np.diag(lam) @ U.T)


def bound_inertias(model: pin.Model) -> tuple[ModelChange | None, dict[str, tuple[float, np.ndarray, np.ndarray]]]:
    """Bound every moving body's inertia (:func:`bounded_inertia`), in place.

    Returns (change, joint name -> (mass, com, inertia about the com) of each bounded body).
    """
    out: dict[str, tuple[float, np.ndarray, np.ndarray]] = {}
    for j in range(1, model.njoints):
        new = bounded_inertia(model.inertias[j])
        if new is None:
            continue
        model.inertias[j] = new
        out[model.names[j]] = (float(new.mass), np.array(new.lever), np.array(new.inertia))
    if not out:
        return None, out
    return ModelChange("inertia bounded", len(out), f"bodies of {names_line(out)} had a mass below {M_BAD} kg, a "
                       f"principal inertia below m·({R_BAD} m)² or broke the triangle inequality (non-physical); "
                       f"raised to {M_MIN} kg and m·({R_MIN} m)²"), out


def lock_effortless(model: pin.Model) -> tuple[pin.Model, ModelChange | None, dict[str, float]]:
    """Lock the joints without an effort limit (no motor) at the angle nearest 0 in their limits.

    Returns (reduced model, change, joint name -> locked angle [rad]).
    """
    locked: dict[str, float] = {}
    ids: list[int] = []
    q = pin.neutral(model)
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nv != 1 or jm.shortname() == "JointModelFreeFlyer":
            continue
        if model.effortLimit[jm.idx_v] > 0:
            continue
        angle = float(np.clip(0.0, model.lowerPositionLimit[jm.idx_q], model.upperPositionLimit[jm.idx_q]))
        q[jm.idx_q] = angle
        locked[model.names[j]] = angle
        ids.append(j)
    if not ids:
        return model, None, locked
    reduced = pin.buildReducedModel(model, ids, q)
    reduced.name = model.name
    return reduced, ModelChange("joints locked", len(ids), f"{names_line(locked)} have no effort limit (no motor); "
                                "locked at the angle nearest 0 within their limits"), locked


def rotor_inertia(model: pin.Model, srdf_path: str | None, armature: dict[str, float]) -> list[ModelChange]:
    """Set ``model.armature`` [kg·m²] from the SRDF's rotor parameters, then from ``armature``
    (joint name -> value). Returns the changes (one per source that set something)."""
    changes: list[ModelChange] = []
    if srdf_path and os.path.isfile(srdf_path) and "rotor_params" in open(srdf_path).read():
        pin.loadRotorParameters(model, srdf_path, False)
        model.armature = np.multiply(model.rotorInertia.flat, np.square(model.rotorGearRatio.flat))
        n = int(np.count_nonzero(model.armature))
        if n:
            changes.append(ModelChange("rotor inertia", n, f"armature = gear ratio² × rotor inertia from "
                                       f"{os.path.basename(srdf_path)}"))
    if armature:
        arm = model.armature.copy()
        for jname, a in armature.items():
            if not model.existJointName(jname):
                raise UnknownNameError("joint (profile armature)", jname, list(model.names)[1:])
            arm[model.joints[model.getJointId(jname)].idx_v] = a
        model.armature = arm
        changes.append(ModelChange("rotor inertia from the profile", len(armature), names_line(armature)))
    return changes


#: mesh formats MuJoCo reads (STL in binary form only)
MUJOCO_MESHES = (".stl", ".obj", ".msh")


def ascii_stl(path: str) -> bool:
    with open(path, "rb") as fh:
        head = fh.read(512)
    return head.lstrip().startswith(b"solid") and b"facet" in head


def mesh_changes(urdf_path: str, package_dirs: list[str]) -> list[ModelChange]:
    """What the MuJoCo scene will do to the URDF's collision meshes (:mod:`wbc.sim.scene` does
    it): meshes it cannot read converted to binary STL, ``package:///`` paths resolved."""
    try:
        root = ET.parse(urdf_path).getroot()
    except ET.ParseError:
        return []
    files = [m.get("filename", "") for m in root.findall("./link/collision/geometry/mesh")]
    triple = [f for f in files if f.startswith("package:///")]
    unread: list[str] = []
    for f in dict.fromkeys(files):
        rel = f.split("://", 1)[1].lstrip("/") if "://" in f else f
        path = next((os.path.join(b, rel) for b in [os.path.dirname(urdf_path), *package_dirs]
                     if os.path.isfile(os.path.join(b, rel))), None)
        ext = os.path.splitext(rel)[1].lower()
        if ext not in MUJOCO_MESHES or (path is not None and ext == ".stl" and ascii_stl(path)):
            unread.append(os.path.basename(rel))
    out = []
    if unread:
        kinds = sorted({"ASCII .stl" if u.lower().endswith(".stl") else (os.path.splitext(u)[1].lower() or "?")
                        for u in unread})
        out.append(ModelChange("meshes converted for MuJoCo", len(unread), f"{'/'.join(kinds)} collision meshes "
                               f"({names_line(unread, 3)}) that MuJoCo cannot read, to binary STL"))
    if triple:
        out.append(ModelChange("package:/// paths", len(triple), "mesh paths package:///pkg/... read as package://pkg/..."))
    return out
