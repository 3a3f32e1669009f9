"""The controller protocol shared by every whole-body controller, and its registry."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..errors import UnknownNameError

#: Command statuses. ``ok``: solved as asked. ``clamped``: solved with contact
#: conditions enforced at a cost to the tasks (analytic reaction-force control).
#: ``degraded``: the tasks could not all be met (a lower level failed, a hierarchy
#: level was dropped). ``infeasible`` / ``failed``: no solution; the command is the
#: controller's documented safe fallback.
STATUSES = ("ok", "clamped", "degraded", "infeasible", "failed")


@dataclass
class Command:
    """What a controller returns at one step.

    Attributes:
        tau: (na,) actuated torques [N·m].
        qdd: (nv,) the acceleration the controller expects.
        wrenches: expected contact wrenches, one array per contact (environment on robot,
            contact frame axes).
        status: one of :data:`STATUSES`.
        timings: seconds spent per part (``build``, ``solve``, ...).
        info: controller-specific diagnostics (iterations, active clamps, ...).
    """

    tau: np.ndarray
    qdd: np.ndarray
    wrenches: list[np.ndarray]
    status: str = "ok"
    timings: dict[str, float] = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status in ("ok", "clamped", "degraded")


class Controller(ABC):
    """A whole-body controller: ``compute(robot, contacts, tasks) -> Command``.

    ``robot`` has been updated at the current state; ``contacts`` are the active contacts
    (with their ramps); ``tasks`` are motion tasks and contact-force tasks. A controller
    never raises from ``compute`` on a numerical failure: it returns a failure status and
    a safe command.
    """

    name = "base"

    @abstractmethod
    def compute(self, robot, contacts, tasks) -> Command: ...

    def reset(self) -> None:
        """Forget any state kept between steps (warm starts, previous torques)."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


_REGISTRY: dict[str, Callable[..., Controller]] = {}
_BUILTIN = ("analytic", "qp")


def register(name: str):
    """Class decorator: make a controller available by ``name``."""

    def deco(cls):
        cls.name = name
        _REGISTRY[name] = cls
        return cls

    return deco


def available_controllers() -> list[str]:
    import importlib

    for mod in _BUILTIN:  # importing a module registers its controller
        importlib.import_module(f"{__package__}.{mod}")
    return sorted(_REGISTRY)


def make_controller(name: str, **options) -> Controller:
    """The controller registered as ``name``, built with ``options``."""
    known = available_controllers()
    if name not in _REGISTRY:
        raise UnknownNameError("controller", name, known)
    return _REGISTRY[name](**options)
