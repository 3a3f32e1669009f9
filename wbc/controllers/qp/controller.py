"""The QP controller: a build (:class:`Builder`), a solve, a command.

:class:`Builder` turns one step's model terms into the QP of :mod:`wbc.controllers.qp`
(its layout, rows, costs, the hierarchy's levels): by the compiled build (``kernel``) where
the configuration and the step allow, else by the general (numpy) build. The public
:func:`build` returns the first level's problem and its :class:`~.layout.VariableMap`.

:class:`QpController` is the base template's ``_step``: build, solve with the configured
back-end (one object per level, warm-started), expand, command. A failed or infeasible
solve, a singular factorisation or a floating-point error of the step raises
:class:`~wbc.controllers.base.NumericalFailure`, which the base turns into the shared
fallback (hold, then gravity compensation); a failed lower level of a hierarchy keeps the
levels above (status ``"degraded"``). ``cmd.info["path"]`` names the build that made the
step: ``"compiled"``, ``"numpy"``, or ``"numpy:declined-dependent-rows"`` (the compiled
build declined a step whose equality rows are dependent; the general build keeps them).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import NoReturn

import numpy as np

from ...contacts import Contact
from ...errors import ConfigError
from ...linalg import LEVEL_TIKHONOV
from ...solvers import QpProblem, Solution, make_solver
from ...solvers.daqp_backend import DaqpCall
from ..base import Command, Controller, NumericalFailure, register
from . import kernel
from . import terms as terms_kernel
from .config import ACTIVE_TOL, SCREEN_RATIO, QpConfig
from .costs import add_tasks, regularise
from .hierarchy import keep_rows, levels
from .layout import KernelBuffers, Layout, VariableMap, contact_key
from .rows import fill_common, fz_bounds, joint_limit_bounds, penalty
from .table import TermsTable, _address
from .terms import solve_finish

#: back-end options the controller's problems need unless the user sets them: the
#: regularisation weights (1e-7) are far below proxsuite's default proximal ρ (1e-6),
#: which then dominates the weak directions and takes thousands of iterations; and the
#: hierarchy's thin feasible sets (rows ± 1e-6 beside active contact rows) trip its
#: infeasibility test at the default eps_primal_inf (1e-4): measured false positives.
#: max_iter 200: a solve takes 1-15 iterations here; an infeasible one runs to the cap
#: (proxsuite rarely certifies infeasibility), so the cap bounds a failed step's time.
#: proxqp through qpsolvers keeps its own ρ on the eliminated problem: with ρ = 1e-9 and
#: no way to pass eps_primal_inf, it reports false infeasibilities there (measured: 1 of
#: 9 test problems; with its default ρ, none, within 0.02 N of the reference)
DEFAULT_OPTIONS = {"proxsuite": {"default_rho": 1e-9, "eps_primal_inf": 1e-8, "max_iter": 200},
                   "proxqp": {"rho": 1e-9}}  # (qpsolvers passes no eps_primal_inf)
DEFAULT_OPTIONS_ELIMINATED = {"proxsuite": DEFAULT_OPTIONS["proxsuite"]}
#: back-end constructor arguments: proxsuite without its Ruiz equilibration (measured
#: 30 % faster per update at the same accuracy on these problems)
DEFAULT_KW = {"proxsuite": {"precondition": False}}


def new_solver(name: str, settings: str | dict | None = "default", *, eliminated: bool = False,
               options: dict | None = None):
    """The back-end ``name`` as the controller builds it: its default options for the
    problem form (equality rows kept, or ``eliminated``), updated by ``options``, and its
    constructor arguments. Benchmarks that replay recorded problems use it too."""
    table = DEFAULT_OPTIONS_ELIMINATED if eliminated else DEFAULT_OPTIONS
    opts = {**table.get(name, {}), **(options or {})}
    return make_solver(name, settings, options=opts or None, **DEFAULT_KW.get(name, {}))


@dataclass
class Level:
    """One level's problem: ``problem`` over z (``eliminated``: x = x₀ + Z z) or over x."""

    problem: QpProblem
    eliminated: bool


