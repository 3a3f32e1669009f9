"""A QP as data (:class:`QpProblem`) and a back-end's answer (:class:`Solution`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError


@dataclass(init=False)
class QpProblem:
    """min ½ xᵀHx + gᵀx  s.t.  A x = b,  l <= C x <= u.

    Shapes: H (n, n) symmetric PSD, g (n,), A (n_eq, n), b (n_eq,), C (n_in, n), l, u (n_in,).
    ``l``/``u`` may hold -inf/+inf for one-sided rows. ``A``/``b`` and ``C``/``l``/``u`` may be
    left out (None) at construction: they become empty (0 rows), so every field is an array.
    """

    H: np.ndarray
    g: np.ndarray
    A: np.ndarray
    b: np.ndarray
    C: np.ndarray
    l: np.ndarray
    u: np.ndarray

    def __init__(self, H: np.ndarray, g: np.ndarray, A: np.ndarray | None = None, b: np.ndarray | None = None,
                 C: np.ndarray | None = None, l: np.ndarray | None = None, u: np.ndarray | None = None) -> None:
        n = g.shape[0]
        if H.shape != (n, n):
            raise ConfigError(f"H must have shape ({n}, {n}), got {H.shape}")
        if A is None:
            A, b = np.zeros((0, n)), np.zeros(0)
        if C is None:
            C, l, u = np.zeros((0, n)), np.zeros(0), np.zeros(0)
        if A.shape[1] != n or b is None or b.shape != (A.shape[0],):
            raise ConfigError(f"A must be (n_eq, {n}) with b (n_eq,), got {A.shape} and "
                              f"{None if b is None else b.shape}")
        n_in = C.shape[0]
        if C.shape[1] != n or l is None or u is None or l.shape != (n_in,) \
                or u.shape != (n_in,):
            raise ConfigError(f"C must be (n_in, {n}) with l, u (n_in,), got {C.shape}")
        self.H, self.g, self.A, self.b, self.C, self.l, self.u = H, g, A, b, C, l, u

    @classmethod
    def unchecked(cls, H, g, A, b, C, l, u) -> QpProblem:
        """Build without the shape checks (for a caller that preallocates valid arrays)."""
        p = cls.__new__(cls)
        p.H, p.g, p.A, p.b, p.C, p.l, p.u = H, g, A, b, C, l, u
        return p

    @property
    def A_eq(self) -> np.ndarray:
        return self.A

    @property
    def b_eq(self) -> np.ndarray:
        return self.b

    @property
    def n(self) -> int:
        return self.g.shape[0]

    @property
    def n_eq(self) -> int:
        return self.A.shape[0]

    @property
    def n_in(self) -> int:
        return self.C.shape[0]

    def objective(self, x: np.ndarray) -> float:
        return float(0.5 * x @ self.H @ x + self.g @ x)

    def residuals(self, x: np.ndarray) -> tuple[float, float]:
        """(equality residual, inequality violation), both ∞-norms, at x."""
        eq = float(np.max(np.abs(self.A @ x - self.b), initial=0.0))
        Cx = self.C @ x
        viol = np.maximum(self.l - Cx, Cx - self.u)
        return eq, float(np.max(viol, initial=0.0))


@dataclass
class Solution:
    """A back-end's answer. ``x`` is None unless ``found``; ``solve_time`` in seconds
    (the back-end's own call, conversions included); ``iterations`` -1 when the back-end
    does not report them; ``z`` the inequality multipliers (> 0: upper bound active,
    < 0: lower bound active) when available."""

    found: bool
    x: np.ndarray | None
    status: str
    iterations: int = -1
    solve_time: float = 0.0
    solver: str = ""
    z: np.ndarray | None = None
    extras: dict = field(default_factory=dict)


__all__ = ["QpProblem", "Solution"]
