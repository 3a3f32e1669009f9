"""The QP build: one step's model terms into the QP of :mod:`wbc.controllers.qp`.

:class:`Builder` makes its layout, rows, costs and the hierarchy's levels: by the compiled
build (``kernel``, with the built-in tasks' and contacts' terms compiled: ``terms``, ``table``)
where the configuration and the step allow, else by the general (numpy) build; and, where the
last step's objects come again unchanged, only its per-step part (:meth:`Builder.build_kept`).
The public :func:`build` returns the first level's problem and its
:class:`~.layout.VariableMap`; :func:`new_solver` makes a back-end as the controller does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...contacts import Contact
from ...errors import ConfigError
from ...linalg import LEVEL_TIKHONOV
from ...solvers import QpProblem, make_solver
from . import kernel
from . import terms as terms_kernel
from .config import QpConfig
from .costs import add_tasks, regularise
from .hierarchy import levels
from .layout import KernelBuffers, Layout, VariableMap, contact_key
from .rows import fill_common, fz_bounds, joint_limit_bounds, penalty
from .table import TermsTable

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


def split_tasks(contacts, tasks) -> tuple[list, list, dict]:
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
    motion, force, index = split_tasks(contacts, list(tasks))
    terms_kernel.warm_up()
    return Builder(config).problem(robot, contacts, motion, force, index)


__all__ = ["DEFAULT_KW", "DEFAULT_OPTIONS", "DEFAULT_OPTIONS_ELIMINATED", "Builder", "Level", "build",
           "compiled_problem", "new_solver", "split_tasks"]
