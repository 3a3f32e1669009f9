"""Timed footsteps, their contact schedule and ZMP reference (:class:`Footstep`, :class:`ContactPhase`,
:class:`FootstepPlan`), and the CoM that follows it by ZMP preview control (:class:`ZmpPreviewCoM`)."""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import solve_discrete_are

from ..errors import ConfigError
from ._common import ZMP_BLENDS, FloatArray, Triple, _check_side, _mj_basis, _other, _positive, _vec3
from .minjerk import SwingTrajectory, Trajectory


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
