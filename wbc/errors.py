"""The exception tree of wbc: every error the toolbox raises derives from :class:`WbcError`.

Each class here is raised somewhere: a bad argument or a programming error (:class:`ConfigError`,
:class:`UnknownNameError` with the closest valid names), a model or a scene that cannot be built.
Inside the control loop only a documented numerical failure is raised,
``wbc.controllers.base.NumericalFailure``, and ``Controller.compute`` turns it into a status
with the safe fallback command.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class WbcError(Exception):
    """Base class of every error raised by wbc."""


class ConfigError(WbcError, ValueError):
    """A bad argument: wrong shape, non-finite value, out-of-range parameter."""


class UnknownNameError(WbcError, KeyError):
    """A name (robot, frame, controller, solver, behaviour) that is not known.

    The message lists the valid choices, closest matches first.
    """

    def __init__(self, kind: str, name: str, choices: Iterable[str], hint: str = "") -> None:
        self.kind = kind
        self.name = name
        self.choices = sorted(choices)
        folded = [c for c in self.choices if c.lower() == str(name).lower()]  # 'QP' -> 'qp' first
        close = folded + [c for c in difflib.get_close_matches(name, self.choices, n=5, cutoff=0.4) if c not in folded]
        msg = f"unknown {kind} {name!r}"
        if close:
            msg += f"; did you mean {', '.join(map(repr, close))}?"
        shown = self.choices if len(self.choices) <= 30 else self.choices[:30] + ["..."]
        msg += f" Valid {kind}s: {', '.join(shown)}."
        if hint:
            msg += " " + hint
        super().__init__(msg)

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class ModelError(WbcError):
    """A robot model that cannot be loaded or lacks what a profile needs."""


class SolverNotFound(UnknownNameError):
    """A QP back-end that is unknown or not installed; says how to install it."""


class BehaviourRefused(WbcError):
    """A behaviour that this robot cannot do (no hands, a reach too short, legs too weak), found
    at the behaviour's setup, before anything is simulated; the message is the one-line reason."""


class SimulationError(WbcError):
    """The MuJoCo scene cannot be built or stepped."""
