"""Robot descriptions derived from the model: limbs, torso, soles.

For a robot without a (complete) profile, :func:`derive_profile` finds:

- **feet**: the tips of the SRDF's leg chains (groups whose name holds ``leg``) when the SRDF has
  them, otherwise the two lowest leaf joints of the kinematic tree at the neutral posture (one on
  each side); left/right by the sign of y at the neutral posture (x forward, z up, as URDFs are drawn);
- **torso**: the deepest joint common to every other leaf joint (the joint where the arms and the
  head branch), its body frame; the base when there is none (a legs-only robot);
- **hands**: the tips of the SRDF's arm chains, otherwise per side the branch of the torso with the
  largest lateral offset, its hand the deepest joint common to the branch's leaves (the wrist of a
  hand with fingers);
- **soles** (:func:`fit_sole`): from the collision geometry of the foot joint's body (its boxes,
  meshes, spheres, cylinders and capsules): the lowest face (the points within :data:`SOLE_BAND`
  of the lowest, with the world's down direction at the neutral posture), its bounding rectangle
  along the foot's forward direction; the sole frame at the rectangle's centre, z up into the leg,
  x forward. An existing frame at that placement (within 5 mm and 0.02 rad) is used by name,
  otherwise a frame ``<side>_sole_wbc`` is added. The SRDF's ``feet/<side>/size`` is used for the
  size when it agrees with the fitted rectangle (within :data:`SRDF_TOLERANCE`) in one of its two
  axis orders, checked against the geometry (:func:`checked_srdf_size`); its ``anklePosition``
  places the sole when it lies within :data:`SRDF_CENTRE` of the fitted centre and
  :data:`SRDF_PLANE` of its plane (a foot without geometry: the SRDF alone).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import ModelError
from .profiles import ExtraFrame, RobotProfile

#: height band [m] above the lowest point of a foot's geometry that makes its sole face
SOLE_BAND = 0.003
#: relative agreement needed to use the SRDF's sole size instead of the fitted one
SRDF_TOLERANCE = 0.25
#: how close [m] the SRDF's sole (anklePosition) must be to the fitted one, in the plane and
#: across it, to be used
SRDF_CENTRE, SRDF_PLANE = 0.015, 0.003
SIDES = ("left", "right")


@dataclass(frozen=True)
class SoleFit:
    """A sole fitted to a foot's geometry.

    Attributes:
        placement: the sole frame in the foot joint's frame (z up into the leg, x forward).
        size: (l_x, l_y) [m] of the bounding rectangle of the lowest face.
        n_points: points on the lowest face.
    """

    placement: pin.SE3
    size: tuple[float, float]
    n_points: int


# ---------------------------------------------------------------------- SRDF
def srdf_root(srdf_path: str | None) -> ET.Element | None:
    if not srdf_path or not os.path.isfile(srdf_path):
        return None
    try:
        return ET.parse(srdf_path).getroot()
    except ET.ParseError:
        return None


def srdf_chains(srdf_path: str | None, word: str) -> list[str]:
    """Tip links of the SRDF's chains in groups whose name contains ``word`` (``leg``, ``arm``)."""
    root = srdf_root(srdf_path)
    if root is None:
        return []
    tips = []
    for g in root.findall("group"):
        if word in g.get("name", "").lower():
            for c in g.findall("chain"):
                tip = c.get("tip_link")
                if tip:
                    tips.append(tip)
    return tips


def srdf_sole_size(srdf_path: str | None) -> tuple[float, float] | None:
    """The SRDF's ``specificities/feet/left/size`` as (width, height) [m], in the file's order
    (its axis convention differs between robots: talos width = x, romeo width = y)."""
    root = srdf_root(srdf_path)
    if root is None:
        return None
    size = root.find("./specificities/feet/left/size")
    if size is None or size.get("width") is None or size.get("height") is None:
        return None
    return float(size.get("width")), float(size.get("height"))  # type: ignore[arg-type]


