"""Minimum-jerk trajectories (Flash & Hogan 1985): :class:`Trajectory`, :func:`min_jerk`, :class:`MinJerk`,
:class:`PiecewiseMinJerk` and the swing-foot path :class:`SwingTrajectory` (:func:`swing_trajectory`)."""

from __future__ import annotations

import bisect
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from ..errors import ConfigError
from ..jit import warm
from ._common import FloatArray, Triple, _mj_basis, _positive, _vec3


class Trajectory:
    """A time-parametrised trajectory: ``traj(t) -> (pos, vel, acc)``, clamped outside its span.

    :meth:`sample_into` writes a sample into arrays the caller holds (a task's own reference
    arrays, at every control step); the default copies ``traj(t)``, a trajectory of vectors may
    write its floats directly."""

    def __call__(self, t: float) -> Triple:
        raise NotImplementedError

    def sample_into(self, t: float, p: FloatArray, v: FloatArray, a: FloatArray) -> None:
        """Write ``traj(t)`` into ``p``, ``v``, ``a`` (each of the trajectory's shape), in place."""
        p[...], v[...], a[...] = self(t)


def _write_sample(p: FloatArray, v: FloatArray, a: FloatArray, p0: list[float], d: list[float], b: float,
                  vk: float, ak: float) -> None:
    """p = p0 + d b, v = d vk, a = d ak, component by component on Python floats (numpy's
    operations on 3-vectors cost more; the same IEEE products and sums as theirs)."""
    for i in range(len(d)):
        di = d[i]
        p[i] = p0[i] + di * b
        v[i] = di * vk
        a[i] = di * ak


#: :func:`_mj_basis` and :func:`_write_sample` compiled (the same source, the same IEEE operations) for
#: :func:`_piecewise_sample`
_basis_compiled = njit(cache=True)(_mj_basis)
_write_compiled = njit(cache=True)(_write_sample)


@njit(cache=True)
def _piecewise_sample(t, starts, inv_dt, points, deltas, p, v, a):  # pragma: no cover - compiled
    """:meth:`PiecewiseMinJerk.sample_into` of vector waypoints in one call: the segment k of t
    (``bisect_right(starts, t) - 1`` within the n − 1 segments) and its phase (t − t_k) / Δt_k
    within [0, 1], as :meth:`PiecewiseMinJerk.__call__` takes them, then :func:`_write_sample` of
    the segment's start ``points[k]`` and change ``deltas[k]`` (each (m,)) into p, v, a; ``inv_dt``
    (n − 1,) the segments' 1 / Δt [1/s]. False, nothing written, where p, v or a is not (m,)."""
    m = points.shape[1]
    if p.shape[0] != m or v.shape[0] != m or a.shape[0] != m:
        return False
    k = np.searchsorted(starts, t, side="right") - 1
    last = starts.shape[0] - 2
    k = 0 if k < 0 else last if k > last else k
    inv = inv_dt[k]
    s = (t - starts[k]) * inv
    b, db, ddb = _basis_compiled(0.0 if s < 0.0 else 1.0 if s > 1.0 else s)
    _write_compiled(p, v, a, points[k], deltas[k], b, db * inv, ddb * inv * inv)
    return True


_WARM: list[bool] = []  # (one entry once the kernel is loaded in this process)


def warm_up() -> None:
    """Compile (or load from numba's cache) :func:`_piecewise_sample` for contiguous and strided
    outputs, once per process, saying so on a cold start: every :class:`PiecewiseMinJerk` of
    vector waypoints calls it at its construction, outside a control loop."""
    if _WARM:
        return

    def run() -> None:
        pts = np.zeros((2, 3))
        for out in (np.zeros(3), np.zeros(6)[::2]):
            _piecewise_sample(0.5, np.array([0.0, 1.0]), np.ones(1), pts[:-1], pts[1:], out, out, out)

    warm("the min-jerk waypoint sampler", run, (_piecewise_sample,))
    _WARM.append(True)


