"""The pieces of the analytic controller's step 6, the torque limits (``wbc.controllers.analytic``'s
module docstring describes the step, its order and its guarantees).

:class:`StepTerms` holds what steps 2-5 need over the actuated joints and gives the same terms
over the free joints of a saturation pass (:meth:`StepTerms.restricted`); :func:`scores` and
:func:`better` order the torque candidates (the contact conditions first, then the levels in
priority order). Shapes: k actuated joints (all, or the free ones), m stacked contact rows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .analytic_pass import candidate_scores, level_errors_at, level_scales, restrict

#: a contact condition row c·f <= d counts as violated above this [N, N·m]
VIOLATION_TOL = 1e-9
#: a row the clamp's correction pushes out is added to the active set above this [N, N·m]
NEW_VIOLATION_TOL = 1e-6
#: step 6's info when no joint is over its limit
UNSATURATED = {"saturated": 0, "saturation_passes": 0, "saturation_clipped": 0}


@dataclass(slots=True)
class StepTerms:
    """What steps 2-5 need at one state, over k actuated joints (all, or the free ones).

    W (k, k) (27); PhiS (nv, k) q̈ per unit τ; G (m, k) contact wrench per unit τ (9); f0 (m,)
    the wrenches at τ = 0; qdd0 (nv,) q̈ at τ = 0; X (r_s, k) (23) and F (r_s,) (21) of the strict
    levels stacked, level i rows lev[i]:lev[i + 1] (``lev`` (n_s + 1,) int); posture: (J, J̇v, f*,
    every actuated joint?) per null-space posture level.
    """

    W: np.ndarray
    PhiS: np.ndarray
    G: np.ndarray
    f0: np.ndarray
    qdd0: np.ndarray
    X: np.ndarray
    F: np.ndarray
    lev: np.ndarray
    posture: list

    def levels(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """(X (r_i, k), F (r_i,)) of each strict level, views."""
        lev = self.lev
        return [(self.X[a:b], self.F[a:b]) for a, b in zip(lev[:-1], lev[1:], strict=True)]

    def qdd(self, tau: np.ndarray) -> np.ndarray:
        """q̈ (nv,) at the torque τ (k,) (10)."""
        return self.PhiS @ tau + self.qdd0

    def wrenches(self, tau: np.ndarray) -> np.ndarray:
        """The stacked contact wrenches (m,) at the torque τ (k,) (9)."""
        return self.G @ tau + self.f0

    def restricted(self, free: np.ndarray, tau_fixed: np.ndarray) -> StepTerms:
        """The terms over the free joints (bool mask (k,)), the others' torque fixed at
        ``tau_fixed`` (k,) (its free entries are ignored): τ = E_s τ_s + E_f τ_f, the fixed
        joints' torque moved into the known terms (:func:`~.analytic_pass.restrict`)."""
        W, PhiS, G, f0, qdd0, X, F = restrict(self.W, self.PhiS, self.G, self.f0, self.qdd0, self.X, self.F, free,
                                              tau_fixed)
        return StepTerms(W, PhiS, G, f0, qdd0, X, F, self.lev, self.posture)


_LAST: list = [None, None]  # condition_rows' last (blocks, result): a contact's inequalities are cached arrays


