"""The QP whole-body controller: one quadratic program per step over (q̈, f).

Variables and constraints (n = nv + m):

    x = (q̈ [nv], f [m])                      f: stacked contact wrenches, environment on robot
    A_u q̈ + nle_u − Jc,uᵀ f = 0               the 6 floating-base rows of A q̈ + nle = Sᵀτ + Jcᵀ f
    Jc q̈ = −(J̇c v + stabilisation)           rigid contacts (``contact.terms`` drift)
    l_c <= C_c f <= u_c                        contact conditions, per contact
    −τ_max <= τ(x) <= τ_max                    τ(x) = S (A q̈ + nle − Jcᵀ f): affine in x
    q̈_min(q, v) <= q̈_j <= q̈_max(q, v)        optional joint position limits

τ is eliminated: the actuated rows of the dynamics define it, so the returned τ, q̈ and f
satisfy them exactly. Three formulations of this one problem (``formulation``):

* ``"eliminated"``: the equalities are eliminated too. Variable reduction
  (``wbc.solvers.EqualityElimination``: LU with partial pivoting of the equality rows picks
  one basic variable per row, usually the base and leg accelerations) writes every (q̈, f)
  that satisfies them as x = x₀ + Z z, and the back-end solves a QP over z (nv − 6
  variables: 32 for Talos in double support instead of 50) with inequalities only. The same
  solutions (a test compares them to 1e-9) and a better conditioned H (2.6e5 against 1.5e8
  on a standing state). Both built with numpy, the elimination's own LAPACK and matrix
  products (≈ 40 µs more build) cost a little less than the solve time it saves (≈ 60 µs
  with DAQP): a step's compute (build + solve) took 0.96–0.98× the reduced form's, on the
  same states, in one closed loop, in an order drawn afresh at each step. It is also the
  form the compiled build (below) serves: the reduced form takes 1.45× the default's
  compute, the default built with numpy 1.42× (3,000 steps; ``same_states`` in
  benchmarks/results/qp_step.json). Where the equality rows are dependent (a redundant
  contact set), a step falls back to keeping them. ``hierarchy=True`` always keeps them.
* ``"reduced"``: the equalities go to the back-end as equality rows.
* ``"full"`` keeps τ as a variable, x = (q̈, f, τ), with all nv dynamics rows as
  equalities and the torque limits as bounds on τ: the same solutions, measured 2.0× the
  default's compute time (1.4× the numpy-built eliminated form's; same states).
* ``"auto"`` (the default): ``"eliminated"``, except ``"reduced"`` with ``hierarchy=True``
  (the levels' rows are kept as equalities of one problem form) and with OSQP: an ADMM
  misses the weakly determined internal forces of the eliminated problem (by up to 192 N
  on 1 of 9 test problems, at any tolerance; 6e-4 N with the equalities kept), where the
  exact and interior-point back-ends agree with the reference on both.

Compiled build. In the default configuration (the eliminated form, one weighted level, no
hard tasks, no force reference, no plain torque weight) a step's problem is built by
``wbc.controllers.qp_kernel`` in compiled code (numba), from the same terms, with the same
LAPACK factorisation: the same reduced problem (a test compares it to the numpy path's to
1e-15 relative, and the commands to 1e-10, on seeded states for every option it serves).
Any other configuration, and a step the kernel declines (dependent equality rows), is
built by the numpy path, which ``compiled=False`` keeps for every
step (the reference). The kernel is compiled, or loaded from numba's on-disk cache, when
the controller is constructed (seconds the first time, ~0.2 s after), never in the loop.

Contact conditions (``cone="pyramid"``, the default) are each contact's own rows
(``Contact.inequalities``): the friction pyramid of ``n_facets`` facets, the CoP inside the
line or sole, torsional friction, and f_min <= f_z <= f_max with f_max scaled by the
contact's transition ramp. ``cone="cwc"`` uses for plane contacts the rectangle's contact
wrench cone (``PlaneContact.wrench_cone``) beside the f_z bounds. ``friction_margin``
(default 0.2) shrinks μ and μ' in the QP's rows: MuJoCo's soft contacts creep well inside
the cone (the unloading foot of the one-foot sequence at μ = 0.3: 2.3 mm with no margin,
1.3 mm at 0.2, 0.7 mm at 0.4).

Objective, ½ xᵀHx + gᵀx, of weighted squares:

    Σ_tasks  w ‖J q̈ + J̇v − f*‖²                  motion tasks (of one priority level)
    + Σ_force w ‖f_sel − f_target‖²                 ContactForceTask
    + ε_a (q̈ᵀ A q̈ + 2 nleᵀ q̈)                      acceleration energy (``energy="paper"``)
    + w_int ‖C_int f‖²                              internal forces, the paper's V.A rows
    + w_tb ‖Tᵀ τ(x)‖²                               least-norm torque among what C_int leaves
    + w_ref ‖Nᵀ (f − f_split)‖²                     optional: ``force_reference="split"``
    + ρ ‖A_u q̈ + nle_u − Jc,uᵀ f‖²                 zero on the feasible set: definiteness only
                                                      (not in the eliminated form: no use there)

* Acceleration energy: on the constraint set Jc q̈ = −J̇c v, the paper's criterion
  ΓᵀA⁻¹(I − Pc)Γ (the energy of the acceleration the torques cause, (24)-(27)) equals
  (q̈ − q̈₀)ᵀA(q̈ − q̈₀), q̈₀ the acceleration at Γ = 0, which is q̈ᵀAq̈ + 2 nleᵀq̈ plus a
  constant. ``energy="plain"`` drops the linear term (then it is not the paper's minimiser;
  with a CoM task the two nearly agree, gravity doing no work on motions that hold the CoM).
* Internal forces (``internal_forces=True``): C_int = ``wbc.internal_forces`` rows (the foot
  moments perpendicular to the axis joining the contacts; only contacts whose
  ``internal_force_choice`` is set take part). The two internal directions C_int
  leaves free (for two soles: the squeeze along the axis and the twist about it) are picked
  as the analytic controller does, by the least 2-norm of τ, through its optimality
  condition Tᵀτ = 0 (T = ∂τ/∂f on those directions). Both terms can be zeroed by internal
  forces at any q̈, so they bias no task, and they determine the internal forces well (a
  plain ε‖τ‖² would: its curvature there is ε × a squared lever arm; ``torque_weight``).
* ``force_reference="split"`` (with ``internal_forces=False``): the internal forces nearest
  the weight shared between the supports by the CoM position (ramp-scaled), zero tangential
  forces and moments; projected on the internal forces N, so it cannot sag the CoM. It
  removes the squeeze the paper's choice asks for (one-foot sequence at μ = 0.7: the right
  foot creeps 4.2 mm with the paper's choice, 0.02 mm with the split).

With no inequality active, the QP reproduces the analytic controller (torques within ~1e-4
relative with the tasks determining q̈; ~2e-6 with ``hierarchy=True`` when they do not):
the same acceleration-energy minimiser, internal forces and least-norm torques. The
residual difference is the bias of ε_a = 1e-7 against task weights of 1.

Priorities: ``hierarchy=False`` (default) stacks every task in one cost with its weight.
``hierarchy=True`` solves one QP per priority level, highest first, each with its tasks
only, then a last level of the regularisers alone. A level keeps those above at their
optimum (the optimal task accelerations of a least-squares level are unique even where q̈
is not) by rows |R (x − x*)| <= ``hierarchy_tol``, R an independent set of the kept task
rows within the contact constraints (redundant rows make the next level degenerate).

Back-ends (``solver``): ``"daqp-native"`` (the default: native DAQP, an exact dual active
set method, warm-started from the previous active set), ``"proxsuite"`` (native dense ProxQP,
warm-started, one object per problem size reused across steps; sizes change only with the
contact set), or any qpsolvers name
(``daqp``, ``osqp``, ``quadprog``, ``clarabel``, ``proxqp``, ``qpsolvers:<name>``);
tolerances as a named group of ``wbc.solvers.SETTINGS``. Why DAQP by default, measured on
6,500 QPs of a closed loop (benchmarks/results/solvers_eliminated.json, and solvers.json with
the equalities kept): faster than proxsuite (median 20 vs 34 µs; 53 vs 65 µs), exact (1e-9 N
from the reference against 1e-2 N; 4e-10 against 2e-3 N), and bit-for-bit repeatable
over long runs (two 12 s ladder climbs with proxsuite drift apart by 2.5e-7 in q; with DAQP,
and with the analytic controller, they are identical).

Failures are data. ``compute`` never raises. When a solve fails or is infeasible, the
command has status ``"infeasible"`` or ``"failed"``, ``controller.failures`` counts it, and τ
is the safe fallback:

* the previous successful τ, while the failures in a row are at most ``hold_steps`` (20)
  and the contact set is the one it was computed for (a few missed steps of a 1 kHz loop
  change the state far less than the torque a fresh solve would change);
* otherwise gravity compensation of the static contact solution: the contact wrenches
  nearest the reference split that balance gravity at q̈ = 0 (least squares on the
  floating-base rows), τ = g_u − Jc,uᵀ f, clipped to the torque limits; with no contact,
  τ = g_u clipped.

A failed lower level of a hierarchy keeps the levels above: status ``"degraded"``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..contacts import Contact, PlaneContact
from ..errors import ConfigError, UnknownNameError
from ..solvers import EqualityElimination, QpProblem, Solution, make_solver
from ..tasks import split_tasks
from . import qp_kernel
from .base import Command, Controller, register

FORMULATIONS = ("auto", "eliminated", "reduced", "full")
CONES = ("pyramid", "cwc")
ENERGIES = ("paper", "plain")
FORCE_REFERENCES = (None, "split")
GRAVITY = 9.81
_EYE3 = np.eye(3)
_SQRT_HALF = math.sqrt(0.5)


def _nonneg(name: str, value: float) -> float:
    value = float(value)
    if not (value >= 0 and math.isfinite(value)):
        raise ConfigError(f"{name} must be finite and >= 0, got {value}")
    return value


@dataclass
class _ContactRows:
    """One contact's constant condition rows: ``C`` (r, dim); ``fz_row`` index of the
    two-sided f_z bound row (or -1); ``d`` (r,) the constant right-hand sides."""

    C: np.ndarray
    d: np.ndarray
    fz_row: int


def _contact_key(c: Contact, cone: str, margin: float) -> tuple:
    return (type(c), c.kind, c.mu, c.n_facets, c.inner, c.bilateral, getattr(c, "lx", 0.0), getattr(c, "ly", 0.0),
            getattr(c, "mu_torsion", 0.0), c.f_max, cone, margin, getattr(c, "internal_force_choice", True))


def _contact_rows(c: Contact, cone: str, margin: float = 0.0) -> _ContactRows:
    """The condition rows of a contact, with the f_z bounds as one two-sided row first.

    ``margin`` shrinks the friction rows (tangential force and torsion against f_z) by that
    fraction; the CoP rows are kept.
    """
    C, d = c.inequalities()
    if c.bilateral:
        return _ContactRows(C, d, -1)
    pure_fz = (np.count_nonzero(C, axis=1) == 1) & (C[:, 2] != 0)
    rest_C, rest_d = C[~pure_fz].copy(), d[~pure_fz]
    if cone == "cwc" and isinstance(c, PlaneContact):
        rest_C = c.wrench_cone(c.mu * math.cos(math.pi / 4) * (1.0 - margin))
        rest_d = np.zeros(rest_C.shape[0])
    elif margin > 0:
        dim = c.dim
        friction = np.any(rest_C[:, :2] != 0, axis=1)
        if dim > 3:
            friction |= rest_C[:, dim - 1] != 0  # torsion rows: |m_z| <= μ' f_z
        rest_C[friction, 2] *= 1.0 - margin
    fz = np.zeros((1, c.dim))
    fz[0, 2] = 1.0
    return _ContactRows(np.vstack([fz, rest_C]), np.concatenate([[0.0], rest_d]), 0)


class _Layout:
    """Preallocated problem arrays for one structure (contact set, options, task rows)."""

    def __init__(self, ctrl: QpController, robot, contacts: list[Contact], n_hard: int, n_hier: int) -> None:
        nv, na, nb = robot.nv, robot.na, robot.n_base
        self.nv, self.na, self.nb = nv, na, nb
        self.dims = [c.dim for c in contacts]
        self.m = m = int(sum(self.dims))
        self.offsets = np.concatenate([[0], np.cumsum(self.dims)]).astype(int)
        self.full = ctrl.form == "full"
        self.n = n = nv + m + (na if self.full else 0)
        self.rows = [_contact_rows(c, ctrl.cone, ctrl.friction_margin) for c in contacts]
        n_c = int(sum(r.C.shape[0] for r in self.rows))
        self.n_tau = na if ctrl.torque_limits else 0
        self.n_jl = na if ctrl.joint_limits else 0
        # equality rows: dynamics (base rows, or all rows when τ is kept), contacts, hard tasks
        self.n_dyn = nv if self.full else nb
        self.n_eq = self.n_dyn + m + n_hard
        self.n_in0 = n_c + self.n_tau + self.n_jl
        self.n_in = self.n_in0 + n_hier
        self.H = np.zeros((n, n))
        self.g = np.zeros(n)
        self.A = np.zeros((self.n_eq, n))
        self.b = np.zeros(self.n_eq)
        self.C = np.zeros((self.n_in, n))
        self.l = np.full(self.n_in, -np.inf)
        self.u = np.full(self.n_in, np.inf)
        # contact rows: constant blocks
        r0 = 0
        self.fz_rows: list[int] = []
        for k, (rows, off) in enumerate(zip(self.rows, self.offsets[:-1], strict=True)):
            nr = rows.C.shape[0]
            self.C[r0 : r0 + nr, nv + off : nv + off + self.dims[k]] = rows.C
            self.u[r0 : r0 + nr] = rows.d
            self.fz_rows.append(r0 + rows.fz_row if rows.fz_row >= 0 else -1)
            r0 += nr
        self.r_tau = r0
        self.r_jl = r0 + self.n_tau
        if self.full:
            # torque limits on τ itself; the torque as a function of x is x[nv+m:]
            if self.n_tau:
                self.C[self.r_tau : self.r_tau + na, nv + m :] = np.eye(na)
            self.A[:nv, nv + m :] = -robot.S.T
        if self.n_jl:
            self.C[self.r_jl : self.r_jl + na, nb:nv] = np.eye(na)
        # the torque map τ = K x + k0 (reduced: K = [A_u, −Jc,uᵀ]; full: K = [0 0 I])
        self.K = np.zeros((na, n))
        if self.full:
            self.K[:, nv + m :] = np.eye(na)
        # internal-force blocks: per contact, the H slice of its moments and the moment axes
        # (plane: mx my mz, axes 0:3; line: mx mz, axes 0 and 2, a slice with step 2)
        # (only contacts that take part in the choice: ``internal_force_choice``)
        self.part = [k for k, c in enumerate(contacts) if getattr(c, "internal_force_choice", True)]
        self.moment_blocks: list[tuple[int, slice, slice] | None] = []
        for k, c in enumerate(contacts):
            if c.bilateral or c.kind == "point" or k not in self.part:
                self.moment_blocks.append(None)
                continue
            s0 = nv + int(self.offsets[k]) + 3
            nm = c.dim - 3
            self.moment_blocks.append((k, slice(s0, s0 + nm), slice(0, 3, 1 if nm == 3 else 2)))
        n_mom = sum((b[1].stop - b[1].start) for b in self.moment_blocks if b is not None)
        self.M_stack = np.zeros((nb + n_mom, m))  # [Jc,bᵀ; C_int]: its null space is the tie-break's
        # two plane contacts (double support on soles): the free internal forces in closed form
        self.two_planes = len(contacts) == 2 and len(self.part) == 2 and all(
            c.kind == "plane" and not c.bilateral for c in contacts)
        self.N2 = np.zeros((m, 2))
        self.f_diag = np.arange(nv, nv + m)  # indices of the force variables
        self.tau_diag = np.arange(nv + m, n)  # of τ (full formulation)
        self.K_in_C = ctrl.torque_limits and not self.full
        if self.K_in_C:
            self.K = self.C[self.r_tau : self.r_tau + na]  # a view: the torque rows are K
        self.Hp = np.zeros((n, n))
        self.gp = np.zeros(n)
        self.Jc = np.zeros((m, nv))
        # the null-space form over z, x = x0 + Z z (``formulation="eliminated"``, one level)
        self.elim = EqualityElimination(n, self.n_eq) if ctrl.form == "eliminated" else None
        self.Nc: np.ndarray | None = None  # null-space basis of Jc (hierarchy only)
        self._kept_f: list = []
        # the compiled build (``qp_kernel``) serves the single-level eliminated problem
        self.kernel_fits = self.elim is not None and n_hard == 0 and n_hier == 0
        self.kernel: _KernelBuffers | None = None

    def force_columns(self, ft, index: dict) -> np.ndarray:
        """The indices in x of a contact-force task's components (``index``: contact id ->
        its position in this layout's contact set)."""
        return self.nv + self.offsets[index[id(ft.contact)]] + ft.components


