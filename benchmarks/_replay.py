"""Recorded closed loops for the speed benchmarks: the QP controller's states (q, v and the
contacts and tasks as they were), and their replay on one live set of task and contact objects.

``bench_qp_step.py``, ``bench_reference.py`` and ``bench_scaling.py`` replay the same recordings."""

from __future__ import annotations

import copy

import numpy as np
import pinocchio as pin

from wbc.controllers import make_controller
from wbc.controllers.base import Controller, register
from wbc.runner import RunConfig, run

T_BREAK = 2.3  # [s] tasks/one_foot.py: the right contact is broken at 2.3 s


def split_options(options: dict) -> tuple[bool, dict]:
    """(whether the robot takes the compiled frame path, the controller's options)."""
    return bool(options.get("compiled_frames", True)), {k: v for k, v in options.items() if k != "compiled_frames"}



@register("bench-recorder")
class Recorder(Controller):
    """The QP controller (``options``), keeping a copy of every state it is asked about:
    (q, v) and the contacts and tasks as they were at that step."""

    last: Recorder | None = None

    def __init__(self, options: dict) -> None:
        super().__init__()
        self.ctrl = make_controller("qp", **split_options(options)[1])
        self.states: list = []
        self.taus: list[np.ndarray] = []
        Recorder.last = self

    def compute(self, robot, contacts, tasks):
        self.states.append((robot.q.copy(), robot.v.copy(), copy.deepcopy((contacts, tasks))))
        cmd = self.ctrl.compute(robot, contacts, tasks)
        self.taus.append(cmd.tau.copy())
        return cmd


def record_stand(steps: int, options: dict | None = None) -> Recorder:
    """A ``stand`` closed loop of ``steps`` steps under the QP controller (``options``), every
    state it was asked about recorded (:class:`Recorder`)."""
    return record("double", steps, options)


def record(support: str, steps: int, options: dict | None = None) -> Recorder:
    """The states of a closed loop under the QP controller (``options``): ``stand`` (double
    support, ``steps`` steps) or ``one_foot`` (single support: from 0.1 s after the break,
    ``steps`` steps; the states before are dropped)."""
    task, t0 = ("stand", 0.0) if support == "double" else ("one_foot", T_BREAK + 0.1)
    run(RunConfig(task=task, controller="bench-recorder", duration=t0 + steps * 1e-3,
                  controller_options={"options": options or {}}))
    rec = Recorder.last
    n0 = len(rec.states) - steps
    rec.states, rec.taus = rec.states[n0:], rec.taus[n0:]
    return rec


def live(states):
    """One set of task and contact objects for a replay, as a closed loop keeps them (a
    compiled-terms build follows its objects by revision and reads their arrays in place): a
    copy of the first state's, loaded with each state's attributes in turn (``load(i)``), as
    the loop sets them: an array or a placement written into the live one in place, another
    value that changed assigned (the force tasks keep their own contact). Private attributes
    (a leading underscore: the objects' own caches, e.g. a contact's inequality rows) are the live
    objects' to keep: assigning the recorded copies would bump their ``revision`` at every state,
    and the compiled build would re-read their declarations each step, which a loop never does."""
    contacts, tasks = copy.deepcopy(states[0][2])

    def load(i):
        rc, rt = states[i][2]
        for live, rec in (*zip(contacts, rc, strict=True), *zip(tasks, rt, strict=True)):
            for k, v in rec.__dict__.items():
                if k in ("contact", "revision") or k.startswith("_"):
                    continue
                held = live.__dict__.get(k)
                if isinstance(held, np.ndarray) and isinstance(v, np.ndarray) and held.shape == v.shape \
                        and held.dtype == v.dtype:
                    held[...] = v
                elif isinstance(held, pin.SE3) and isinstance(v, pin.SE3):
                    held.rotation, held.translation = v.rotation, v.translation
                elif not _same(held, v):
                    setattr(live, k, v)
        return contacts, tasks

    return load


def _same(a, b) -> bool:
    """Whether a recorded attribute equals the live one (a value, not an array: those are
    written in place)."""
    if a is b:
        return True
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return False
    try:
        return bool(a == b)
    except (TypeError, ValueError):
        return False
