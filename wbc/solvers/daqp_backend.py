"""The native DAQP back-end (``"daqp-native"``), and a direct call of DAQP's C solver on fixed
buffers (:class:`DaqpCall`).

``daqp.solve`` wraps one C call, ``daqp_quadprog(result, problem, settings)``, in some 10 µs of
Python: typed memoryviews of its six arguments, fresh x and λ arrays, a settings struct of its
keyword defaults, an info dict. Where the arrays are the same at every call (the QP controller's
raw solve), :class:`DaqpCall` makes the three structs once, pointing at those arrays and at its
own x and λ, and each solve is one ctypes call into the library ``daqp`` itself loaded: the same
C function on the same data and settings, so the same x, λ, exit flag and iterations, bit for bit
(tests/test_solvers.py). Compiled code makes the same call by the addresses in ``DaqpCall.at``
(the QP controller's raw solve: ``wbc.controllers.qp.terms.solve_finish``).
The structs' layout is DAQP's own and version-specific: the direct call
is made only for the versions whose layout was checked (:data:`DIRECT_VERSIONS`; the settings
struct is filled by the library's ``daqp_default_settings``, then the two options the controller
sets are written at their offsets); any other version, or another option, takes ``daqp.solve``
on the same buffers (:class:`_WrappedCall`).
"""

from __future__ import annotations

import ctypes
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

    def raw_call(self, H: np.ndarray, g: np.ndarray, C: np.ndarray, bu: np.ndarray, bl: np.ndarray,
                 sense: np.ndarray) -> DaqpCall | _WrappedCall:
        """A solve of :meth:`solve_raw`'s problem on these arrays, bound to them once: called with
        no argument, it returns (exit flag, iterations) and leaves x and λ in its ``x``, ``lam``.
        The direct C call (:class:`DaqpCall`) where this DAQP version's structs are known and
        every option is one it sets, else ``daqp.solve`` (the same results)."""
        functions = _direct_functions()
        if functions is not None and all(k in _SETTINGS for k in self.options):
            return DaqpCall(functions, self.options, H, g, C, bu, bl, sense)
        return _WrappedCall(self, H, g, C, bu, bl, sense)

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


#: daqp versions whose C structs' layout :class:`DaqpCall` was checked against (their
#: ``daqp.solve`` defaults equal to ``daqp_default_settings``' values, field by field)
DIRECT_VERSIONS = ("0.11.",)
#: DAQPSettings: byte offset and ctypes type of the options the direct call may set
_SETTINGS: dict[str, tuple[int, type[ctypes.c_double] | type[ctypes.c_int]]] = {
    "primal_tol": (0, ctypes.c_double), "dual_tol": (8, ctypes.c_double), "zero_tol": (16, ctypes.c_double),
    "pivot_tol": (24, ctypes.c_double), "progress_tol": (32, ctypes.c_double), "cycle_tol": (40, ctypes.c_int),
    "iter_limit": (44, ctypes.c_int), "fval_bound": (48, ctypes.c_double)}
_STRUCT_BYTES = 256  # room for each struct (DAQP 0.11: problem 80, settings 136, result 64 bytes)
_library: list = []  # [daqp_quadprog, daqp_default_settings] once loaded, [None] where not available


def _direct_functions():
    """DAQP's ``daqp_quadprog`` and ``daqp_default_settings`` from the library the ``daqp``
    module loaded, or None where its version is not one of :data:`DIRECT_VERSIONS`."""
    if not _library:
        import importlib.metadata

        import daqp

        version = importlib.metadata.version("daqp")
        if version.startswith(DIRECT_VERSIONS):
            lib = ctypes.PyDLL(daqp.__file__)  # the module's own library; the GIL kept (a µs-long call)
            quadprog, defaults = lib.daqp_quadprog, lib.daqp_default_settings
            quadprog.argtypes = (ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p)
            quadprog.restype = None
            defaults.argtypes = (ctypes.c_void_p,)
            defaults.restype = None
            _library[:] = [(quadprog, defaults)]
        else:
            _library[:] = [None]
    return _library[0]