class _KernelBuffers:
    """Per-layout inputs and outputs of ``qp_kernel.build_eliminated`` (Z and x₀ are the
    layout's ``elim`` arrays, so that readers of ``layout.elim`` see this step's)."""

    def __init__(self, ctrl: QpController, lay: _Layout, robot) -> None:
        nv, na, m, n = lay.nv, lay.na, lay.m, lay.n
        k = n - lay.n_eq
        self.Jc = np.zeros((m, nv))
        self.drift = np.zeros(m)
        self.Jt = np.zeros((0, nv))
        self.rt = np.zeros(0)
        self.wt = np.zeros(0)
        n_c = len(lay.dims)
        self.geo = np.zeros((n_c, 4, 3))  # each contact's centre and rotation (internal forces)
        self.mblk = np.zeros((n_c, 4), dtype=np.int64)  # its moments' block (qp_kernel._internal_forces)
        for i, blk in enumerate(lay.moment_blocks):
            self.mblk[i, 3] = i in lay.part  # a point contact takes part with no moments
            if blk is not None:
                sl, ax = blk[1], blk[2]
                self.mblk[i, :3] = (sl.start, sl.stop - sl.start, ax.step)
        self.K = np.zeros((na, n))
        self.Aeq = np.zeros((lay.n_eq, n))  # the equality rows, factorised in place
        self.perm = np.zeros(n, dtype=np.int64)
        self.Hz, self.gz = np.zeros((k, k)), np.zeros(k)
        self.Cz, self.lz, self.uz = np.zeros((lay.n_in, k)), np.zeros(lay.n_in), np.zeros(lay.n_in)
        self.A0, self.b0 = np.zeros((0, k)), np.zeros(0)
        self.no_force = (np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0))  # no contact-force task
        s0 = s1 = o1 = 0
        if not (ctrl.internal_forces and m and len(lay.part) >= 2):
            self.mode = qp_kernel.NO_CHOICE
        elif lay.two_planes:
            self.mode = qp_kernel.TWO_SOLES
            s0, s1 = lay.moment_blocks[0][1].start, lay.moment_blocks[1][1].start
            o1 = int(lay.offsets[1])
        else:
            self.mode = qp_kernel.GENERIC
        self.prm = np.array([ctrl.acceleration_energy, float(ctrl.energy == "paper"), ctrl.internal_weight,
                             ctrl.tie_break_weight, lay.elim.pivot_tol])
        self.iprm = np.array([lay.nb, lay.r_tau, int(lay.n_tau > 0), self.mode, s0, s1, o1], dtype=np.int64)
        self.tau_max = np.ascontiguousarray(robot.tau_max, dtype=float)

    def task_rows(self, rows: int) -> None:
        """Room for ``rows`` stacked task rows."""
        if rows > self.Jt.shape[0]:
            self.Jt = np.zeros((rows, self.Jt.shape[1]))
            self.rt, self.wt = np.zeros(rows), np.zeros(rows)