def checked_srdf_size(srdf: tuple[float, float], reference: tuple[float, float] | None) -> tuple[
        tuple[float, float] | None, str]:
    """The SRDF's (width, height) as (l_x, l_y), in the axis order that agrees with ``reference``
    (the fitted or the profile's size), or None when neither order agrees within
    :data:`SRDF_TOLERANCE`. Without a reference, the longer side is taken along x (a foot is
    longer than wide). Returns (size or None, a note saying what was decided)."""
    w, h = srdf
    if reference is None:
        size = (max(w, h), min(w, h))
        return size, f"SRDF sole {w} × {h} m read as l_x = {size[0]}, l_y = {size[1]} (longer side along x)"
    rx, ry = reference

    def err(s):
        return max(abs(s[0] - rx) / rx, abs(s[1] - ry) / ry)

    best = min(((w, h), (h, w)), key=err)
    order = "width along x" if best == (w, h) else "width along y"
    if err(best) > SRDF_TOLERANCE:
        return None, (f"SRDF sole {w} × {h} m disagrees with {rx:.4f} × {ry:.4f} m in both axis orders "
                      f"(best {100 * err(best):.0f} %): not used")
    return best, f"SRDF sole {w} × {h} m read with {order} (checked against {rx:.4f} × {ry:.4f} m)"


# ---------------------------------------------------------------------- tree
def _leaf_joints(model: pin.Model) -> list[int]:
    parents = set(model.parents[2:]) if model.njoints > 2 else set()
    return [j for j in range(2, model.njoints) if j not in parents]


def _deepest_common(model: pin.Model, joints: list[int]) -> int:
    common = set(model.supports[joints[0]])
    for j in joints[1:]:
        common &= set(model.supports[j])
    return max(common)


def _frame_joint(model: pin.Model, name: str) -> int:
    return model.frames[model.getFrameId(name)].parentJoint


def body_frame(model: pin.Model, joint: int) -> str:
    """The name of the body frame a joint moves (the URDF child link of the joint)."""
    best = None
    for f in model.frames:
        if f.parentJoint == joint and f.type == pin.FrameType.BODY:
            if best is None or np.linalg.norm(f.placement.translation) < np.linalg.norm(best.placement.translation):
                best = f
    if best is None:
        raise ModelError(f"joint {model.names[joint]!r} moves no body frame")
    return best.name


@dataclass(frozen=True)
class Limbs:
    """What :func:`limbs` finds (model joint ids; directions in the world at the neutral posture).

    Attributes:
        feet, hands: side -> joint moving the foot / hand; torso: the torso joint (1: the base).
        forward, left: (3,) horizontal unit vectors of the robot's facing and its left.
        how: field -> how it was found; tips: ``foot_<side>`` / ``hand_<side>`` -> SRDF tip frame.
    """

    feet: dict[str, int]
    hands: dict[str, int]
    torso: int
    forward: np.ndarray
    left: np.ndarray
    how: dict[str, str]
    tips: dict[str, str]


def _two_feet(model: pin.Model, data, srdf_path: str | None) -> tuple[list[int], list[str], str]:
    """Two foot joints (unordered), the SRDF tip frames if any, and how they were found."""
    tips = [f for f in srdf_chains(srdf_path, "leg") if model.existFrame(f)]
    joints = list(dict.fromkeys(_frame_joint(model, f) for f in tips))
    if len(joints) == 2:
        return joints, tips, f"SRDF leg chains ({', '.join(tips)})"
    leaves = sorted(_leaf_joints(model), key=lambda j: data.oMi[j].translation[2])
    for a in leaves:
        legs_a = {k for k in model.supports[a] if k > 1}
        for b in leaves:
            if b != a and not ({k for k in model.supports[b] if k > 1} & legs_a):
                return [a, b], [], "the two lowest leaf joints on separate branches of the tree"
        break
    raise ModelError(f"robot {model.name!r}: no two leaf joints on separate branches to be its feet; give a profile")


