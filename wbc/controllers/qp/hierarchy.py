"""Priorities: the levels of a step, and the rows that keep a solved level at its optimum.

``hierarchy=False`` (the default) stacks every task in one level, weighted, with the
regularisers. ``hierarchy=True`` solves one QP per priority level, highest first, each with
its tasks only, then a last level of the regularisers alone. A level keeps those above at
their optimum (the optimal task accelerations of a least-squares level are unique even where
q̈ is not) by rows |R (x − x*)| <= ``hierarchy_tol``, R an independent set of the kept task
rows within the contact constraints (redundant rows make the next level degenerate).
"""

from __future__ import annotations

import numpy as np

from .config import JACOBIAN_RANK_TOL, RANK_TOL, QpConfig
from .layout import Layout


def levels(config: QpConfig, soft: list, force: list) -> list[tuple[list[int], list, bool]]:
    """[(motion task indices, force tasks, is the regularisation level)], highest first.

    Weighted: one level with everything. Hierarchy: one pure level per priority (tasks
    only, so that the regularisers do not bias a level that later levels must keep), then
    a last level of the regularisers alone within what the task levels left free.
    """
    if not config.formulation.hierarchy:
        return [(list(range(len(soft))), list(force), True)]
    prios = sorted({t.priority for t in soft} | {ft.priority for ft in force})
    out = [([i for i, t in enumerate(soft) if t.priority == p], [ft for ft in force if ft.priority == p], False)
           for p in prios]
    out.append(([], [], True))
    return out


def keep_rows(config: QpConfig, lay: Layout, kept: list, lt, lf, index: dict, x: np.ndarray) -> int:
    """Rows that keep every solved level at its optimum; their count (written after the
    base inequality rows).

    The task rows of the levels so far are reduced to an independent set within the
    contact constraints first (the rows J_kept N_c, N_c a basis of null(Jc), by SVD):
    a posture level and the contacts together over-determine q̈, and the redundant rows
    would make the next levels degenerate (proxsuite then reports them infeasible). The
    rows R = Uᵀ J_kept keep |R (x − x*)| <= ``hierarchy_tol``, x* the latest solution.
    """
    nv, tol = lay.nv, config.formulation.hierarchy_tol
    kept.extend(tt.J for tt in lt)
    r = lay.n_in0
    if kept:
        J = np.vstack(kept)
        if lay.m:
            if lay.Nc is None:
                _, sv, Vt = np.linalg.svd(lay.Jc)
                rank = int(np.count_nonzero(sv > JACOBIAN_RANK_TOL * max(sv[0], 1e-300)))
                lay.Nc = Vt[rank:].T
            B = J @ lay.Nc
        else:
            B = J
        U, sv, _ = np.linalg.svd(B, full_matrices=False)
        rank = int(np.count_nonzero(sv > RANK_TOL * max(sv[0], 1e-300))) if sv.size else 0
        R = U[:, :rank].T @ J
        y = R @ x[:nv]
        lay.C[r : r + rank] = 0.0
        lay.C[r : r + rank, :nv] = R
        lay.l[r : r + rank] = y - tol
        lay.u[r : r + rank] = y + tol
        r += rank
    lay.kept_f.extend(lf)
    for ft in lay.kept_f:
        d = len(ft.components)
        idx = lay.force_columns(ft, index)
        lay.C[r : r + d] = 0.0
        lay.C[np.arange(r, r + d), idx] = 1.0
        lay.l[r : r + d] = x[idx] - tol
        lay.u[r : r + d] = x[idx] + tol
        r += d
    return r - lay.n_in0


__all__ = ["keep_rows", "levels"]
