"""The QP's objective, ½ xᵀHx + gᵀx, of weighted squares (the general build's).

    Σ_tasks  w ‖J q̈ + J̇v − f*‖²                  motion tasks (of one priority level)
    + Σ_force w ‖f_sel − f_target‖²                 ContactForceTask
    + ε_a (q̈ᵀ A q̈ + 2 nleᵀ q̈)                      acceleration energy (``energy="paper"``)
    + w_int ‖C_int f‖²                              internal forces, the paper's V.A rows
    + w_tb ‖Tᵀ τ(x)‖²                               least-norm torque among what C_int leaves
    + ε_τ ‖τ(x)‖²                                   optional plain torque weight
    + w_ref ‖Nᵀ (f − f_split)‖²                     optional: ``force_reference="split"``
    + ρ ‖A_d x − b_d‖²                              zero on the feasible set: definiteness only

The V.A terms are the compiled functions of :mod:`.kernel` (``two_soles``,
``internal_forces``), the ones the compiled build calls: one implementation.
"""

from __future__ import annotations

import numpy as np

from ..base import reference_split
from . import kernel
from .config import RANK_TOL, QpConfig
from .layout import Layout


def regularise(config: QpConfig, lay: Layout, robot, contacts, k0: np.ndarray) -> None:
    """lay.H, lay.g = the equality penalty plus the regularisers (the module docstring)."""
    w = config.weights
    nv, m = lay.nv, lay.m
    H, g = lay.H, lay.g
    K = lay.K
    ea, et = w.acceleration_energy, w.torque_weight
    if lay.full or et == 0:
        np.copyto(H, lay.Hp)
        np.copyto(g, lay.gp)
        if lay.full and et > 0:
            H[lay.tau_diag, lay.tau_diag] += et
    else:
        np.dot(K.T, K, out=H)
        H *= et
        H += lay.Hp
        np.dot(k0, K, out=g)
        g *= et
        g += lay.gp
    H[:nv, :nv] += ea * robot.A
    if w.energy == "paper":
        g[:nv] += ea * robot.nle
    if lay.choice:
        internal_force_terms(lay, H, g, k0)
    if m and len(contacts) >= 2 and w.force_reference == "split" and w.force_reference_weight > 0:
        split_reference(w.force_reference_weight, lay, robot, contacts, H, g)


def internal_force_terms(lay: Layout, H: np.ndarray, g: np.ndarray, k0: np.ndarray) -> None:
    """The V.A internal-force terms (w_int ‖C_int f‖² and the least-norm-torque tie-break)
    added to H, g: the two soles' closed form where it applies (``lay.two_planes``; their
    centres apart), else the generic SVD basis. lay.geo must hold this step's contacts."""
    if lay.two_planes and kernel.two_soles(H, g, lay.K, lay.Jc, k0, lay.geo, lay.prm, lay.iprm, lay.N2):
        return
    kernel.internal_forces(H, g, lay.K, lay.Jc, k0, lay.geo, lay.mblk, lay.prm, lay.nb, lay.M_stack)


def split_reference(weight: float, lay: Layout, robot, contacts, H: np.ndarray, g: np.ndarray) -> None:
    """w_ref ‖Nᵀ(f − f_ref)‖², N an orthonormal basis of the internal forces (no base
    wrench): the reference picks the internal forces only, never the motion, so it cannot
    sag the CoM (a cost on f itself trades the tasks for the reference)."""
    nv, m = lay.nv, lay.m
    Jb = lay.Jc[:, : lay.nb]
    _, sv, Vt = np.linalg.svd(Jb.T)
    rank = int(np.count_nonzero(sv > RANK_TOL * max(sv[0], 1e-300))) if sv.size else 0
    N = Vt[rank:]  # (r, m)
    if N.shape[0]:
        f_ref = reference_split(robot, contacts)
        fs = slice(nv, nv + m)
        H[fs, fs] += weight * (N.T @ N)
        g[fs] -= weight * (N.T @ (N @ f_ref))


def add_tasks(lay: Layout, H: np.ndarray, g: np.ndarray, terms, force, index: dict) -> None:
    """Σ w ‖J q̈ + J̇v − f*‖² of the motion tasks' ``terms`` and Σ w ‖f_sel − f_target‖² of
    the contact-force tasks ``force`` (``index``: contact id -> position), added to H, g."""
    nv = lay.nv
    if terms:
        if len(terms) == 1:
            J, w, r = terms[0].J, terms[0].weight, terms[0].f_star - terms[0].drift
        else:
            J = np.vstack([tt.J for tt in terms])
            w = np.concatenate([tt.weight for tt in terms])
            r = np.concatenate([tt.f_star - tt.drift for tt in terms])
        WJ = w[:, None] * J
        H[:nv, :nv] += J.T @ WJ
        g[:nv] -= r @ WJ
    for ft in force:
        idx = lay.force_columns(ft, index)
        H[idx, idx] += ft.weight
        g[idx] -= ft.weight * ft.target


__all__ = ["add_tasks", "internal_force_terms", "regularise", "split_reference"]
