"""Build the MuJoCo scene of a robot from the same URDF as its pinocchio model.

What :func:`build_scene` does to the URDF, and why:

- Parse it with ``mujoco.MjSpec.from_file``; visual geoms are dropped (MuJoCo's URDF
  default ``discardvisual``); collision meshes are kept (their ``package://`` paths are
  rewritten to the robot's package directories; meshes MuJoCo cannot read, COLLADA or ASCII
  STL, are converted to binary STL) so every link can still touch the world.
- Repeat the model clean-up done to the pinocchio model (``robot.description.edits``: joints
  dropped or locked, inertias bounded; :mod:`wbc.sim.scene_edits`), so both see the same robot.
- Add a free joint on the root link (the pinocchio free-flyer) and one torque motor per
  actuated joint, in pinocchio's joint order, with ``ctrlrange = forcerange = ±`` the
  URDF effort limit [N·m].
- Zero the URDF's joint damping and dry friction: the controller's model (pinocchio) has
  neither, so the simulated robot is the modelled one; joint position limits are kept
  (they are hard stops of the real robot and the model ignores them on purpose).
- Set every joint's armature [kg·m²] to pinocchio's ``model.armature`` so that the mass
  matrices agree (tested to 1e-9).
- Feet: remove the collision geoms of each foot body (and any other robot geom that
  touches the ground in the nominal posture) and add a sole box whose bottom face is the
  profile's sole rectangle ``l_x × l_y`` centred on the sole frame's origin.
- Collision filtering: robot geoms collide only with the environment (ground, props),
  never with each other (self-collision off). Hand geoms have their own bit so that
  ladder rungs can ignore them (see :class:`~wbc.sim.props.Ladder`).
- Friction: environment geoms have priority, so the ground's / prop's friction
  ``(μ, torsional, rolling)`` is the friction of every contact with it.
- Sites at every profile foot and hand frame (and any extra frame asked for), so the
  frame pose can be read and the contact wrench expressed there; every link of a foot or a
  hand (its subtree: toes, fingers) counts as that frame's contact (``Scene.contact_bodies``).
- Looks (sky, checker floor, lights, offscreen size): :func:`wbc.sim.appearance.dress`, which
  touches no physical parameter.
- Grasps: per hand frame one weld and one connect equality constraint to the world,
  inactive; :meth:`~wbc.sim.Simulator.grasp` fills in the pose and activates one.

Solver choices (measured on Talos standing under PD + gravity compensation, see
tests/test_sim.py and the module docstring of :mod:`wbc.sim`): ``implicitfast``
integrator, elliptic friction cone, Newton solver with tight tolerance.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from ..errors import ConfigError, SimulationError, UnknownNameError
from . import scene_spec as steps
from .appearance import dress
from .props import Prop
from .scene_edits import apply_model_edits, resolve_mesh_paths
from .scene_spec import CONES, INTEGRATORS, ROOT_JOINT, subtree_mask

if TYPE_CHECKING:
    from ..robot import RobotModel

@dataclass(frozen=True)
class SolverSettings:
    """MuJoCo solver options of a scene.

    Attributes:
        integrator: ``"implicitfast"`` (default), ``"implicit"``, ``"euler"`` or ``"rk4"``.
        cone: friction cone, ``"elliptic"`` (default; the exact Coulomb cone, as the
            controllers' exact contact check) or ``"pyramidal"``.
        iterations / tolerance: Newton solver iteration cap and tolerance.
        ls_iterations / ls_tolerance: line-search settings.
        impratio: ratio of frictional to normal constraint impedance (elliptic cones);
            > 1 makes friction harder, i.e. less creep under tangential load.
        noslip_iterations: iterations of MuJoCo's no-slip post-processing (0 = off).
        solref / solimp: contact softness of the environment geoms (MuJoCo's
            (time constant [s], damping ratio) and impedance triple).
    """

    integrator: str = "implicitfast"
    cone: str = "elliptic"
    iterations: int = 100
    tolerance: float = 1e-10
    ls_iterations: int = 50
    ls_tolerance: float = 1e-3
    impratio: float = 10.0
    noslip_iterations: int = 0
    solref: tuple[float, float] = (0.005, 1.0)
    solimp: tuple[float, float, float, float, float] = (0.95, 0.99, 0.001, 0.5, 2.0)


@dataclass
class Scene:
    """A compiled MuJoCo scene of one robot and what is needed to map it to pinocchio.

    Built by :func:`build_scene`; read by :class:`~wbc.sim.Simulator`. Index arrays map
    pinocchio's joint order (``robot.joint_names``) onto MuJoCo's.

    Attributes:
        model: the compiled ``mujoco.MjModel``.
        robot: the :class:`~wbc.robot.RobotModel` it was built from.
        qpos_adr, dof_adr: (na,) MuJoCo qpos / dof addresses of the actuated joints, in
            pinocchio order; actuator ``i`` drives pinocchio joint ``i``.
        root_body: MuJoCo body id of the root link (free joint at qpos[0:7], qvel[0:6]).
        sites: frame name -> site id, for each frame with a site.
        frame_body: frame name -> MuJoCo body id carrying the frame.
        sole_geoms: foot frame name -> geom id of its sole box.
        hand_frames: the frames that may grasp (``grasp_eq`` has their constraints).
        grasp_eq: (frame, "weld" | "connect") -> equality id.
        graspable: geom name -> geom id of props a hand may grasp.
        props: the props of the scene.
        removed_geoms: names of URDF collision geoms removed or disabled (feet, and any
            other that touched the ground in the nominal posture).
        settings: the solver settings used.
        mu: (sliding, torsional, rolling) friction of the ground.
        contact_bodies: every frame on a foot's or a hand's body (the foot or hand frame, a sole or
            fingertip frame on it) -> MuJoCo body ids of every link of that foot or hand (its body and
            subtree: toes, fingers), whose contacts are that frame's contact.
        converted_meshes: mesh files MuJoCo could not read, converted (:func:`convert_mesh`).
    """

    model: mujoco.MjModel
    robot: RobotModel
    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    root_body: int
    sites: dict[str, int]
    frame_body: dict[str, int]
    sole_geoms: dict[str, int]
    hand_frames: tuple[str, ...]
    grasp_eq: dict[tuple[str, str], int]
    graspable: dict[str, int]
    props: tuple[Prop, ...]
    removed_geoms: tuple[str, ...]
    settings: SolverSettings
    mu: tuple[float, float, float]
    contact_bodies: dict[str, tuple[int, ...]] = field(default_factory=dict)
    converted_meshes: tuple[str, ...] = ()
    _spec: mujoco.MjSpec | None = field(repr=False, default=None)

    @property
    def timestep(self) -> float:
        """Integration step [s]."""
        return float(self.model.opt.timestep)

    @property
    def foot_frames(self) -> tuple[str, ...]:
        return tuple(self.sole_geoms)

    def contact_body_mask(self, frame: str, subtree: bool = False) -> np.ndarray:
        """(nbody,) whether a body's contacts are ``frame``'s: every link of the foot or hand the
        frame is on (:attr:`contact_bodies`), else the frame's body (and, with ``subtree``, its
        descendants); never the world (body 0 marks a contact that is not robot-environment)."""
        fb = self.frame_body[frame]
        group = self.contact_bodies.get(frame)
        if subtree or group is None:
            out = subtree_mask(self.model, fb) if subtree else np.arange(self.model.nbody) == fb
        else:  # on a foot or a hand: every link of it
            out = np.zeros(self.model.nbody, dtype=bool)
            out[list(group)] = True
        out[0] = False
        return out

    def site_id(self, frame: str) -> int:
        if frame not in self.sites:
            raise UnknownNameError("frame with a MuJoCo site", frame, self.sites)
        return self.sites[frame]

    def body_id(self, name: str) -> int:
        """MuJoCo body id of body ``name``, or of the body carrying frame ``name``."""
        bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)
        if bid >= 0:
            return bid
        if name in self.frame_body:
            return self.frame_body[name]
        raise UnknownNameError("body", name, self.body_names + list(self.frame_body))

    @property
    def body_names(self) -> list[str]:
        m = self.model
        return [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(1, m.nbody)]

    def geom_name(self, gid: int) -> str:
        return mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_GEOM, gid) or f"geom{gid}"

    def body_name(self, bid: int) -> str:
        return mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_BODY, bid) or f"body{bid}"

    # ------------------------------------------------------------------ state maps
    def q_pin_to_mj(self, q: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """MuJoCo qpos from a pinocchio q: quaternion (x,y,z,w) -> (w,x,y,z), joints by name."""
        qpos = np.empty(self.model.nq) if out is None else out
        qpos[0:3] = q[0:3]
        qpos[3] = q[6]
        qpos[4:7] = q[3:6]
        qpos[self.qpos_adr] = q[7:]
        return qpos

    def q_mj_to_pin(self, qpos: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Pinocchio q from a MuJoCo qpos (inverse of :meth:`q_pin_to_mj`, exact)."""
        q = np.empty(self.robot.nq) if out is None else out
        q[0:3] = qpos[0:3]
        q[3:6] = qpos[4:7]
        q[6] = qpos[3]
        q[7:] = qpos[self.qpos_adr]
        return q

    def v_pin_to_mj(self, v: np.ndarray, q: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """MuJoCo qvel from a pinocchio v at pinocchio configuration q.

        The base linear velocity goes from the base frame to the world frame
        (``R v_lin``); the angular velocity stays in the base frame; joints by name.
        """
        qvel = np.empty(self.model.nv) if out is None else out
        R = _rot_xyzw(q[3:7])
        qvel[0:3] = R @ v[0:3]
        qvel[3:6] = v[3:6]
        qvel[self.dof_adr] = v[6:]
        return qvel

    def v_mj_to_pin(self, qvel: np.ndarray, qpos: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Pinocchio v from a MuJoCo qvel at MuJoCo configuration qpos."""
        v = np.empty(self.robot.nv) if out is None else out
        R = _rot_wxyz(qpos[3:7])
        v[0:3] = qvel[0:3] @ R  # R^T v_world
        v[3:6] = qvel[3:6]
        v[6:] = qvel[self.dof_adr]
        return v

    def velocity_map(self, q: np.ndarray) -> np.ndarray:
        """(nv, nv) T with ``v_mj = T v_pin`` at pinocchio configuration q: blkdiag(R, I3, P)."""
        nv = self.robot.nv
        T = np.zeros((nv, nv))
        T[0:3, 0:3] = _rot_xyzw(q[3:7])
        T[3:6, 3:6] = np.eye(3)
        T[self.dof_adr, np.arange(6, nv)] = 1.0
        return T

    def save_xml(self, path: str) -> None:
        """Write the scene as MJCF (for a viewer; the model itself is already compiled)."""
        if self._spec is None:
            raise SimulationError("this scene has no spec to save")
        with open(path, "w") as fh:
            fh.write(self._spec.to_xml())


def _rot_xyzw(quat: np.ndarray) -> np.ndarray:
    """Rotation matrix of the unit quaternion (x, y, z, w)."""
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, np.array((quat[3], quat[0], quat[1], quat[2])))
    return R.reshape(3, 3)


def _rot_wxyz(quat: np.ndarray) -> np.ndarray:
    """Rotation matrix of the unit quaternion (w, x, y, z)."""
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, quat)
    return R.reshape(3, 3)


# ---------------------------------------------------------------------- building
def build_scene(
    robot: RobotModel,
    *,
    mu: float = 0.7,
    torsional: float = 0.005,
    rolling: float = 1e-4,
    condim: int = 3,
    props: Iterable[Prop] = (),
    timestep: float = 0.001,
    settings: SolverSettings | None = None,
    sole_thickness: float = 0.02,
    frames: Iterable[str] = (),
    ground: bool = True,
    ground_clearance: float = 0.002,
    grasp_solref: tuple[float, float] = (0.01, 1.0),
    hand_depth: int = 2,
) -> Scene:
    """Build and compile the MuJoCo scene of ``robot`` (a :class:`~wbc.robot.RobotModel`).

    Args:
        robot: the robot; its URDF, package dirs, profile (feet, hands, sole size) and
            armature are used.
        mu: sliding friction coefficient of the ground [-] (props default to it too).
        torsional: torsional friction [m] of the environment (used when condim >= 4).
        rolling: rolling friction [m] (used when condim == 6).
        condim: contact dimensionality of environment contacts (3: sliding friction only;
            a sole box still resists yaw through its several contact points).
        props: :class:`~wbc.sim.props.Box` / ``Wall`` / ``Ladder`` objects.
        timestep: integration step [s].
        settings: solver options (defaults: :class:`SolverSettings`).
        sole_thickness: height of the sole boxes above the sole frame [m].
        frames: extra pinocchio frame names to get a site (the profile's feet, hands and
            torso frames always do).
        ground: add the ground plane z = 0 (named ``"ground"``).
        ground_clearance: a non-foot robot geom closer than this to the ground [m] in the
            nominal posture is disabled (it would be a spurious support).
        grasp_solref: (time constant [s], damping ratio) of the grasp constraints.
        hand_depth: the "hand" collision group (which props such as ladder rungs may
            ignore) is the subtree of the body ``hand_depth`` moving links above the hand
            frame's body: the hand with its wrist links.

    Raises:
        ConfigError: bad arguments or a robot without a profile / free-flyer.
        SimulationError: MuJoCo cannot build the scene.
    """
    prof = robot.profile
    if prof is None or not prof.feet:
        raise ConfigError(f"robot {robot.name!r} needs a profile with feet to be simulated")
    if not robot.floating:
        raise ConfigError(f"robot {robot.name!r} must have a free-flyer root to be simulated")
    if robot.nq - 7 != robot.na:
        raise ConfigError("every actuated joint must have one configuration coordinate (no continuous joints)")
    if not robot.urdf_path or not os.path.exists(robot.urdf_path):
        raise ConfigError(f"robot {robot.name!r} has no URDF file to build a scene from: {robot.urdf_path!r}")
    if not (timestep > 0 and np.isfinite(timestep)):
        raise ConfigError(f"timestep must be positive [s], got {timestep!r}")
    if not (mu >= 0 and np.isfinite(mu)):
        raise ConfigError(f"mu must be a non-negative friction coefficient, got {mu!r}")
    if condim not in (1, 3, 4, 6):
        raise ConfigError(f"condim must be 1, 3, 4 or 6, got {condim!r}")
    if not sole_thickness > 0:
        raise ConfigError(f"sole_thickness must be positive [m], got {sole_thickness!r}")
    settings = settings or SolverSettings()
    if settings.integrator not in INTEGRATORS:
        raise UnknownNameError("integrator", settings.integrator, INTEGRATORS)
    if settings.cone not in CONES:
        raise UnknownNameError("friction cone", settings.cone, CONES)
    props = tuple(props)
    friction = (float(mu), float(torsional), float(rolling))

    try:
        spec = mujoco.MjSpec.from_file(robot.urdf_path)
    except Exception as exc:
        raise SimulationError(f"MuJoCo cannot parse {robot.urdf_path}: {exc}") from exc
    converted = resolve_mesh_paths(spec, robot.package_dirs, os.path.dirname(robot.urdf_path))
    apply_model_edits(spec, robot)
    root = spec.worldbody.first_body()
    if root is None:
        raise SimulationError(f"the URDF {robot.urdf_path} has no link")
    bodies = steps.SpecBodies(spec, robot, root)
    hand_frames = tuple(prof.hands.values())
    frame_names = list(dict.fromkeys([*prof.feet.values(), *hand_frames, prof.torso, *frames]))

    steps.set_options(spec, settings, timestep, float(np.linalg.norm(robot.model.gravity.linear)))
    steps.prepare_joints(spec, robot, root)
    steps.add_motors(spec, robot)
    steps.set_collision_groups(bodies, hand_frames, hand_depth)
    removed, sole_names = steps.add_soles(bodies, prof.feet, prof.sole_size, sole_thickness)
    steps.add_sites(bodies, frame_names)
    descs = steps.add_environment(spec, props, ground=ground, friction=friction, condim=condim, settings=settings)
    steps.add_grasps(bodies, hand_frames, grasp_solref)
    dress(spec, root)  # sky, floor, lights: nothing that touches the physics
    try:
        m = spec.compile()
    except Exception as exc:
        raise SimulationError(f"MuJoCo cannot compile the scene of {robot.name!r}: {exc}") from exc

    # ---- index maps
    qpos_adr = np.array([m.jnt_qposadr[m.joint(jn).id] for jn in robot.joint_names], dtype=np.intp)
    dof_adr = np.array([m.jnt_dofadr[m.joint(jn).id] for jn in robot.joint_names], dtype=np.intp)
    rj = m.joint(ROOT_JOINT).id
    if m.jnt_qposadr[rj] != 0 or m.jnt_dofadr[rj] != 0:
        raise SimulationError("the root free joint is not MuJoCo's first joint")
    sites = {f: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f) for f in frame_names}
    frame_body = {f: int(m.site_bodyid[s]) for f, s in sites.items()}
    sole_geoms = {f: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for f, n in sole_names.items()}
    grasp_eq = {
        (hf, kind): mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, f"grasp_{kind}:{hf}")
        for hf in hand_frames
        for kind in ("weld", "connect")
    }
    graspable = {gd.name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, gd.name) for gd in descs if gd.graspable}
    if ground:
        removed += steps.disable_ground_touching(m, spec, robot, qpos_adr, sole_geoms.values(), ground_clearance)
    return Scene(
        model=m,
        robot=robot,
        qpos_adr=qpos_adr,
        dof_adr=dof_adr,
        root_body=int(m.jnt_bodyid[rj]),
        sites=sites,
        frame_body=frame_body,
        sole_geoms=sole_geoms,
        hand_frames=hand_frames,
        grasp_eq=grasp_eq,
        graspable=graspable,
        props=props,
        removed_geoms=tuple(removed),
        settings=settings,
        mu=friction,
        contact_bodies=steps.limb_contact_bodies(m, frame_body, (*prof.feet.values(), *hand_frames)),
        converted_meshes=tuple(converted),
        _spec=spec,
    )
