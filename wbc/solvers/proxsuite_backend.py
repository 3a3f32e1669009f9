"""The native dense ProxQP back-end (``"proxsuite"``)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..errors import ConfigError, UnknownNameError
from .problem import QpProblem, Solution
from .settings import _settings


class ProxsuiteSolver:
    """Native dense ProxQP, one object per problem size, warm-started and reused.

    Args:
        settings: a :data:`SETTINGS` group name or a dict of its keys.
        options: raw proxsuite settings (attribute names of ``proxqp.Settings``).
        warm_start: start each solve from the previous result of the same size.
        update_preconditioner: recompute the Ruiz equilibration at every update (False:
            keep the one computed at the object's first solve; the problems of one
            contact set differ little from step to step).
        backend: dense back-end ``"automatic"``, ``"primal_dual_ldlt"``, ``"primal_ldlt"``.
        precondition: compute proxsuite's Ruiz equilibration at a new object's first solve
            (and apply it at every update). Off, each update skips that scaling: measured 30 %
            faster on the QP controller's problems at the same accuracy.
    """

    name = "proxsuite"

    def __init__(self, settings: str | dict | None = "default", *, options: dict | None = None,
                 warm_start: bool = True, update_preconditioner: bool = False,
                 backend: str = "automatic", cache_size: int = 8, precondition: bool = True) -> None:
        from proxsuite import proxqp

        self._proxqp = proxqp
        self.settings = _settings(settings)
        self.options = dict(options or {})
        self.warm_start = bool(warm_start)
        self.update_preconditioner = bool(update_preconditioner) and bool(precondition)
        self.precondition = bool(precondition)
        backends = {
            "automatic": proxqp.dense.DenseBackend.Automatic,
            "primal_dual_ldlt": proxqp.dense.DenseBackend.PrimalDualLDLT,
            "primal_ldlt": proxqp.dense.DenseBackend.PrimalLDLT,
        }
        if backend not in backends:
            raise UnknownNameError("proxsuite dense backend", backend, backends)
        self._backend = backends[backend]
        self.cache_size = int(cache_size)
        self._qps: dict[tuple[int, int, int], Any] = {}  # proxqp.dense.QP objects (untyped module)
        self._cold: set[tuple[int, int, int]] = set()
        #: objects created so far (a test and the benchmark read it)
        self.created = 0
        self._status = {
            proxqp.QPSolverOutput.PROXQP_SOLVED: "solved",
            proxqp.QPSolverOutput.PROXQP_MAX_ITER_REACHED: "max_iter",
            proxqp.QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE: "infeasible",
            proxqp.QPSolverOutput.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE: "infeasible",
            proxqp.QPSolverOutput.PROXQP_DUAL_INFEASIBLE: "failed",
            proxqp.QPSolverOutput.PROXQP_NOT_RUN: "failed",
        }

    def _new(self, key: tuple[int, int, int]):
        proxqp = self._proxqp
        n, n_eq, n_in = key
        qp = proxqp.dense.QP(n, n_eq, n_in, False, proxqp.dense.HessianType.Dense, self._backend)
        s = qp.settings
        s.eps_abs = float(self.settings["eps_abs"])
        s.eps_rel = float(self.settings["eps_rel"])
        s.max_iter = int(self.settings["max_iter"])
        s.verbose = False
        s.compute_timings = False
        for k, v in self.options.items():
            if not hasattr(s, k):
                raise ConfigError(f"proxsuite has no setting {k!r}")
            setattr(s, k, v)
        if len(self._qps) >= self.cache_size:
            self._qps.pop(next(iter(self._qps)))
        self.created += 1
        return qp

    def reset(self) -> None:
        """Forget every solver object (the next solve of each size starts cold)."""
        self._qps.clear()
        self._cold.clear()

    def solve(self, p: QpProblem, x0: np.ndarray | None = None) -> Solution:
        proxqp = self._proxqp
        key = (p.n, p.n_eq, p.n_in)
        t0 = time.perf_counter()
        try:
            qp = self._qps.get(key)
            C, l, u = p.C, p.l, p.u
            if qp is None:
                qp = self._new(key)
                qp.settings.initial_guess = proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
                qp.init(p.H, p.g, p.A, p.b, C, l, u, self.precondition)
                self._qps[key] = qp
                qp.solve()
            else:
                warm = self.warm_start and key not in self._cold
                qp.settings.initial_guess = (
                    proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
                    if warm
                    else proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
                )
                qp.update(p.H, p.g, p.A, p.b, C, l, u, self.update_preconditioner)
                qp.solve()
            res = qp.results
            status = self._status.get(res.info.status, "failed")
            x = res.x
            if status == "solved" and not np.all(np.isfinite(x)):
                status = "failed"
        except Exception as exc:  # a back-end error is data too
            self._qps.pop(key, None)
            return Solution(False, None, "failed", -1, time.perf_counter() - t0, self.name, extras={"error": repr(exc)})
        dt = time.perf_counter() - t0
        found = status == "solved"
        if found:
            self._cold.discard(key)
        else:
            self._cold.add(key)  # a failed result is no start for the next step
        return Solution(found, x.copy() if found else None, status, int(res.info.iter), dt, self.name,
                        z=res.z.copy() if found else None)


__all__ = ["ProxsuiteSolver"]
