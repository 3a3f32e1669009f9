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

from ..jit import warm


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
    left = robot.world_placement(foot_frame_id(robot, "left"))
    right = robot.world_placement(foot_frame_id(robot, "right"))
    side, share = lighter_foot_share(zmp, left.translation, right.translation)
    w = np.zeros(6)
    w[:3] = (left if side == "left" else right).rotation.T @ (share * force)
    return side, w


_FOOT_IDS: WeakKeyDictionary = WeakKeyDictionary()


def foot_frame_id(robot, side: str) -> int:
    """The frame index of ``robot.foot(side)``, looked up once per robot (a per-step helper's
    lookup by name would search the model's frames every step)."""
    ids = _FOOT_IDS.get(robot)
    if ids is None:
        ids = _FOOT_IDS[robot] = {}
    fid = ids.get(side)
    if fid is None:
        fid = ids[side] = robot.frame_id(robot.foot(side))
    return fid


def least_torque_wrenches(robot, contacts) -> list[np.ndarray]:
    """Static contact wrenches (one (c.dim,) array per contact) holding the robot against gravity
    with the least torque relative to each joint's limit.

    Minimises ‖(g_a − J_aᵀ f) / τ_max‖² + Σ_c ε_c ‖f_c‖² subject to the floating-base equilibrium
    J_uᵀ f = g_u (a KKT system, :func:`least_torque_kkt`), at the robot model's current state.
    ε_c = 1e-7 + 1e-3 (1 − ramp) grows as contact c's transition ramp goes to zero, so a contact
    being made or broken takes little load; a line contact's moments (roll along the line, yaw) get
    1e-3 more and a unilateral plane contact's moments 3e-4 more (keep the CoP off the edges).
    The solve is compiled: call :func:`warm_up` at the behaviour's setup.
    """
    r = robot
    J = np.concatenate([c.jacobian(r) for c in contacts])  # (m, nv): each contact's (dim, nv) rows
    reg: list[float] = []  # one entry a row of f, as Python floats (numpy's per-contact arrays cost more)
    for c in contacts:
        e = 1e-7 + 1e-3 * (1.0 - min(max(c.ramp, 0.0), 1.0))
        extra = 1e-3 if c.kind == "line" else 3e-4 if c.kind == "plane" and not c.bilateral else 0.0
        reg += [e] * min(c.dim, 3) + [e + extra] * (c.dim - 3)
    sol = least_torque_kkt(J, r.n_base, r.tau_max ** -2.0, r.g, np.array(reg))
    out, o = [], 0
    for c in contacts:
        out.append(sol[o : o + c.dim])
        o += c.dim
    return out


@njit(cache=True, error_model="numpy")
def least_torque_kkt(J, nb, w2, g, reg):  # pragma: no cover - compiled
    """The stacked wrenches f (m,) minimising ‖(g_a − J_aᵀ f) ∘ √w2‖² + Σ reg_i f_i² subject to
    J_uᵀ f = g_u: the KKT system [[H, J_u], [J_uᵀ, 0]] [f; λ] = [J_a (w2 ∘ g_a); g_u] with
    H = J_a diag(w2) J_aᵀ + diag(reg). J (m, nv) the contacts' stacked rows, ``nb`` the base's
    columns (J = [J_u J_a]), w2 (nv − nb,), g (nv,) the gravity torques [N·m], reg (m,)."""
    m, nv = J.shape
    n = m + nb
    K = np.zeros((n, n))
    rhs = np.zeros(n)
    for i in range(m):
        for j in range(i + 1):
            s = 0.0
            for k in range(nb, nv):
                s += J[i, k] * w2[k - nb] * J[j, k]
            K[i, j] = s
            K[j, i] = s
        K[i, i] += reg[i]
        s = 0.0
        for k in range(nb, nv):
            s += J[i, k] * w2[k - nb] * g[k]
        rhs[i] = s
        for k in range(nb):
            K[i, m + k] = J[i, k]
            K[m + k, i] = J[i, k]
    for k in range(nb):
        rhs[m + k] = g[k]
    return np.linalg.solve(K, rhs)[:m]


def warm_up() -> None:
    """Compile (or load from numba's cache) :func:`least_torque_kkt`, saying so on a cold start: a
    behaviour that calls :func:`least_torque_wrenches` calls this at its setup, outside the loop."""
    def run() -> None:
        least_torque_kkt(np.eye(7), 6, np.ones(1), np.zeros(7), np.ones(7))  # a regular KKT system

    warm("the least-torque wrench targets", run, (least_torque_kkt,))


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