def _foot_axis(model: pin.Model, data, geom, geom_owner, joint: int) -> np.ndarray | None:
    """The horizontal direction (3,) of the longest extent of a foot's lowest face (sign unknown)."""
    if geom is None:
        return None
    jname = model.names[joint]
    owner = geom_owner or model
    pts = [_geometry_points(go, np.array([0.0, 0.0, 1.0]), world=True, data=data, model=model, joint=joint)
           for go in geom.geometryObjects if owner.names[go.parentJoint] == jname]
    P = np.vstack(pts) if pts else np.empty((0, 3))
    if len(P) < 2:
        return None
    band = P[P[:, 2] < P[:, 2].min() + SOLE_BAND][:, :2]
    if len(band) < 2:
        return None
    w, V = np.linalg.eigh(np.cov((band - band.mean(0)).T))
    if w[1] < 1.5 * max(w[0], 1e-12):  # no long axis (a point foot, a round sole)
        return None
    axis = np.r_[V[:, 1], 0.0]
    # a foot is drawn along its link's axes: snap to the nearest horizontal one within 0.15 rad
    for col in data.oMi[joint].rotation.T:
        h = np.r_[col[:2], 0.0]
        if np.linalg.norm(h) > 0.9 and abs(axis @ h) / np.linalg.norm(h) > np.cos(0.15):
            return h / np.linalg.norm(h)
    return axis


def _knee(model: pin.Model, data, chain: list[int], lateral: np.ndarray | None = None) -> int | None:
    """The leg joint turning about a horizontal axis (along ``lateral`` if given) farthest from
    both ends of the chain."""
    ends = (data.oMi[chain[0]].translation, data.oMi[chain[-1]].translation)
    best, far = None, -1.0
    for j in chain:
        jm = model.joints[j]
        if jm.nv != 1 or jm.nq != 1:
            continue
        a = pin.getJointJacobian(model, data, j, pin.ReferenceFrame.WORLD)[3:, jm.idx_v]
        n = np.linalg.norm(a)
        if n < 0.5 or abs(a[2]) > 0.3 * n or (lateral is not None and abs(a @ lateral) < 0.9 * n):
            continue
        d = min(float(np.linalg.norm(data.oMi[j].translation - e)) for e in ends)
        if d > far:
            best, far = j, d
    return best


def limbs(model: pin.Model, srdf_path: str | None, geom=None, geom_owner: pin.Model | None = None,
          q_ref: np.ndarray | None = None) -> Limbs:
    """Feet, hands, torso and the robot's facing, from the tree, the SRDF and the feet's geometry
    (``geom``, a collision GeometryModel of ``geom_owner``, default ``model``; its joints matched by
    name). At the neutral posture with the base at the origin.

    The facing (:func:`_facing`): perpendicular to the knee's axis, signed so that the knee
    bends backward; without a knee, the long axis of the sole (or the base's x). Left is up ×
    forward. The torso: where the joints off the legs meet; the hands: :func:`_hands`.
    """
    data = model.createData()
    pin.computeJointJacobians(model, data, pin.neutral(model))
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    how: dict[str, str] = {}
    pair, foot_tips, how_feet = _two_feet(model, data, srdf_path)
    fwd = _facing(model, data, pair[0], geom, geom_owner, q_ref, how)
    left = np.cross(np.array([0.0, 0.0, 1.0]), fwd)
    a, b = sorted(pair, key=lambda j: float(data.oMi[j].translation @ left), reverse=True)
    feet = {"left": a, "right": b}
    how["feet"] = how_feet + f": {model.names[a]} (left), {model.names[b]} (right)"
    tips = {f"foot_{'left' if _frame_joint(model, f) == a else 'right'}": f for f in foot_tips}
    legs = {k for j in feet.values() for k in model.supports[j] if k > 1}
    others = [j for j in _leaf_joints(model) if not (set(model.supports[j]) & legs)]
    torso = _deepest_common(model, others) if others else 1
    how["torso"] = ("the joint where the arms and head branch" if others else "no upper body: the base") + \
        f" ({model.names[torso]})"
    hands = _hands(model, data, srdf_path, others, torso, left, tips, how)
    return Limbs(feet, hands, torso, fwd, left, how, tips)


