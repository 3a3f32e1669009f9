"""The simulator's state read, compiled: MuJoCo's (qpos, qvel) as pinocchio's (q, v) in one pass.

Called by :meth:`wbc.sim.Simulator.state` at every control step. Pinocchio's q is MuJoCo's
qpos with the base quaternion reordered (w, x, y, z) -> (x, y, z, w) and the joints in the
robot's order; v's base linear part is the world one rotated into the base frame (Rᵀ v),
its base angular part and joint rates are qvel's (reordered). The first call compiles
(seconds; cached on disk by numba beside this module).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..jit import warm


@njit(cache=True)
def pin_state(qpos, qvel, R9, q_from, v_from, q, v):  # pragma: no cover - compiled
    """q = qpos[q_from] (nq,); v[0:3] = Rᵀ qvel[0:3] with R9 the base rotation (9,) row-major
    (summed left to right, as numpy's ``qvel[0:3] @ R``); v[3:] = qvel[v_from] (nv - 3,)."""
    for k in range(q.shape[0]):
        q[k] = qpos[q_from[k]]
    for j in range(3):
        v[j] = qvel[0] * R9[j] + qvel[1] * R9[3 + j] + qvel[2] * R9[6 + j]
    for k in range(v_from.shape[0]):
        v[3 + k] = qvel[v_from[k]]


def warm_up() -> None:
    """Compile (or load) :func:`pin_state` for contiguous arrays, saying so on a cold start."""

    def run() -> None:
        idx = np.arange(3, dtype=np.intp)
        pin_state(np.zeros(7), np.zeros(6), np.eye(3).reshape(9), idx, idx, np.empty(3), np.empty(6))

    warm("the simulator's state read", run, (pin_state,))
