"""The QP controller: a build (:class:`~.builder.Builder`), a solve, a command.

:class:`QpController` is the base template's ``_step``: build (:mod:`.builder`), solve with
the configured back-end (one object per level, warm-started; the compiled build's problem by
raw DAQP calls on its buffers), expand, command. A failed or infeasible solve, a singular
factorisation or a floating-point error of the step raises
:class:`~wbc.controllers.base.NumericalFailure`, which the base turns into the shared
fallback (hold, then gravity compensation); a failed lower level of a hierarchy keeps the
levels above (status ``"degraded"``). ``cmd.info["path"]`` names the build that made the
step: ``"compiled"``, ``"numpy"``, or ``"numpy:declined-dependent-rows"`` (the compiled
build declined a step whose equality rows are dependent; the general build keeps them).
"""

from __future__ import annotations

import math
import time
from typing import NoReturn

import numpy as np

from ...errors import ConfigError
from ...solvers import QpProblem, Solution
from ...solvers.daqp_backend import DaqpCall
from ..base import Command, Controller, NumericalFailure, register
from . import terms as terms_kernel
from .builder import Builder, compiled_problem, new_solver, split_tasks
from .config import ACTIVE_TOL, SCREEN_RATIO, QpConfig
from .hierarchy import keep_rows
from .layout import Layout, VariableMap
from .table import _address
from .terms import solve_finish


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
        motion, force, index = split_tasks(contacts, list(tasks))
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


__all__ = ["QpController"]
