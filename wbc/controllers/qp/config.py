"""The QP controller's configuration: frozen dataclasses, each validated at construction.

``QpConfig`` groups what was once a flat list of keyword arguments:

* :class:`Formulation` — which problem form (``formulation``, resolved to ``form``), strict
  priorities (``hierarchy``, ``hierarchy_tol``), ``hard_tasks``, the ``compiled`` build;
* :class:`Weights` — the objective's regularisers (acceleration energy, the V.A internal-force
  terms, a plain torque weight, the equality penalty, the split force reference);
* :class:`Limits` — the inequality rows (contact cone and friction margin, torque and joint
  limits);
* :class:`SolverConfig` — the back-end, its tolerance group and raw options;
* ``fallback`` — the shared :class:`~wbc.controllers.base.FallbackPolicy`.

Every piece of the package (rows, costs, hierarchy, the compiled build) reads these, never
the controller object. The flat keyword options of ``make_controller("qp", **options)`` map
one to one onto the groups' fields (:data:`OPTION_GROUPS`, :meth:`QpConfig.from_options`).

The rank and pivot thresholds of the QP are named here (``*_TOL``); the same values as
before the package, so the same problems.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

from ...errors import ConfigError, UnknownNameError
from ...internal_forces import COINCIDENT
from ...linalg import JACOBIAN_RANK_RTOL, QP_RANK_RTOL
from ...solvers.elimination import PIVOT_TOL
from ..base import FallbackPolicy

FORMULATIONS = ("auto", "eliminated", "reduced", "full")
CONES = ("pyramid", "cwc")
ENERGIES = ("paper", "plain")
FORCE_REFERENCES = (None, "split")

#: the QP's rank thresholds (``RANK_TOL``, ``JACOBIAN_RANK_TOL``, ``LEVEL_TIKHONOV``, and the LU
#: pivot threshold of ``wbc.solvers.elimination``) live with every other one in ``wbc.linalg``
RANK_TOL = QP_RANK_RTOL
JACOBIAN_RANK_TOL = JACOBIAN_RANK_RTOL
#: [m²] squared distance below which two contact centres coincide (no V.A axis); COINCIDENT
#: (``wbc.internal_forces``, 1e-6 m) the same as a distance (the two soles' closed form)
COINCIDENT_SQ = 1e-12
#: the torque rows are left out of a step whose previous |τ_i| were all below this fraction of
#: τ_max,i (``Limits.screen_torque_rows``)
SCREEN_RATIO = 0.9
#: multiplier magnitude above which an inequality row counts as active (``info["active_rows"]``)
ACTIVE_TOL = 1e-9


def _nonneg(name: str, value: float) -> float:
    value = float(value)
    if not (value >= 0 and math.isfinite(value)):
        raise ConfigError(f"{name} must be finite and >= 0, got {value}")
    return value


def _choice(kind: str, value, valid) -> None:
    if value not in valid:
        raise UnknownNameError(kind, str(value), [str(v) for v in valid])


@dataclass(frozen=True)
class SolverConfig:
    """The QP back-end.

    Args:
        solver: back-end name (``wbc.solvers.available_solvers()``).
        settings: tolerance group of ``wbc.solvers.SETTINGS`` or a dict of its keys.
        solver_options: raw options passed to the back-end.
        raw: with ``"daqp-native"``, the compiled terms' problem goes to one raw DAQP call
            on the build's own buffers (``DaqpSolver.raw_call``: DAQP's C solver called directly
            where its version is known, else ``daqp.solve``), with the expansion and the warm
            start compiled; off: through ``DaqpSolver.solve``.
    """

    solver: str = "daqp-native"
    settings: str | dict = "default"
    solver_options: dict = field(default_factory=dict)
    raw: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.solver, str):
            raise ConfigError(f"solver must be a back-end name, got {self.solver!r}")
        object.__setattr__(self, "solver_options", dict(self.solver_options or {}))
        object.__setattr__(self, "raw", bool(self.raw))


@dataclass(frozen=True)
class Formulation:
    """The problem form and the priorities (see the package docstring).

    Args:
        formulation: ``"auto"``, ``"eliminated"``, ``"reduced"`` or ``"full"``.
        hierarchy: strict priorities by a hierarchy of QPs (one per priority level).
        hierarchy_tol: slack of the rows that keep a level's task accelerations [task units/s²].
        hard_tasks: names of motion tasks enforced exactly as equality constraints.
        compiled: build the default configuration's problem in compiled code (``kernel``).
        compiled_terms: in that build, the built-in tasks' and contacts' terms by compiled code
            too (``terms``; a robot on the compiled frame path), a user's task by its own
            Python terms; off: every task's and contact's Python terms.
    """

    formulation: str = "auto"
    hierarchy: bool = False
    hierarchy_tol: float = 1e-6
    hard_tasks: tuple[str, ...] = ()
    compiled: bool = True
    compiled_terms: bool = True

    def __post_init__(self) -> None:
        _choice("formulation", self.formulation, FORMULATIONS)
        object.__setattr__(self, "hierarchy", bool(self.hierarchy))
        object.__setattr__(self, "hierarchy_tol", _nonneg("hierarchy_tol", self.hierarchy_tol))
        hard = (self.hard_tasks,) if isinstance(self.hard_tasks, str) else tuple(self.hard_tasks)
        object.__setattr__(self, "hard_tasks", hard)
        object.__setattr__(self, "compiled", bool(self.compiled))
        object.__setattr__(self, "compiled_terms", bool(self.compiled_terms))


@dataclass(frozen=True)
class Weights:
    """The objective's regularisers (see the package docstring).

    Args:
        acceleration_energy: ε_a, weight of the acceleration energy [s⁴/(kg·m²)-ish; tiny].
        energy: ``"paper"`` (the paper's acceleration energy) or ``"plain"`` (q̈ᵀAq̈).
        internal_forces: add the section V.A internal-force terms.
        internal_weight: w_int [1/(N·m)²] of the V.A moment rows.
        tie_break_weight: w_tb [1/(N·m)²] of the least-norm-torque condition on the internal
            forces C_int leaves free.
        torque_weight: ε_τ, weight of a plain ‖τ‖² [1/(N·m)²] (default 0).
        equality_penalty: ρ of ρ‖A_eq x − b_eq‖² (definiteness only; no effect on the solution).
        force_reference: ``None`` or ``"split"``.
        force_reference_weight: w_ref [1/N²].
    """

    acceleration_energy: float = 1e-7
    energy: str = "paper"
    internal_forces: bool = True
    internal_weight: float = 1e-4
    tie_break_weight: float = 1e-4
    torque_weight: float = 0.0
    equality_penalty: float = 1e-6
    force_reference: str | None = None
    force_reference_weight: float = 1e-4

    def __post_init__(self) -> None:
        _choice("energy", self.energy, ENERGIES)
        if self.force_reference not in FORCE_REFERENCES:
            raise UnknownNameError("force reference", str(self.force_reference), ["None", "split"])
        object.__setattr__(self, "internal_forces", bool(self.internal_forces))
        for name in ("acceleration_energy", "internal_weight", "tie_break_weight", "torque_weight",
                     "equality_penalty", "force_reference_weight"):
            object.__setattr__(self, name, _nonneg(name, getattr(self, name)))


@dataclass(frozen=True)
class Limits:
    """The inequality rows.

    Args:
        cone: ``"pyramid"`` (each contact's rows) or ``"cwc"`` (rectangle wrench cone for plane
            contacts).
        friction_margin: fraction in [0, 1) by which every friction row shrinks (μ, μ' become
            (1 − margin) μ, (1 − margin) μ').
        torque_limits: enforce |τ| <= τ_max.
        joint_limits: joint position limits as acceleration bounds over ``joint_limit_horizon``:
            q̈ ∈ [2(q_min − q − v T)/T², 2(q_max − q − v T)/T²].
        joint_limit_horizon: T [s], > 0.
        screen_torque_rows: in the raw DAQP solve, leave the torque rows out of a step whose
            previous torques were all below ``SCREEN_RATIO`` of their limits; a solution that
            then violates a limit is solved again with every row (leaving rows out relaxes
            the problem: a relaxed optimum that satisfies them is the optimum).
    """

    cone: str = "pyramid"
    friction_margin: float = 0.2
    torque_limits: bool = True
    joint_limits: bool = False
    joint_limit_horizon: float = 0.05
    screen_torque_rows: bool = True

    def __post_init__(self) -> None:
        _choice("cone", self.cone, CONES)
        margin = float(self.friction_margin)
        if not 0.0 <= margin < 1.0:
            raise ConfigError(f"friction_margin must be in [0, 1), got {self.friction_margin}")
        object.__setattr__(self, "friction_margin", margin)
        object.__setattr__(self, "torque_limits", bool(self.torque_limits))
        object.__setattr__(self, "joint_limits", bool(self.joint_limits))
        T = float(self.joint_limit_horizon)
        if not (T > 0 and math.isfinite(T)):
            raise ConfigError(f"joint_limit_horizon must be > 0 [s], got {self.joint_limit_horizon}")
        object.__setattr__(self, "joint_limit_horizon", T)
        object.__setattr__(self, "screen_torque_rows", bool(self.screen_torque_rows))


#: flat option name -> the QpConfig group that holds it (``hold_steps``: the fallback)
OPTION_GROUPS: dict[str, str] = {
    **{f.name: "solver" for f in fields(SolverConfig)},
    **{f.name: "formulation" for f in fields(Formulation)},
    **{f.name: "weights" for f in fields(Weights)},
    **{f.name: "limits" for f in fields(Limits)},
    "hold_steps": "fallback",
}


@dataclass(frozen=True)
class QpConfig:
    """The QP controller's whole configuration (each group validated at its construction).

    ``form`` is the formulation in use: ``"auto"`` resolves to ``"eliminated"``, except
    ``"reduced"`` with a hierarchy (whose level rows are kept as equalities of one problem
    form) and with OSQP; a hierarchy also keeps the equalities of ``"eliminated"``.
    """

    solver: SolverConfig = field(default_factory=SolverConfig)
    formulation: Formulation = field(default_factory=Formulation)
    weights: Weights = field(default_factory=Weights)
    limits: Limits = field(default_factory=Limits)
    fallback: FallbackPolicy = field(default_factory=FallbackPolicy)

    def __post_init__(self) -> None:
        for name, cls in (("solver", SolverConfig), ("formulation", Formulation), ("weights", Weights),
                          ("limits", Limits), ("fallback", FallbackPolicy)):
            if not isinstance(getattr(self, name), cls):
                raise ConfigError(f"QpConfig.{name} must be a {cls.__name__}, got {getattr(self, name)!r}")

    @classmethod
    def from_options(cls, **options) -> QpConfig:
        """The configuration of flat keyword options (``make_controller("qp", **options)``):
        each name is a field of one group (:data:`OPTION_GROUPS`); the others keep defaults."""
        groups: dict[str, dict] = {}
        for name, value in options.items():
            if name not in OPTION_GROUPS:
                raise UnknownNameError("QP option", name, OPTION_GROUPS)
            groups.setdefault(OPTION_GROUPS[name], {})[name] = value
        return cls(solver=SolverConfig(**groups.get("solver", {})),
                   formulation=Formulation(**groups.get("formulation", {})),
                   weights=Weights(**groups.get("weights", {})),
                   limits=Limits(**groups.get("limits", {})),
                   fallback=FallbackPolicy(**groups.get("fallback", {})))

    @property
    def form(self) -> str:
        f = self.formulation
        if f.formulation == "full":
            return "full"
        if f.hierarchy or (f.formulation == "auto" and self.solver.solver in ("osqp", "qpsolvers:osqp")):
            return "reduced"
        return "eliminated" if f.formulation == "auto" else f.formulation

    @property
    def compiled_build(self) -> bool:
        """Whether the compiled build (``kernel``) serves this configuration's steps: the
        eliminated form, one weighted level, no hard task, no force reference, no plain
        torque weight, and ``compiled`` on."""
        f, w = self.formulation, self.weights
        return (f.compiled and self.form == "eliminated" and not f.hierarchy and not f.hard_tasks
                and w.force_reference is None and w.torque_weight == 0)


__all__ = ["COINCIDENT", "CONES", "ENERGIES", "FORCE_REFERENCES", "FORMULATIONS", "OPTION_GROUPS", "PIVOT_TOL",
           "Formulation", "Limits", "QpConfig", "SolverConfig", "Weights"]
