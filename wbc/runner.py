"""The closed loop: behaviour × controller × MuJoCo → Log.

Each control step: read the simulator's state, update the controller's robot model
once, ask the behaviour for the active contacts and tasks, compute the command, step
the simulator. The controller never reads MuJoCo; the log records what the simulator
measured (true contact wrenches, foot placements, CoM) beside what the controller
expected, so that metrics judge the run by the world, not by the controller's belief.

Conditions a run may carry: ground friction μ, a push size, a model mismatch (link
masses and inertias scaled in the controller's model only), joint-velocity sensor
noise, and a control latency of whole steps.
"""

from __future__ import annotations

import math
import time
import traceback
from dataclasses import asdict, dataclass, field

import numpy as np
import pinocchio as pin

from .behaviour import Behaviour, load_behaviour
from .controllers import make_controller
from .errors import ConfigError, SimulationError
from .robot import RobotModel, load_robot

STATUS_CODES = {"ok": 0, "clamped": 1, "degraded": 2, "infeasible": 3, "failed": 4}


@dataclass
class RunConfig:
    """One cell of a comparison: what to run and under which conditions."""

    task: str = "stand"
    controller: str = "analytic"
    robot: str | None = None
    duration: float | None = None
    push: float = 0.0
    mu: float = 0.7
    seed: int = 0
    dt: float = 1e-3
    mass_scale: float = 1.0  # controller-model link masses and inertias × this
    velocity_noise: float = 0.0  # std of joint-velocity noise [rad/s]
    latency_steps: int = 0  # whole control steps between measurement and actuation
    controller_options: dict = field(default_factory=dict)
    stop_on_fall: bool = True
    timeout_s: float | None = None  # wall-clock budget; past it the run ends as a failure

    def validate(self) -> None:
        if self.duration is not None and not (self.duration > 0 and math.isfinite(self.duration)):
            raise ConfigError(f"duration must be a positive number of seconds, got {self.duration}")
        if not (self.mu > 0 and math.isfinite(self.mu)):
            raise ConfigError(f"mu must be positive, got {self.mu}")
        if not (self.push >= 0 and math.isfinite(self.push)):
            raise ConfigError(f"push must be >= 0 [N], got {self.push}")
        if not (self.dt > 0):
            raise ConfigError(f"dt must be positive, got {self.dt}")
        if not (0.1 < self.mass_scale < 10):
            raise ConfigError(f"mass_scale must be in (0.1, 10), got {self.mass_scale}")
        if self.velocity_noise < 0:
            raise ConfigError(f"velocity_noise must be >= 0, got {self.velocity_noise}")
        if int(self.latency_steps) != self.latency_steps or self.latency_steps < 0:
            raise ConfigError(f"latency_steps must be an integer >= 0, got {self.latency_steps}")


class Log:
    """Per-step records of a run, preallocated. Arrays are trimmed to ``n`` steps by :meth:`finish`."""

    def __init__(self, n: int, robot: RobotModel, foot_frames: dict[str, str], hand_frames: dict[str, str]) -> None:
        self.n = 0
        self.dt = 0.0
        self.t = np.zeros(n)
        self.q = np.zeros((n, robot.nq))
        self.v = np.zeros((n, robot.nv))
        self.tau = np.zeros((n, robot.na))
        self.status = np.zeros(n, dtype=np.int8)
        self.com = np.zeros((n, 3))
        self.com_ref = np.full((n, 3), np.nan)
        self.frames = {f"foot_{k}": f for k, f in foot_frames.items()}
        self.frames.update({f"hand_{k}": f for k, f in hand_frames.items()})
        self.pos = {k: np.zeros((n, 3)) for k in self.frames}
        self.rot = {k: np.zeros((n, 3, 3)) for k in self.frames}
        self.pos_ref = {k: np.full((n, 3), np.nan) for k in self.frames}
        self.wrench = {k: np.zeros((n, 6)) for k in self.frames}  # true, from MuJoCo
        self.touch = {k: np.zeros(n, dtype=bool) for k in self.frames}  # in contact (MuJoCo)
        self.planned = {k: np.zeros(n, dtype=bool) for k in self.frames}  # controller's contact set
        self.expected = {k: np.full((n, 6), np.nan) for k in self.frames}  # controller's wrench
        self.other_ground_contact = np.zeros(n, dtype=bool)
        self.base_height = np.zeros(n)
        self.time_update = np.zeros(n)
        self.time_build = np.zeros(n)
        self.time_solve = np.zeros(n)
        self.extra: dict[str, np.ndarray] = {}
        self.contact_params: dict[str, dict] = {}
        self.fell = False
        self.t_fall: float | None = None
        self.failure: str | None = None
        self.nominal_height = 0.0
        self.wall_time = 0.0

    def finish(self) -> None:
        n = self.n
        for name, val in list(vars(self).items()):
            if isinstance(val, np.ndarray) and val.ndim >= 1 and val.shape[0] >= n and name not in ("extra",):
                setattr(self, name, val[:n])
            elif isinstance(val, dict):
                for k, a in val.items():
                    if isinstance(a, np.ndarray) and a.ndim >= 1 and a.shape[0] >= n:
                        val[k] = a[:n]

    @property
    def step_time(self) -> np.ndarray:
        return self.time_update + self.time_build + self.time_solve