class Builder:
    """The QP of a step, for one configuration; keeps a layout per problem structure.

    Attributes:
        layout: the layout of the latest step (its arrays hold that step's problem).
    """

    def __init__(self, config: QpConfig) -> None:
        self.config = config
        self.compiled = config.compiled_build
        self.compiled_terms = config.formulation.compiled_terms
        self._layouts: dict[tuple, Layout] = {}
        self.layout: Layout | None = None
        #: the last step's (contacts, their revisions, sizes, layout): get_layout's fast path
        self._last: tuple | None = None
        #: the last compiled-terms step's (contacts, their revisions, their ramps, layout, table),
        #: while no other build ran since: :meth:`build_kept`'s
        self._kept: tuple | None = None

    def get_layout(self, robot, contacts, n_hard: int, n_hier: int) -> Layout:
        """The preallocated arrays of this problem structure (made on first use). The same
        contact objects as the last step's, none of them changed since (their ``revision``),
        with the same sizes, have the last step's layout without building its key."""
        self._kept = None  # another build: the kept step's buffers are no longer the last step's
        last = self._last
        revs = [c.revision for c in contacts]
        if last is not None and last[0] == contacts and last[1] == revs and last[2] == (robot.nv, n_hard, n_hier):
            self.layout = last[3]
            return last[3]
        lim = self.config.limits
        key = (tuple(contact_key(c, lim.cone, lim.friction_margin) for c in contacts), robot.nv, n_hard, n_hier)
        lay = self._layouts.get(key)
        if lay is None:
            if len(self._layouts) > 16:
                self._layouts.clear()
            lay = self._layouts[key] = Layout(self.config, robot, contacts, n_hard, n_hier)
        self.layout = lay  # the current problem's arrays (diagnostics, benchmarks)
        self._last = (list(contacts), revs, (robot.nv, n_hard, n_hier), lay)
        return lay

    # ------------------------------------------------------------------ compiled
    def build_compiled(self, robot, contacts, motion, force, index, screen: bool = False) -> QpProblem | None:
        """The default configuration's problem over z, built by :func:`kernel.build_eliminated`;
        None where the compiled build does not serve this step (a layout it does not fit:
        ``lay.path`` stays empty; dependent equality rows: ``"numpy:declined-dependent-rows"``).
        ``screen``: the torque rows may be left unreduced where the layout's raw solve leaves
        them out at this step (``kb.screened``; the controller's step only)."""
        if not self.build_compiled_into(robot, contacts, motion, force, index, screen):
            return None
        assert self.layout is not None  # the build made it
        return compiled_problem(self.layout)

    def build_compiled_into(self, robot, contacts, motion, force, index, screen: bool = False) -> bool:
        """:meth:`build_compiled` into the layout's buffers (``self.layout.kernel``), without
        the :class:`QpProblem` view of them (:func:`compiled_problem`); whether it built."""
        lay = self.get_layout(robot, contacts, 0, 0)
        lay.path = ""
        if not lay.kernel_fits:
            return False
        kb = lay.kernel
        if kb is None:
            kb = lay.kernel = KernelBuffers(lay, robot)
        if self.compiled_terms and robot.frame_kernel is not None:
            # the compiled terms (``terms``): every built-in task's and contact's rows and the
            # problem in one compiled call; a user's task or contact joins by its Python terms
            tab = kb.table
            if tab is None or not tab.matches(motion, force, contacts):
                tab = kb.find_table(motion, force, contacts)
                if tab is None:  # a task set not seen with this layout: made once, then kept
                    tab = kb.add_table(TermsTable(lay, kb, robot, motion, force, contacts, index))
                kb.table = tab
            tab.refresh(robot)
            fz_bounds(lay, contacts)
            if lay.n_jl:
                joint_limit_bounds(self.config, lay, robot)
            # the torque rows left out of the reduction where the raw solve leaves them out
            kb.screened = screen and kb.screen
            status = tab.build(robot, lay.r_tau if kb.screened else -1)
            lay.terms = "compiled"
            if status == kernel.OK and screen and not tab.has_python:
                self._kept = (contacts, [c.revision for c in contacts], [c.ramp for c in contacts], lay, tab)
        else:
            status = self._build_python_terms(robot, contacts, motion, force, index, lay, kb)
            lay.terms = "python"
            kb.screened = False
        if status != kernel.OK:
            lay.path = "numpy:declined-dependent-rows"
            return False
        lay.path = "compiled"
        lay.eliminated = True
        lay.k0 = robot.nle[lay.nb :]
        return True

    def build_kept(self, robot, contacts) -> bool:
        """The controller's step of :meth:`build_compiled_into` (``screen``) where it is the last
        step's over again: the same task and contact objects, unchanged (the base template kept
        its split: the caller says so), the same contacts' revisions, no other build since, every
        record compiled. Then the layout, the table and their declarations are the last step's:
        only the per-step part runs (the table's copies and the frame kernel's buffers followed,
        the f_z bounds where a contact's transition ramp moved (the one input of the build that a
        ramp changes: ``rows.fz_bounds``), the joint-limit bounds, the compiled call). False where
        it does not apply, or the build declined (the caller then takes the general way)."""
        kept = self._kept
        if kept is None or kept[0] is not contacts or kept[1] != [c.revision for c in contacts]:
            return False
        lay, tab = kept[3], kept[4]
        kb = lay.kernel
        self.layout = lay
        ramps = [c.ramp for c in contacts]
        if ramps != kept[2]:  # a transition: the ramped f_z bounds
            fz_bounds(lay, contacts)
            self._kept = (contacts, kept[1], ramps, lay, tab)
        moved = tab.follow(robot)
        if lay.n_jl:
            joint_limit_bounds(self.config, lay, robot)
        kb.screened = screened = kb.screen
        if tab.build(robot, lay.r_tau if screened else -1) != kernel.OK:
            self._kept = None
            return False
        if moved:  # the frame kernel's buffer moved (lay.k0 views it)
            lay.k0 = robot.nle[lay.nb :]
        return True

    def _build_python_terms(self, robot, contacts, motion, force, index, lay: Layout, kb: KernelBuffers) -> int:
        """The compiled build on the tasks' and contacts' Python terms (a robot on the default
        frame path); its status."""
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
        lay.contact_terms(robot, contacts)
        fz_bounds(lay, contacts)
        if lay.n_jl:
            joint_limit_bounds(self.config, lay, robot)
        fidx, fw, fref = kb.no_force
        if force:  # the contact-force tasks: indices of x, weights, targets
            fidx = np.concatenate([lay.force_columns(ft, index) for ft in force])
            fw = np.concatenate([np.full(len(ft.components), ft.weight) for ft in force])
            fref = np.concatenate([ft.target for ft in force]).astype(float)
        elim = lay.elim
        assert elim is not None  # kernel_fits: the eliminated form
        return kernel.build_eliminated(
            robot.A, robot.nle, lay.Jc, lay.drift, Jt[:r], rt[:r], wt[:r], fidx.astype(np.int64, copy=False), fw,
            fref, lay.geo, lay.mblk, kb.tau_max, lay.prm, lay.iprm, lay.N2, lay.M_stack,
            lay.C, lay.l, lay.u, lay.H, lay.g, kb.K, kb.Aeq, kb.perm, elim.Z, elim.x0,
            kb.Hz, kb.gz, kb.Cz, kb.lz, kb.uz, -1)

    def problem(self, robot, contacts, motion, force, index) -> tuple[QpProblem, VariableMap]:
        """The step's (first level's) problem by the build that serves it, and its variables."""
        prob = self.build_compiled(robot, contacts, motion, force, index) if self.compiled else None
        if prob is None:
            lay, lv, terms, k0 = self.prepare(robot, contacts, motion, force)
            prob = self.level(lay, robot, contacts, lv[0], terms, k0, index, lay.n_in0).problem
        assert self.layout is not None  # either build set it
        return prob, self.layout.variables()

    # ------------------------------------------------------------------ general
    def prepare(self, robot, contacts, motion, force):
        """The general build's common part: the levels, the soft tasks' terms, the layout
        with this step's constraint rows; returns (layout, levels, terms, k0)."""
        hard_names = self.config.formulation.hard_tasks
        hard = [t for t in motion if t.name in hard_names]
        soft = [t for t in motion if t.name not in hard_names] if hard else motion
        terms = [t.terms(robot) for t in soft]
        hard_terms = [t.terms(robot) for t in hard]
        lv = levels(self.config, soft, force)
        n_hard = int(sum(tt.J.shape[0] for tt in hard_terms))
        # rows by which the hierarchy keeps the levels above: every task level but the last
        n_hier = 0
        for lt, lf, is_reg in lv:
            if not is_reg:
                n_hier += int(sum(terms[i].J.shape[0] for i in lt) + sum(len(ft.components) for ft in lf))
        path = self.layout.path if self.compiled and self.layout is not None else ""
        lay = self.get_layout(robot, contacts, n_hard, n_hier)
        lay.path = path or "numpy"
        k0 = fill_common(self.config, lay, robot, contacts, hard_terms)
        lay.Nc = None
        lay.kept_f = []
        return lay, lv, terms, k0

    def level(self, lay: Layout, robot, contacts, level, terms, k0, index, n_in: int) -> Level:
        """One level's problem (the general build): its objective in lay.H, lay.g (the
        regularisation level) or a fresh H, g (a hierarchy's task level), the rows of the
        layout up to ``n_in``, reduced to z where the equalities are eliminated."""
        w = self.config.weights
        lt_idx, lf, is_reg = level
        if is_reg:
            regularise(self.config, lay, robot, contacts, k0)
            H, g = lay.H, lay.g
            if self.config.formulation.hierarchy and w.acceleration_energy > 0:
                # alone in its level, the regularisation's scale is free: bring its
                # weights to O(1) so that absolute solver tolerances mean the same
                H *= 1.0 / w.acceleration_energy
                g *= 1.0 / w.acceleration_energy
        else:
            # a pure task level; a Tikhonov term keeps it strictly convex (it would
            # bias the regularisation level's tiny weights, so that level has none)
            H, g = lay.Hp.copy(), lay.gp.copy()
            H.flat[:: lay.n + 1] += LEVEL_TIKHONOV
        add_tasks(lay, H, g, [terms[i] for i in lt_idx], lf, index)
        prob = QpProblem.unchecked(H, g, lay.A, lay.b, lay.C[:n_in], lay.l[:n_in], lay.u[:n_in])
        elim = lay.elim
        if elim is not None:
            if elim.update(lay.A, lay.b):
                lay.eliminated = True
                return Level(elim.reduce(prob), True)
            # dependent equality rows: solve with them kept, as "reduced" does
            penalty(self.config, lay)
            H += lay.Hp
            g += lay.gp
        lay.eliminated = False
        return Level(prob, False)


