"""The closed loop: one control step at a time, behaviour × controller × world → Log.

Each step: read the world's state, update the controller's robot model once (with sensor
noise on the joint rates if asked), ask the behaviour for the active contacts and tasks,
compute the command, delay it by the latency, let the behaviour act on the world, record,
tell the world which contacts the schedule holds, step the world, and record what the world
measured during the step. The controller never sees the world.
"""

from __future__ import annotations

import gc
import time
import traceback
from collections.abc import Callable

import numpy as np

from ..behaviour import Behaviour
from ..errors import SimulationError
from ..metrics import all_finite, fallen
from ..metrics import warm_up as warm_fall_check
from .config import RunConfig, RunResult
from .judge import judge
from .setup import Setup, setup


class Loop:
    """The per-step state of a run (latency queue, last torque, noise generator) and its step.

    Args:
        s: the run's :class:`~wbc.runner.setup.Setup`.
        on_step: optional ``on_step(i, t, world, cmd)`` called after recording step i's command,
            before the world steps (a viewer, a video recorder, a benchmark probe).
    """

    def __init__(self, s: Setup, on_step: Callable | None = None) -> None:
        self.s = s
        self.on_step = on_step
        self.rng = np.random.default_rng(s.config.seed)
        self.delay: list[np.ndarray] = []
        self.tau_prev = np.zeros(s.robot.na)
        warm_fall_check()
        self.wall0 = time.perf_counter()

    def step(self, i: int) -> bool:
        """Play control step i; False when the run must end (a failure or a fall)."""
        s, cfg, log, world = self.s, self.s.config, self.s.log, self.s.world
        robot = s.robot
        t, q, v = world.state()
        v_meas = v
        if cfg.velocity_noise > 0:
            v_meas = v.copy()
            v_meas[robot.n_base :] += self.rng.normal(0.0, cfg.velocity_noise, robot.na)
        ta = time.perf_counter()
        robot.update(q, v_meas)
        tb = time.perf_counter()
        try:
            contacts, tasks = s.behaviour.update(t)
            cmd = s.controller.compute(robot, contacts, tasks)
        except Exception as exc:  # a controller or behaviour bug: the run ends as a failure
            return self._fail(f"exception: {type(exc).__name__}: {exc}")
        tau = cmd.tau
        if not all_finite(tau):
            tau = self.tau_prev
        if cfg.latency_steps:
            self.delay.append(tau)
            tau = self.delay.pop(0) if len(self.delay) > cfg.latency_steps else self.tau_prev
        try:
            s.behaviour.on_step(t, world)
        except Exception as exc:  # a behaviour's scene action failed (a grasp out of reach, ...)
            return self._fail(f"exception in the behaviour: {type(exc).__name__}: {exc}")
        s.recorder.command(i, t, q, v, tau, cmd, contacts, tb - ta)
        if self.on_step is not None:
            self.on_step(i, t, world, cmd)
        world.set_contacts(contacts)
        try:
            world.step(tau)
        except SimulationError as exc:  # the world diverged: the run ends, recorded as a fall
            s.recorder.failed_step(i)
            log.failure = f"simulation diverged at t = {t:.3f} s: {exc}"
            log.fell, log.t_fall = True, t
            return False
        # the contact forces that acted during this step, under this step's command
        s.recorder.contacts(i)
        self.tau_prev = tau
        if cfg.timeout_s is not None and (i & 255) == 0 and time.perf_counter() - self.wall0 > cfg.timeout_s:
            log.failure = f"timeout: wall-clock budget of {cfg.timeout_s:.0f} s exceeded at t = {t:.2f} s"
            return False
        return not (cfg.stop_on_fall and fallen(q, log.nominal_height))

    def _fail(self, message: str) -> bool:
        self.s.log.failure = message
        self.s.log.extra["traceback"] = np.array([traceback.format_exc()])
        return False


def run(config: RunConfig, *, behaviour_cls: type[Behaviour] | None = None, on_step=None) -> RunResult:
    """Play ``config.task`` with ``config.controller`` in ``config.world`` and measure it.

    ``behaviour_cls`` overrides the lookup of ``config.task``; ``on_step(i, t, world, cmd)`` is
    called every step (see :class:`Loop`). Limits this process's BLAS and OpenMP threads to
    one each (``wbc.set_thread_limits``), as a single-threaded control loop wants. During the
    loop the objects alive after the setup are out of the garbage collector's reach
    (``gc.freeze``, undone after it; unless the caller froze some itself): a full collection
    in the loop then traverses the loop's own objects, not the models' and compiled code's
    (a process's first run of climb_ladder: two full collections, 100 ms, in its loop)."""
    from .. import set_thread_limits

    set_thread_limits()
    s = setup(config, behaviour_cls)
    freeze = gc.get_freeze_count() == 0
    if freeze:
        gc.freeze()
    try:
        loop = Loop(s, on_step)
        for i in range(s.n):
            if not loop.step(i):
                break
    finally:
        if freeze:
            gc.unfreeze()
    log = s.log
    log.wall_time = time.perf_counter() - loop.wall0
    s.recorder.finish()
    outcome = judge(log, s.behaviour)
    return RunResult(config, log, outcome, s.controller.failures, s.controller.approximations())
