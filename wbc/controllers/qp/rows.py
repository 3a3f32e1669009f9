"""The QP's constraint rows of one step, written into a :class:`~.layout.Layout`.

    A_d q̈ + nle_d − Jc,dᵀ f = 0               d: the 6 base rows (all nv rows in the full form,
                                              with − Sᵀτ)
    Jc q̈ = −(J̇c v + stabilisation)           rigid contacts (``contact.terms`` drift)
    J_h q̈ = f*_h − J̇_h v                      hard tasks
    l_c <= C_c f <= u_c                        contact conditions (constant rows, f_z bounds
                                              ramped here)
    −τ_max <= τ(x) <= τ_max                    τ(x) = K x + k0, K = [A_u, −Jc,uᵀ], k0 = nle_u
    q̈_min(q, v) <= q̈_j <= q̈_max(q, v)        joint position limits over a horizon T

The equality assembly, the torque map and its bounds are the compiled functions of
:mod:`.kernel`, the same ones the compiled build calls.
"""

from __future__ import annotations

import math

import numpy as np

from . import kernel
from .config import QpConfig
from .layout import Layout


def fill_common(config: QpConfig, lay: Layout, robot, contacts, hard_terms) -> np.ndarray:
    """Write this step's constraint rows (and, with the equalities kept, the equality
    penalty); return k0 = τ(0) (na,)."""
    nv, nb, na = lay.nv, lay.nb, lay.na
    A_rb, nle = robot.A, robot.nle
    lay.contact_terms(robot, contacts)
    # equalities: dynamics rows, then contacts (Jc q̈ = −drift), then hard tasks
    Aeq, beq = lay.A, lay.b
    kernel.assemble_equalities(A_rb, nle, lay.Jc, lay.drift, lay.n_dyn, Aeq, beq)
    r = lay.n_dyn + lay.m
    for tt in hard_terms:
        d = tt.J.shape[0]
        Aeq[r : r + d, :nv] = tt.J
        beq[r : r + d] = tt.f_star - tt.drift
        r += d
    # torque map τ = K x + k0 (in the reduced form K is a view of the torque rows of C)
    if not lay.full:
        kernel.torque_map(A_rb, lay.Jc, nb, lay.K)
        k0 = nle[nb:]
    else:
        k0 = lay.k0_zero
    if lay.n_tau:  # −τ_max <= K x + k0 <= τ_max
        kernel.torque_bounds(lay.tau_max, k0, lay.l[lay.r_tau : lay.r_tau + na], lay.u[lay.r_tau : lay.r_tau + na])
    fz_bounds(lay, contacts)
    if lay.n_jl:
        joint_limit_bounds(config, lay, robot)
    if lay.elim is None:
        penalty(config, lay)
    lay.k0 = k0
    return k0


def fz_bounds(lay: Layout, contacts) -> None:
    """The contacts' f_z bounds, f_max ramped during transitions; written where a contact, its
    ramp or its revision (its force limits are attributes) differs from the last write's."""
    state = [(c.ramp, c.revision) for c in contacts]
    last = lay.fz_written
    if last is not None and last[0] == contacts and last[1] == state:
        return
    for c, rz in zip(contacts, lay.fz_rows, strict=True):
        if rz >= 0:
            lay.l[rz] = c.fz_lower()
            lay.u[rz] = c.fz_upper()
    lay.fz_written = (list(contacts), state)


def joint_limit_bounds(config: QpConfig, lay: Layout, robot) -> None:
    """The joint position limits as acceleration bounds over the horizon T:
    q̈ ∈ [2(q_min − q − v T)/T², 2(q_max − q − v T)/T²]."""
    T, na, r = config.limits.joint_limit_horizon, lay.na, lay.r_jl
    q, v = robot.q[robot.nq - na :], robot.v[lay.nb :]
    lay.l[r : r + na] = (2.0 / (T * T)) * (robot.q_min - q - v * T)
    lay.u[r : r + na] = (2.0 / (T * T)) * (robot.q_max - q - v * T)


def penalty(config: QpConfig, lay: Layout) -> None:
    """lay.Hp, lay.gp: the equality penalty ρ‖A x − b‖² of the dynamics rows.

    Zero on the feasible set, so it changes no solution; it makes H positive definite
    where only the equalities fix x (the contact wrenches' base resultant), which a
    solver that keeps the equalities needs. The eliminated form has no use for it.
    """
    nd = lay.n_dyn
    rho = config.weights.equality_penalty
    Ad = lay.A[:nd] * math.sqrt(rho)  # the dynamics rows suffice: εA already covers q̈
    np.dot(Ad.T, Ad, out=lay.Hp)
    np.dot(lay.b[:nd], Ad, out=lay.gp)
    lay.gp *= -math.sqrt(rho)


__all__ = ["fill_common", "fz_bounds", "joint_limit_bounds", "penalty"]