def compiled_problem(lay: Layout) -> QpProblem:
    """The problem over z that the compiled build wrote into ``lay``'s kernel buffers."""
    kb = lay.kernel
    assert kb is not None  # the compiled build made it
    return QpProblem.unchecked(kb.Hz, kb.gz, kb.A0, kb.b0, kb.Cz, kb.lz, kb.uz)


def _split(contacts, tasks) -> tuple[list, list, dict]:
    """The active motion tasks, the active force tasks of active contacts, and the contacts'
    index (contact id -> position), as the base template splits them."""
    index = {id(c): i for i, c in enumerate(contacts)}
    motion = [t for t in tasks if t.active and t.role == "motion"]
    force = [t for t in tasks if t.active and t.role == "force" and id(t.contact) in index]
    return motion, force, index


def build(robot, contacts, tasks, config: QpConfig | None = None) -> tuple[QpProblem, VariableMap]:
    """The QP of the robot's current state (its first level, for a hierarchy), as the
    controller would solve it, and the map of its variables.

    Args:
        robot: updated at the current state.
        contacts: the active contacts.
        tasks: tasks of either role (the active ones are used).
        config: the configuration (default ``QpConfig()``).

    Returns:
        (problem, variables): ``problem`` over z for the eliminated form (then
        ``variables.expand(z)`` is x = (q̈, f[, τ])), else over x.
    """
    config = QpConfig() if config is None else config
    if not isinstance(config, QpConfig):
        raise ConfigError(f"config must be a QpConfig, got {type(config).__name__}")
    contacts = list(contacts)
    for c in contacts:
        if not isinstance(c, Contact):
            raise ConfigError(f"a contact must be a wbc Contact, got {type(c).__name__} ({c!r})")
    motion, force, index = _split(contacts, list(tasks))
    terms_kernel.warm_up()
    return Builder(config).problem(robot, contacts, motion, force, index)