def _facing(model: pin.Model, data, foot: int, geom, geom_owner, q_ref: np.ndarray | None,
            how: dict[str, str]) -> np.ndarray:
    """The robot's forward direction (3,) in the world (``data``: the neutral posture's kinematics),
    its reason in ``how["forward"]``.

    Perpendicular to the axis of the knee (:func:`_knee` on the chain of joint ``foot``), signed
    so that flexing the knee to the wider side of its range moves the foot backward (a knee bends
    one way only; the side it is bent to in the reference posture ``q_ref`` (nq,) when given, as
    limits are sometimes wrong); without a knee, the long axis of the sole (or the base's x),
    signed by the base's x."""
    up = np.array([0.0, 0.0, 1.0])
    base_x = data.oMi[1].rotation[:, 0] if model.njoints > 1 else np.array([1.0, 0.0, 0.0])
    chain = [j for j in model.supports[foot] if j > 1]
    knee = _knee(model, data, chain) if chain else None
    if knee is not None:
        jm = model.joints[knee]
        a = pin.getJointJacobian(model, data, knee, pin.ReferenceFrame.WORLD)[3:, jm.idx_v]
        e = np.cross(np.r_[a[:2], 0.0], up)
        e /= np.linalg.norm(e)
        lo, hi = model.lowerPositionLimit[jm.idx_q], model.upperPositionLimit[jm.idx_q]
        flex = 1.0 if hi > -lo else -1.0  # the knee's wider side of its range
        if q_ref is not None and abs(q_ref[jm.idx_q]) > 0.1:
            flex = float(np.sign(q_ref[jm.idx_q]))  # the side the reference posture bends it to
        Jf = pin.getJointJacobian(model, data, foot, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3, jm.idx_v]
        sign = -float(np.sign(flex * (Jf @ e)))
        if sign != 0.0:
            how["forward"] = f"across the knee {model.names[knee]}'s axis, the knee bending backward"
            return sign * e
    axis = _foot_axis(model, data, geom, geom_owner, foot)
    e = axis if axis is not None else np.r_[base_x[:2], 0.0] / max(np.linalg.norm(base_x[:2]), 1e-9)
    how["forward"] = "the sole's long axis" if axis is not None else "the base's x axis"
    return (1.0 if e @ base_x >= 0 else -1.0) * e


def _hands(model: pin.Model, data, srdf_path: str | None, others: list[int], torso: int, left: np.ndarray,
           tips: dict[str, str], how: dict[str, str]) -> dict[str, int]:
    """side -> hand joint: the tips of the SRDF's arm chains (their frames added to ``tips``),
    otherwise the torso's two most lateral branches (of the leaf joints ``others`` off the
    legs), each hand where its branch's leaves meet; {} when neither is found. The reason in
    ``how["hands"]``; ``data``: the neutral posture's kinematics."""
    arm_tips = [f for f in srdf_chains(srdf_path, "arm") if model.existFrame(f)]
    if len(arm_tips) >= 2:
        ordered = sorted(arm_tips, key=lambda f: float(data.oMf[model.getFrameId(f)].translation @ left))
        tips.update({"hand_left": ordered[-1], "hand_right": ordered[0]})
        how["hands"] = f"SRDF arm chains ({ordered[-1]}, {ordered[0]})"
        return {"left": _frame_joint(model, ordered[-1]), "right": _frame_joint(model, ordered[0])}
    branches: dict[int, list[int]] = {}
    for j in others:
        sup = list(model.supports[j])
        if torso in sup and sup.index(torso) + 1 < len(sup):
            branches.setdefault(sup[sup.index(torso) + 1], []).append(j)
    y = {br: float(data.oMi[br].translation @ left) for br in branches}
    if len(branches) >= 2:
        bl, br_ = max(y, key=y.__getitem__), min(y, key=y.__getitem__)
        if y[bl] > 0 > y[br_]:
            hands = {"left": _deepest_common(model, branches[bl]), "right": _deepest_common(model, branches[br_])}
            how["hands"] = (f"the torso's most lateral branches, the hand where their leaves meet "
                            f"({model.names[hands['left']]}, {model.names[hands['right']]})")
            return hands
    how["hands"] = "no arms found: none"
    return {}


