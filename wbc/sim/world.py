"""The world protocol: what the closed loop needs from whatever plays the robot's physics.

The runner (:mod:`wbc.runner`) talks only to a :class:`World`: it resets it to the behaviour's
initial state, schedules the behaviour's pushes, reads the state each control step, applies the
controller's torques for one step, and reads back what the world measured (true contact
wrenches, frame placements, which bodies touched the environment). Two implementations:

- :class:`wbc.sim.Simulator`: MuJoCo, the true contact physics (unilateral, frictional,
  compliant), props and grasps;
- :class:`wbc.sim.model_world.ModelWorld`: the robot model's own rigid-contact dynamics
  (the paper's (9)-(10)) of the contacts the behaviour's schedule makes active, integrated
  with semi-implicit Euler on the configuration manifold. No MuJoCo needed: loop tests run on it.

Conventions (both): pinocchio's q = [p_base, quat (x, y, z, w), joints] and v = [v_base,
ω_base in the base frame, joint rates]; torques in ``robot.joint_names`` order; wrenches
[f (N), m (N·m)] applied BY the environment ON the robot, about a frame's origin, in the
frame's axes. Contact quantities read after :meth:`World.step` are those that acted during
that step.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np

from ..errors import ConfigError


class World(ABC):
    """A robot's world, stepped with joint torques at a fixed period :attr:`dt` [s]."""

    dt: float  # one step [s]

    # ------------------------------------------------------------------ state
    @property
    @abstractmethod
    def time(self) -> float:
        """Simulated time [s]."""

    @abstractmethod
    def reset(self, q: np.ndarray | None = None, v: np.ndarray | None = None, t: float = 0.0) -> None:
        """Put the robot at (q (nq,), v (nv,)) at time t [s]; clears pending pushes.

        ``q`` defaults to the robot's nominal posture, ``v`` to zero."""

    @abstractmethod
    def state(self) -> tuple[float, np.ndarray, np.ndarray]:
        """(t [s], q (nq,), v (nv,)) in pinocchio conventions, new arrays."""

    # ------------------------------------------------------------------ stepping
    @abstractmethod
    def step(self, tau: np.ndarray) -> None:
        """Apply actuated torques ``tau`` (na,) [N·m] for one step of :attr:`dt`.

        Raises:
            ConfigError: tau of the wrong shape or not finite.
            SimulationError: the integration diverged.
        """

    def set_contacts(self, contacts: Sequence) -> None:
        """The contacts (:class:`wbc.contacts.Contact`) the behaviour's schedule makes active
        for the next step. A world with its own contact physics ignores them (the default);
        a world without (the model world) constrains exactly these frames."""

    @abstractmethod
    def schedule_push(self, t0: float, body: str, force, duration: float) -> None:
        """Push ``body`` (a body or frame name) with ``force`` (3,) [N] in world axes during
        [t0, t0 + duration) [s]."""

    @staticmethod
    def check_push(force, duration: float) -> np.ndarray:
        """``force`` as a (3,) array [N], after checking it and ``duration`` [s] > 0; every
        world's :meth:`schedule_push` calls it."""
        f = np.asarray(force, dtype=float)
        if f.shape != (3,) or not np.all(np.isfinite(f)):
            raise ConfigError(f"force must be 3 finite numbers [N], got {force!r}")
        if not (duration > 0 and np.isfinite(duration)):
            raise ConfigError(f"duration must be positive [s], got {duration!r}")
        return f.copy()

    # ------------------------------------------------------------------ measurements
    @abstractmethod
    def frame_placement(self, frame: str) -> tuple[np.ndarray, np.ndarray]:
        """(R (3, 3), p (3,) [m]) of ``frame`` in the world at the current state."""

    def frame_placements(self, frames: Sequence[str], R_out: np.ndarray, p_out: np.ndarray) -> None:
        """:meth:`frame_placement` of each of the k ``frames``, into ``R_out`` (k, 3, 3) and
        ``p_out`` (k, 3) [m]."""
        for k, frame in enumerate(frames):
            R_out[k], p_out[k] = self.frame_placement(frame)

    #: whether :meth:`step_start_placements` can give, after a step, the frames' placements at
    #: the state the step started from (a recorder then reads them after the step, not before)
    keeps_step_start: bool = False

    def step_start_placements(self, frames: Sequence[str], R_out: np.ndarray, p_out: np.ndarray) -> None:
        """:meth:`frame_placements` of the state the last :meth:`step` started from (after a
        reset: of the reset state), for a world whose :attr:`keeps_step_start` is True."""
        raise NotImplementedError(f"{type(self).__name__} keeps no step-start placements (keeps_step_start is False)")

    @abstractmethod
    def contact_wrench(self, frame: str) -> np.ndarray:
        """(6,) [f, m] of the environment on the body of ``frame`` during the last step,
        about the frame's origin, in the frame's axes (zero when it touched nothing)."""

    @abstractmethod
    def in_contact(self, frame: str) -> bool:
        """Whether the body of ``frame`` touched the environment during the last step."""

    def contact_wrenches(self, frames: Sequence[str], wrench_out: np.ndarray, touch_out: np.ndarray) -> None:
        """:meth:`contact_wrench` and :meth:`in_contact` of each of the k ``frames``, into
        ``wrench_out`` (k, 6) and ``touch_out`` (k,) bool (a world may do it in one pass)."""
        for k, frame in enumerate(frames):
            wrench_out[k] = self.contact_wrench(frame)
            touch_out[k] = self.in_contact(frame)

    def contact_outside(self, allowed: frozenset[str]) -> bool:
        """Whether a body not named in ``allowed`` touched the environment in the last step."""
        return bool(set(self.ground_contacts()) - allowed)

    def step_measurements(self, frames: Sequence[str], allowed: frozenset[str], wrench_out: np.ndarray,
                          touch_out: np.ndarray, R_out: np.ndarray | None = None,
                          p_out: np.ndarray | None = None) -> bool:
        """What a recorder reads after a step, in one call (a world may do it in one pass): the
        k ``frames``' :meth:`contact_wrenches` into ``wrench_out`` (k, 6), ``touch_out`` (k,);
        with ``R_out`` (k, 3, 3) and ``p_out`` (k, 3), their :meth:`step_start_placements`;
        returns :meth:`contact_outside` of ``allowed``."""
        if R_out is not None and p_out is not None:
            self.step_start_placements(frames, R_out, p_out)
        self.contact_wrenches(frames, wrench_out, touch_out)
        return self.contact_outside(allowed)

    @abstractmethod
    def body_of(self, frame: str) -> str:
        """Name of the body that carries ``frame`` (as :meth:`ground_contacts` names it)."""

    def contact_bodies(self, frame: str) -> list[str]:
        """Names of the bodies whose contacts count as ``frame``'s (every link of a foot or a
        hand where the world tells them apart); by default the frame's body."""
        return [self.body_of(frame)]

    @abstractmethod
    def ground_contacts(self) -> list[str]:
        """Sorted names of the robot bodies that touched the environment in the last step."""
