"""The steps :func:`wbc.sim.scene.build_scene` applies to a robot's ``MjSpec``, one per concern.

Each step edits the spec in place, in the order ``build_scene`` calls them (the order fixes
the compiled model's element order): options, joints, motors, collision groups, soles,
sites, environment, grasp constraints; then, on the compiled model, the ground-touching
geoms are disabled and each foot's and hand's links gathered. Why each edit is made is in
:mod:`wbc.sim.scene`'s docstring.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING

import mujoco
import numpy as np
import pinocchio as pin

from ..errors import ConfigError, SimulationError
from .appearance import FLOOR_MATERIAL
from .props import GeomDesc, Prop
from .scene_edits import static_subtree, subtree

if TYPE_CHECKING:
    from ..robot import RobotModel
    from .scene import SolverSettings

# contype / conaffinity bits
BIT_BODY = 1  # robot geoms other than the hands'
BIT_HAND = 2  # robot geoms of the hand bodies
ROOT_JOINT = "root"
GROUND = "ground"

INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}
CONES = {"elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC, "pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL}
_GEOM_TYPES = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
}


def mat_to_wxyz(R: np.ndarray) -> np.ndarray:
    """MuJoCo's (w, x, y, z) quaternion of a rotation matrix."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).reshape(9))
    return q


class SpecBodies:
    """Where a pinocchio frame sits in the spec: its body, and its placement in that body."""

    def __init__(self, spec: mujoco.MjSpec, robot: RobotModel, root: mujoco.MjsBody) -> None:
        self.spec, self.robot, self.root = spec, robot, root

    def of(self, frame: str) -> tuple[mujoco.MjsBody, pin.SE3]:
        """(MjsBody carrying ``frame``, the frame's placement in that body)."""
        model = self.robot.model
        fr = model.frames[self.robot.frame_id(frame)]
        if model.joints[fr.parentJoint].shortname() == "JointModelFreeFlyer":
            return self.root, fr.placement
        return self.spec.joint(model.names[fr.parentJoint]).parent, fr.placement


def set_options(spec: mujoco.MjSpec, settings: SolverSettings, timestep: float, gravity: float) -> None:
    """Integrator, cone, Newton solver settings, timestep [s] and gravity [m/s²] along −z."""
    opt = spec.option
    opt.timestep = float(timestep)
    opt.integrator = INTEGRATORS[settings.integrator]
    opt.cone = CONES[settings.cone]
    opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
    opt.jacobian = mujoco.mjtJacobian.mjJAC_DENSE  # grasp wrenches read dense efc_J rows
    opt.iterations = int(settings.iterations)
    opt.tolerance = float(settings.tolerance)
    opt.ls_iterations = int(settings.ls_iterations)
    opt.ls_tolerance = float(settings.ls_tolerance)
    opt.impratio = float(settings.impratio)
    opt.noslip_iterations = int(settings.noslip_iterations)
    opt.gravity = np.array([0.0, 0.0, -float(gravity)])


def prepare_joints(spec: mujoco.MjSpec, robot: RobotModel, root: mujoco.MjsBody) -> None:
    """Free joint on the root; every other joint's damping and dry friction zeroed and its
    armature [kg·m²] set to pinocchio's; both models' joints checked to be the same."""
    root.add_freejoint(name=ROOT_JOINT)
    model = robot.model
    for j in spec.joints:
        if j.name == ROOT_JOINT:
            continue
        if not model.existJointName(j.name):
            raise SimulationError(f"MuJoCo joint {j.name!r} is not in the pinocchio model")
        pj = model.joints[model.getJointId(j.name)]
        j.damping = np.zeros_like(np.asarray(j.damping, dtype=float))
        j.frictionloss = 0.0
        j.armature = float(model.armature[pj.idx_v])
    for jn in robot.joint_names:
        if spec.joint(jn) is None:
            raise SimulationError(f"pinocchio joint {jn!r} has no MuJoCo joint")