# ---------------------------------------------------------------------- soles
def _geometry_points(go, up: np.ndarray, *, world: bool = False, data=None, model=None, joint: int = 0) -> np.ndarray:
    """Points (n, 3) of a collision object in its parent joint's frame (or the world's with
    ``world``: then ``data`` holds the kinematics and ``joint`` is the object's joint in ``model``);
    ``up`` (3,) in the same frame: a sphere or capsule gives its lowest points along it."""
    import coal

    g = go.geometry
    M = go.placement
    oMi = data.oMi[joint] if world else pin.SE3.Identity()
    up_l = (oMi.rotation @ M.rotation).T @ up  # in the object's frame
    if isinstance(g, coal.Box):
        h = np.asarray(g.halfSide)
        pts = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
    elif isinstance(g, coal.Sphere):
        pts = -g.radius * up_l[None, :]
    elif isinstance(g, (coal.Cylinder, coal.Capsule)):
        a = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        ring = np.c_[np.cos(a), np.sin(a), np.zeros_like(a)] * g.radius
        ends = [np.array([0, 0, s * g.halfLength]) for s in (-1, 1)]
        if isinstance(g, coal.Cylinder):
            pts = np.vstack([ring + e for e in ends])
        else:
            pts = np.vstack([e - g.radius * up_l for e in ends])
    elif isinstance(g, coal.BVHModelBase):
        pts = np.asarray(g.vertices(), float).reshape(-1, 3)
    elif isinstance(g, coal.ConvexBase):
        pts = np.asarray(g.points(), float).reshape(-1, 3)
    else:
        return np.empty((0, 3))
    X = oMi * M
    return pts @ X.rotation.T + X.translation


def fit_sole(model: pin.Model, geom_model, foot_joint: int, forward: np.ndarray,
             geom_owner: pin.Model | None = None) -> SoleFit | None:
    """The sole of the foot moved by joint ``foot_joint`` (id in ``model``), fitted to its collision
    geometry at the neutral posture, x along ``forward`` (3,) in the world (None when the foot has
    no geometry). ``geom_model``'s joints are ``geom_owner``'s (default ``model``), matched by name."""
    if geom_model is None:
        return None
    owner = geom_owner or model
    jname = model.names[foot_joint]
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    R = data.oMi[foot_joint].rotation
    up = R.T @ np.array([0.0, 0.0, 1.0])  # world up in the joint frame
    x = R.T @ forward
    x = x - (x @ up) * up
    x /= np.linalg.norm(x)
    y = np.cross(up, x)
    pts = [_geometry_points(go, up) for go in geom_model.geometryObjects if owner.names[go.parentJoint] == jname]
    P = np.vstack(pts) if pts else np.empty((0, 3))
    if len(P) == 0:
        return None
    h = P @ up
    band = P[h < h.min() + SOLE_BAND]
    u, w = band @ x, band @ y
    size = (float(u.max() - u.min()), float(w.max() - w.min()))
    if min(size) <= 1e-3:
        return None
    c = x * (u.max() + u.min()) / 2 + y * (w.max() + w.min()) / 2 + up * h.min()
    return SoleFit(pin.SE3(np.column_stack([x, y, up]), c), size, len(band))


def sole_from_srdf(model: pin.Model, srdf_path: str | None, foot_joint: int, forward: np.ndarray) -> SoleFit | None:
    """A sole from the SRDF's ``feet/left/anklePosition`` and size (the ankle's position in the
    sole frame), x along ``forward``: for a foot without geometry."""
    root = srdf_root(srdf_path)
    size = srdf_sole_size(srdf_path)
    if root is None or size is None:
        return None
    ap = root.find("./specificities/feet/left/anklePosition")
    if ap is None:
        return None
    a = np.array([float(ap.get(k, 0.0)) for k in "xyz"])
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    up = np.array([0.0, 0.0, 1.0])
    R_world_sole = np.column_stack([forward, np.cross(up, forward), up])
    R = data.oMi[foot_joint].rotation.T @ R_world_sole  # sole axes in the joint frame
    lxy, _ = checked_srdf_size(size, None)
    assert lxy is not None
    return SoleFit(pin.SE3(R, -(R @ a)), lxy, 0)


