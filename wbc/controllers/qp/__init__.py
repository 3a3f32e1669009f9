"""The QP whole-body controller: one quadratic program per step over (q̈, f).

Variables and constraints (n = nv + m):

    x = (q̈ [nv], f [m])                      f: stacked contact wrenches, environment on robot
    A_b q̈ + nle_b − Jc,bᵀ f = 0               the 6 floating-base rows of A q̈ + nle = Sᵀτ + Jcᵀ f
    Jc q̈ = −(J̇c v + stabilisation)           rigid contacts (``contact.terms`` drift)
    l_c <= C_c f <= u_c                        contact conditions, per contact
    −τ_max <= τ(x) <= τ_max                    τ(x) = S (A q̈ + nle − Jcᵀ f): affine in x
    q̈_min(q, v) <= q̈_j <= q̈_max(q, v)        optional joint position limits

τ is eliminated: the actuated rows of the dynamics define it, so the returned τ, q̈ and f
satisfy them exactly. The formulations of this one problem (``Formulation.formulation``):

* ``"eliminated"``: the equalities are eliminated too. Variable reduction
  (``wbc.solvers.EqualityElimination``: LU with partial pivoting of the equality rows picks
  one basic variable per row) writes every (q̈, f) that satisfies them as x = x₀ + Z z, and
  the back-end solves a QP over z (nv − 6 variables) with inequalities only: the same
  solutions, a better conditioned H. Where the equality rows are dependent (a redundant
  contact set), a step keeps them. A hierarchy always keeps them.
* ``"reduced"``: the equalities go to the back-end as equality rows.
* ``"full"`` keeps τ as a variable, x = (q̈, f, τ), with all nv dynamics rows as equalities
  and the torque limits as bounds on τ.
* ``"auto"`` (the default): ``"eliminated"``, except ``"reduced"`` with a hierarchy and with
  OSQP (an ADMM misses the weakly determined internal forces of the eliminated problem).

The compiled build. In the default configuration (the eliminated form, one weighted level,
no hard tasks, no force reference, no plain torque weight) a step's problem is built by
:mod:`.kernel` in compiled code (numba), from the same terms and the same compiled pieces as
the general build; any other configuration, and a step the kernel declines (dependent
equality rows), is built by the general (numpy) build, which ``compiled=False`` keeps for
every step. ``cmd.info["path"]`` says which built the step.

The compiled terms (:mod:`.terms`, :mod:`.table`). On a robot of the compiled frame path (the
default; not ``load_robot(..., compiled_frames=False)``), the compiled build also makes the built-in tasks'
and contacts' terms, from their declarations (``compiled_terms``), in the same compiled call;
a user's task (or a built-in one whose class overrides its protocol methods) joins by its
Python ``terms``. The problem then goes to one raw ``daqp.solve`` on the build's buffers
(``SolverConfig.raw``), and a step whose previous torques were far from their limits leaves
the torque rows out, solving again with them if the solution violates one
(``Limits.screen_torque_rows``). ``cmd.info["terms"]`` says which code made the terms
(``"compiled"``, ``"python"``), ``cmd.info["torque_rows"]`` whether the raw solve kept the
torque rows (``"all"``, ``"screened"``, ``"resolved"``). ``Formulation.compiled_terms=False``
keeps the Python terms.

Contact conditions (``Limits.cone="pyramid"``) are each contact's own rows
(``Contact.inequalities``) with f_max scaled by the contact's transition ramp; ``"cwc"`` uses
a plane contact's contact wrench cone. ``friction_margin`` shrinks μ and μ' in the QP's rows:
the simulator's soft contacts creep inside the true cone.

The objective (:mod:`.costs`): the tasks' weighted squares, the paper's acceleration energy
(on Jc q̈ = −J̇c v, ΓᵀA⁻¹(I − Pc)Γ of (24)-(27) equals q̈ᵀAq̈ + 2 nleᵀq̈ plus a constant), the
section V.A internal-force rows and, among the internal forces they leave free, the
least-norm torque through its optimality condition Tᵀτ = 0; optionally a split force
reference. With no inequality active the QP reproduces the analytic controller.

Priorities (:mod:`.hierarchy`), back-ends (``SolverConfig``; DAQP by default: exact, fast,
repeatable), and the fallback of a failed step (the base template's ``FallbackPolicy``).

The package: :mod:`.config` (frozen, validated configuration), :mod:`.layout` (variables
and preallocated arrays), :mod:`.rows` (constraints), :mod:`.costs`, :mod:`.hierarchy`,
:mod:`.kernel` (the compiled build), :mod:`.terms` and :mod:`.table` (the compiled terms),
:mod:`.builder` (``Builder``, :func:`build`), :mod:`.controller` (``QpController``).
"""

from ..base import FallbackPolicy
from .builder import Builder, build, new_solver
from .config import (
    CONES,
    ENERGIES,
    FORMULATIONS,
    OPTION_GROUPS,
    Formulation,
    Limits,
    QpConfig,
    SolverConfig,
    Weights,
)
from .controller import QpController
from .layout import VariableMap

__all__ = ["CONES", "ENERGIES", "FORMULATIONS", "OPTION_GROUPS", "Builder", "FallbackPolicy", "Formulation",
           "Limits", "QpConfig", "QpController", "SolverConfig", "VariableMap", "Weights", "build", "new_solver"]