def scaled_model(robot: RobotModel, scale: float) -> RobotModel:
    """A copy of ``robot`` whose link masses and inertias are × ``scale`` (model mismatch)."""
    model = robot.model.copy()
    for i in range(1, model.njoints):
        I = model.inertias[i]
        model.inertias[i] = pin.Inertia(I.mass * scale, I.lever, I.inertia * scale)
    prof = robot.profile
    if prof is not None:  # extra frames already exist in the copied model
        from dataclasses import replace

        prof = replace(prof, extra_frames=())
    return RobotModel(model, prof, urdf_path=robot.urdf_path, srdf_path=robot.srdf_path,
                      package_dirs=robot.package_dirs, q_nominal=robot.q_nominal)


@dataclass
class RunResult:
    config: RunConfig
    log: Log
    outcome: object
    controller_failures: int

    def summary(self) -> dict:
        from .metrics import compute_metrics

        st = self.log.step_time * 1e6
        m = compute_metrics(self.log)
        m.update(self.outcome.metrics)
        return {
            "task": self.config.task,
            "controller": self.config.controller,
            "robot": self.config.robot,
            "success": bool(self.outcome.success),
            "fell": bool(self.log.fell),
            "failure": self.outcome.failure,
            "metrics": m,
            "step_time_us": {
                "median": float(np.median(st)) if st.size else None,
                "p99": float(np.percentile(st, 99)) if st.size else None,
            },
            "conditions": {k: v for k, v in asdict(self.config).items() if k not in ("task", "controller", "robot")},
        }


