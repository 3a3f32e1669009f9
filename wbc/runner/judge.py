"""Judging a finished run: the fall rule over the log, then the behaviour's verdict.

A run has fallen when the world diverged (the loop records it) or when the one fall rule of
:mod:`wbc.metrics` (:func:`~wbc.metrics.fallen_states`: a base below 70 % of its nominal height,
or a state that is not finite) holds at some logged step; the fall time is the first such
step. A run that ended on an exception, a behaviour error or the wall-clock budget fails with
that message; any other is judged by :meth:`wbc.behaviour.Behaviour.evaluate`.
"""

from __future__ import annotations

from ..behaviour import Behaviour, Outcome
from ..metrics import fall_time
from .record import Log


def judge(log: Log, behaviour: Behaviour) -> Outcome:
    """Set ``log.fell`` / ``log.t_fall`` by the fall rule (unless the loop already recorded a
    divergence) and return the run's outcome."""
    if not log.fell:
        t = fall_time(log)
        if t is not None:
            log.fell, log.t_fall = True, t
    if log.failure is not None:
        return Outcome(False, log.failure)
    return behaviour.evaluate(log)