@register("qp")
class QpController(Controller):
    """QP whole-body controller over (q̈, f); see the module docstring for the formulation.

    Args:
        solver: back-end name (``wbc.solvers.available_solvers()``).
        settings: tolerance group of ``wbc.solvers.SETTINGS`` or a dict of its keys.
        solver_options: raw options passed to the back-end.
        formulation: ``"auto"`` (the default: ``"eliminated"`` but where it does not suit,
            see the module docstring), ``"eliminated"`` (τ and the equalities eliminated),
            ``"reduced"`` (τ eliminated, the equalities kept) or ``"full"`` (τ a variable).
            The one in use is ``form``.
        hierarchy: strict priorities by a hierarchy of QPs (one per priority level).
        hierarchy_tol: slack of the rows that keep a level's task accelerations [task units/s²].
        hard_tasks: names of motion tasks enforced exactly as equality constraints.
        acceleration_energy: ε_a, weight of the acceleration energy [s⁴/(kg·m²)-ish; tiny].
        energy: ``"paper"`` (the paper's acceleration energy) or ``"plain"`` (q̈ᵀAq̈).
        internal_forces: add the section V.A internal-force rows w_int ‖C_int f‖².
        internal_weight: w_int [1/(N·m)²] of the section V.A moment rows.
        tie_break_weight: w_tb [1/(N·m)²] of the projected least-norm-torque condition on the
            internal forces C_int leaves free (see :meth:`_internal`).
        torque_weight: ε_τ, weight of a plain ‖τ‖² [1/(N·m)²] (default 0: the projected
            tie-break needs no such term, and it would bias the tasks).
        equality_penalty: ρ of ρ‖A_eq x − b_eq‖², added to H for definiteness (no effect on
            the solution).
        force_reference: ``None`` or ``"split"`` (the weight shared between the supports by
            the CoM position, ramp-scaled).
        force_reference_weight: w_ref [1/N²].
        cone: ``"pyramid"`` (each contact's rows) or ``"cwc"`` (rectangle wrench cone for
            plane contacts).
        friction_margin: fraction in [0, 1) by which the QP shrinks every friction row
            (μ and μ' become (1 − margin) μ, (1 − margin) μ'): the simulator's soft contacts
            creep before the true cone's boundary.
        torque_limits: enforce |τ| <= τ_max.
        joint_limits: joint position limits as acceleration bounds over ``joint_limit_horizon``:
            q̈ ∈ [2(q_min − q − v T)/T², 2(q_max − q − v T)/T²].
        joint_limit_horizon: T [s].
        hold_steps: failures in a row during which the previous τ is held (then gravity
            compensation); see the module docstring.
        compiled: build the eliminated problem in compiled code where it applies (the
            default configuration: see ``wbc.controllers.qp_kernel``); False builds every
            step with numpy (the same problem; measured 1.4× the compiled compute time).
    """

    def __init__(
        self,
        *,
        solver: str = "daqp-native",
        settings: str | dict = "default",
        solver_options: dict | None = None,
        formulation: str = "auto",
        hierarchy: bool = False,
        hierarchy_tol: float = 1e-6,
        hard_tasks: tuple[str, ...] | list[str] = (),
        acceleration_energy: float = 1e-7,
        energy: str = "paper",
        internal_forces: bool = True,
        internal_weight: float = 1e-4,
        tie_break_weight: float = 1e-4,
        torque_weight: float = 0.0,
        equality_penalty: float = 1e-6,
        force_reference: str | None = None,
        force_reference_weight: float = 1e-4,
        cone: str = "pyramid",
        friction_margin: float = 0.2,
        torque_limits: bool = True,
        joint_limits: bool = False,
        joint_limit_horizon: float = 0.05,
        hold_steps: int = 20,
        compiled: bool = True,
    ) -> None:
        for name, val, valid in (("formulation", formulation, FORMULATIONS), ("cone", cone, CONES),
                                 ("energy", energy, ENERGIES)):
            if val not in valid:
                raise UnknownNameError(name, str(val), valid)
        if force_reference not in FORCE_REFERENCES:
            raise UnknownNameError("force reference", str(force_reference), ["None", "split"])
        self.solver_name = solver
        self.settings = settings
        self.solver_options = dict(solver_options or {})
        self.formulation = formulation
        self.hierarchy = bool(hierarchy)
        #: the formulation in use: a hierarchy keeps the equalities (as "reduced" or "full")
        if formulation == "full":
            self.form = "full"
        elif self.hierarchy or (formulation == "auto" and solver in ("osqp", "qpsolvers:osqp")):
            self.form = "reduced"
        else:
            self.form = "eliminated" if formulation == "auto" else formulation
        self.hierarchy_tol = _nonneg("hierarchy_tol", hierarchy_tol)
        if isinstance(hard_tasks, str):
            hard_tasks = (hard_tasks,)
        self.hard_tasks = tuple(hard_tasks)
        self.acceleration_energy = _nonneg("acceleration_energy", acceleration_energy)
        self.energy = energy
        self.internal_forces = bool(internal_forces)
        self.internal_weight = _nonneg("internal_weight", internal_weight)
        self.torque_weight = _nonneg("torque_weight", torque_weight)
        self.tie_break_weight = _nonneg("tie_break_weight", tie_break_weight)
        self.equality_penalty = _nonneg("equality_penalty", equality_penalty)
        self.force_reference = force_reference
        self.force_reference_weight = _nonneg("force_reference_weight", force_reference_weight)
        self.cone = cone
        self.friction_margin = float(friction_margin)
        if not 0.0 <= self.friction_margin < 1.0:
            raise ConfigError(f"friction_margin must be in [0, 1), got {friction_margin}")
        self.torque_limits = bool(torque_limits)
        self.joint_limits = bool(joint_limits)
        self.joint_limit_horizon = float(joint_limit_horizon)
        if not (self.joint_limit_horizon > 0 and math.isfinite(self.joint_limit_horizon)):
            raise ConfigError(f"joint_limit_horizon must be > 0 [s], got {joint_limit_horizon}")
        if int(hold_steps) != hold_steps or hold_steps < 0:
            raise ConfigError(f"hold_steps must be an integer >= 0, got {hold_steps}")
        self.hold_steps = int(hold_steps)
        #: the default configuration's step runs the compiled build (``qp_kernel``);
        #: ``compiled=False`` keeps every step on the general path (the reference)
        self._kernel = bool(compiled) and self.form == "eliminated" and not self.hierarchy and not self.hard_tasks \
            and self.force_reference is None and self.torque_weight == 0
        if self._kernel:
            qp_kernel.warm_up()
        # fails here, at construction, on an unknown or uninstalled back-end
        self._solvers = [self._new_solver()]
        self.failures = 0
        self._streak = 0
        self._layouts: dict[tuple, _Layout] = {}
        self.layout: _Layout | None = None
        self._last: tuple[tuple, Command] | None = None

    #: back-end options the controller's problems need unless the user sets them: the
    #: regularisation weights (1e-7) are far below proxsuite's default proximal ρ (1e-6),
    #: which then dominates the weak directions and takes thousands of iterations; and the
    #: hierarchy's thin feasible sets (rows ± 1e-6 beside active contact rows) trip its
    #: infeasibility test at the default eps_primal_inf (1e-4): measured false positives
    #: max_iter 200: a solve takes 1-15 iterations here; an infeasible one runs to the cap
    #: (proxsuite rarely certifies infeasibility), so the cap bounds a failed step's time
    #: proxqp through qpsolvers keeps its own ρ on the eliminated problem: with ρ = 1e-9 and
    #: no way to pass eps_primal_inf, it reports false infeasibilities there (measured: 1 of
    #: 9 test problems; with its default ρ, none, within 0.02 N of the reference)
    DEFAULT_OPTIONS = {"proxsuite": {"default_rho": 1e-9, "eps_primal_inf": 1e-8, "max_iter": 200},
                       "proxqp": {"rho": 1e-9}}  # (qpsolvers passes no eps_primal_inf)
    DEFAULT_OPTIONS_ELIMINATED = {"proxsuite": DEFAULT_OPTIONS["proxsuite"]}

    #: back-end constructor arguments: proxsuite without its Ruiz equilibration (measured
    #: 30 % faster per update at the same accuracy on these problems)
    DEFAULT_KW = {"proxsuite": {"precondition": False}}

    @classmethod
    def new_solver(cls, name: str, settings: str | dict | None = "default", *, eliminated: bool = False,
                   options: dict | None = None):
        """The back-end ``name`` as this controller builds it: its default options for the
        problem form (equality rows kept, or ``eliminated``), updated by ``options``, and
        its constructor arguments. Benchmarks that replay recorded problems use it too."""
        table = cls.DEFAULT_OPTIONS_ELIMINATED if eliminated else cls.DEFAULT_OPTIONS
        opts = {**table.get(name, {}), **(options or {})}
        return make_solver(name, settings, options=opts or None, **cls.DEFAULT_KW.get(name, {}))

    def _new_solver(self):
        return self.new_solver(self.solver_name, self.settings, options=self.solver_options,
                               eliminated=self.form == "eliminated")

    def reset(self) -> None:
        for s in self._solvers:
            s.reset()
        self.failures = 0
        self._streak = 0
        self._last = None

    def __repr__(self) -> str:
        return (f"QpController(solver={self.solver_name!r}, settings={self.settings!r}, "
                f"formulation={self.formulation!r} ({self.form}), hierarchy={self.hierarchy})")

    # ------------------------------------------------------------------ public
    def compute(self, robot, contacts, tasks) -> Command:
        t0 = time.perf_counter()
        contacts = list(contacts)
        try:
            return self._compute(robot, contacts, list(tasks), t0)
        except Exception as exc:  # the control loop never raises: a failure is data
            return self._fail(robot, contacts, "failed", time.perf_counter() - t0, 0.0, {"error": repr(exc)})

    # ------------------------------------------------------------------ the step
    def _levels(self, soft, force):
        """[(motion task indices, force tasks, is the regularisation level)], highest first.

        Weighted: one level with everything. Hierarchy: one pure level per priority (tasks
        only, so that the regularisers do not bias a level that later levels must keep), then
        a last level of the regularisers alone within what the task levels left free.
        """
        if not self.hierarchy:
            return [(list(range(len(soft))), list(force), True)]
        prios = sorted({t.priority for t in soft} | {ft.priority for ft in force})
        out = [([i for i, t in enumerate(soft) if t.priority == p], [ft for ft in force if ft.priority == p], False)
               for p in prios]
        out.append(([], [], True))
        return out

    def _compute(self, robot, contacts, tasks, t0: float) -> Command:
        motion, force = split_tasks(tasks)
        index = {id(c): i for i, c in enumerate(contacts)}
        force = [ft for ft in force if id(ft.contact) in index]  # those of active contacts
        if self._kernel:
            cmd = self._compute_kernel(robot, contacts, motion, force, index, t0)
            if cmd is not None:
                return cmd
        hard = [t for t in motion if t.name in self.hard_tasks]
        soft = [t for t in motion if t.name not in self.hard_tasks] if hard else motion
        terms = [t.terms(robot) for t in soft]
        hard_terms = [t.terms(robot) for t in hard]
        levels = self._levels(soft, force)
        n_hard = int(sum(tt.J.shape[0] for tt in hard_terms))
        # rows by which the hierarchy keeps the levels above: every task level but the last
        n_hier = 0
        for lt, lf, is_reg in levels:
            if not is_reg:
                n_hier += int(sum(terms[i].J.shape[0] for i in lt) + sum(len(ft.components) for ft in lf))
        lay = self._layout(robot, contacts, n_hard, n_hier)
        k0 = self._fill_common(lay, robot, contacts, hard_terms)
        nv = lay.nv
        t_build = time.perf_counter() - t0
        t_solve = 0.0
        iterations = 0
        sol: Solution | None = None
        x = None
        status = "ok"
        n_in = lay.n_in0
        kept: list[np.ndarray] = []
        lay.Nc = None
        lay._kept_f = []
        n_levels = len(levels)
        done = 0
        for k, (lt_idx, lf, is_reg) in enumerate(levels):
            tb = time.perf_counter()
            if is_reg:
                self._regularise(lay, robot, contacts, k0)
                H, g = lay.H, lay.g
                if self.hierarchy and self.acceleration_energy > 0:
                    # alone in its level, the regularisation's scale is free: bring its
                    # weights to O(1) so that absolute solver tolerances mean the same
                    H *= 1.0 / self.acceleration_energy
                    g *= 1.0 / self.acceleration_energy
            else:
                # a pure task level; a 1e-10 Tikhonov term keeps it strictly convex (it would
                # bias the regularisation level's tiny weights, so that level has none)
                H, g = lay.Hp.copy(), lay.gp.copy()
                H.flat[:: lay.n + 1] += 1e-10
            lt = [terms[i] for i in lt_idx]
            if lt:
                if len(lt) == 1:
                    J, w, r = lt[0].J, lt[0].weight, lt[0].f_star - lt[0].drift
                else:
                    J = np.vstack([tt.J for tt in lt])
                    w = np.concatenate([tt.weight for tt in lt])
                    r = np.concatenate([tt.f_star - tt.drift for tt in lt])
                WJ = w[:, None] * J
                H[:nv, :nv] += J.T @ WJ
                g[:nv] -= r @ WJ
            for ft in lf:
                idx = lay.force_columns(ft, index)
                H[idx, idx] += ft.weight
                g[idx] -= ft.weight * ft.target
            prob = QpProblem.unchecked(H, g, lay.A, lay.b, lay.C[:n_in], lay.l[:n_in], lay.u[:n_in])
            if len(self._solvers) <= k:
                self._solvers.append(self._new_solver())
            elim = lay.elim
            if elim is not None:
                if elim.update(lay.A, lay.b):
                    prob = elim.reduce(prob)
                else:  # dependent equality rows: solve with them kept, as "reduced" does
                    elim = None
                    self._penalty(lay)
                    H += lay.Hp
                    g += lay.gp
            ts = time.perf_counter()
            t_build += ts - tb
            s = self._solvers[k].solve(prob)
            t_solve += time.perf_counter() - ts
            if elim is not None and s.found:
                tb = time.perf_counter()
                s.x = elim.expand(s.x)
                t_build += time.perf_counter() - tb
            iterations += max(s.iterations, 0)
            if not s.found:
                if k == 0:
                    return self._solve_failed(robot, contacts, s, iterations, t_build, t_solve)
                status = "degraded"
                failed_level = (k, s.status)
                break
            sol, x = s, s.x
            done = k + 1
            if not is_reg:
                # keep this level's task accelerations (and forces) at their optimum below
                tb = time.perf_counter()
                n_in = lay.n_in0 + self._keep_rows(lay, kept, lt, lf, index, x)
                t_build += time.perf_counter() - tb
        tau = lay.K @ x
        if not lay.full:
            tau += k0
        extra = {"levels_solved": done, "level_failure": failed_level} if status == "degraded" else None
        return self._command(lay, contacts, x, tau, sol, iterations, n_levels, status, t_build, t_solve, extra)

    def _command(self, lay: _Layout, contacts, x, tau, sol: Solution, iterations: int, n_levels: int, status: str,
                 t_build: float, t_solve: float, extra: dict | None = None) -> Command:
        """The command of a solved step (x = (q̈, f, ...), τ), its diagnostics in ``info``."""
        nv = lay.nv
        f = x[nv : nv + lay.m]
        wrenches = [f[lay.offsets[i] : lay.offsets[i + 1]].copy() for i in range(len(contacts))]
        z = sol.z
        active = int(np.count_nonzero(np.abs(z[: lay.n_in0]) > 1e-9)) if z is not None else -1
        info = {"solver": self._solvers[0].name, "iterations": iterations, "solve_status": sol.status,
                "levels": n_levels, "active_rows": active, "failures": self.failures}
        if extra:
            info.update(extra)
        cmd = Command(tau, x[:nv].copy(), wrenches, status, {"build": t_build, "solve": t_solve}, info)
        self._streak = 0
        self._last = (self._contact_ids(contacts), cmd)
        return cmd

    def _solve_failed(self, robot, contacts, s: Solution, iterations: int, t_build: float,
                      t_solve: float) -> Command:
        """The failure command of a step whose (first) solve found no solution."""
        fail = "infeasible" if s.status == "infeasible" else "failed"
        return self._fail(robot, contacts, fail, t_build, t_solve, {"solve_status": s.status, "iterations": iterations})

    def _layout(self, robot, contacts, n_hard: int, n_hier: int) -> _Layout:
        """The preallocated arrays of this problem structure (made on first use)."""
        key = (tuple(_contact_key(c, self.cone, self.friction_margin) for c in contacts), robot.nv, n_hard, n_hier)
        lay = self._layouts.get(key)
        if lay is None:
            if len(self._layouts) > 16:
                self._layouts.clear()
            lay = self._layouts[key] = _Layout(self, robot, contacts, n_hard, n_hier)
        self.layout = lay  # the current problem's arrays (diagnostics, benchmarks)
        return lay

    def _compute_kernel(self, robot, contacts, motion, force, index, t0: float) -> Command | None:
        """The default configuration's step with the build compiled (``qp_kernel``): the
        same problem as the general path's (see the kernel's docstring). None where the
        kernel does not serve this step (a layout it does not fit, dependent equality rows):
        the general path then takes the step."""
        lay = self._layout(robot, contacts, 0, 0)
        if not lay.kernel_fits:
            return None
        kb = lay.kernel
        if kb is None:
            kb = lay.kernel = _KernelBuffers(self, lay, robot)
        terms = [t.terms(robot) for t in motion]
        kb.task_rows(sum(tt.J.shape[0] for tt in terms))
        Jt, rt, wt = kb.Jt, kb.rt, kb.wt
        r = 0
        for tt in terms:
            d = tt.J.shape[0]
            Jt[r : r + d] = tt.J
            np.subtract(tt.f_star, tt.drift, out=rt[r : r + d])
            wt[r : r + d] = tt.weight
            r += d
        o = 0
        oMf = robot.data.oMf if kb.mode != qp_kernel.NO_CHOICE else None
        for i, c in enumerate(contacts):
            ct = c.terms(robot)
            d = ct.J.shape[0]
            kb.Jc[o : o + d] = ct.J
            kb.drift[o : o + d] = ct.drift
            o += d
            if oMf is not None:  # centre and rotation, for the internal-force choice
                M = oMf[c.fid(robot)]
                kb.geo[i, 0] = M.translation
                kb.geo[i, 1:] = M.rotation
        self._fz_bounds(lay, contacts)
        if lay.n_jl:
            self._joint_limit_bounds(lay, robot)
        fidx, fw, fref = kb.no_force
        if force:  # the contact-force tasks: indices of x, weights, targets
            fidx = np.concatenate([lay.force_columns(ft, index) for ft in force])
            fw = np.concatenate([np.full(len(ft.components), ft.weight) for ft in force])
            fref = np.concatenate([ft.target for ft in force]).astype(float)
        elim = lay.elim
        status = qp_kernel.build_eliminated(
            robot.A, robot.nle, kb.Jc, kb.drift, Jt[:r], rt[:r], wt[:r], fidx.astype(np.int64, copy=False), fw, fref,
            kb.geo, kb.mblk, kb.tau_max, kb.prm, kb.iprm,
            lay.C, lay.l, lay.u, lay.H, lay.g, kb.K, kb.Aeq, kb.perm, elim.Z, elim.x0,
            kb.Hz, kb.gz, kb.Cz, kb.lz, kb.uz)
        if status != qp_kernel.OK:
            return None
        prob = QpProblem.unchecked(kb.Hz, kb.gz, kb.A0, kb.b0, kb.Cz, kb.lz, kb.uz)
        ts = time.perf_counter()
        s = self._solvers[0].solve(prob)
        t_solve = time.perf_counter() - ts
        if not s.found:
            return self._solve_failed(robot, contacts, s, s.iterations, ts - t0, t_solve)
        tb = time.perf_counter()
        x = elim.expand(s.x)
        tau = kb.K @ x
        tau += robot.nle[lay.nb :]
        t_build = ts - t0 + time.perf_counter() - tb
        return self._command(lay, contacts, x, tau, s, max(s.iterations, 0), 1, "ok", t_build, t_solve)

    def _keep_rows(self, lay: _Layout, kept: list, lt, lf, index, x) -> int:
        """Rows that keep every solved level at its optimum; their count (written after the
        base inequality rows).

        The task rows of the levels so far are reduced to an independent set within the
        contact constraints first (the rows J_kept N_c, N_c a basis of null(Jc), by SVD):
        a posture level and the contacts together over-determine q̈, and the redundant rows
        would make the next levels degenerate (proxsuite then reports them infeasible). The
        rows R = Uᵀ J_kept keep |R (x − x*)| <= ``hierarchy_tol``, x* the latest solution.
        """
        nv, tol = lay.nv, self.hierarchy_tol
        kept.extend(tt.J for tt in lt)
        r = lay.n_in0
        if kept:
            J = np.vstack(kept)
            if lay.m:
                if lay.Nc is None:
                    _, sv, Vt = np.linalg.svd(lay.Jc)
                    rank = int(np.count_nonzero(sv > 1e-10 * max(sv[0], 1e-300)))
                    lay.Nc = Vt[rank:].T
                B = J @ lay.Nc
            else:
                B = J
            U, sv, _ = np.linalg.svd(B, full_matrices=False)
            rank = int(np.count_nonzero(sv > 1e-9 * max(sv[0], 1e-300))) if sv.size else 0
            R = U[:, :rank].T @ J
            y = R @ x[:nv]
            lay.C[r : r + rank] = 0.0
            lay.C[r : r + rank, :nv] = R
            lay.l[r : r + rank] = y - tol
            lay.u[r : r + rank] = y + tol
            r += rank
        kept_f = getattr(lay, "_kept_f", [])
        kept_f.extend(lf)
        lay._kept_f = kept_f
        for ft in kept_f:
            d = len(ft.components)
            idx = lay.force_columns(ft, index)
            lay.C[r : r + d] = 0.0
            lay.C[np.arange(r, r + d), idx] = 1.0
            lay.l[r : r + d] = x[idx] - tol
            lay.u[r : r + d] = x[idx] + tol
            r += d
        return r - lay.n_in0

    def _fill_common(self, lay: _Layout, robot, contacts, hard_terms):
        """Write this step's constraint rows and the equality penalty; return k0 = τ(0)."""
        nv, nb, na, m = lay.nv, lay.nb, lay.na, lay.m
        A_rb, nle = robot.A, robot.nle
        # equalities: dynamics rows, then contacts (Jc q̈ = −drift), then hard tasks
        Aeq, beq = lay.A, lay.b
        nd = lay.n_dyn
        r = nd
        for c in contacts:
            ct = c.terms(robot)
            d = ct.J.shape[0]
            Aeq[r : r + d, :nv] = ct.J
            np.negative(ct.drift, out=beq[r : r + d])
            r += d
        Jc = Aeq[nd : nd + m, :nv]  # the stacked contact Jacobians (m, nv), a view
        Aeq[:nd, :nv] = A_rb[:nd]
        np.negative(Jc[:, :nd].T, out=Aeq[:nd, nv : nv + m])
        np.negative(nle[:nd], out=beq[:nd])
        for tt in hard_terms:
            d = tt.J.shape[0]
            Aeq[r : r + d, :nv] = tt.J
            beq[r : r + d] = tt.f_star - tt.drift
            r += d
        # torque map τ = K x + k0 (in the reduced form K is a view of the torque rows of C)
        K = lay.K
        if not lay.full:
            K[:, :nv] = A_rb[nb:]
            np.negative(Jc[:, nb:].T, out=K[:, nv:])
            k0 = nle[nb:]
            if lay.n_tau:  # −τ_max <= K x + k0 <= τ_max
                np.subtract(-robot.tau_max, k0, out=lay.l[lay.r_tau : lay.r_tau + na])
                np.subtract(robot.tau_max, k0, out=lay.u[lay.r_tau : lay.r_tau + na])
        else:
            k0 = np.zeros(na)
            if lay.n_tau:
                np.negative(robot.tau_max, out=lay.l[lay.r_tau : lay.r_tau + na])
                lay.u[lay.r_tau : lay.r_tau + na] = robot.tau_max
        self._fz_bounds(lay, contacts)
        if lay.n_jl:
            self._joint_limit_bounds(lay, robot)
        if lay.elim is None:
            self._penalty(lay)
        lay.Jc = Jc
        return k0

    @staticmethod
    def _fz_bounds(lay: _Layout, contacts) -> None:
        """The contacts' f_z bounds, f_max ramped during transitions."""
        for c, rz in zip(contacts, lay.fz_rows, strict=True):
            if rz >= 0:
                lay.l[rz] = c.fz_lower()
                lay.u[rz] = c.fz_upper()

    def _joint_limit_bounds(self, lay: _Layout, robot) -> None:
        """The joint position limits as acceleration bounds over the horizon T."""
        T, na, r = self.joint_limit_horizon, lay.na, lay.r_jl
        q, v = robot.q[robot.nq - na :], robot.v[lay.nb :]
        lay.l[r : r + na] = (2.0 / (T * T)) * (robot.q_min - q - v * T)
        lay.u[r : r + na] = (2.0 / (T * T)) * (robot.q_max - q - v * T)

    def _penalty(self, lay: _Layout) -> None:
        """lay.Hp, lay.gp: the equality penalty ρ‖A x − b‖² of the dynamics rows.

        Zero on the feasible set, so it changes no solution; it makes H positive definite
        where only the equalities fix x (the contact wrenches' base resultant), which a
        solver that keeps the equalities needs. The eliminated form has no use for it.
        """
        nd = lay.n_dyn
        rho = self.equality_penalty
        Ad = lay.A[:nd] * math.sqrt(rho)  # the dynamics rows suffice: εA already covers q̈
        np.dot(Ad.T, Ad, out=lay.Hp)
        np.dot(lay.b[:nd], Ad, out=lay.gp)
        lay.gp *= -math.sqrt(rho)

    def _regularise(self, lay: _Layout, robot, contacts, k0) -> None:
        """lay.H, lay.g = the equality penalty plus the regularisers of the module docstring."""
        nv, m = lay.nv, lay.m
        H, g = lay.H, lay.g
        K = lay.K
        ea, et = self.acceleration_energy, self.torque_weight
        if lay.full or et == 0:
            np.copyto(H, lay.Hp)
            np.copyto(g, lay.gp)
            if lay.full and et > 0:
                H[lay.tau_diag, lay.tau_diag] += et
        else:
            np.dot(K.T, K, out=H)
            H *= et
            H += lay.Hp
            np.dot(k0, K, out=g)
            g *= et
            g += lay.gp
        H[:nv, :nv] += ea * robot.A
        if self.energy == "paper":
            g[:nv] += ea * robot.nle
        if m and len(lay.part) >= 2 and self.internal_forces:
            if not (lay.two_planes and self._internal_two_planes(lay, robot, contacts, H, g, lay.Jc, k0)):
                self._internal(lay, robot, contacts, H, g, lay.Jc, k0)
        if m and len(contacts) >= 2 and self.force_reference == "split" and self.force_reference_weight > 0:
            # w_ref ‖Nᵀ(f − f_ref)‖², N an orthonormal basis of the internal forces (no base
            # wrench): the reference picks the internal forces only, never the motion, so
            # it cannot sag the CoM (a cost on f itself trades the tasks for the reference)
            Jb = lay.Jc[:, : lay.nb]
            _, sv, Vt = np.linalg.svd(Jb.T)
            rank = int(np.count_nonzero(sv > 1e-9 * max(sv[0], 1e-300))) if sv.size else 0
            N = Vt[rank:]  # (r, m)
            if N.shape[0]:
                f_ref = self.reference_split(robot, contacts)
                wr = self.force_reference_weight
                fs = slice(nv, nv + m)
                H[fs, fs] += wr * (N.T @ N)
                g[fs] -= wr * (N.T @ (N @ f_ref))

    def _internal_two_planes(self, lay: _Layout, robot, contacts, H, g, Jc, k0) -> bool:
        """:meth:`_internal` for two plane contacts (double support), term for term, with
        the fewest array operations; False (nothing added) if their centres coincide.

        The internal forces C_int leaves free have a closed form here: the squeeze along the
        axis u joining the centres (f₁ = u, f₂ = −u) and the twist about it (m₁ = u, m₂ = −u),
        each in its contact's axes. Both make no wrench at the base and no moment
        perpendicular to u; scaled by 1/√2 they are orthonormal, so they span the same space
        as the generic path's SVD basis and give the same cost."""
        oMf = robot.data.oMf
        M0, M1 = oMf[contacts[0].fid(robot)], oMf[contacts[1].fid(robot)]
        axis = M1.translation - M0.translation
        nrm = math.sqrt(float(axis @ axis))
        if nrm <= 1e-6:
            return False
        axis *= 1.0 / nrm
        u0 = M0.rotation.T @ axis  # the axis in each contact's frame
        u1 = M1.rotation.T @ axis
        nb = lay.nb
        w = self.internal_weight
        if w > 0:  # w ‖P f_m‖², P = I − u uᵀ: the moments perpendicular to the axis
            s0, s1 = lay.moment_blocks[0][1], lay.moment_blocks[1][1]
            H[s0, s0] += w * (_EYE3 - np.multiply.outer(u0, u0))
            H[s1, s1] += w * (_EYE3 - np.multiply.outer(u1, u1))
        wt = self.tie_break_weight
        if wt <= 0:
            return True
        # N2: the squeeze along the axis and the twist about it, orthonormal columns
        u0 *= _SQRT_HALF
        u1 *= -_SQRT_HALF
        N2 = lay.N2
        N2[0:3, 0] = u0
        N2[6:9, 0] = u1
        N2[3:6, 1] = u0
        N2[9:12, 1] = u1
        T = N2.T @ Jc[:, nb:]  # (2, na): ∂τ/∂f on them, up to sign
        if lay.full:
            ii = lay.tau_diag
            H[np.ix_(ii, ii)] += wt * (T.T @ T)
            return True
        R = T @ lay.K  # (2, n)
        sw = math.sqrt(wt)
        R *= sw
        H += R.T @ R
        r0 = T @ k0
        r0 *= sw
        g += r0 @ R
        return True

    def _internal(self, lay: _Layout, robot, contacts, H, g, Jc, k0) -> None:
        """The internal-force terms (see the module docstring).

        1. w_int ‖C_int f‖²: per contact, the projector P on the moments perpendicular to the
           axis from its centre to the centroid of the other contacts. ``internal_force_rows``
           gives the same rows up to an orthonormal change of basis, hence the same C_intᵀC_int.
        2. The torque tie-break among the internal forces that remain free: with N2 a basis of
           {f : Jc,bᵀ f = 0, C_int f = 0} (no base wrench, no moment perpendicular to the axis)
           and T = ∂τ/∂f N2 = −Jc,uᵀ N2, the cost w_tb ‖Tᵀ τ(x)‖². Tᵀτ = 0 is the optimality
           condition of min ‖τ‖² over those forces, and some internal force meets it for every
           q̈: the term picks the analytic controller's least-norm torque without biasing any
           task, and keeps those forces well determined (a plain ε‖τ‖² would give them a
           curvature of ε times a squared lever arm only).
        """
        w = self.internal_weight
        oMf = robot.data.oMf
        Ms = [oMf[c.fid(robot)] for c in contacts]
        pos = [M.translation for M in Ms]
        k = len(lay.part)
        total = sum((pos[i] for i in lay.part[1:]), pos[lay.part[0]]) if k else None
        wt = self.tie_break_weight
        tie_break = wt > 0  # it needs the stack [Jc,bᵀ; C_int]
        Mst = lay.M_stack
        nb, nv = lay.nb, lay.nv
        if tie_break:
            Mst.fill(0.0)
            Mst[:nb] = Jc[:, :nb].T
        r = nb
        for blk in lay.moment_blocks:
            if blk is None:
                continue
            i, sl, ax = blk
            nm = sl.stop - sl.start
            axis = (total - pos[i]) / (k - 1) - pos[i]
            nrm2 = float(axis @ axis)
            if nrm2 > 1e-12:
                u = Ms[i].rotation.T @ axis
                P = np.multiply.outer(u, u * (-1.0 / nrm2))
                P.flat[::4] += 1.0
                Pb = P[ax, ax]
                if w > 0:
                    H[sl, sl] += w * Pb
                if tie_break:
                    Mst[r : r + nm, sl.start - nv : sl.stop - nv] = Pb
            r += nm
        if not tie_break:
            return
        _, sv, Vt = np.linalg.svd(Mst)
        rank = int(np.count_nonzero(sv > 1e-9 * max(sv[0], 1e-300)))
        if rank >= lay.m:
            return
        N2 = Vt[rank:].T  # (m, r): the internal forces left free
        T = Jc[:, nb:].T @ N2  # (na, r), sign dropped: only its span matters
        if lay.full:
            ii = lay.tau_diag
            H[np.ix_(ii, ii)] += wt * (T @ T.T)
        else:
            R = T.T @ lay.K  # (r, n)
            R *= math.sqrt(wt)
            H += R.T @ R
            g += (T.T @ k0) @ (R * math.sqrt(wt))

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def reference_split(robot, contacts) -> np.ndarray:
        """(m,) stacked reference wrenches: the robot's weight shared between the contacts by
        the CoM position (linear along the axis of two contacts, inverse squared horizontal
        distance for more), scaled by each contact's ramp; normal force in each contact
        frame, no moments."""
        oMf = robot.data.oMf
        k = len(contacts)
        pos = np.array([oMf[c.fid(robot)].translation for c in contacts])
        com = robot.com
        if k == 1:
            share = np.ones(1)
        elif k == 2:
            a = pos[0, :2] - pos[1, :2]
            den = float(a @ a)
            s0 = float(np.clip((com[:2] - pos[1, :2]) @ a / den, 0.0, 1.0)) if den > 1e-12 else 0.5
            share = np.array([s0, 1.0 - s0])
        else:
            d2 = np.sum((pos[:, :2] - com[:2]) ** 2, axis=1) + 1e-4
            share = 1.0 / d2
        ramp = np.array([0.0 if c.bilateral else min(max(c.ramp, 0.0), 1.0) for c in contacts])
        share = share * ramp
        tot = share.sum()
        share = share / tot if tot > 1e-12 else share
        weight = robot.mass * GRAVITY
        out = np.zeros(sum(c.dim for c in contacts))
        o = 0
        for i, c in enumerate(contacts):
            f_world = np.array([0.0, 0.0, share[i] * weight])
            f_local = oMf[c.fid(robot)].rotation.T @ f_world
            out[o : o + c.dim][: 3] = f_local  # every contact type starts with (fx, fy, fz)
            o += c.dim
        return out

    @staticmethod
    def _contact_ids(contacts) -> tuple:
        return tuple(id(c) for c in contacts)

    def safe_command(self, robot, contacts) -> tuple[np.ndarray, list[np.ndarray]]:
        """Gravity compensation of the static contact solution (see the module docstring)."""
        nb = robot.n_base
        g = robot.g
        if not contacts or nb == 0:
            tau = g[nb:].copy()
            wr = [np.zeros(c.dim) for c in contacts]
        else:
            Jc = np.vstack([c.terms(robot).J for c in contacts])
            f_ref = self.reference_split(robot, contacts)
            B = Jc[:, :nb].T  # (6, m): base wrench of the contact wrenches
            f = f_ref + np.linalg.lstsq(B, g[:nb] - B @ f_ref, rcond=None)[0]
            tau = g[nb:] - Jc[:, nb:].T @ f
            wr, o = [], 0
            for c in contacts:
                wr.append(f[o : o + c.dim].copy())
                o += c.dim
        tau = np.clip(np.nan_to_num(tau), -robot.tau_max, robot.tau_max)
        return tau, wr

    def _fail(self, robot, contacts, status: str, t_build: float, t_solve: float, info: dict) -> Command:
        self.failures += 1
        self._streak += 1
        info = dict(info)
        info["failures"] = self.failures
        info.setdefault("solver", self._solvers[0].name if self._solvers else self.solver_name)
        last = self._last
        if last is not None and self._streak <= self.hold_steps and last[0] == self._contact_ids(contacts):
            prev = last[1]
            tau, qdd, wr = prev.tau.copy(), prev.qdd.copy(), [w.copy() for w in prev.wrenches]
            info["fallback"] = "hold"
        else:
            try:
                tau, wr = self.safe_command(robot, contacts)
                info["fallback"] = "gravity"
            except Exception as exc:  # a robot whose model itself is broken: zero torque
                tau, wr = np.zeros(robot.na), [np.zeros(c.dim) for c in contacts]
                info["fallback"] = "zero"
                info["fallback_error"] = repr(exc)
            qdd = np.zeros(robot.nv)
        return Command(tau, qdd, wr, status, {"build": t_build, "solve": t_solve}, info)


__all__ = ["CONES", "ENERGIES", "FORMULATIONS", "QpController"]