def condition_rows(contacts: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The contact conditions C f <= d of the stacked wrenches f (m,): C (n, m), d (n,), and
    each row's contact normal-force column (n,) (int). The same arrays as the last call's when
    every contact returns the same (cached) ``inequalities()`` arrays, the same C and columns with
    a new d where only their right-hand sides are new (a transition's ramp): read them, do not
    write them."""
    blocks = [c.inequalities() for c in contacts]
    last = _LAST[0]
    if last is not None and len(last) == len(blocks):
        same_c = same_d = True
        for a, b in zip(last, blocks, strict=True):  # (a loop: at every step, cheaper than two all())
            if a[0] is not b[0]:
                same_c = False
                break
            same_d = same_d and a[1] is b[1]
        if same_c and same_d:
            return _LAST[1]
        if same_c:
            C, _, fz_col = _LAST[1]
            _LAST[0], _LAST[1] = blocks, (C, np.concatenate([b[1] for b in blocks]), fz_col)
            return _LAST[1]
    m = sum(c.dim for c in contacts)
    C = np.zeros((sum(b[0].shape[0] for b in blocks), m))
    d = np.concatenate([b[1] for b in blocks])
    fz_col = np.zeros(C.shape[0], dtype=int)
    r0 = c0 = 0
    for (Ci, _), c in zip(blocks, contacts, strict=True):
        C[r0 : r0 + Ci.shape[0], c0 : c0 + c.dim] = Ci
        fz_col[r0 : r0 + Ci.shape[0]] = c0 + 2
        r0 += Ci.shape[0]
        c0 += c.dim
    _LAST[0], _LAST[1] = blocks, (C, d, fz_col)
    return C, d, fz_col


def solve_info(w_rank: int, clamped: tuple[int, float] | None) -> tuple[dict, str]:
    """Steps 2-5's (info, status): W's rank, and where the reaction-force control ran
    (``clamped``: its active rows and max |X Δτ|), ``clamped_rows`` and, when a row was active,
    ``clamp_task_force_error`` and the status ``clamped`` (else ``ok``)."""
    info: dict = {"w_rank": w_rank}
    if clamped is None:
        return info, "ok"
    n_active, err = clamped
    info["clamped_rows"] = n_active
    if not n_active:
        return info, "ok"
    info["clamp_task_force_error"] = err
    return info, "clamped"


def _stacked(levels: list) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The levels (J (r_i, nv), J̇v, f* (r_i,)) stacked: (J (r, nv), J̇v (r,), f* (r,), lev (n_s + 1,))."""
    if not levels:
        return np.zeros((0, 0)), np.zeros(0), np.zeros(0), np.zeros(1, dtype=np.int64)
    ends = [0]
    for J, _, _ in levels:
        ends.append(ends[-1] + J.shape[0])
    lev = np.array(ends, dtype=np.int64)
    if len(levels) == 1:
        J, dJ, fs = levels[0]
        return np.ascontiguousarray(J), np.ascontiguousarray(dJ), np.ascontiguousarray(fs), lev
    return (np.vstack([lv[0] for lv in levels]), np.concatenate([lv[1] for lv in levels]),
            np.concatenate([lv[2] for lv in levels]), lev)


def level_errors(levels: list, qdd: np.ndarray) -> list[float]:
    """max |J q̈ + J̇v − f*| [m/s², rad/s²] of each level (J, J̇v, f*) at q̈ (nv,)
    (:func:`~.analytic_pass.level_errors_at`)."""
    J, dJ, fs, lev = _stacked(levels)
    if not J.shape[0]:
        return [0.0] * len(levels)
    return level_errors_at(J, dJ, fs, lev, np.ascontiguousarray(qdd, dtype=float)).tolist()


def better(a, b) -> bool:
    """Whether the scores a, b (errors in priority order, 0 within tolerance) order a first:
    lexicographically, the first differing entry decides."""
    for x, y in zip(a, b, strict=True):
        if x != y:
            return x < y
    return False


def level_scale(dJ: np.ndarray, fs: np.ndarray) -> float:
    """max |f* − J̇v| [m/s², rad/s²] of a level (J, J̇v, f*): the scale of its error's tolerance,
    ``degraded_tol · (1 + scale)``. The fast path's levels hold (J, 0, f* − J̇v): the same number."""
    return float(level_scales(np.ascontiguousarray(dJ, dtype=float), np.ascontiguousarray(fs, dtype=float),
                              np.array([0, fs.shape[0]], dtype=np.int64))[0])


def scores(t: StepTerms, levels: list, conditions, taus: np.ndarray, degraded_tol: float,
           violation_tol: float) -> np.ndarray:
    """The torque candidates' errors in priority order (n_c, n), a row per candidate τ of ``taus``
    (n_c, k), for :func:`better`: the contact conditions' largest violation max(C f − d) [N, N·m]
    (``conditions``: :func:`condition_rows`' output, or None without reaction-force control), then
    each strict level's max |J q̈ + J̇v − f*| (``levels``: (J, J̇v, f*) each); an entry within its
    tolerance (``violation_tol``; for a level ``degraded_tol · (1 + max|f* − J̇v|)``,
    :func:`level_scale`) is 0. One compiled call (:func:`~.analytic_pass.candidate_scores`)."""
    J, dJ, fs, lev = _stacked(levels)
    nv = t.PhiS.shape[0]
    if not J.shape[0]:
        J = np.zeros((0, nv))
    on = conditions is not None
    C, d, _ = conditions if on else (np.zeros((0, t.G.shape[0])), np.zeros(0), None)
    c = np.ascontiguousarray
    return candidate_scores(c(taus), c(t.PhiS), c(t.qdd0), c(t.G), c(t.f0), c(C), c(d), J, dJ, fs, lev,
                            float(degraded_tol), on, float(violation_tol))
