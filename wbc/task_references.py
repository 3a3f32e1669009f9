"""How a task stores its references and gains: checked against the declared shapes (a
:class:`~wbc.errors.ConfigError` naming the task), written into the task's own arrays in place where
it holds them (its revision stays, and compiled code keeps reading the same memory), never the
caller's array kept. :mod:`wbc.tasks` uses these for every built-in task's ``apply_reference`` and
``set_gains``."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from .errors import ConfigError

if TYPE_CHECKING:
    from .tasks import Task

_F64 = np.dtype(np.float64)  # (a float64 array's dtype is this one object)


def _vector(task: Task, what: str, value, n: int) -> np.ndarray:
    """``value`` as a float (n,) array, or a ConfigError naming the task and the shape (a float64
    (n,) array, a trajectory's usual sample, is taken as it is: :func:`_store` copies it)."""
    if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == (n,):
        return value
    a = np.asarray(value, dtype=float)
    if a.size != n:
        raise ConfigError(f"task {task.name!r} ({type(task).__name__}): {what} must have {n} values, "
                          f"got shape {a.shape}")
    return a.reshape(n)


def _store(task: Task, name: str, value: np.ndarray) -> None:
    """Set the reference array ``name`` of ``task`` to ``value``: written into the task's own
    array in place where it holds one of that shape (no attribute replaced, so its
    :attr:`~Task.revision` stays and compiled code keeps reading the same memory), else a copy
    of ``value`` stored. Either way the task never holds the caller's array."""
    held = task.__dict__.get(name)
    if type(held) is np.ndarray and held.shape == value.shape and held.dtype == np.float64:
        held[...] = value
    else:
        setattr(task, name, np.array(value, dtype=float))


def _put(task: Task, name: str, what: str, value, n: int, rows: slice | np.ndarray | None = None) -> None:
    """:func:`_store` of ``value`` checked by :func:`_vector` as (n,) (``what`` names it in the
    error), only its ``rows`` (an index expression; None: all) kept. In one call where ``value``
    is a float64 (n,) array and the task holds a float64 array of the rows' shape, as at every
    step of a behaviour (the same numbers: the checks of the general path pass)."""
    held = task.__dict__.get(name)
    if type(value) is np.ndarray and value.dtype is _F64 and value.shape == (n,) and type(held) is np.ndarray \
            and held.dtype is _F64:
        kept = value if rows is None else value[rows]
        if held.shape == kept.shape:
            held[...] = kept
            return
    a = _vector(task, what, value, n)
    _store(task, name, a if rows is None else a[rows])


def _store_rate(task: Task, name: str, what: str, value, n: int) -> None:
    """:func:`_put` of a rate (n,) that may be None (zero): zeros written in place."""
    if value is None:
        held = task.__dict__.get(name)
        if type(held) is np.ndarray and held.shape == (n,) and held.dtype == np.float64:
            held.fill(0.0)
            return
        value = np.zeros(n)
    _put(task, name, what, value, n)


def _gain(name: str, value, dim: int) -> np.ndarray:
    """``value`` (a scalar or ``dim`` values) as a new float (dim,) array, finite and >= 0."""
    g = np.empty(dim)
    try:
        g[...] = value
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a number or {dim} numbers, got {value!r}") from None
    # each value as a float (a gain's few values: numpy's min and max of a small array cost more)
    for x in (value,) if type(value) is float else g.tolist():
        if not 0.0 <= x < math.inf:  # NaN fails the first comparison
            raise ConfigError(f"{name} must be finite and >= 0, got {value}")
    return g