def _existing_frame(model: pin.Model, joint: int, X: pin.SE3) -> str | None:
    """A body or operational frame of ``joint`` within 5 mm and 0.02 rad of ``X``, if any."""
    for f in model.frames:
        if f.parentJoint != joint or f.type not in (pin.FrameType.BODY, pin.FrameType.OP_FRAME):
            continue
        d = f.placement.inverse() * X
        if np.linalg.norm(d.translation) < 5e-3 and np.linalg.norm(pin.log3(d.rotation)) < 0.02:
            return f.name
    return None


def derive_profile(name: str, model: pin.Model, geom_model, srdf_path: str | None,
                   geom_owner: pin.Model | None = None, q_ref: np.ndarray | None = None) -> tuple[
                       RobotProfile, dict[str, str], list[str]]:
    """A profile of ``model`` derived from its tree, geometry and SRDF (see the module docstring).

    ``geom_model``: a collision GeometryModel of ``geom_owner`` (default ``model``; the joints
    are matched by name, so the model may be a reduced one); ``q_ref``: the SRDF's reference
    posture (nq,) if any. Returns (profile, field -> how it
    was found, notes). Raises ModelError when no feet or no sole can be found.
    """
    lb = limbs(model, srdf_path, geom_model, geom_owner, q_ref)
    how = dict(lb.how)
    notes: list[str] = []
    feet: dict[str, str] = {}
    extra: list[ExtraFrame] = []
    sizes = []
    for side in SIDES:
        j = lb.feet[side]
        fit = fit_sole(model, geom_model, j, lb.forward, geom_owner)
        what = "collision geometry"
        by_srdf = sole_from_srdf(model, srdf_path, j, lb.forward)
        if fit is None:
            fit, what = by_srdf, "SRDF anklePosition (the foot has no geometry)"
        elif by_srdf is not None:
            d = fit.placement.inverse() * by_srdf.placement
            off = float(np.linalg.norm(d.translation[:2]))
            if off < SRDF_CENTRE and abs(d.translation[2]) < SRDF_PLANE:
                fit = SoleFit(by_srdf.placement, fit.size, fit.n_points)
                what = f"SRDF anklePosition, {1e3 * off:.1f} mm from the geometry's sole centre"
            else:
                notes.append(f"SRDF anklePosition puts the {side} sole {1e3 * off:.1f} mm / "
                             f"{1e3 * abs(d.translation[2]):.1f} mm from the geometry's: not used")
        if fit is None:
            raise ModelError(f"robot {name!r}: the foot of joint {model.names[j]!r} has no collision geometry and the "
                             "SRDF no feet size: give a profile with the sole frames and size")
        sizes.append(fit.size)
        frame = _existing_frame(model, j, fit.placement)
        if frame is None:
            parent = body_frame(model, j)
            X = model.frames[model.getFrameId(parent)].placement.inverse() * fit.placement
            frame = f"{side}_sole_wbc"
            extra.append(ExtraFrame(frame, parent, tuple(X.translation), tuple(pin.rpy.matrixToRpy(X.rotation))))
        feet[side] = frame
        how[f"sole_{side}"] = f"{what}: {frame} on {model.names[j]}"
    fitted = (float(np.mean([s[0] for s in sizes])), float(np.mean([s[1] for s in sizes])))
    size = fitted
    how["sole_size"] = f"fitted to the geometry: {fitted[0]:.4f} × {fitted[1]:.4f} m"
    srdf = srdf_sole_size(srdf_path)
    if srdf is not None:
        checked, note = checked_srdf_size(srdf, fitted)
        notes.append(note)
        if checked is not None:
            size = checked
            how["sole_size"] = note
    hands = {s: lb.tips.get(f"hand_{s}") or body_frame(model, j) for s, j in lb.hands.items()}
    torso = body_frame(model, lb.torso)
    prof = RobotProfile(name=name, feet=feet, hands=hands, sole_size=size, torso=torso, extra_frames=tuple(extra))
    return prof, how, notes
