"""The simulator's array work of a control step, compiled: one call each instead of numpy's.

- :func:`pin_state` (:meth:`wbc.sim.Simulator.state`): MuJoCo's (qpos, qvel) as pinocchio's
  (q, v): q is qpos with the base quaternion reordered (w, x, y, z) -> (x, y, z, w) and the
  joints in the robot's order; v's base linear part is the world one rotated into the base
  frame (Rᵀ v), its base angular part and joint rates are qvel's (reordered);
- :func:`step_inputs` (:meth:`wbc.sim.Simulator.step`): the torques into MuJoCo's controls,
  checked finite, and the step's start state saved.

The first call compiles (seconds; cached on disk by numba beside this module).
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


@njit(cache=True)
def step_inputs(tau, ctrl, qpos, qvel, qpos_start, qvel_prev):  # pragma: no cover - compiled
    """ctrl = tau (na,); when every entry is finite, the start state saved (qpos_start = qpos,
    qvel_prev = qvel) and True; else False (nothing saved)."""
    finite = True
    for k in range(ctrl.shape[0]):
        ctrl[k] = tau[k]
        finite = finite and np.isfinite(tau[k])
    if finite:
        qpos_start[:] = qpos
        qvel_prev[:] = qvel
    return finite


def warm_up() -> None:
    """Compile (or load) the kernels for contiguous arrays, saying so on a cold start."""

    def run() -> None:
        idx = np.arange(3, dtype=np.intp)
        pin_state(np.zeros(7), np.zeros(6), np.eye(3).reshape(9), idx, idx, np.empty(3), np.empty(6))
        step_inputs(np.zeros(3), np.zeros(3), np.zeros(7), np.zeros(6), np.zeros(7), np.zeros(6))

    warm("the simulator's step", run, (pin_state, step_inputs))
