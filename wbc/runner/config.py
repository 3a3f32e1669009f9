"""What a run is asked (:class:`RunConfig`) and what it returns (:class:`RunResult`)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ConfigError, UnknownNameError

if TYPE_CHECKING:
    from ..behaviour import Outcome
    from .record import Log

#: the log's integer code of each command status
STATUS_CODES = {"ok": 0, "clamped": 1, "degraded": 2, "infeasible": 3, "failed": 4}
#: the worlds a run can play in: MuJoCo's contact physics, or the model's own rigid-contact dynamics
WORLDS = ("mujoco", "model")


@dataclass
class RunConfig:
    """One cell of a comparison: what to run and under which conditions.

    ``world``: ``"mujoco"`` (:class:`wbc.sim.Simulator`, the default) or ``"model"``
    (:class:`wbc.sim.ModelWorld`, no MuJoCo; behaviours with props are refused).
    ``robot``: an example-robot-data name or the path of a URDF file, with ``robot_srdf`` (an SRDF
    path) and ``robot_profile`` (a TOML profile file, or ``"derived"``) if given.
    """

    task: str = "stand"
    controller: str = "analytic"
    robot: str | None = None
    duration: float | None = None
    push: float = 0.0  # [N]
    push_bw: float | None = None  # the push in body weights of the robot (then ``push`` must be 0)
    mu: float = 0.7
    seed: int = 0
    dt: float = 1e-3
    mass_scale: float = 1.0  # controller-model link masses and inertias × this
    velocity_noise: float = 0.0  # std of joint-velocity noise [rad/s]
    latency_steps: int = 0  # whole control steps between measurement and actuation
    controller_options: dict = field(default_factory=dict)
    stop_on_fall: bool = True
    timeout_s: float | None = None  # wall-clock budget; past it the run ends as a failure
    world: str = "mujoco"
    robot_srdf: str | None = None
    robot_profile: str | None = None

    def validate(self) -> None:
        if self.duration is not None and not (self.duration > 0 and math.isfinite(self.duration)):
            raise ConfigError(f"duration must be a positive number of seconds, got {self.duration}")
        if not (self.mu > 0 and math.isfinite(self.mu)):
            raise ConfigError(f"mu must be positive, got {self.mu}")
        if not (self.push >= 0 and math.isfinite(self.push)):
            raise ConfigError(f"push must be >= 0 [N], got {self.push}")
        if self.push_bw is not None:
            if not (self.push_bw >= 0 and math.isfinite(self.push_bw)):
                raise ConfigError(f"push_bw must be >= 0 [body weights], got {self.push_bw}")
            if self.push:
                raise ConfigError(f"give the push in newtons or in body weights, not both (push={self.push} N, "
                                  f"push_bw={self.push_bw})")
        if not (self.dt > 0):
            raise ConfigError(f"dt must be positive, got {self.dt}")
        if not (0.1 < self.mass_scale < 10):
            raise ConfigError(f"mass_scale must be in (0.1, 10), got {self.mass_scale}")
        if self.velocity_noise < 0:
            raise ConfigError(f"velocity_noise must be >= 0, got {self.velocity_noise}")
        if int(self.latency_steps) != self.latency_steps or self.latency_steps < 0:
            raise ConfigError(f"latency_steps must be an integer >= 0, got {self.latency_steps}")
        if self.world not in WORLDS:
            raise UnknownNameError("world", self.world, WORLDS)
        if self.robot is not None:
            from ..robots.loading import check_robot

            check_robot(self.robot, self.robot_srdf, self.robot_profile)


def parse_push(text: str) -> tuple[float, float | None]:
    """A push as the CLI and the bench conditions spell it: ``"150"`` (newtons) or ``"0.3bw"``
    (body weights). Returns ``(push [N], push_bw)`` for :class:`RunConfig` (one of them unused:
    0 N or None)."""
    s = str(text).strip().lower()
    bw = s.endswith("bw")
    try:
        x = float(s[:-2] if bw else s)
    except ValueError:
        raise ConfigError(f"a push is a force in newtons (150) or in body weights (0.3bw), got {text!r}") from None
    if not (x >= 0 and math.isfinite(x)):
        raise ConfigError(f"a push must be >= 0, got {text!r}")
    return (0.0, x) if bw else (x, None)


def push_newtons(config: RunConfig, weight: float) -> float:
    """The run's push [N]: ``push_bw`` × ``weight`` [N] (the robot's) when given, else ``push``."""
    return config.push if config.push_bw is None else config.push_bw * weight


@dataclass
class RunResult:
    """A finished run: its configuration, its :class:`~wbc.runner.Log`, the behaviour's
    :class:`~wbc.behaviour.Outcome`, the controller's count of failed steps, and what the
    controller approximated of the behaviour's tasks and contacts
    (:meth:`~wbc.controllers.Controller.approximations`: a peer library's limits; [] for ours)."""

    config: RunConfig
    log: Log
    outcome: Outcome
    controller_failures: int
    approximations: list[str] = field(default_factory=list)

    def summary(self) -> dict:
        from ..metrics import compute_metrics

        st = self.log.step_time * 1e6
        m = compute_metrics(self.log)
        m.update(self.outcome.metrics)
        if self.approximations:  # one text, so that the results table keeps it (its extra column);
            # each note names its object first ("contact '…'", "task '…'"): wbc.report splits there
            m["approximations"] = "; ".join(self.approximations)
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