class DaqpCall:
    """min ½ xᵀHx + gᵀx, bl <= C x <= bu on fixed arrays, by one direct call of DAQP's C
    ``daqp_quadprog`` per solve (see the module docstring).

    The arrays are read at every call (their values may change in place, never their shapes or
    memory); ``sense`` (intc, one per row) is DAQP's warm start, as for ``daqp.solve``.
    Attributes: ``x`` (n,) and ``lam`` (m,), this object's own, overwritten by each call.
    """

    def __init__(self, functions, options: dict, H: np.ndarray, g: np.ndarray, C: np.ndarray, bu: np.ndarray,
                 bl: np.ndarray, sense: np.ndarray) -> None:
        quadprog, defaults = functions
        n, m = H.shape[0], C.shape[0]
        for a, dtype in ((H, np.float64), (g, np.float64), (C, np.float64), (bu, np.float64), (bl, np.float64),
                         (sense, np.intc)):
            if a.dtype != dtype or not a.flags.c_contiguous:
                raise TypeError(f"DaqpCall needs C-contiguous {np.dtype(dtype).name} arrays")
        if H.shape != (n, n) or g.shape != (n,) or C.shape != (m, n) or bu.shape != (m,) or bl.shape != (m,) \
                or sense.shape != (m,):
            raise ValueError("DaqpCall: the arrays' shapes do not make one problem")
        self.x, self.lam = np.zeros(n), np.zeros(m)
        self._settings = (ctypes.c_ubyte * _STRUCT_BYTES)()
        defaults(ctypes.addressof(self._settings))
        for k, v in options.items():
            at, ctype = _SETTINGS[k]
            ctype.from_buffer(self._settings, at).value = v
        # DAQPProblem: n, m, ms (ints), H, f, A, bupper, blower, sense, break_points (pointers), nh,
        # problem_type (ints); no simple bounds, no hierarchy, a QP
        self._problem = np.zeros(_STRUCT_BYTES // 8, dtype=np.int64)
        self._problem.view(np.int32)[:3] = (n, m, 0)
        self._problem[2:8] = [a.ctypes.data for a in (H, g, C, bu, bl, sense)]
        # DAQPResult: x, lam (pointers), fval, soft_slack (doubles), exitflag, iter, nodes (ints), ...
        self._result = np.zeros(_STRUCT_BYTES // 8, dtype=np.int64)
        self._result[:2] = self.x.ctypes.data, self.lam.ctypes.data
        self._flags = self._result.view(np.int32)  # exitflag at [8], iter at [9]
        self._keep = (H, g, C, bu, bl, sense)  # the memory the problem struct points into
        self._call = quadprog
        self._args = (self._result.ctypes.data, self._problem.ctypes.data, ctypes.addressof(self._settings))
        #: the call for compiled code: (address of ``daqp_quadprog``, of the result, problem and settings
        #: structs), int64; the exit flag and iterations are then int32 number 8 and 9 at the result's
        #: address (``__call__`` reads them there too)
        self.at = np.array([ctypes.cast(quadprog, ctypes.c_void_p).value, *self._args], dtype=np.int64)
        self.at_address = int(self.at.ctypes.data)

    def __call__(self) -> tuple[int, int]:
        """One solve; (DAQP's exit flag, iterations); x and λ in :attr:`x`, :attr:`lam`."""
        self._call(*self._args)
        f = self._flags
        return int(f[8]), int(f[9])


class _WrappedCall:
    """:class:`DaqpCall`'s interface by ``daqp.solve`` (another DAQP version, or an option the
    direct call does not set)."""

    def __init__(self, solver: DaqpSolver, H, g, C, bu, bl, sense) -> None:
        self._solver, self._arrays = solver, (H, g, C, bu, bl, sense)
        self.x, self.lam = np.zeros(H.shape[0]), np.zeros(C.shape[0])

    def __call__(self) -> tuple[int, int]:
        self.x, flag, self.lam, iterations = self._solver.solve_raw(*self._arrays)
        return flag, iterations


__all__ = ["DIRECT_VERSIONS", "DaqpCall", "DaqpSolver"]
