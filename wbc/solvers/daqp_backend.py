"""The native DAQP back-end (``"daqp-native"``)."""

from __future__ import annotations

import math
import time
from ctypes import c_int

import numpy as np

from .problem import QpProblem, Solution
from .settings import _daqp_options, _settings


class DaqpSolver:
    """Native DAQP (a dual active-set method, exact up to rounding), warm-started: each
    solve starts from the active set of the previous solve of the same size.

    One call of ``daqp.solve`` per problem, with per-size buffers for the stacked rows and
    the previous active set (passed as DAQP's ``sense`` flags: active at the upper or the
    lower bound). Measured on the QP controller's problems, this one-shot call takes 50 µs
    where ``daqp.Model.update`` + ``solve`` on the same problem take 70 µs. Equalities
    become rows of sense 5; infinite bounds become ±1e30. H must be positive definite (the
    QP controller's is).
    """

    name = "daqp-native"
    _BIG = 1e30
    _STATUS = {1: "solved", 2: "solved", -1: "infeasible", -4: "max_iter"}
    _ACTIVE_UPPER, _ACTIVE_LOWER, _EQUALITY = 1, 3, 5

    def __init__(self, settings: str | dict | None = "default", *, options: dict | None = None,
                 warm_start: bool = True, cache_size: int = 8) -> None:
        import daqp

        self._solve = daqp.solve
        self.settings = _settings(settings)
        self.options = _daqp_options(self.settings)
        self.options.update(options or {})
        self.warm_start = bool(warm_start)
        self.cache_size = int(cache_size)
        self._entries: dict[tuple[int, int, int], list] = {}
        self.created = 0

    def reset(self) -> None:
        self._entries.clear()

    def solve_raw(self, H: np.ndarray, g: np.ndarray, C: np.ndarray, bu: np.ndarray, bl: np.ndarray,
                  sense: np.ndarray) -> tuple[np.ndarray, int, np.ndarray, int]:
        """One ``daqp.solve`` of min ½ xᵀHx + gᵀx, bl <= C x <= bu on the caller's arrays,
        nothing copied or checked: the bounds finite (±1e30 for none), ``sense`` (int32,
        one per row) the warm start, kept by the caller (``reset`` counts in ``resets``, so
        that a caller forgets its own). Returns (x, exit flag, multipliers, iterations)."""
        x, _, flag, info = self._solve(H, g, C, bu, bl, sense, **self.options)
        return x, flag, info["lam"], info["iterations"]

    def solve(self, p: QpProblem, x0: np.ndarray | None = None) -> Solution:
        key = (p.n, p.n_eq, p.n_in)
        t0 = time.perf_counter()
        ne, m = p.n_eq, p.n_eq + p.n_in
        try:
            entry = self._entries.get(key)
            if entry is None:
                sense = np.zeros(m, dtype=c_int)
                sense[:ne] = self._EQUALITY
                entry = [np.empty((m, p.n)), np.empty(m), np.empty(m), sense]
                if len(self._entries) >= self.cache_size:
                    self._entries.pop(next(iter(self._entries)))
                self._entries[key] = entry
                self.created += 1
            M, bu, bl, sense = entry
            if ne:
                M[:ne] = p.A
                M[ne:] = p.C
                bu[:ne] = p.b
                bl[:ne] = p.b
                A_rows = M
            else:
                A_rows = p.C  # no stacking to do
            np.minimum(p.u, self._BIG, out=bu[ne:])
            np.maximum(p.l, -self._BIG, out=bl[ne:])
            x, _, flag, info = self._solve(p.H, p.g, A_rows, bu, bl, sense, **self.options)
        except Exception as exc:
            self._entries.pop(key, None)
            return Solution(False, None, "failed", -1, time.perf_counter() - t0, self.name, extras={"error": repr(exc)})
        status = self._STATUS.get(flag, "failed")
        x = np.asarray(x, float)
        if status == "solved" and not math.isfinite(x.sum()):
            status = "failed"
        if status != "solved":
            self._entries.pop(key, None)  # restart from scratch: no stale active set
            return Solution(False, None, status, int(info.get("iterations", -1)), time.perf_counter() - t0, self.name)
        z = np.asarray(info["lam"], float)[ne:]
        if self.warm_start:  # the next solve of this size starts from this active set
            s_in = sense[ne:]
            if z.any():
                s_in.fill(0)
                s_in[z > 0] = self._ACTIVE_UPPER
                s_in[z < 0] = self._ACTIVE_LOWER
            elif s_in.any():
                s_in.fill(0)
        return Solution(True, x, "solved", info["iterations"], time.perf_counter() - t0, self.name, z=z)


__all__ = ["DaqpSolver"]