def add_motors(spec: mujoco.MjSpec, robot: RobotModel) -> None:
    """One torque motor per actuated joint, in pinocchio's order, ranges ± the effort limit [N·m]."""
    for jn, tmax in zip(robot.joint_names, robot.tau_max, strict=True):
        tmax = float(tmax)
        if not (tmax > 0 and np.isfinite(tmax)):
            raise ConfigError(f"joint {jn!r} has no finite positive effort limit ({tmax}) to set its motor range")
        act = spec.add_actuator(name=jn, target=jn)
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.gainprm[0] = 1.0
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = np.array([-tmax, tmax])
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = np.array([-tmax, tmax])


def set_collision_groups(bodies: SpecBodies, hand_frames: Sequence[str], hand_depth: int) -> None:
    """Name the URDF's collision geoms after their link; every robot geom gets the body bit,
    and the geoms of each hand (the subtree ``hand_depth`` moving links above the hand
    frame's body, short of the root) the hand bit."""
    root = bodies.root
    for b in subtree(root):
        for k, g in enumerate(b.geoms):
            if not g.name:
                g.name = f"{b.name}_collision{k}"
            g.contype, g.conaffinity = BIT_BODY, 0
            g.condim = 3
    for hf in hand_frames:
        body, _ = bodies.of(hf)
        for _ in range(hand_depth):  # up to the hand_depth-th moving ancestor, short of the root
            parent = body.parent
            while parent is not None and parent.name not in ("world", root.name) and not parent.joints:
                parent = parent.parent  # a fixed link: fused into its parent
            if parent is None or parent.name in ("world", root.name):
                break
            body = parent
        for b in subtree(body):
            for g in b.geoms:
                g.contype = BIT_HAND


def add_soles(bodies: SpecBodies, feet: dict[str, str], sole_size: tuple[float, float],
              thickness: float) -> tuple[list[str], dict[str, str]]:
    """Replace each foot's collision geoms by a sole box whose bottom face is the ``l_x × l_y``
    [m] sole rectangle centred on the sole frame. Returns (removed geom names, foot frame →
    sole geom name)."""
    removed: list[str] = []
    sole_names: dict[str, str] = {}
    lx, ly = sole_size
    for side, ff in feet.items():
        body, X = bodies.of(ff)
        for b in static_subtree(body):
            for g in list(b.geoms):
                removed.append(g.name)
                bodies.spec.delete(g)
        name = f"sole_{side}"
        g = body.add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[lx / 2, ly / 2, thickness / 2],
            pos=X.act(np.array([0.0, 0.0, thickness / 2])),
            quat=mat_to_wxyz(X.rotation),
            contype=BIT_BODY,
            conaffinity=0,
            condim=3,
            rgba=[0.2, 0.6, 0.3, 1.0],
        )
        g.mass = 0.0
        g.density = 0.0
        sole_names[ff] = name
    return removed, sole_names


def add_sites(bodies: SpecBodies, frames: Iterable[str]) -> None:
    """A site at each frame, so its pose can be read and a contact wrench expressed there."""
    for fname in frames:
        body, X = bodies.of(fname)
        body.add_site(name=fname, pos=X.translation, quat=mat_to_wxyz(X.rotation), size=[0.01, 0.01, 0.01])


