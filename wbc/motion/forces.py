"""Contact-force targets a behaviour hands to :class:`~wbc.tasks.ContactForceTask` s.

* :func:`double_support_split`: in double support, the wrench of the less loaded foot that gives
  it its planned share of the feet's total force (no squeeze, no twist between the feet).
* :func:`least_torque_wrenches`: the static wrench distribution over a contact set that holds the
  robot against gravity with the least torque relative to each joint's limit.
* :func:`sliding_friction`: the kinetic friction a sliding contact drags along its path.
* :func:`stepped_bound`: a contact's force bound ramped in whole steps.

Forces in N, moments in N·m; a contact's wrench in its own frame, [f; m] as the contact orders it.
"""

from __future__ import annotations

import math
from weakref import WeakKeyDictionary

import numpy as np
from numba import njit

from ..contacts import LOCAL, Contact
from ..jit import warm
from ..linalg_compiled import chol, chol_solve_inplace, lower_solve_rows


def lighter_foot_share(zmp: np.ndarray, p_left: np.ndarray, p_right: np.ndarray) -> tuple[str, float]:
    """The less loaded foot and its share in [0, 0.5] of the load, from the ZMP (2,) [m] between the
    sole centres ``p_left``, ``p_right`` (their first two entries [m]): the ZMP's projection on the
    segment joining them, clipped to it (share of the right foot 0 at the left sole, 1 at the right one)."""
    # on Python floats (numpy's operations on 2-vectors cost more), summed as numpy's dot does
    zx, zy, lx, ly = float(zmp[0]), float(zmp[1]), float(p_left[0]), float(p_left[1])
    dx, dy = float(p_right[0]) - lx, float(p_right[1]) - ly
    share_r = min(max(((zx - lx) * dx + (zy - ly) * dy) / max(dx * dx + dy * dy, 1e-9), 0.0), 1.0)
    return ("right", share_r) if share_r <= 0.5 else ("left", 1.0 - share_r)


def double_support_split(robot, zmp: np.ndarray, force: np.ndarray) -> tuple[str, np.ndarray]:
    """The target of the less loaded foot in double support: (side, wrench (6,) in its sole frame).

    The foot (``robot.foot(side)`` at the robot model's current state) carries ``share × force``
    (``force`` (3,) [N]: the total the feet exert, world frame, e.g. m (c̈ + g)) and no moment about
    its centre; the other foot takes the rest. Asked of one foot only: targets on both feet would
    also fix the total, which is not an internal force.
    """
    fl, fr = foot_frame_ids(robot)
    side, share = lighter_foot_share(zmp, robot.world_position(fl), robot.world_position(fr))
    w = np.zeros(6)
    w[:3] = robot.world_rotation(fl if side == "left" else fr).T @ (share * force)
    return side, w


_FOOT_IDS: WeakKeyDictionary = WeakKeyDictionary()


def foot_frame_ids(robot) -> tuple[int, int]:
    """The frame indices of ``robot.foot("left")`` and ``robot.foot("right")``, looked up once per
    robot (a per-step helper's lookup by name would search the model's frames every step)."""
    ids = _FOOT_IDS.get(robot)
    if ids is None:
        ids = _FOOT_IDS[robot] = (robot.frame_id(robot.foot("left")), robot.frame_id(robot.foot("right")))
    return ids


def least_torque_wrenches(robot, contacts) -> list[np.ndarray]:
    """Static contact wrenches (one (c.dim,) array per contact) holding the robot against gravity
    with the least torque relative to each joint's limit.

    Minimises ‖(g_a − J_aᵀ f) / τ_max‖² + Σ_c ε_c ‖f_c‖² subject to the floating-base equilibrium
    J_uᵀ f = g_u (a KKT system, :func:`least_torque_kkt`), at the robot model's current state.
    ε_c = 1e-7 + 1e-3 (1 − ramp) grows as contact c's transition ramp goes to zero, so a contact
    being made or broken takes little load; a line contact's moments (roll along the line, yaw) get
    1e-3 more and a unilateral plane contact's moments 3e-4 more (keep the CoP off the edges)
    (:func:`_regularisation`). The solve is compiled: call :func:`warm_up` at the behaviour's setup.
    A caller that asks at every step keeps a :class:`LeastTorqueWrenches` instead.
    """
    return LeastTorqueWrenches(robot)(contacts)


