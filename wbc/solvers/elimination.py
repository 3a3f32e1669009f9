"""Variable reduction of an equality-constrained QP (see :class:`EqualityElimination`).

The reduction itself is one compiled function, :func:`lu_reduce` (numba: LAPACK's ``getrf``
factorisation and the triangular solves written as loops), which plain Python
(``EqualityElimination.update``) and compiled code (the QP controller's build) both call.
Compiled on first use, then cached on disk by numba beside this module.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..errors import ConfigError
from ..linalg import PIVOT_RTOL
from ..linalg_compiled import lower_solve_inplace, unit_upper_solve_inplace
from .problem import QpProblem

#: default pivot threshold (``wbc.linalg.PIVOT_RTOL``)
PIVOT_TOL = PIVOT_RTOL


@njit(cache=True)
def lu_reduce(Aeq, b, pivot_tol, ipiv, perm, Z, x0, Zb, x0b):  # pragma: no cover - compiled
    """Z, x₀ of {x : A x = b}, A = ``Aeq`` (ne, n) factorised in place; False if A's rows are
    (numerically) dependent. Also Zb = Z[basic] (ne, k) and x0b = x₀[basic], the basic
    variables being perm[:ne] and the free ones perm[ne:] (Z[free] = I). The one
    implementation of the reduction: :meth:`EqualityElimination.update` and the QP
    controller's compiled build both call it.

    Aᵀ (n, ne) is factorised as LAPACK's ``getrf`` does (right-looking LU with partial pivoting
    over the variables, the first largest pivot, |L| <= 1; ``ipiv`` its 1-based interchanges),
    by loops: A's rows are Aᵀ's columns, so each update runs along a row of ``Aeq``, and at these
    sizes (18 × 50) the loops cost a third of the LAPACK calls. For y = x[perm] = (y₁, y₂),
    A x = b  ⇔  Lᵀ y = U⁻ᵀ b  ⇔  y₁ = L₁⁻ᵀ U⁻ᵀ b − L₁⁻ᵀ L₂ᵀ y₂."""
    ne, n = Aeq.shape
    k = n - ne
    for i in range(n):
        perm[i] = i
    for c in range(ne):
        p, big = c, abs(Aeq[c, c])
        for i in range(n - c - 1):  # the pivot: the first largest |Aᵀ[i, c]|, i >= c
            a = abs(Aeq[c, c + 1 + i])
            if a > big:
                p, big = c + 1 + i, a
        ipiv[c] = p + 1
        if p != c:  # Aᵀ's rows c and p (every column, as getrf's interchanges)
            for j in range(ne):
                Aeq[j, c], Aeq[j, p] = Aeq[j, p], Aeq[j, c]
            perm[c], perm[p] = perm[p], perm[c]
        if not big > 0.0:  # a zero column (or NaN): dependent rows
            return False
        r = 1.0 / Aeq[c, c]
        for i in range(n - c - 1):  # L's column c
            Aeq[c, c + 1 + i] *= r
        for j in range(ne - c - 1):  # the trailing block: Aᵀ[i, j] −= L[i, c] U[c, j]
            u = Aeq[c + 1 + j, c]
            if u != 0.0:
                for i in range(n - c - 1):
                    Aeq[c + 1 + j, c + 1 + i] -= Aeq[c, c + 1 + i] * u
    dmax, dmin = 0.0, np.inf
    for j in range(ne):
        d = abs(Aeq[j, j])
        dmax, dmin = max(dmax, d), min(dmin, d)
    if not dmin > pivot_tol * dmax:  # also NaN
        return False
    # Zb = −L₁⁻ᵀ L₂ᵀ: L₁ᵀ (upper, unit) is Aeq's strict upper triangle, L₂ᵀ its last k columns
    for i in range(ne):
        for c in range(k):
            Zb[i, c] = -Aeq[i, ne + c]
    unit_upper_solve_inplace(Aeq, Zb)
    # x0b = L₁⁻ᵀ U⁻ᵀ b: Uᵀ (lower) is Aeq's lower triangle
    for i in range(ne):
        x0b[i] = b[i]
    lower_solve_inplace(Aeq, x0b)
    unit_upper_solve_inplace(Aeq, x0b.reshape((ne, 1)))
    Z[:] = 0.0
    x0[:] = 0.0
    for c in range(k):
        Z[perm[ne + c], c] = 1.0
    for i in range(ne):
        r = perm[i]
        for c in range(k):
            Z[r, c] = Zb[i, c]
        x0[r] = x0b[i]
    return True


class EqualityElimination:
    """The null-space form of an equality-constrained QP, by variable reduction.

    {x : A x = b} = {x₀ + Z z}: the basic variables x_B (one per equality row) are solved
    for from the others, x_B = B⁻¹(b − N x_N), so Z = [−B⁻¹N; I] in the order (x_B, x_N)
    and x₀ = [B⁻¹b; 0] (Nocedal & Wright, Numerical Optimization, section 15.3). The QP
    becomes one over z with inequalities only:

        min ½ zᵀ(ZᵀHZ)z + (Zᵀ(g + H x₀))ᵀz   s.t.  l − C x₀ <= (C Z) z <= u − C x₀

    The basic variables are picked at every update by LU with partial pivoting of Aᵀ
    (as LAPACK's ``getrf``), so they follow the configuration; Z's identity rows are rewritten
    only when the pick changes. ``update`` returns False when A has (numerically) dependent
    rows (a pivot below ``pivot_tol`` × the largest); the caller then solves with the
    equalities kept.
    """

    def __init__(self, n: int, n_eq: int, *, pivot_tol: float = PIVOT_TOL) -> None:
        if not 0 <= n_eq <= n:
            raise ConfigError(f"need 0 <= n_eq <= n, got n_eq = {n_eq}, n = {n}")
        self.n, self.n_eq, self.k = n, n_eq, n - n_eq
        self.pivot_tol = float(pivot_tol)
        self._key: bytes | None = None
        self.Z = np.zeros((n, self.k))
        self.x0 = np.zeros(n)
        self.basic: np.ndarray | None = None
        self.free: np.ndarray | None = None
        self.picks = 0  # how many times the basic variables were (re)picked
        self._A0, self._b0 = np.zeros((0, self.k)), np.zeros(0)  # the reduced QP's (no) equalities
        # work arrays of :func:`lu_reduce` (it factorises its copy of A in place)
        self._work = np.zeros((n_eq, n))
        self._ipiv = np.zeros(n_eq, dtype=np.int32)
        self._perm = np.zeros(n, dtype=np.int64)
        self._Zb, self._x0b = np.zeros((n_eq, self.k)), np.zeros(n_eq)

    def update(self, A: np.ndarray, b: np.ndarray) -> bool:
        """Z and x₀ for this A x = b; False if the rows of A are (numerically) dependent.

        With Aᵀ[perm] = L U (``getrf``: partial pivoting over the variables, so |L| <= 1),
        the basic variables are perm[:n_eq] and, for y = x[perm] = (y₁, y₂),
        A x = b  ⇔  Lᵀ y = U⁻ᵀ b  ⇔  y₁ = L₁⁻ᵀ U⁻ᵀ b − L₁⁻ᵀ L₂ᵀ y₂ (:func:`lu_reduce`).
        """
        ne, n = self.n_eq, self.n
        if ne == 0:
            if self.basic is None:
                self.basic, self.free = np.zeros(0, int), np.arange(n)
                self.Z[:] = np.eye(n)
            return True
        np.copyto(self._work, A)
        if not lu_reduce(self._work, np.ascontiguousarray(b, dtype=float), self.pivot_tol, self._ipiv, self._perm,
                         self.Z, self.x0, self._Zb, self._x0b):
            return False
        key = self._ipiv.tobytes()
        if key != self._key:  # other basic variables than last step
            self.basic, self.free = self._perm[:ne].copy(), self._perm[ne:].copy()
            self._key = key
            self.picks += 1
        return True

    def reduce(self, p: QpProblem) -> QpProblem:
        """The inequality-only QP over z (call :meth:`update` with p.A, p.b first)."""
        Z, x0 = self.Z, self.x0
        HZ = p.H @ Z
        Hz = Z.T @ HZ
        gz = (p.g + p.H @ x0) @ Z
        Cx = p.C @ x0
        return QpProblem.unchecked(Hz, gz, self._A0, self._b0, p.C @ Z, p.l - Cx, p.u - Cx)

    def expand(self, z: np.ndarray) -> np.ndarray:
        """x = x₀ + Z z."""
        x = self.Z @ z
        x += self.x0
        return x


__all__ = ["EqualityElimination"]