def run(config: RunConfig, *, behaviour_cls: type[Behaviour] | None = None, on_step=None) -> RunResult:
    """Play ``config.task`` with ``config.controller`` in MuJoCo and measure it."""
    from . import sim as wsim

    config.validate()
    bcls = behaviour_cls or load_behaviour(config.task)
    config.robot = config.robot or bcls.default_robot
    controller = make_controller(config.controller, **config.controller_options)
    robot_true = load_robot(config.robot)
    robot = robot_true if config.mass_scale == 1.0 else scaled_model(robot_true, config.mass_scale)
    ctrl_robot = robot if robot is not robot_true else load_robot(config.robot)
    behaviour = bcls(ctrl_robot, push=config.push, mu=config.mu, seed=config.seed)
    duration = config.duration or bcls.duration
    # a behaviour may log a hand at another frame of it (``log_hand_frames``: side -> frame, e.g.
    # a fingertip contact frame); those frames get a MuJoCo site
    log_hands = dict(getattr(behaviour, "log_hand_frames", None) or {})
    sim = wsim.Simulator(robot_true, mu=config.mu, props=behaviour.props(), timestep=config.dt,
                         frames=tuple(log_hands.values()))
    q0, v0 = behaviour.initial_state()
    sim.reset(q0, v0)
    for p in behaviour.disturbances():
        sim.schedule_push(p.t, p.body, np.asarray(p.force, float), p.duration)
    n = int(round(duration / config.dt))
    prof = robot_true.profile
    feet = dict(prof.feet) if prof else {}
    hands = dict(prof.hands) if prof else {}
    hands.update(log_hands)
    log = Log(n, robot_true, feet, hands)
    log.dt = config.dt
    log.tau_max = robot_true.tau_max
    log.nominal_height = float(q0[2])
    rng = np.random.default_rng(config.seed)
    delay: list[np.ndarray] = []
    tau_prev = np.zeros(robot.na)
    wall0 = time.perf_counter()
    frame_of = log.frames
    allowed = {sim.scene.body_name(sim.scene.frame_body[f]) for f in behaviour.contact_frames()}
    allowed |= set(getattr(behaviour, "allowed_contact_bodies", ()))
    mt, dt_ = robot_true.model, robot_true.model.createData()
    for i in range(n):
        t, q, v = sim.state()
        v_meas = v
        if config.velocity_noise > 0:
            v_meas = v.copy()
            v_meas[robot.n_base :] += rng.normal(0.0, config.velocity_noise, robot.na)
        ta = time.perf_counter()
        ctrl_robot.update(q, v_meas)
        tb = time.perf_counter()
        try:
            contacts, tasks = behaviour.update(t)
            cmd = controller.compute(ctrl_robot, contacts, tasks)
        except Exception as exc:  # a controller or behaviour bug: the run ends as a failure
            log.failure = f"exception: {type(exc).__name__}: {exc}"
            log.extra["traceback"] = np.array([traceback.format_exc()])
            break
        tau = cmd.tau
        if not np.all(np.isfinite(tau)):
            tau = tau_prev
        if config.latency_steps:
            delay.append(tau)
            tau = delay.pop(0) if len(delay) > config.latency_steps else tau_prev
        try:
            behaviour.on_step(t, sim)
        except Exception as exc:  # a behaviour's scene action failed (a grasp out of reach, ...)
            log.failure = f"exception in the behaviour: {type(exc).__name__}: {exc}"
            log.extra["traceback"] = np.array([traceback.format_exc()])
            break
        # ---- record (measured from MuJoCo where it matters)
        log.t[i] = t
        log.q[i] = q
        log.v[i] = v
        log.tau[i] = tau
        log.status[i] = STATUS_CODES.get(cmd.status, 4)
        log.time_update[i] = tb - ta
        log.time_build[i] = cmd.timings.get("build", 0.0)
        log.time_solve[i] = cmd.timings.get("solve", 0.0)
        log.com[i] = pin.centerOfMass(mt, dt_, q)  # the true CoM of the simulated state
        com_task = getattr(behaviour, "com_task", None)
        if com_task is not None:
            log.com_ref[i] = com_task.ref_pos
        active = {c.frame: (c, w) for c, w in zip(contacts, cmd.wrenches, strict=False)}
        for key, frame in frame_of.items():
            R, p = sim.frame_placement(frame)
            log.pos[key][i] = p
            log.rot[key][i] = R
            if frame in active:
                c, w = active[frame]
                log.planned[key][i] = True
                log.expected[key][i] = c.wrench6(w)
                if key not in log.contact_params:
                    log.contact_params[key] = _contact_params(c)
        refs = getattr(behaviour, "frame_refs", {})
        for key, task in refs.items():
            log.pos_ref[key][i] = task.ref.translation
        log.base_height[i] = q[2]
        log.n = i + 1
        if on_step is not None:
            on_step(i, t, sim, cmd)
        try:
            sim.step(tau)
        except SimulationError as exc:  # MuJoCo diverged: the run ends, recorded as a fall
            log.failure = f"simulation diverged at t = {t:.3f} s: {exc}"
            log.fell, log.t_fall = True, t
            break
        # the contact forces that acted during this step, under this step's command
        for key, frame in frame_of.items():
            log.wrench[key][i] = sim.contact_wrench(frame)
            log.touch[key][i] = sim.in_contact(frame)
        log.other_ground_contact[i] = bool(set(sim.ground_contacts()) - allowed)
        tau_prev = tau
        if config.timeout_s is not None and (i & 255) == 0 and time.perf_counter() - wall0 > config.timeout_s:
            log.failure = f"timeout: wall-clock budget of {config.timeout_s:.0f} s exceeded at t = {t:.2f} s"
            break
        if q[2] < 0.5 * log.nominal_height or not np.all(np.isfinite(q)):
            log.fell = True
            log.t_fall = t
            if config.stop_on_fall:
                break
    log.wall_time = time.perf_counter() - wall0
    log.finish()
    if log.failure is None and not log.fell:
        # a fall is also a base below 70 % of its nominal height
        if np.any(log.base_height < 0.7 * log.nominal_height):
            log.fell = True
            log.t_fall = float(log.t[np.argmax(log.base_height < 0.7 * log.nominal_height)])
    from .behaviour import Outcome

    if log.failure is not None:
        outcome = Outcome(False, log.failure)
    else:
        outcome = behaviour.evaluate(log)
    return RunResult(config, log, outcome, getattr(controller, "failures", 0))


def _contact_params(c) -> dict:
    return {
        "kind": c.kind, "mu": c.mu, "lx": getattr(c, "lx", 0.0), "ly": getattr(c, "ly", 0.0),
        "mu_torsion": getattr(c, "mu_torsion", 0.0), "bilateral": c.bilateral,
    }