@register("qp")
class QpController(Controller):
    """QP whole-body controller over (q̈, f); see :mod:`wbc.controllers.qp` for the problem.

    Args:
        config: the configuration (:class:`QpConfig`); or, instead, flat keyword options,
            each a field of one of its groups (``QpConfig.from_options``: ``solver``,
            ``settings``, ``solver_options``, ``raw``; ``formulation``, ``hierarchy``,
            ``hierarchy_tol``, ``hard_tasks``, ``compiled``, ``compiled_terms``; ``acceleration_energy``,
            ``energy``, ``internal_forces``, ``internal_weight``, ``tie_break_weight``,
            ``torque_weight``, ``equality_penalty``, ``force_reference``,
            ``force_reference_weight``; ``cone``, ``friction_margin``, ``torque_limits``,
            ``joint_limits``, ``joint_limit_horizon``, ``screen_torque_rows``; ``hold_steps``).

    Attributes:
        config: the configuration; ``form`` the formulation in use.
        layout: the arrays of the latest step's problem.
        failures: failed steps (the base's count).
    """

    def __init__(self, config: QpConfig | None = None, **options) -> None:
        if config is not None and options:
            raise ConfigError("give either a QpConfig or flat options, not both")
        if config is None:
            config = QpConfig.from_options(**options)
        elif not isinstance(config, QpConfig):
            raise ConfigError(f"config must be a QpConfig, got {type(config).__name__}")
        super().__init__(fallback=config.fallback)
        self.config = config
        #: the formulation in use: a hierarchy keeps the equalities (as "reduced" or "full")
        self.form = config.form
        # the compiled pieces (the build, and those the general build and the variable
        # reduction call) are compiled, or loaded from numba's cache, here: never in the loop
        terms_kernel.warm_up()  # the kernel's pieces and the compiled terms (a cold start says so)
        self._builder = Builder(config)
        # fails here, at construction, on an unknown or uninstalled back-end
        self._solvers = [self._new_solver()]
        self._solver_name = self._solvers[0].name  # (the first level's solver, kept for the object's life)
        #: the raw DAQP solve of the compiled terms' problems, and its torque-row screening
        self._raw = config.solver.raw and config.solver.solver == "daqp-native"
        self._screen = config.limits.screen_torque_rows
        self._index_of: tuple[list, dict] | None = None  # the last step's contacts and their index

    @classmethod
    def from_options(cls, **options) -> QpController:
        """The controller of flat keyword options (see :meth:`QpConfig.from_options`)."""
        return cls(QpConfig.from_options(**options))

    @property
    def layout(self) -> Layout | None:
        return self._builder.layout

    @property
    def _layouts(self) -> dict[tuple, Layout]:
        return self._builder._layouts

    def _new_solver(self):
        s = self.config.solver
        return new_solver(s.solver, s.settings, options=s.solver_options, eliminated=self.form == "eliminated")

    def build(self, robot, contacts, tasks) -> tuple[QpProblem, VariableMap]:
        """:func:`build` with this controller's configuration and layouts."""
        contacts = list(contacts)
        motion, force, index = _split(contacts, list(tasks))
        return self._builder.problem(robot, contacts, motion, force, index)

    def reset(self) -> None:
        for s in self._solvers:
            s.reset()
        for lay in self._builder._layouts.values():  # the raw solve's warm starts
            kb = lay.kernel
            if kb is not None:
                kb.sense[:] = 0
                kb.sense_screened[:] = 0
                kb.screen = False
        super().reset()

    def __repr__(self) -> str:
        f = self.config.formulation
        return (f"QpController(solver={self.config.solver.solver!r}, settings={self.config.solver.settings!r}, "
                f"formulation={f.formulation!r} ({self.form}), hierarchy={f.hierarchy})")

    # ------------------------------------------------------------------ the step
    def _step(self, robot, contacts, motion, force) -> Command:
        t0 = time.perf_counter()
        try:
            return self._solve_step(robot, contacts, motion, force, t0)
        except (np.linalg.LinAlgError, FloatingPointError) as exc:  # a singular factorisation
            raise NumericalFailure(f"numerical error in the QP step: {exc!r}", status="failed",
                                   info={"solver": self._solvers[0].name}) from exc

    def _index(self, contacts: list) -> dict:
        """contact id -> its position in ``contacts``; the last step's where the list is the
        same object (the base template passes the same list while the contacts are the same)."""
        last = self._index_of
        if last is not None and last[0] is contacts:
            return last[1]
        index = {id(c): i for i, c in enumerate(contacts)}
        self._index_of = (contacts, index)
        return index

    def _solve_step(self, robot, contacts, motion, force, t0: float) -> Command:
        b = self._builder
        if self._split_kept and self._raw and b.build_kept(robot, contacts):  # the last step's, over again
            return self._solve_raw(robot, contacts, t0)
        index = self._index(contacts)
        if b.compiled and b.build_compiled_into(robot, contacts, motion, force, index, screen=True):
            lay = b.layout
            assert lay is not None  # the compiled build made the step
            if self._raw and lay.terms == "compiled":
                return self._solve_raw(robot, contacts, t0)
            return self._solve_compiled(robot, contacts, compiled_problem(lay), t0)
        lay, lv, terms, k0 = b.prepare(robot, contacts, motion, force)
        lay.terms = "python"
        t_build = time.perf_counter() - t0
        t_solve = 0.0
        iterations = 0
        sol: Solution | None = None
        x = None
        status = "ok"
        n_in = lay.n_in0
        kept: list[np.ndarray] = []
        done = 0
        extra = None
        for k, level in enumerate(lv):
            tb = time.perf_counter()
            lvl = b.level(lay, robot, contacts, level, terms, k0, index, n_in)
            if len(self._solvers) <= k:
                self._solvers.append(self._new_solver())
            ts = time.perf_counter()
            t_build += ts - tb
            s = self._solvers[k].solve(lvl.problem)
            t_solve += time.perf_counter() - ts
            if lvl.eliminated and s.found:
                tb = time.perf_counter()
                s.x = lay.elim.expand(s.x)
                t_build += time.perf_counter() - tb
            iterations += max(s.iterations, 0)
            if not s.found:
                if k == 0:
                    self._solve_failed(s, iterations, t_build, t_solve, lay.path)
                status = "degraded"
                extra = {"levels_solved": done, "level_failure": (k, s.status)}
                break
            sol, x = s, s.x
            done = k + 1
            if not level[2]:
                # keep this level's task accelerations (and forces) at their optimum below
                tb = time.perf_counter()
                n_in = lay.n_in0 + keep_rows(self.config, lay, kept, [terms[i] for i in level[0]], level[1],
                                             index, x)
                t_build += time.perf_counter() - tb
        assert sol is not None  # level 0 was solved (else _solve_failed raised)
        tau = lay.K @ x
        if not lay.full:
            tau += k0
        return self._command(lay, contacts, x, tau, sol, iterations, len(lv), status, t_build, t_solve, extra)

    def _solve_raw(self, robot, contacts, t0: float) -> Command:
        """Solve the compiled terms' problem by raw DAQP calls on the layout's buffers (the
        torque rows left out where the previous step's torques were far from their limits,
        and solved again with every row if the solution violates one); a failed solve goes
        the general way (:meth:`_solve_compiled`: every row, the solver's own statuses)."""
        lay = self._builder.layout
        assert lay is not None and lay.kernel is not None  # the compiled build made the step
        kb, tab = lay.kernel, lay.kernel.table
        assert tab is not None  # its compiled terms
        ts = time.perf_counter()
        screened = kb.screened
        flag, iterations, ratio, active = self._raw_solve(robot, lay, kb, screened)
        resolved = False
        if screened and ratio > 1.0:  # the relaxed solution violates a torque limit
            resolved = True
            tab.complete(lay.r_tau, lay.n_in)
            flag, it, ratio, active = self._raw_solve(robot, lay, kb, False)
            iterations += it
        if not (flag == 1 or flag == 2) or not math.isfinite(ratio):
            if screened and not resolved:
                tab.complete(lay.r_tau, lay.n_in)  # the problem with every row, for the general way
            kb.sense[:] = 0
            kb.sense_screened[:] = 0
            kb.screen = False
            return self._solve_compiled(robot, contacts, compiled_problem(lay), t0)
        kb.screen = self._screen and lay.n_tau > 0 and lay.n_jl == 0 and ratio < SCREEN_RATIO
        t_solve = time.perf_counter() - ts
        return self._made_command(lay, kb.x, kb.tau.copy(), "solved", active, iterations, 1, "ok", ts - t0, t_solve,
                                  {"torque_rows": "resolved" if resolved else ("screened" if screened else "all")})

    def _raw_solve(self, robot, lay: Layout, kb, screened: bool) -> tuple[int, int, float, int]:
        """One raw solve (every row, or those before the torque rows), then x, τ and the warm start
        (:func:`.terms.finish`; a direct call in compiled code with it, :func:`.terms.solve_finish`):
        (exit flag, iterations, the torques' largest ratio to their limits (NaN: none), active rows)."""
        call = kb.raw_calls[screened] or self._raw_call(kb, screened)
        solved = kb.solved[screened]
        if solved is not None:
            return solve_finish(call.at_address, kb.table.at, solved[1], robot.nle, lay.n_in0)
        flag, iterations = call()
        if not (flag == 1 or flag == 2):
            return flag, iterations, math.nan, 0
        ratio = terms_kernel.finish(kb.table.at, call.x, call.lam, robot.nle, kb.x, kb.tau, kb.rows[screened][3])
        return flag, iterations, ratio, terms_kernel.count_active(call.lam, lay.n_in0, ACTIVE_TOL)

    def _raw_call(self, kb, screened: bool):
        """The raw solve of the layout's buffers (every row, or those before the torque rows),
        bound to them on first use (``DaqpSolver.raw_call``); for a direct call, the table of
        its fixed buffers' addresses that :func:`.terms.finish_at` reads."""
        call = kb.raw_calls[screened]
        if call is None:
            call = kb.raw_calls[screened] = self._solvers[0].raw_call(kb.Hz, kb.gz, *kb.rows[screened])
            if isinstance(call, DaqpCall):  # fixed x and λ: the expansion reads them by address
                sense = kb.rows[screened][3]
                solved = np.array([_address(call.x), _address(call.lam), _address(kb.x), _address(kb.tau),
                                   sense.__array_interface__["data"][0], sense.size], dtype=np.int64)
                kb.solved[screened] = (solved, _address(solved))
        return call

    def _solve_compiled(self, robot, contacts, prob: QpProblem, t0: float) -> Command:
        """Solve and expand the compiled build's problem."""
        lay = self._builder.layout
        # build_compiled made this step's problem in it, over the eliminated form's z
        assert lay is not None and lay.elim is not None and lay.kernel is not None
        ts = time.perf_counter()
        s = self._solvers[0].solve(prob)
        t_solve = time.perf_counter() - ts
        if not s.found:
            self._solve_failed(s, s.iterations, ts - t0, t_solve, lay.path)
        tb = time.perf_counter()
        x = lay.elim.expand(s.x)
        tau = lay.kernel.K @ x
        tau += robot.nle[lay.nb :]
        t_build = ts - t0 + time.perf_counter() - tb
        return self._command(lay, contacts, x, tau, s, max(s.iterations, 0), 1, "ok", t_build, t_solve)

    def _command(self, lay: Layout, contacts, x, tau, sol: Solution, iterations: int, n_levels: int, status: str,
                 t_build: float, t_solve: float, extra: dict | None = None) -> Command:
        """The command of a step solved by a solver object (its multipliers give the active rows)."""
        z = sol.z
        active = int(np.count_nonzero(np.abs(z[: lay.n_in0]) > ACTIVE_TOL)) if z is not None else -1
        return self._made_command(lay, x, tau, sol.status, active, iterations, n_levels, status, t_build, t_solve,
                                  extra)

    def _made_command(self, lay: Layout, x, tau, solve_status: str, active: int, iterations: int, n_levels: int,
                      status: str, t_build: float, t_solve: float, extra: dict | None = None) -> Command:
        """The command of a solved step (x = (q̈, f, ...), τ), its diagnostics in ``info``: q̈
        and the wrenches are views of one copy of x (the command's own)."""
        x = x.copy()
        info = {"solver": self._solver_name, "iterations": iterations, "solve_status": solve_status,
                "levels": n_levels, "active_rows": active, "failures": self.failures, "path": lay.path,
                "terms": lay.terms}
        if extra:
            info.update(extra)
        wrenches = [x[s] for s in lay.wrench_slices]
        return Command(tau, x[: lay.nv], wrenches, status, {"build": t_build, "solve": t_solve}, info)

    def _solve_failed(self, s: Solution, iterations: int, t_build: float, t_solve: float, path: str) -> NoReturn:
        """Raise the failure of a step whose (first) solve found no solution."""
        status = "infeasible" if s.status == "infeasible" else "failed"
        raise NumericalFailure(f"the QP solve found no solution ({s.status})", status=status,
                               info={"solver": self._solvers[0].name, "solve_status": s.status,
                                     "iterations": iterations, "path": path},
                               timings={"build": t_build, "solve": t_solve})


__all__ = ["DEFAULT_KW", "DEFAULT_OPTIONS", "DEFAULT_OPTIONS_ELIMINATED", "Builder", "QpController", "build",
           "new_solver"]
