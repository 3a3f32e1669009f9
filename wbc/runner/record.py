"""What a run records: the :class:`Log`, filled each step by a :class:`Recorder`.

The log keeps the world's measurements (true CoM, frame placements, true contact wrenches,
which bodies touched) beside the controller's belief (planned contact set, expected wrenches,
references), so that metrics judge a run by the world. Arrays are preallocated for the whole
run; after it, :meth:`Recorder.finish` adds the true CoM of each recorded state and trims
them (:meth:`Log.finish`).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..contacts import Contact, LineContact, PlaneContact
from ..robot import RobotModel
from .config import STATUS_CODES


class Log:
    """Per-step records of a run, preallocated for ``n`` steps.

    Args:
        n: steps to allocate.
        robot: the true robot model (sizes).
        frames: log key -> frame (``foot_<side>``, ``hand_<side>``, ...).
        tau_max: (na,) torque limits [N·m] for the saturation metric (None: not measured).
    """

    def __init__(self, n: int, robot: RobotModel, frames: dict[str, str], tau_max: np.ndarray | None = None) -> None:
        self.n = 0
        self.dt = 0.0
        self.tau_max = tau_max
        self.t = np.zeros(n)
        self.q = np.zeros((n, robot.nq))
        self.v = np.zeros((n, robot.nv))
        self.tau = np.zeros((n, robot.na))
        self.status = np.zeros(n, dtype=np.int8)
        self.com = np.zeros((n, 3))
        self.com_ref = np.full((n, 3), np.nan)
        self.frames = dict(frames)
        # the world's measurements of every frame, one block a step (the Recorder fills a step's
        # row at once); pos, rot, wrench and touch are their per-frame views
        k = len(self.frames)
        self.frame_pos, self.frame_rot = np.zeros((n, k, 3)), np.zeros((n, k, 3, 3))
        self.frame_wrench, self.frame_touch = np.zeros((n, k, 6)), np.zeros((n, k), dtype=bool)
        self.pos = {key: self.frame_pos[:, j] for j, key in enumerate(self.frames)}
        self.rot = {key: self.frame_rot[:, j] for j, key in enumerate(self.frames)}
        self.pos_ref = {k: np.full((n, 3), np.nan) for k in self.frames}
        self.wrench = {key: self.frame_wrench[:, j] for j, key in enumerate(self.frames)}  # true, from the world
        self.touch = {key: self.frame_touch[:, j] for j, key in enumerate(self.frames)}  # in contact (the world)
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

    #: the per-step arrays (one row a step) and dicts of them: what :meth:`finish` trims
    PER_STEP = ("t", "q", "v", "tau", "status", "com", "com_ref", "other_ground_contact", "base_height",
                "time_update", "time_build", "time_solve", "frame_pos", "frame_rot", "frame_wrench", "frame_touch")
    PER_STEP_DICTS = ("pos", "rot", "pos_ref", "wrench", "touch", "planned", "expected")

    def finish(self) -> None:
        """Trim every per-step array (:attr:`PER_STEP`, :attr:`PER_STEP_DICTS`) to the ``n`` steps
        recorded (each frame's its own contiguous array); nothing else (``tau_max``, ``extra``) is
        touched, whatever its length."""
        n = self.n
        for name in self.PER_STEP:
            setattr(self, name, getattr(self, name)[:n])
        for name in self.PER_STEP_DICTS:
            table = getattr(self, name)
            for k in table:
                table[k] = np.ascontiguousarray(table[k][:n])

    @property
    def step_time(self) -> np.ndarray:
        """(n,) controller time per step [s]: model update + build + solve."""
        return self.time_update + self.time_build + self.time_solve


class Recorder:
    """Fills a :class:`Log` from a world, a behaviour and the commands, one step at a time.

    :meth:`command` records the state and the command before the world steps;
    :meth:`contacts` records what the world measured during the step (and the frames'
    placements at its start, where the world keeps them: :attr:`wbc.sim.World.keeps_step_start`);
    :meth:`finish` completes the log after the run.

    Args:
        log: the log to fill.
        world: the :class:`wbc.sim.World`.
        behaviour: the behaviour (its CoM and frame references are logged).
        robot_true: the world's robot model: the true CoM of each state.
        allowed: world body names that may touch the environment.
    """

    def __init__(self, log: Log, world, behaviour, robot_true: RobotModel, allowed: set[str]) -> None:
        self.log = log
        self.world = world
        self.behaviour = behaviour
        self._model = robot_true.model
        self._data = robot_true.model.createData()
        self._allowed = frozenset(allowed)
        self._frames = tuple(log.frames.values())
        # the frames' placements read after the step where the world keeps them (the same numbers)
        self._after = world.keeps_step_start
        # frame -> its log rows (key, planned, expected): a contact's frame finds them at once
        self._by_frame: dict[str, list[tuple[str, np.ndarray, np.ndarray]]] = {}
        for key, frame in log.frames.items():
            self._by_frame.setdefault(frame, []).append((key, log.planned[key], log.expected[key]))

    def command(self, i: int, t: float, q: np.ndarray, v: np.ndarray, tau: np.ndarray, cmd, contacts,
                t_update: float) -> None:
        """Record step i: state (t, q, v), applied ``tau``, the command's status, timings and
        expected wrenches, and the frames' placements and references (the true CoM and the
        base height of q: :meth:`finish`)."""
        log, world, timings = self.log, self.world, cmd.timings
        log.t[i] = t
        log.q[i] = q
        log.v[i] = v
        log.tau[i] = tau
        log.status[i] = STATUS_CODES.get(cmd.status, 4)
        log.time_update[i] = t_update
        log.time_build[i] = timings.get("build", 0.0)
        log.time_solve[i] = timings.get("solve", 0.0)
        com_ref = self.behaviour.com_reference()
        if com_ref is not None:
            log.com_ref[i] = com_ref
        if not self._after:
            world.frame_placements(self._frames, log.frame_rot[i], log.frame_pos[i])
        # a frame's expected wrench and first contact parameters: of its last contact
        params = log.contact_params
        new: dict[str, Contact] | None = None
        for c, w in zip(contacts, cmd.wrenches, strict=False):
            rows = self._by_frame.get(c.frame)
            if rows is not None:
                for key, planned, expected in rows:
                    planned[i] = True
                    c.wrench6(w, expected[i])
                    if key not in params:
                        new = new or {}
                        new[key] = c
        if new:
            for key, c in new.items():
                params[key] = contact_params(c)
        for key, ref in self.behaviour.frame_references().items():
            log.pos_ref[key][i] = ref
        log.n = i + 1

    def contacts(self, i: int) -> None:
        """Record the contact wrenches and touches of the world's last step as step i's (and,
        where the world keeps them, the frames' placements at the step's start)."""
        log, world, frames, allowed = self.log, self.world, self._frames, self._allowed
        if self._after:
            log.other_ground_contact[i] = world.step_measurements(
                frames, allowed, log.frame_wrench[i], log.frame_touch[i], log.frame_rot[i], log.frame_pos[i])
        else:
            log.other_ground_contact[i] = world.step_measurements(frames, allowed, log.frame_wrench[i],
                                                                  log.frame_touch[i])

    def finish(self) -> None:
        """After the run: the true CoM of each recorded state (the world's robot model at
        ``log.q[i]``: a function of q alone, so computed here rather than in the loop) and its
        base height, then :meth:`Log.finish`."""
        log = self.log
        for i in range(log.n):
            log.com[i] = pin.centerOfMass(self._model, self._data, log.q[i])
        log.base_height[: log.n] = log.q[: log.n, 2]
        log.finish()

    def failed_step(self, i: int) -> None:
        """Step i's world step failed (diverged): record what :meth:`command` leaves to after
        the step (the frames' placements at its start), no contacts."""
        if self._after:
            self.world.step_start_placements(self._frames, self.log.frame_rot[i], self.log.frame_pos[i])


def contact_params(c: Contact) -> dict:
    """The parameters of contact ``c`` that the contact-condition metrics need."""
    return {
        "kind": c.kind, "mu": c.mu,
        "lx": c.lx if isinstance(c, PlaneContact) else 0.0,
        "ly": c.ly if isinstance(c, LineContact) else 0.0,
        "mu_torsion": c.mu_torsion if isinstance(c, LineContact) else 0.0,
        "bilateral": c.bilateral,
    }
