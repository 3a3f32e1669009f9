"""Any solver of qpsolvers, by name (``"daqp"``, ``"osqp"``, ..., ``"qpsolvers:<name>"``)."""

from __future__ import annotations

import time
import warnings

import numpy as np

from .problem import QpProblem, Solution
from .settings import OPTION_NAMES, _settings

#: The back-ends wbc names directly (beside ``qpsolvers:<name>``).
QPSOLVERS_NAMES = ("daqp", "osqp", "quadprog", "clarabel", "proxqp")

#: Solvers qpsolvers 4 can drive when installed (for the install hint).
QPSOLVERS_KNOWN = (
    "clarabel", "copt", "cvxopt", "daqp", "ecos", "gurobi", "highs", "hpipm", "jaxopt_osqp", "kvxopt",
    "mosek", "nppro", "osqp", "pdhcg", "piqp", "proxqp", "pyqpmad", "qpalm", "qpax", "qpoases",
    "qpswift", "qtqp", "quadprog", "scs", "sip",
)



class QpsolversSolver:
    """Any solver of qpsolvers, by name, warm-started with the previous x where supported.

    ``l <= C x <= u`` becomes the one-sided ``G x <= h`` of qpsolvers (finite rows only).
    """

    def __init__(self, name: str, settings: str | dict | None = "default", *, options: dict | None = None,
                 warm_start: bool = True) -> None:
        import qpsolvers

        self._qpsolvers = qpsolvers
        self.solver = name
        self.name = name if name in QPSOLVERS_NAMES else f"qpsolvers:{name}"
        self.settings = _settings(settings)
        conv = OPTION_NAMES.get(name)
        self.options = conv(self.settings) if conv else {}
        self.options.update(options or {})
        self.warm_start = bool(warm_start)
        self._x: dict[int, np.ndarray] = {}
        self.created = 1

    def reset(self) -> None:
        self._x.clear()

    def solve(self, p: QpProblem, x0: np.ndarray | None = None) -> Solution:
        qs = self._qpsolvers
        t0 = time.perf_counter()
        up = np.isfinite(p.u)
        lo = np.isfinite(p.l)
        G = np.vstack([p.C[up], -p.C[lo]])
        h = np.concatenate([p.u[up], -p.l[lo]])
        prob = qs.Problem(p.H, p.g, G if G.shape[0] else None, h if G.shape[0] else None,
                          p.A if p.n_eq else None, p.b if p.n_eq else None)
        init = x0 if x0 is not None else (self._x.get(p.n) if self.warm_start else None)
        status = "failed"
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                sol = qs.solve_problem(prob, solver=self.solver, initvals=init, **self.options)
            found = bool(sol.found) and sol.x is not None and bool(np.all(np.isfinite(sol.x)))
            status = "solved" if found else self._why(sol)
        except Exception as exc:  # qpsolvers and the back-ends raise several types
            msg = str(exc).lower()
            status = "infeasible" if ("inconsistent" in msg or "infeasible" in msg) else "failed"
            return Solution(False, None, status, -1, time.perf_counter() - t0, self.name, extras={"error": repr(exc)})
        dt = time.perf_counter() - t0
        it = self._iterations(sol)
        if not found:
            self._x.pop(p.n, None)
            return Solution(False, None, status, it, dt, self.name)
        x = np.asarray(sol.x, float)
        self._x[p.n] = x
        z = None
        if sol.z is not None and len(sol.z) == G.shape[0]:
            z = np.zeros(p.n_in)
            nu = int(up.sum())
            z[up] += sol.z[:nu]
            z[lo] -= sol.z[nu:]
        return Solution(True, x, "solved", it, dt, self.name, z=z)

    @staticmethod
    def _iterations(sol) -> int:
        info = sol.extras.get("info") if sol.extras else None
        for attr in ("iter", "iterations"):
            if info is not None and hasattr(info, attr):
                return int(getattr(info, attr))
        return -1

    @staticmethod
    def _why(sol) -> str:
        text = " ".join(str(v) for v in (sol.extras or {}).values()).lower()
        info = (sol.extras or {}).get("info")
        if info is not None:
            text += " " + str(getattr(info, "status", "")).lower()
        if "infeasible" in text and "dual" not in text:
            return "infeasible"
        if "max" in text and "iter" in text:
            return "max_iter"
        return "failed"


__all__ = ["QPSOLVERS_KNOWN", "QPSOLVERS_NAMES", "QpsolversSolver"]
