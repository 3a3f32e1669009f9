"""How a robot was described, and what was changed in its model to make it simulable.

A :class:`Description` travels with every :class:`~wbc.robot.RobotModel` (``robot.description``):
where each field of the profile came from (a built-in profile, a profile file, the model itself),
the model changes made when it loaded (:class:`ModelChange`, one per kind, with counts) and the
edits the MuJoCo scene must repeat so that both simulators see the same robot
(:class:`ModelEdits`). Each kind of change is logged once per robot and process, as one line.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

log = logging.getLogger("wbc.robots")

#: how a robot may be described
SOURCES = ("profile", "file", "derived")

_reported: set[tuple[str, str]] = set()


@dataclass(frozen=True)
class ModelChange:
    """One kind of change made to a model when it loaded.

    Attributes:
        kind: short key, e.g. ``"inertia bounded"``, ``"joints locked"``, ``"mesh converted"``.
        count: how many items (bodies, joints, meshes) it touched.
        detail: one line saying what and why (the names, or the first few).
    """

    kind: str
    count: int
    detail: str

    def line(self) -> str:
        return f"{self.kind} ({self.count}): {self.detail}"


@dataclass(frozen=True)
class ModelEdits:
    """What the MuJoCo scene repeats of the pinocchio model's edits (joint names of the URDF).

    Attributes:
        dropped: joints removed with their whole subtree (bodies, masses, geometry), as
            example-robot-data's ``talos_legs`` does.
        locked: joint -> angle [rad] at which the joint is welded (its body fused into the parent).
        inertias: joint -> (mass [kg], centre of mass (3,) [m], rotational inertia about the
            centre of mass (3, 3) [kg·m²]) of the body the joint moves, in the joint's frame, for
            the bodies whose inertia was bounded (pinocchio's per-joint inertia, its fixed links fused).
    """

    dropped: tuple[str, ...] = ()
    locked: dict[str, float] = field(default_factory=dict)
    inertias: dict[str, tuple[float, np.ndarray, np.ndarray]] = field(default_factory=dict)


@dataclass(frozen=True)
class Description:
    """How a robot was described and what its model was made into.

    Attributes:
        source: ``"profile"`` (a built-in profile), ``"file"`` (a profile file) or
            ``"derived"`` (from the kinematic tree, the geometry and the SRDF); a file or a
            family profile that leaves fields out has them derived (``fields`` says which).
        fields: profile field -> where it came from (``"profile talos"``, ``"file x.toml"``,
            ``"derived: ..."``, ``"SRDF ..."``).
        changes: the model changes made when it loaded.
        edits: what the MuJoCo scene must repeat of them.
        notes: anything else worth a line (an SRDF size not used, a posture residual).
        stance: why the robot cannot stand, one line ('' when it can): a derived posture
            without a flat-soled stance within the joint limits; the behaviours on feet refuse it.
    """

    source: str
    fields: dict[str, str] = field(default_factory=dict)
    changes: tuple[ModelChange, ...] = ()
    edits: ModelEdits = field(default_factory=ModelEdits)
    notes: tuple[str, ...] = ()
    stance: str = ""

    def summary(self) -> str:
        """One line: the source and the kinds of change."""
        kinds = ", ".join(f"{c.kind} {c.count}" for c in self.changes) or "no model change"
        return f"{self.source}; {kinds}"


def report(robot_name: str, changes: tuple[ModelChange, ...] | list[ModelChange]) -> None:
    """Log each kind of change once per robot and process (a WARNING line each)."""
    for c in changes:
        key = (robot_name, c.kind)
        if key in _reported:
            continue
        _reported.add(key)
        log.warning("robot %s: %s", robot_name, c.line())


def names_line(names, n: int = 4) -> str:
    """``a, b, c, d and 5 more`` for a list of names."""
    names = list(names)
    head = ", ".join(names[:n])
    return head + (f" and {len(names) - n} more" if len(names) > n else "")