class LeastTorqueWrenches:
    """:func:`least_torque_wrenches` of ``robot`` at its current state, called with the contacts,
    for a caller that asks at every step (a behaviour): the contact set's tables (each contact's
    dimension and moments' extra ε, and on the compiled frame path its Jacobian rows' places in
    the frame kernel's :attr:`~wbc.frames.FrameKernel.jacobian_rows`) are kept while the same
    contacts, unchanged (their revisions), are asked about and the kernel's buffer stays (its
    generation); the kernel then reads the contacts' rows from the frame kernel's table."""

    def __init__(self, robot) -> None:
        self.robot = robot
        self._key: tuple | None = None
        self._spec = np.zeros((0, 3))  # per contact (dim, ramp, moments' extra ε): the kernel's spec
        self._bounds: list[tuple[int, int]] = []  # per contact its rows of the stacked wrench
        self._rows: np.ndarray | None = None  # the stacked rows in the frame kernel's jacobian_rows
        self._all_rows = np.zeros(0, dtype=np.intp)  # 0, ..., m − 1: the rows of J stacked here
        self._ramps: list[float] | None = None  # the ramps in _spec (None: to be written)

    def _set_key(self, contacts) -> bool:
        """Whether the key of ``contacts`` (the objects, their revisions, the frame kernel's
        generation) is the tables'; it becomes theirs."""
        fk = self.robot.frame_kernel
        key = (tuple(contacts), [c.revision for c in contacts], None if fk is None else fk.generation)
        same = key == self._key
        self._key = key
        return same

    def _build(self, contacts) -> None:
        """The tables of ``contacts``."""
        r, fk = self.robot, self.robot.frame_kernel
        self._spec = np.array([(c.dim, c.ramp, 1e-3 if c.kind == "line" else 3e-4 if c.kind == "plane"
                                and not c.bilateral else 0.0) for c in contacts], dtype=float).reshape(-1, 3)
        self._bounds, o = [], 0
        for c in contacts:
            self._bounds.append((o, o + c.dim))
            o += c.dim
        self._rows = None
        self._ramps = None
        self._all_rows = np.arange(o)
        if fk is not None and all(type(c).jacobian is Contact.jacobian for c in contacts):
            slots = [r.frame_slot(c.fid(r), LOCAL) for c in contacts]  # (registering renews the buffer)
            self._rows = np.concatenate([6 * s + c.rows for s, c in zip(slots, contacts, strict=True)])
        self._set_key(contacts)

    def __call__(self, contacts) -> list[np.ndarray]:
        """The wrenches, one (c.dim,) array per contact of ``contacts`` (views of one solution),
        the contacts' ramps written into the kernel's spec where they changed; the weights
        τ_max⁻² from the robot's ``tau_max`` as it is at this call (it may be changed in place)."""
        r = self.robot
        if not self._set_key(contacts):
            self._build(contacts)
        spec = self._spec
        ramps = [c.ramp for c in contacts]
        if ramps != self._ramps:  # (mostly all 1.0, step after step)
            spec[:, 1] = self._ramps = ramps
        if self._rows is not None:  # each contact's (dim, nv) rows among the frame kernel's
            J, rows = r.frame_kernel.jacobian_rows, self._rows
        else:
            J = np.concatenate([c.jacobian(r) for c in contacts])
            rows = self._all_rows
        sol = _least_torque(J, rows, r.n_base, r.tau_max, r.g, spec)
        return [sol[a:b] for a, b in self._bounds]


@njit(cache=True, error_model="numpy")
def _regularisation(spec, m):  # pragma: no cover - compiled
    """reg (m,): per row of contact c (``spec[c]`` = (dim, ramp, extra)) ε_c = 1e-7 + 1e-3 (1 −
    clip(ramp, 0, 1)), and ε_c + extra on its moment rows (those past the third)."""
    reg = np.empty(m)
    o = 0
    for c in range(spec.shape[0]):
        d = int(spec[c, 0])
        e = 1e-7 + 1e-3 * (1.0 - min(max(spec[c, 1], 0.0), 1.0))
        for k in range(d):
            reg[o + k] = e + spec[c, 2] if k >= 3 else e
        o += d
    return reg


@njit(cache=True, error_model="numpy")
def _least_torque(J, rows, nb, tau_max, g, spec):  # pragma: no cover - compiled
    """:func:`least_torque_kkt` with w2 = τ_max⁻² (nv − nb,) and reg from the contacts' ``spec``
    (:func:`_regularisation`)."""
    return least_torque_kkt(J, rows, nb, tau_max ** -2.0, g, _regularisation(spec, rows.shape[0]))


#: below this ratio of the Schur complement's smallest to largest Cholesky pivot (squared, about its
#: condition number's inverse) :func:`least_torque_kkt` solves the whole KKT system by LU instead
SCHUR_MIN_RCOND = 1e-8


