"""What the trajectory modules share: array types, side and support names, argument checks and the
min-jerk basis."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigError

FloatArray = NDArray[np.float64]
Triple = tuple[FloatArray, FloatArray, FloatArray]

SIDES: tuple[str, ...] = ("left", "right")
SUPPORTS: tuple[str, ...] = ("both", "left", "right")
ZMP_BLENDS: tuple[str, ...] = ("linear", "min_jerk")
JUMP_PHASES: tuple[str, ...] = ("stand", "squat", "push", "flight", "landing", "recover")


def _positive(name: str, value: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ConfigError(f"{name} must be a finite number > 0, got {value!r}")
    return v


def _check_side(side: object, name: str = "side") -> str:
    if side not in SIDES:
        raise ConfigError(f"{name} must be one of {SIDES}, got {side!r}")
    return str(side)


def _other(side: str) -> str:
    return "right" if side == "left" else "left"


def _vec3(name: str, value: ArrayLike) -> FloatArray:
    v = np.array(value, dtype=np.float64)
    if v.shape != (3,):
        raise ConfigError(f"{name} must have shape (3,), got {v.shape}")
    return v


def _mj_basis(s: Any) -> tuple[Any, Any, Any]:  # float or ndarray in, same type out
    """Min-jerk basis b(s) = 10s^3 - 15s^4 + 6s^5 and its first two s-derivatives."""
    s2 = s * s
    return (s2 * s * (10.0 - 15.0 * s + 6.0 * s2),
            30.0 * s2 * (1.0 - 2.0 * s + s2),
            60.0 * s * (1.0 - 3.0 * s + 2.0 * s2))
