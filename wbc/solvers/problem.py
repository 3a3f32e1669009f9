"""A QP as data (:class:`QpProblem`) and a back-end's answer (:class:`Solution`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError


@dataclass
class QpProblem:
    """min ½ xᵀHx + gᵀx  s.t.  A x = b,  l <= C x <= u.

    Shapes: H (n, n) symmetric PSD, g (n,), A (n_eq, n), b (n_eq,), C (n_in, n), l, u (n_in,).
    ``l``/``u`` may hold -inf/+inf for one-sided rows.
    """

    H: np.ndarray
    g: np.ndarray
    A: np.ndarray | None = None
    b: np.ndarray | None = None
    C: np.ndarray | None = None
    l: np.ndarray | None = None
    u: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = self.g.shape[0]
        if self.H.shape != (n, n):
            raise ConfigError(f"H must have shape ({n}, {n}), got {self.H.shape}")
        if self.A is None:
            self.A, self.b = np.zeros((0, n)), np.zeros(0)
        if self.C is None:
            self.C, self.l, self.u = np.zeros((0, n)), np.zeros(0), np.zeros(0)
        if self.A.shape[1] != n or self.b is None or self.b.shape != (self.A.shape[0],):
            raise ConfigError(f"A must be (n_eq, {n}) with b (n_eq,), got {self.A.shape} and "
                              f"{None if self.b is None else self.b.shape}")
        n_in = self.C.shape[0]
        if self.C.shape[1] != n or self.l is None or self.u is None or self.l.shape != (n_in,) \
                or self.u.shape != (n_in,):
            raise ConfigError(f"C must be (n_in, {n}) with l, u (n_in,), got {self.C.shape}")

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
