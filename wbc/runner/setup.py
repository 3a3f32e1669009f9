"""Setting a run up: the robots, the behaviour, the controller, the world and the log.

Two robot models: the world's (the true one) and the controller's (a separate instance, with
link masses and inertias scaled under a model-mismatch condition). The world is MuJoCo's
:class:`wbc.sim.Simulator` or the model's :class:`wbc.sim.ModelWorld`, reset to the
behaviour's initial state with the behaviour's pushes scheduled.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pinocchio as pin

from ..behaviour import Behaviour, load_behaviour
from ..controllers import Controller, make_controller
from ..errors import ConfigError
from ..robot import RobotModel, load_robot
from ..sim.world import World
from .config import RunConfig, push_newtons
from .record import Log, Recorder


@dataclass
class Setup:
    """Everything a run's loop works with (built by :func:`setup`)."""

    config: RunConfig
    behaviour: Behaviour
    controller: Controller
    robot: RobotModel  # the controller's model
    robot_true: RobotModel  # the world's
    world: World
    log: Log
    recorder: Recorder
    n: int  # steps to run


def scaled_model(robot: RobotModel, scale: float) -> RobotModel:
    """A copy of ``robot`` whose link masses and inertias are × ``scale`` (model mismatch)."""
    model = robot.model.copy()
    for i in range(1, model.njoints):
        I = model.inertias[i]
        model.inertias[i] = pin.Inertia(I.mass * scale, I.lever, I.inertia * scale)
    prof = robot.profile
    if prof is not None:  # extra frames already exist in the copied model
        prof = replace(prof, extra_frames=())
    scaled = RobotModel(model, prof, urdf_path=robot.urdf_path, srdf_path=robot.srdf_path,
                        package_dirs=robot.package_dirs, q_nominal=robot.q_nominal, description=robot.description)
    scaled.name = robot.name
    return scaled


def share_frames(robot: RobotModel, robot_true: RobotModel, frames) -> None:
    """Add to the world's model the ``frames`` that the behaviour added to the controller's model
    (a derived hand tip, say) and that the world must place: same parent joint, parent frame and
    placement (both models are built alike, so their joint and frame indices agree)."""
    m = robot_true.model
    added = False
    for name in frames:
        if not m.existFrame(name) and robot.model.existFrame(name):
            f = robot.model.frames[robot.frame_id(name)]
            m.addFrame(pin.Frame(f.name, f.parentJoint, f.parentFrame, f.placement, f.type))
            added = True
    if added:
        robot_true.data = m.createData()
        robot_true.update(robot_true.q, robot_true.v)


def make_world(kind: str, robot_true: RobotModel, behaviour: Behaviour, config: RunConfig,
               frames: dict[str, str]) -> World:
    """The world ``kind`` ("mujoco" | "model") for ``behaviour``, with MuJoCo sites for the
    logged ``frames`` that the robot's profile does not already carry.

    Raises:
        ConfigError: the model world for a behaviour with props (it cannot represent them).
    """
    if kind == "model":
        from ..sim.model_world import ModelWorld

        props = behaviour.props()
        if props:
            names = ", ".join(type(p).__name__ for p in props)
            raise ConfigError(f"the model world has no props: behaviour {behaviour.name!r} needs {names}; "
                              "run it with world='mujoco'")
        return ModelWorld(robot_true, dt=config.dt)
    from ..sim.simulator import Simulator

    prof = robot_true.profile
    known = {*prof.feet.values(), *prof.hands.values()} if prof else set()
    extra = tuple(f for f in frames.values() if f not in known)
    return Simulator(robot_true, mu=config.mu, props=behaviour.props(), timestep=config.dt, frames=extra)


def setup(config: RunConfig, behaviour_cls: type[Behaviour] | None = None) -> Setup:
    """Validate ``config`` and build the run: robots, behaviour, controller, world (reset,
    pushes scheduled) and an empty log for the run's steps."""
    config.validate()
    bcls = behaviour_cls or load_behaviour(config.task)
    config.robot = config.robot or bcls.default_robot
    controller = make_controller(config.controller, **config.controller_options)
    name: str = config.robot
    given: dict[str, Any] = {k: v for k, v in (("srdf", config.robot_srdf), ("profile", config.robot_profile))
                             if v is not None}  # only what was given: a patched loader may take the name alone

    def load() -> RobotModel:
        return load_robot(name, **given)

    robot_true = load()
    robot = scaled_model(robot_true, config.mass_scale) if config.mass_scale != 1.0 else load()
    # the behaviour is scaled to the true robot's size (a mass mismatch leaves it as it is), and
    # a push in body weights is of the true robot's weight
    weight = robot_true.mass * float(np.linalg.norm(robot_true.model.gravity.linear))
    behaviour = bcls(robot, push=push_newtons(config, weight), mu=config.mu, seed=config.seed, size_of=robot_true)
    frames = behaviour.logged_frames()
    share_frames(robot, robot_true, frames.values())
    world = make_world(config.world, robot_true, behaviour, config, frames)
    q0, v0 = behaviour.initial_state()
    world.reset(q0, v0)
    for p in behaviour.disturbances():
        world.schedule_push(p.t, p.body, np.asarray(p.force, float), p.duration)
    n = int(round((config.duration or behaviour.duration) / config.dt))
    log = Log(n, robot_true, frames, tau_max=robot_true.tau_max)
    log.dt = config.dt
    log.nominal_height = float(q0[2])
    allowed = {b for f in behaviour.contact_frames() for b in world.contact_bodies(f)}
    allowed |= set(behaviour.allowed_contact_bodies())
    recorder = Recorder(log, world, behaviour, robot_true, allowed)
    return Setup(config, behaviour, controller, robot, robot_true, world, log, recorder, n)
