"""The closed loop: behaviour × controller × world → Log, and its verdict.

Split by job: :mod:`~wbc.runner.config` (what a run is asked: :class:`RunConfig`, and what it
returns: :class:`RunResult`), :mod:`~wbc.runner.setup` (robots, behaviour, controller, world),
:mod:`~wbc.runner.loop` (one control step; :func:`run`), :mod:`~wbc.runner.record` (the
:class:`Log` and what fills it), :mod:`~wbc.runner.judge` (the fall rule over the log, the
behaviour's verdict).

The controller never reads the world; the log records what the world measured (true contact
wrenches, frame placements, CoM) beside what the controller expected, so that metrics judge the
run by the world, not by the controller's belief. The world is MuJoCo (``world="mujoco"``) or the
model's own rigid-contact dynamics (``world="model"``, :class:`wbc.sim.ModelWorld`).

Conditions a run may carry: ground friction μ, a push size, a model mismatch (link masses and
inertias scaled in the controller's model only), joint-velocity sensor noise, and a control
latency of whole steps.
"""

from .config import STATUS_CODES, WORLDS, RunConfig, RunResult, parse_push, push_newtons
from .judge import judge
from .loop import Loop, run
from .record import Log, Recorder, contact_params
from .setup import Setup, make_world, scaled_model, setup, share_frames

__all__ = [
    "STATUS_CODES",
    "WORLDS",
    "Log",
    "Loop",
    "Recorder",
    "RunConfig",
    "RunResult",
    "Setup",
    "contact_params",
    "judge",
    "make_world",
    "parse_push",
    "push_newtons",
    "run",
    "scaled_model",
    "setup",
    "share_frames",
]