def add_environment(spec: mujoco.MjSpec, props: Sequence[Prop], *, ground: bool,
                    friction: tuple[float, float, float], condim: int, settings: SolverSettings) -> list[GeomDesc]:
    """The ground plane z = 0 (if ``ground``) and the props' geoms, with priority so their
    friction ``(μ, torsional [m], rolling [m])`` is every contact's. Returns the props' geoms."""
    env_bits = BIT_BODY | BIT_HAND
    wb = spec.worldbody
    common = {"contype": 0, "condim": condim, "priority": 1,
              "solref": list(settings.solref), "solimp": list(settings.solimp)}
    if ground:
        wb.add_geom(name=GROUND, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.0, 0.0, 0.05], conaffinity=env_bits,
                    friction=list(friction), material=FLOOR_MATERIAL, **common)
    descs: list[GeomDesc] = []
    for p in props:
        if not hasattr(p, "geoms"):
            raise ConfigError(f"not a prop: {p!r} (use Box, Wall or Ladder)")
        descs.extend(p.geoms())
    seen = {GROUND} if ground else set()
    for gd in descs:
        if gd.name in seen:
            raise ConfigError(f"two props define the geom {gd.name!r}: give the props distinct names")
        seen.add(gd.name)
        fr = list(friction)
        if gd.friction is not None:
            fr[0] = float(gd.friction)
        wb.add_geom(name=gd.name, type=_GEOM_TYPES[gd.kind], size=list(gd.size) + [0.0] * (3 - len(gd.size)),
                    pos=list(gd.pos), quat=list(gd.quat_wxyz),
                    conaffinity=env_bits if gd.hand_collision else BIT_BODY, friction=fr, rgba=list(gd.rgba),
                    **common)
    return descs


def add_grasps(bodies: SpecBodies, hand_frames: Sequence[str], solref: tuple[float, float]) -> None:
    """Per hand frame, an inactive weld and an inactive connect constraint of its body to the
    world; :meth:`~wbc.sim.Simulator.grasp` fills in the pose and activates one."""
    for hf in hand_frames:
        body, _ = bodies.of(hf)
        for kind, eqtype in (("weld", mujoco.mjtEq.mjEQ_WELD), ("connect", mujoco.mjtEq.mjEQ_CONNECT)):
            eq = bodies.spec.add_equality(name=f"grasp_{kind}:{hf}")
            eq.type = eqtype
            eq.objtype = mujoco.mjtObj.mjOBJ_BODY
            eq.name1 = body.name
            eq.name2 = "world"
            eq.active = False
            eq.solref = np.array(solref, dtype=float)


def disable_ground_touching(m: mujoco.MjModel, spec: mujoco.MjSpec, robot: RobotModel, qpos_adr: np.ndarray,
                            soles: Iterable[int], clearance: float) -> list[str]:
    """Disable the robot geoms other than the soles closer than ``clearance`` [m] to the ground
    in the nominal posture (spurious supports), in the model and the spec. Returns their names."""
    gid_ground = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, GROUND)
    d = mujoco.MjData(m)
    qn = robot.q_nominal
    qpos = np.empty(m.nq)
    qpos[0:3] = qn[0:3]
    qpos[3], qpos[4:7] = qn[6], qn[3:6]
    qpos[qpos_adr] = qn[7:]
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    soles = set(soles)
    fromto = np.zeros(6)
    removed: list[str] = []
    for gid in range(m.ngeom):
        if m.geom_bodyid[gid] == 0 or gid in soles or m.geom_contype[gid] == 0:
            continue
        if mujoco.mj_geomDistance(m, d, gid, gid_ground, clearance + 1.0, fromto) < clearance:
            m.geom_contype[gid] = 0
            m.geom_conaffinity[gid] = 0
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, gid)
            spec.geom(name).contype = 0
            removed.append(name)
    return removed


def subtree_mask(m: mujoco.MjModel, root: int) -> np.ndarray:
    """(nbody,) whether each body is ``root`` or one of its descendants (MuJoCo numbers every
    body after its parent)."""
    out = np.zeros(m.nbody, dtype=bool)
    parent = m.body_parentid
    for b in range(1, m.nbody):
        out[b] = b == root or out[parent[b]]
    return out


def limb_contact_bodies(m: mujoco.MjModel, frame_body: dict[str, int],
                        limb_frames: Iterable[str]) -> dict[str, tuple[int, ...]]:
    """Every frame on a foot's or a hand's body (the sole, a fingertip frame) → the body ids of
    all that limb's links (its body and subtree), whose contacts are that frame's."""
    limbs = {frame_body[f]: tuple(int(b) for b in np.flatnonzero(subtree_mask(m, frame_body[f])))
             for f in limb_frames}
    return {f: limbs[b] for f, b in frame_body.items() if b in limbs}