@njit(cache=True, error_model="numpy")
def least_torque_kkt(J, rows, nb, w2, g, reg):  # pragma: no cover - compiled
    """The stacked wrenches f (m,) minimising ‖(g_a − J_aᵀ f) ∘ √w2‖² + Σ reg_i f_i² subject to
    J_uᵀ f = g_u: the KKT system [[H, J_u], [J_uᵀ, 0]] [f; λ] = [b; g_u] with
    H = J_a diag(w2) J_aᵀ + diag(reg) and b = J_a (w2 ∘ g_a). The contacts' stacked rows are
    rows ``rows`` (m,) of ``J`` (·, nv) (a table of frame Jacobian rows, or the stacked rows
    themselves with ``rows = arange(m)``); ``nb`` the base's columns (J = [J_u J_a]), w2 (nv − nb,),
    g (nv,) the gravity torques [N·m], reg (m,) > 0.

    By the Schur complement of H = L Lᵀ (positive definite): W = L⁻¹ J_u, w = L⁻¹ b,
    S = Wᵀ W (= J_uᵀ H⁻¹ J_u), λ = S⁻¹ (Wᵀ w − g_u), f = L⁻ᵀ (w − W λ); by LU of the whole system
    where S is singular or ill-conditioned (contacts that leave the base free:
    :data:`SCHUR_MIN_RCOND`)."""
    m = rows.shape[0]
    na = J.shape[1] - nb
    sw = np.sqrt(w2)
    Jw = np.empty((m, na))  # J_a diag(√w2), gathered: H and b by two BLAS products
    for i in range(m):
        Ji = J[rows[i]]
        for k in range(na):
            Jw[i, k] = Ji[nb + k] * sw[k]
    H = Jw @ Jw.T
    for i in range(m):
        H[i, i] += reg[i]
    rhs = Jw @ (sw * g[nb:])
    L = np.empty((m, m))
    if chol(H, L)[0] > 0.0:
        W = np.empty((m, nb + 1))  # [J_u b], solved in place into L⁻¹ [J_u b] = [W w]
        for i in range(m):
            Ji = J[rows[i]]
            for k in range(nb):
                W[i, k] = Ji[k]
            W[i, nb] = rhs[i]
        lower_solve_rows(L, W)
        S = np.zeros((nb, nb))  # Wᵀ W (lower triangle, then mirrored), λ's right-hand side Wᵀ w − g_u
        lam = -g[:nb]
        for i in range(m):
            for a in range(nb):
                wa = W[i, a]
                for b in range(a + 1):
                    S[a, b] += wa * W[i, b]
                lam[a] += wa * W[i, nb]
        for a in range(nb):
            for b in range(a):
                S[b, a] = S[a, b]
        Ls = np.empty((nb, nb))
        dmin, dmax = chol(S, Ls)
        if dmin > 0.0 and dmin * dmin >= SCHUR_MIN_RCOND * dmax * dmax:
            chol_solve_inplace(Ls, lam)
            f = np.empty(m)
            for i in range(m - 1, -1, -1):  # f = L⁻ᵀ (w − W λ)
                s = W[i, nb]
                for a in range(nb):
                    s -= W[i, a] * lam[a]
                for j in range(i + 1, m):
                    s -= L[j, i] * f[j]
                f[i] = s / L[i, i]
            return f
    # the whole system by LU
    n = m + nb
    K = np.zeros((n, n))
    b_full = np.zeros(n)
    K[:m, :m] = H
    for i in range(m):
        b_full[i] = rhs[i]
        Ji = J[rows[i]]
        for k in range(nb):
            K[i, m + k] = Ji[k]
            K[m + k, i] = Ji[k]
    for k in range(nb):
        b_full[m + k] = g[k]
    return np.linalg.solve(K, b_full)[:m]


def warm_up() -> None:
    """Compile (or load from numba's cache) the least-torque solve, saying so on a cold start: a
    behaviour that calls :func:`least_torque_wrenches` calls this at its setup, outside the loop."""
    def run() -> None:
        _least_torque(np.eye(7)[:6], np.arange(6), 6, np.ones(1), np.zeros(7), np.array([[6.0, 1.0, 0.0]]))  # regular

    warm("the least-torque wrench targets", run, (_least_torque,))


def sliding_friction(v_ref: np.ndarray, normal: np.ndarray, mu: float, fn: float, v0: float) -> np.ndarray:
    """Kinetic friction (3,) [N, world] on a contact sliding at ``v_ref`` (3,) [m/s] on a surface of
    unit ``normal`` (3,): −μ f_n v̂ with v̂ the tangential direction, smoothed near rest as
    v_t / √(|v_t|² + v0²) (``v0`` [m/s]); ``fn`` [N] the normal force."""
    vt = v_ref - normal * float(v_ref @ normal)
    return -mu * fn * vt / math.sqrt(float(vt @ vt) + v0 ** 2)


def stepped_bound(f_max: float, ramp: float, levels: int) -> float:
    """A force bound [N] ramped in ``levels`` whole steps: f_max ⌈ramp · levels⌉ / levels, at least
    0.2 / levels of f_max (so that a bound kept by value changes ``levels`` times, not every step)."""
    return f_max * max(math.ceil(ramp * levels - 1e-9), 0.2) / levels