def min_jerk(p0: ArrayLike, p1: ArrayLike, s: float) -> Any:
    """Min-jerk interpolation ``p0 + (p1 - p0) b(s)``, ``s`` clipped to [0, 1] (two floats: a float)."""
    a: Any = p0 if type(p0) is float and type(p1) is float else np.asarray(p0, dtype=np.float64)
    c: Any = p1 if type(a) is float else np.asarray(p1, dtype=np.float64)
    return a + (c - a) * _mj_basis(min(max(float(s), 0.0), 1.0))[0]


class MinJerk(Trajectory):
    """Rest-to-rest min-jerk motion from ``p0`` to ``p1``.

    Args:
        p0, p1: start/end positions (any common shape, e.g. m or rad).
        t0: start time [s].
        duration: motion duration [s], > 0.

    ``traj(t)`` returns ``(pos, vel, acc)`` of ``p0``'s shape, in units of ``p0``, ``p0``/s, ``p0``/s^2;
    it holds ``p0`` before ``t0`` and ``p1`` after ``t0 + duration``.
    """

    def __init__(self, p0: ArrayLike, p1: ArrayLike, t0: float, duration: float) -> None:
        self.p0 = np.array(p0, dtype=np.float64)
        self.p1 = np.array(p1, dtype=np.float64)
        if self.p0.shape != self.p1.shape:
            raise ConfigError(f"p0 and p1 shapes differ: {self.p0.shape} vs {self.p1.shape}")
        self.t0 = float(t0)
        self.duration = _positive("duration", duration)
        self._delta = self.p1 - self.p0
        self._inv_t = 1.0 / self.duration
        # a vector's start and change as floats, for sample_into
        self._flat = (self.p0.tolist(), self._delta.tolist()) if self.p0.ndim == 1 else None

    @property
    def t_end(self) -> float:
        """End time of the motion [s]."""
        return self.t0 + self.duration

    def __call__(self, t: float) -> Triple:
        s = min(max((t - self.t0) * self._inv_t, 0.0), 1.0)
        b, db, ddb = _mj_basis(s)
        d, k = self._delta, self._inv_t
        return self.p0 + d * b, d * (db * k), d * (ddb * k * k)

    def sample_into(self, t: float, p: FloatArray, v: FloatArray, a: FloatArray) -> None:
        if self._flat is None:
            return super().sample_into(t, p, v, a)
        k = self._inv_t
        b, db, ddb = _mj_basis(min(max((t - self.t0) * k, 0.0), 1.0))
        _write_sample(p, v, a, *self._flat, b, db * k, ddb * k * k)


class PiecewiseMinJerk(Trajectory):
    """Waypoint trajectory: min-jerk between consecutive waypoints.

    Velocity and acceleration are zero at every waypoint (stop-and-go).

    Args:
        times: (n,) strictly increasing waypoint times [s], n >= 2.
        points: (n, ...) waypoints; ``points[i]`` is reached at ``times[i]``.
    """

    def __init__(self, times: ArrayLike, points: ArrayLike) -> None:
        tt = np.array(times, dtype=np.float64)
        pts = np.array(points, dtype=np.float64)
        if tt.ndim != 1 or tt.size < 2:
            raise ConfigError(f"times must be 1-D with at least 2 entries, got shape {tt.shape}")
        if not np.all(np.isfinite(tt)) or not np.all(np.diff(tt) > 0.0):
            raise ConfigError("times must be finite and strictly increasing")
        if pts.ndim < 1 or pts.shape[0] != tt.size:
            raise ConfigError(f"points must have leading dimension {tt.size}, got shape {pts.shape}")
        self.times, self.points = tt, pts
        self._starts = tt.tolist()
        self._deltas = np.diff(pts, axis=0)
        inv_dt = 1.0 / np.diff(tt)
        self._inv_dt = inv_dt.tolist()
        # vector waypoints: the compiled sample_into's segment starts, changes and 1 / Δt
        self._vector = (pts[:-1], self._deltas, inv_dt) if pts.ndim == 2 else None
        if self._vector is not None:
            warm_up()

    @property
    def t_start(self) -> float:
        return self._starts[0]

    @property
    def t_end(self) -> float:
        return self._starts[-1]

    def __call__(self, t: float) -> Triple:
        k = min(max(bisect.bisect_right(self._starts, t) - 1, 0), len(self._inv_dt) - 1)
        inv = self._inv_dt[k]
        s = min(max((t - self._starts[k]) * inv, 0.0), 1.0)
        b, db, ddb = _mj_basis(s)
        d = self._deltas[k]
        return self.points[k] + d * b, d * (db * inv), d * (ddb * inv * inv)

    def sample_into(self, t: float, p: FloatArray, v: FloatArray, a: FloatArray) -> None:
        """``traj(t)`` into ``p``, ``v``, ``a`` in place: vector waypoints in one compiled call
        (:func:`_piecewise_sample`, 1-D outputs of the waypoints' size), else the default copy."""
        vec = self._vector
        if vec is None or p.ndim != 1 or not _piecewise_sample(float(t), self.times, vec[2], vec[0], vec[1], p, v, a):
            super().sample_into(t, p, v, a)


