"""Reference trajectories for humanoid whole-body control.

Everything is precomputed at construction so that evaluation in a 1 kHz control loop is O(1) or O(log n)
(binary search over segment starts).  SI units (m, s, rad), float64, world frame x forward, y left, z up.
Every time-parametrised trajectory is a callable ``traj(t) -> (pos, vel, acc)`` clamped outside its span
(:class:`Trajectory`; ``traj.sample_into(t, p, v, a)`` writes the same into the caller's arrays).

* :func:`min_jerk`, :class:`MinJerk`, :class:`PiecewiseMinJerk`: quintic minimum-jerk interpolation
  (Flash & Hogan 1985), zero velocity and acceleration at the ends.
* :class:`Footstep`, :class:`ContactPhase`, :class:`FootstepPlan`: timed footsteps, contact schedule, ZMP reference.
* :func:`swing_trajectory` / :class:`SwingTrajectory`: swing-foot path.
* :class:`ZmpPreviewCoM`: ZMP preview control of the cart-table model (Kajita et al. 2003) with integral
  action (incremental form of Katayama et al. 1985).
* :class:`JumpProfile`: vertical CoM profile of a vertical jump.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import solve_discrete_are

from .errors import ConfigError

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
        self._inv_dt = (1.0 / np.diff(tt)).tolist()
        # vector waypoints and changes as floats, for sample_into
        self._flat = (pts[:-1].tolist(), self._deltas.tolist()) if pts.ndim == 2 else None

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
        if self._flat is None:
            return super().sample_into(t, p, v, a)
        k = min(max(bisect.bisect_right(self._starts, t) - 1, 0), len(self._inv_dt) - 1)
        inv = self._inv_dt[k]
        b, db, ddb = _mj_basis(min(max((t - self._starts[k]) * inv, 0.0), 1.0))
        points, deltas = self._flat
        _write_sample(p, v, a, points[k], deltas[k], b, db * inv, ddb * inv * inv)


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

    def __call__(self, t: float) -> Triple:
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
        return (np.array((x0 + dx * b, y0 + dy * b, z0 + dz * bz)),
                np.array((dx * vk, dy * vk, dz * dbz * kh)),
                np.array((dx * ak, dy * ak, dz * ddbz * kh * kh)))


def swing_trajectory(p_start: ArrayLike, p_end: ArrayLike, t0: float, duration: float,
                     height: float) -> SwingTrajectory:
    """Swing from ``p_start`` to ``p_end`` [m] over ``[t0, t0+duration]`` [s], apex ``height`` [m] above the
    higher endpoint.  See :class:`SwingTrajectory`."""
    return SwingTrajectory(p_start, p_end, t0, duration, height)


@dataclass(frozen=True, eq=False)
class Footstep:
    """A foothold and the timing of the swing that lands on it.

    Attributes:
        side: ``"left"`` or ``"right"`` (the swinging/landing foot).
        position: (3,) sole position in world frame [m]; any array-like, stored as read-only float64.
        yaw: foot heading about world z [rad].
        t_start: lift-off time of the swing [s].
        t_end: touch-down time [s], > ``t_start``.
    """

    side: str
    position: FloatArray
    yaw: float
    t_start: float
    t_end: float

    def __post_init__(self) -> None:
        _check_side(self.side)
        pos = _vec3("position", self.position)
        pos.setflags(write=False)
        object.__setattr__(self, "position", pos)
        for name in ("yaw", "t_start", "t_end"):
            object.__setattr__(self, name, float(getattr(self, name)))
        if not self.t_end > self.t_start:
            raise ConfigError(f"Footstep t_end ({self.t_end}) must be > t_start ({self.t_start})")

    @property
    def duration(self) -> float:
        """Swing duration [s]."""
        return self.t_end - self.t_start


@dataclass(frozen=True)
class ContactPhase:
    """One interval ``[t_start, t_end)`` [s] of the contact schedule.

    ``support``: feet in contact, one of ``SUPPORTS``; ``swing``: swinging foot or ``None``;
    ``step_index``: index into :attr:`FootstepPlan.steps` during a swing, else ``None``.
    """

    support: str
    swing: str | None
    t_start: float
    t_end: float
    step_index: int | None = None


class FootstepPlan:
    """Timed footstep sequence with contact schedule and ZMP reference.

    Args:
        steps: footsteps in chronological order; swings must not overlap.
        initial_left, initial_right: (3,) initial foot positions [m].
        t_begin: plan start [s] (default: first lift-off); the interval before
            the first swing is double support.
        t_final: plan end [s] (default: last touch-down); the interval after
            the last swing is double support.
        zmp_blend: ZMP transfer in double support, one of ``ZMP_BLENDS``.

    The ZMP reference starts at the midpoint of the initial feet, sits at the support-foot centre (x, y) in
    single support, moves between consecutive support feet in double support and ends at the midpoint of the
    final feet (given a final double support).  Outside ``[t_begin, t_final]`` both feet are in contact and
    the ZMP is held.
    """

    def __init__(self, steps: Sequence[Footstep], initial_left: ArrayLike, initial_right: ArrayLike,
                 t_begin: float | None = None, t_final: float | None = None, zmp_blend: str = "min_jerk") -> None:
        self.steps: tuple[Footstep, ...] = tuple(steps)
        if not self.steps:
            raise ConfigError("FootstepPlan needs at least one footstep")
        if zmp_blend not in ZMP_BLENDS:
            raise ConfigError(f"zmp_blend must be one of {ZMP_BLENDS}, got {zmp_blend!r}")
        self.zmp_blend = zmp_blend
        feet = {"left": _vec3("initial_left", initial_left), "right": _vec3("initial_right", initial_right)}
        self.initial_left, self.initial_right = feet["left"].copy(), feet["right"].copy()
        self.t_begin = self.steps[0].t_start if t_begin is None else float(t_begin)
        if self.t_begin > self.steps[0].t_start:
            raise ConfigError("t_begin must be <= the first footstep's t_start")
        phases: list[ContactPhase] = []
        zmp_pts: list[tuple[FloatArray, FloatArray]] = []
        origins: list[FloatArray] = []
        cur, zmp_prev = self.t_begin, 0.5 * (feet["left"][:2] + feet["right"][:2])
        for i, st in enumerate(self.steps):
            if st.t_start < cur:
                raise ConfigError(f"footstep {i} starts at {st.t_start} before the previous phase ends at {cur}")
            support = _other(st.side)
            centre = feet[support][:2].copy()
            if st.t_start > cur:
                phases.append(ContactPhase("both", None, cur, st.t_start))
                zmp_pts.append((zmp_prev, centre))
            phases.append(ContactPhase(support, st.side, st.t_start, st.t_end, i))
            zmp_pts.append((centre, centre))
            origins.append(feet[st.side].copy())
            feet[st.side] = st.position.copy()
            cur, zmp_prev = st.t_end, centre
        self.t_final = cur if t_final is None else float(t_final)
        if self.t_final < cur:
            raise ConfigError("t_final must be >= the last footstep's t_end")
        if self.t_final > cur:
            phases.append(ContactPhase("both", None, cur, self.t_final))
            zmp_pts.append((zmp_prev, 0.5 * (feet["left"][:2] + feet["right"][:2])))
        self.final_left, self.final_right = feet["left"], feet["right"]
        self._phases = tuple(phases)
        self._origins = tuple(origins)
        self._starts = np.array([p.t_start for p in phases])
        self._starts_list = self._starts.tolist()
        self._inv_dur = 1.0 / np.array([p.t_end - p.t_start for p in phases])
        self._zmp_a = np.array([a for a, _ in zmp_pts])
        self._zmp_d = np.array([b - a for a, b in zmp_pts])
        self._pre = ContactPhase("both", None, -math.inf, self.t_begin)
        self._post = ContactPhase("both", None, self.t_final, math.inf)

    @classmethod
    def straight(cls, n_steps: int, step_length: float, step_width: float, t_ss: float, t_ds: float,
                 first_side: str = "right", start_left: ArrayLike | None = None, start_right: ArrayLike | None = None,
                 t0: float = 0.0, t_ds_initial: float = 1.0, t_ds_final: float = 1.0,
                 zmp_blend: str = "min_jerk") -> FootstepPlan:
        """Walk straight along +x.

        ``n_steps`` progressing steps on alternating feet (first ``first_side``) land at
        ``x = x_mid + (k+1) step_length``, ``y = y_mid +/- step_width/2`` [m] (``x_mid, y_mid``: midpoint of the
        start feet); one closing step then brings the other foot side by side: ``n_steps + 1`` footsteps in
        total.  Each foot keeps its start z.  Start feet default to ``(0, +/- step_width/2, 0)``.

        Timing [s]: double support ``t_ds_initial`` from ``t0``, swings of ``t_ss`` separated by ``t_ds``, final
        double support ``t_ds_final``.  The CoM starts at rest and cannot anticipate the first weight transfer,
        so ``t_ds_initial`` must be long against the pendulum time constant sqrt(h/g) (~0.3 s).
        """
        if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 1:
            raise ConfigError(f"n_steps must be an integer >= 1, got {n_steps!r}")
        first_side = _check_side(first_side, "first_side")
        width = _positive("step_width", step_width)
        t_ss, t_ds = _positive("t_ss", t_ss), _positive("t_ds", t_ds)
        t_ini, t_fin = _positive("t_ds_initial", t_ds_initial), _positive("t_ds_final", t_ds_final)
        start = {"left": _vec3("start_left", (0.0, 0.5 * width, 0.0) if start_left is None else start_left),
                 "right": _vec3("start_right", (0.0, -0.5 * width, 0.0) if start_right is None else start_right)}
        mid = 0.5 * (start["left"] + start["right"])
        steps: list[Footstep] = []
        t, side = float(t0) + t_ini, first_side
        for k in range(n_steps + 1):
            adv = min(k + 1, n_steps) * float(step_length)
            lateral = 0.5 * width if side == "left" else -0.5 * width
            pos = (mid[0] + adv, mid[1] + lateral, start[side][2])
            steps.append(Footstep(side, np.array(pos), 0.0, t, t + t_ss))
            t, side = t + t_ss + t_ds, _other(side)
        return cls(steps, start["left"], start["right"], float(t0), steps[-1].t_end + t_fin, zmp_blend)

    @property
    def duration(self) -> float:
        """``t_final - t_begin`` [s]."""
        return self.t_final - self.t_begin

    def phase(self, t: float) -> ContactPhase:
        """Contact phase active at time ``t`` [s] (O(log n), no allocation)."""
        k = bisect.bisect_right(self._starts_list, t) - 1
        if k < 0:
            return self._pre
        if t >= self.t_final:
            return self._post
        return self._phases[k]

    def contact_sequence(self) -> list[tuple[float, float, str]]:
        """Contiguous ``(t_start, t_end, support)`` intervals covering ``[t_begin, t_final]``."""
        return [(p.t_start, p.t_end, p.support) for p in self._phases]

    def swing_origin(self, index: int) -> FloatArray:
        """(3,) position [m] the swing foot of ``steps[index]`` lifts off from."""
        return self._origins[index].copy()

    def swing_for_step(self, index: int, height: float) -> SwingTrajectory:
        """Swing trajectory for ``steps[index]`` with apex ``height`` [m]."""
        st = self.steps[index]
        return SwingTrajectory(self._origins[index], st.position, st.t_start, st.duration, height)

    def zmp_reference(self, t: float | ArrayLike) -> FloatArray:
        """Reference ZMP (x, y) [m] at time(s) ``t`` [s]: shape (2,) or (len(t), 2)."""
        if isinstance(t, (float, int)):   # fast scalar path for the control loop
            i = min(max(bisect.bisect_right(self._starts_list, t) - 1, 0), len(self._phases) - 1)
            sk = min(max((t - self._starts_list[i]) * float(self._inv_dur[i]), 0.0), 1.0)
            return self._zmp_a[i] + self._zmp_d[i] * (_mj_basis(sk)[0] if self.zmp_blend == "min_jerk" else sk)
        tt = np.asarray(t, dtype=np.float64)
        k = np.clip(np.searchsorted(self._starts, tt, side="right") - 1, 0, len(self._phases) - 1)
        s = np.clip((tt - self._starts[k]) * self._inv_dur[k], 0.0, 1.0)
        if self.zmp_blend == "min_jerk":
            s = _mj_basis(s)[0]
        return self._zmp_a[k] + self._zmp_d[k] * np.asarray(s)[..., None]


class ZmpPreviewCoM(Trajectory):
    """CoM x-y trajectory from ZMP preview control (Kajita et al. 2003).

    Cart-table model per horizontal axis: state ``x = (c, dc, ddc)``, input jerk ``u``, output ZMP
    ``p = c - (h/g) ddc``, discretised exactly with period ``dt``.  Integral action through the incremental
    form: augmented state ``(p_k - p_ref_k, x_k - x_{k-1})``, cost ``sum q_e e^2 + r du^2``, gains from the
    discrete algebraic Riccati equation.  Summed from rest (``u_{-1} = 0``, ``x_{-1} = x_0``) the law is

        u_k = -K_e sum_i e_i - K_x (x_k - x_0) + sum_j G_j (p_ref_{k+j} - p_ref_{j-1}).

    The trajectory over ``[t_start, t_end + tail_time]`` is simulated at construction (arrays ``times``,
    ``com_pos``, ``com_vel``, ``com_acc``, ``com_jerk``, ``zmp``, ``zmp_ref``); ``traj(t)`` integrates the
    constant jerk of the sample before ``t`` (O(1)) and returns (2,) ``(pos [m], vel [m/s], acc [m/s^2])``.

    Args:
        plan_or_zmp_fn: a :class:`FootstepPlan` or a callable ``t -> (2,)`` ZMP [m].
        com_height: constant CoM height ``h`` above the ZMP plane [m].
        dt: control/simulation period [s].
        preview_time: preview horizon [s].
        q_e, r: weights on ZMP error [1/m^2] and jerk increment [s^6/m^2].
        g: gravity [m/s^2].
        com0: (2,) initial CoM x-y [m], at rest (default: reference ZMP at ``t_start``).
        t_start, t_end: time span [s] (default: the plan's; required for a callable).
        tail_time: extra simulated time after ``t_end`` [s] (default ``preview_time``).
    """

    def __init__(self, plan_or_zmp_fn: FootstepPlan | Callable[[float], ArrayLike], com_height: float, dt: float,
                 preview_time: float = 1.6, q_e: float = 1.0, r: float = 1e-6, g: float = 9.81, *,
                 com0: ArrayLike | None = None, t_start: float | None = None, t_end: float | None = None,
                 tail_time: float | None = None) -> None:
        h, self.dt = _positive("com_height", com_height), _positive("dt", dt)
        g, q_e, r = _positive("g", g), _positive("q_e", q_e), _positive("r", r)
        self.com_height, self.g = h, g
        self.preview_time = _positive("preview_time", preview_time)
        if isinstance(plan_or_zmp_fn, FootstepPlan):
            plan = plan_or_zmp_fn
            t_start = plan.t_begin if t_start is None else t_start
            t_end = plan.t_final if t_end is None else t_end
            ref_fn: Callable[[FloatArray], FloatArray] = plan.zmp_reference
        elif callable(plan_or_zmp_fn):
            if t_start is None or t_end is None:
                raise ConfigError("t_start and t_end are required when a ZMP callable is given")
            fn = plan_or_zmp_fn

            def ref_fn(ts: FloatArray) -> FloatArray:
                return np.array([np.asarray(fn(float(x)), dtype=np.float64) for x in ts])
        else:
            raise ConfigError("plan_or_zmp_fn must be a FootstepPlan or a callable t -> (2,) ZMP")
        self.t_start, self.t_end = float(t_start), float(t_end)
        if self.t_end < self.t_start:
            raise ConfigError("t_end must be >= t_start")
        tail = self.preview_time if tail_time is None else float(tail_time)
        if tail < 0.0:
            raise ConfigError(f"tail_time must be >= 0, got {tail_time!r}")
        n_prev = max(1, round(self.preview_time / self.dt))
        n_k = math.ceil((self.t_end + tail - self.t_start) / self.dt - 1e-9)
        grid: FloatArray = self.t_start + self.dt * np.arange(n_k + n_prev + 1, dtype=np.float64)
        ref = np.asarray(ref_fn(grid), dtype=np.float64)
        if ref.shape != (grid.size, 2):
            raise ConfigError(f"ZMP reference must be (2,) per sample, got shape {ref.shape[1:]}")

        d = self.dt
        a = np.array([[1.0, d, d * d / 2.0], [0.0, 1.0, d], [0.0, 0.0, 1.0]])
        b = np.array([d ** 3 / 6.0, d * d / 2.0, d])
        c = np.array([1.0, 0.0, -h / g])
        a_aug = np.zeros((4, 4))
        a_aug[0, 0], a_aug[0, 1:], a_aug[1:, 1:] = 1.0, c @ a, a
        b_aug = np.concatenate(([c @ b], b))[:, None]
        p_ric = solve_discrete_are(a_aug, b_aug, np.diag([q_e, 0.0, 0.0, 0.0]), np.array([[r]]))
        m = np.linalg.solve(r + b_aug.T @ p_ric @ b_aug, b_aug.T)        # (1, 4)
        k_aug = (m @ p_ric @ a_aug).ravel()
        self.gain_integral, self.gain_state = float(k_aug[0]), k_aug[1:].copy()
        ac_t = (a_aug - b_aug @ k_aug[None, :]).T
        gains, xg = np.empty(n_prev), p_ric[:, 0].copy()
        for j in range(n_prev):
            gains[j] = (m @ xg)[0]
            xg = ac_t @ xg
        self.gain_preview = gains

        # Preview term f_k = sum_j G_j p_ref_{k+j}; f_{-1} uses p_ref_{-1} = p_ref_0.
        prev = np.stack([np.correlate(ref[1:, i], gains, mode="valid") for i in range(2)], 1)
        prev -= gains @ ref[:n_prev]
        x0 = np.zeros((3, 2))
        x0[0] = ref[0] if com0 is None else np.asarray(com0, dtype=np.float64).reshape(2)
        x, sum_e = x0.copy(), np.zeros(2)
        states, jerks, zmps = np.empty((n_k + 1, 3, 2)), np.empty((n_k + 1, 2)), np.empty((n_k + 1, 2))
        for k in range(n_k + 1):
            p = c @ x
            sum_e += p - ref[k]
            u = -self.gain_integral * sum_e - self.gain_state @ (x - x0) + prev[k]
            states[k], jerks[k], zmps[k] = x, u, p
            x = a @ x + b[:, None] * u[None, :]
        self.times = grid[: n_k + 1]
        self.com_pos, self.com_vel = states[:, 0].copy(), states[:, 1].copy()
        self.com_acc, self.com_jerk = states[:, 2].copy(), jerks
        self.zmp, self.zmp_ref = zmps, ref[: n_k + 1].copy()
        self._n = n_k
        # per sample (c, ċ, c̈, c⃛) of both axes as floats: __call__ evaluates a sample's cubic
        # on Python floats, which costs less than numpy's operations on (2,) arrays
        self._samples = np.stack((self.com_pos, self.com_vel, self.com_acc, self.com_jerk), 1).reshape(-1, 8).tolist()

    def __call__(self, t: float) -> Triple:
        cx, cy, vx, vy, ax, ay = self.sample(t)
        return np.array((cx, cy)), np.array((vx, vy)), np.array((ax, ay))

    def sample(self, t: float) -> tuple[float, float, float, float, float, float]:
        """``traj(t)`` as six floats (c_x, c_y, ċ_x, ċ_y, c̈_x, c̈_y) [m, m/s, m/s²]: no arrays made."""
        u = t - self.t_start
        if u <= 0.0:
            k, u = 0, 0.0
        else:
            k = int(u / self.dt)
            if k >= self._n:
                k, u = self._n, 0.0
            else:
                u -= k * self.dt
        cx, cy, vx, vy, ax, ay, jx, jy = self._samples[k]
        return (cx + u * (vx + u * (0.5 * ax + u * jx / 6.0)), cy + u * (vy + u * (0.5 * ay + u * jy / 6.0)),
                vx + u * (ax + 0.5 * u * jx), vy + u * (ay + 0.5 * u * jy), ax + u * jx, ay + u * jy)

    def zmp_at(self, t: float) -> FloatArray:
        """Cart-table ZMP (x, y) [m] of the planned CoM at time ``t`` [s]."""
        c, _, a = self(t)
        return self.zmp_of(c, a)

    def zmp_of(self, c: Any, a: Any) -> Any:
        """Cart-table ZMP (x, y) [m] of a CoM at ``c`` (2,) [m] accelerating at ``a`` (2,) [m/s²]
        (what :meth:`zmp_at` gives of this plan's own (c, c̈) at t); of one axis for floats."""
        return c - (self.com_height / self.g) * a


def _quintic(T: float, p0: float, v0: float, a0: float, p1: float, v1: float, a1: float) -> FloatArray:
    """Coefficients (ascending powers of tau) of the quintic meeting the boundary states."""
    mat = np.array([[T**3, T**4, T**5], [3 * T**2, 4 * T**3, 5 * T**4], [6 * T, 12 * T**2, 20 * T**3]])
    rhs = np.array([p1 - p0 - v0 * T - 0.5 * a0 * T * T, v1 - v0 - a0 * T, a1 - a0])
    return np.concatenate(([p0, v0, 0.5 * a0], np.linalg.solve(mat, rhs)))


class JumpProfile:
    """Vertical CoM height profile for a vertical jump.

    Phases (``phase(t)`` names): ``stand`` -> ``squat`` (min-jerk down by ``squat_depth`` in ``t_squat``) ->
    ``push`` (quintic in ``t_push`` from rest at the squat bottom to ``z_takeoff`` with velocity
    ``takeoff_velocity`` and acceleration ``-g``, i.e. zero contact force at lift-off) -> ``flight``
    (ballistic, acc = -g, until the CoM is back at ``z_touchdown``) -> ``landing`` (quintic in
    ``t_land_absorb`` from the touch-down state, acc ``-g``, to rest at ``z_stand - landing_depth``) ->
    ``recover`` (min-jerk back to ``z_stand`` in ``t_recover``) -> ``stand``.  Position, velocity and
    acceleration are continuous.  The quintics are not checked for overshoot: keep ``t_land_absorb`` short
    enough for the touch-down speed, about ``2 landing_depth / |v_touchdown|``.

    Heights in m, times in s, velocities in m/s, ``g`` in m/s^2; ``z_takeoff`` and ``z_touchdown`` default to
    ``z_stand``.  ``profile(t)`` returns floats ``(z [m], vz [m/s], az [m/s^2])``.
    """

    def __init__(self, z_stand: float, squat_depth: float, t_squat: float, t_push: float, takeoff_velocity: float,
                 t0: float = 0.0, g: float = 9.81, landing_depth: float = 0.1, t_land_absorb: float = 0.3,
                 t_recover: float = 0.6, z_takeoff: float | None = None, z_touchdown: float | None = None) -> None:
        self.z_stand = _positive("z_stand", z_stand)
        self.squat_depth = _positive("squat_depth", squat_depth)
        self.landing_depth = _positive("landing_depth", landing_depth)
        t_squat, t_push = _positive("t_squat", t_squat), _positive("t_push", t_push)
        t_land, t_rec = _positive("t_land_absorb", t_land_absorb), _positive("t_recover", t_recover)
        v = self.takeoff_velocity = _positive("takeoff_velocity", takeoff_velocity)
        g = self.g = _positive("g", g)
        self.t0 = float(t0)
        z_b, z_low = self.z_stand - self.squat_depth, self.z_stand - self.landing_depth
        z_to = self.z_takeoff = self.z_stand if z_takeoff is None else float(z_takeoff)
        z_td = self.z_touchdown = self.z_stand if z_touchdown is None else float(z_touchdown)
        if z_to <= z_b:
            raise ConfigError("z_takeoff must be above the squat bottom z_stand - squat_depth")
        if z_td <= z_low:
            raise ConfigError("z_touchdown must be above the landing bottom z_stand - landing_depth")
        self.apex_z = z_to + v * v / (2.0 * g)
        if z_td >= self.apex_z:
            raise ConfigError(f"z_touchdown ({z_td}) must be below the flight apex ({self.apex_z})")
        disc = math.sqrt(v * v - 2.0 * g * (z_td - z_to))
        self.flight_time = (v + disc) / g
        self.touchdown_velocity = -disc
        self.t_takeoff = self.t0 + t_squat + t_push
        self.t_touchdown = self.t_takeoff + self.flight_time
        self.t_end = self.t_touchdown + t_land + t_rec
        const = np.array([self.z_stand, 0, 0, 0, 0, 0], dtype=np.float64)
        coeffs = [const, _quintic(t_squat, self.z_stand, 0.0, 0.0, z_b, 0.0, 0.0),
                  _quintic(t_push, z_b, 0.0, 0.0, z_to, v, -g), np.array([z_to, v, -0.5 * g, 0.0, 0.0, 0.0]),
                  _quintic(t_land, z_td, -disc, -g, z_low, 0.0, 0.0),
                  _quintic(t_rec, z_low, 0.0, 0.0, self.z_stand, 0.0, 0.0), const]
        self.boundaries = (self.t0, self.t0 + t_squat, self.t_takeoff, self.t_touchdown, self.t_touchdown + t_land,
                           self.t_end)
        self._starts = [self.t0, *self.boundaries]   # segment 0 is 'stand' before t0
        # per segment the coefficients of z, ż, z̈, descending, each led by zeros to six (for __call__)
        self._coef = [(tuple(cf[::-1].tolist()), (0.0, *(cf[1:] * np.arange(1, 6))[::-1].tolist()),
                       (0.0, 0.0, *(cf[2:] * np.array([2.0, 6.0, 12.0, 20.0]))[::-1].tolist())) for cf in coeffs]
        self._names = (*JUMP_PHASES, "stand")

    def _segment(self, t: float) -> int:
        return bisect.bisect_right(self.boundaries, t)

    def phase(self, t: float) -> str:
        """Phase name at time ``t`` [s], one of ``JUMP_PHASES``."""
        return self._names[self._segment(t)]

    def __call__(self, t: float) -> tuple[float, float, float]:
        k = self._segment(t)
        x = 0.0 if k in (0, 6) else t - self._starts[k]
        z, vz, az = [(((((0.0 * x + c5) * x + c4) * x + c3) * x + c2) * x + c1) * x + c0  # Horner's rule from 0
                     for c5, c4, c3, c2, c1, c0 in self._coef[k]]
        return z, vz, az