class SwingTrajectory(Trajectory):
    """Swing-foot position: min-jerk in x-y over the whole swing, two min-jerk halves in z.

    z rises from ``p_start[2]`` to the apex ``max(z_start, z_end) + height`` [m] in the first half and descends
    to ``p_end[2]`` in the second, so velocity and acceleration vanish at lift-off, apex and touch-down.
    ``traj(t)`` returns (3,) ``(pos [m], vel [m/s], acc [m/s^2])``.
    """

    def __init__(self, p_start: ArrayLike, p_end: ArrayLike, t0: float, duration: float, height: float) -> None:
        self.p_start = _vec3("p_start", p_start)
        self.p_end = _vec3("p_end", p_end)
        self.t0 = float(t0)
        self.duration = _positive("duration", duration)
        self.height = _positive("height", height)
        self.apex_z = max(self.p_start[2], self.p_end[2]) + self.height
        self.t_apex = self.t0 + 0.5 * self.duration
        self._dxy = self.p_end[:2] - self.p_start[:2]
        self._inv_t = 1.0 / self.duration
        self._inv_half = 2.0 / self.duration
        # the same as floats, for __call__ (numpy's operations on 2-vectors and scalars cost more)
        self._start, self._dxy_f = self.p_start.tolist(), self._dxy.tolist()
        self._apex, self._rise = float(self.apex_z), float(self.apex_z - self.p_start[2])
        self._fall = float(self.p_end[2] - self.apex_z)

    @property
    def t_end(self) -> float:
        return self.t0 + self.duration

    def _sample(self, t: float) -> tuple[float, float, float, float, float, float, float, float, float]:
        """``traj(t)`` as nine floats: position [m], velocity [m/s], acceleration [m/s²] (x, y, z each)."""
        k = self._inv_t
        b, db, ddb = _mj_basis(min(max((t - self.t0) * k, 0.0), 1.0))
        (x0, y0, z_start), (dx, dy) = self._start, self._dxy_f
        vk, ak = db * k, ddb * k * k
        if t < self.t_apex:
            z0, dz, tau = z_start, self._rise, t - self.t0
        else:
            z0, dz, tau = self._apex, self._fall, t - self.t_apex
        kh = self._inv_half
        bz, dbz, ddbz = _mj_basis(min(max(tau * kh, 0.0), 1.0))
        return (x0 + dx * b, y0 + dy * b, z0 + dz * bz, dx * vk, dy * vk, dz * dbz * kh,
                dx * ak, dy * ak, dz * ddbz * kh * kh)

    def __call__(self, t: float) -> Triple:
        x, y, z, vx, vy, vz, ax, ay, az = self._sample(t)
        return np.array((x, y, z)), np.array((vx, vy, vz)), np.array((ax, ay, az))

    def sample_into(self, t: float, p: FloatArray, v: FloatArray, a: FloatArray) -> None:
        p[0], p[1], p[2], v[0], v[1], v[2], a[0], a[1], a[2] = self._sample(t)


def swing_trajectory(p_start: ArrayLike, p_end: ArrayLike, t0: float, duration: float,
                     height: float) -> SwingTrajectory:
    """Swing from ``p_start`` to ``p_end`` [m] over ``[t0, t0+duration]`` [s], apex ``height`` [m] above the
    higher endpoint.  See :class:`SwingTrajectory`."""
    return SwingTrajectory(p_start, p_end, t0, duration, height)
