"""Step 6 of the analytic controller, the torque limits (``wbc.controllers.analytic``'s module
docstring describes the step, its order and its guarantees): :func:`saturate` fixes the joints
over their limit, re-solves steps 2-5 over the others (:func:`resolve`; on the fast path a pass is
one compiled call, :func:`pass_compiled`), offers the fixed joints release, and keeps the best
candidate by :func:`~.analytic_limits.scores` (one compiled call for all of them). The same code
for both paths.

A re-solve is a function of the fixed joints and their torques alone, so each such set is solved
once per step (:class:`_Passes`): a release trial that returns to the set of an earlier pass
(typically: the joint fixed last is offered first, and that pass had it over its limit) or to no
joint fixed (steps 2-5's own answer) takes that answer. It still counts as a trial towards
``saturation_iterations``: the decisions are those of re-solving every time."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..linalg import TINY
from .analytic_kernel import restricted_pinv
from .analytic_limits import NEW_VIOLATION_TOL, UNSATURATED, StepTerms, better, condition_rows, scores, solve_info
from .analytic_pass import resolve_pass

if TYPE_CHECKING:
    from .analytic import AnalyticController


def saturate(ctrl: AnalyticController, robot, contacts: list, force_tasks: list, t: StepTerms, levels: list,
             first: tuple[np.ndarray, dict, str], Z: np.ndarray | None) -> tuple[np.ndarray, dict, str]:
    """Step 6, the torque limits (module docstring): (τ (k,), info, status) of the best
    candidate. ``levels``: (J, J̇v, f*) per strict level; ``first``: steps 2-5's (τ, info, status);
    ``Z``: the fast path's basis of null(W) (k, z), None on the reference path."""
    tmax = robot.tau_max
    tau, info, status = first
    over = np.abs(tau) > tmax
    if not over.any():
        info.update(UNSATURATED)
        return tau, info, status
    lo = -tmax

    def clip(x: np.ndarray) -> np.ndarray:
        """x clipped to the limits (np.clip's values, without its dispatch)."""
        return np.minimum(np.maximum(x, lo), tmax)

    conditions = condition_rows(contacts) if ctrl.reaction_force_control and contacts else None
    n_over = int(np.count_nonzero(over))
    clipped = clip(tau)
    # candidates: (τ, info, status, kept: what it is, passes, joints clipped, joints at the limit)
    cands = [(clipped, info, status, "clip", 0, n_over, n_over)]
    if conditions is not None and ctrl.saturation_iterations and n_over < tau.shape[0]:
        # the clip, and the reaction-force control (35)-(40) run again over the joints it left free
        under = ~over
        tr = t.restricted(under, clipped)
        tau_free, n_active, err = ctrl._clamp(contacts, tr.G, tr.f0, tr.W, clipped[under], tr.X)  # (35)-(40)
        cand = clipped.copy()
        cand[under] = tau_free
        still = np.abs(cand) > tmax
        info_c = {**info, "clamped_rows": n_active, "clamp_task_force_error": err}
        cands.append((clip(cand), info_c, "clamped" if n_active else status, "clip+clamp", 0,
                      int(np.count_nonzero(still)), int(np.count_nonzero(over | still))))
    k = tau.shape[0]
    fixed = np.zeros(k, dtype=bool)
    tau_fixed = np.zeros(k)
    # the order in which fixed joints are offered release: least over their limit in step 5 first
    order = np.argsort(np.abs(tau) / np.maximum(tmax, TINY)).tolist()
    tried = [False] * k  # offered release (each joint once: no cycling)
    n_pass, n_released = 0, 0
    passes = _Passes(ctrl, robot, contacts, force_tasks, t, Z, conditions, first)

    def add_resolved(tau: np.ndarray, over: np.ndarray, info_p: dict, status_p: str) -> None:
        """A re-solve's candidate, with the passes and releases so far."""
        cands.append((clip(tau), {**info_p, "saturation_released": n_released}, status_p,
                      "re-solve", n_pass, int(np.count_nonzero(over)), int(np.count_nonzero(fixed | over))))

    while n_pass < ctrl.saturation_iterations:
        n_pass += 1
        # fix the joints over their limit at it, re-solve steps 2-5 over the others
        fixed |= over
        tau_fixed[over] = np.copysign(tmax[over], tau[over])
        solved = passes.solve(fixed, tau_fixed)
        if solved is None:  # a decomposition failed or the torque is not finite: keep the candidates so far
            break
        tau, info_p, status_p = solved
        over = np.abs(tau) > tmax  # the fixed joints are at their limit, not over it
        add_resolved(tau, over, info_p, status_p)
        # release (active-set style): a fixed joint whose re-solve with it free puts its torque
        # inside its limit is freed; one trial per pass, each joint offered once
        while not over.any() and ctrl.saturation_release and n_pass < ctrl.saturation_iterations:
            j = next((j for j in order if fixed[j] and not tried[j]), -1)
            if j < 0:
                break
            tried[j] = True
            n_pass += 1
            fixed[j] = False
            solved = passes.solve(fixed, tau_fixed)
            if solved is None or not abs(solved[0][j]) < tmax[j]:
                fixed[j] = True  # it stays at its limit
                continue
            n_released += 1
            tau, info_p, status_p = solved
            over = np.abs(tau) > tmax
            add_resolved(tau, over, info_p, status_p)
        if not over.any():
            break
    errs = scores(t, levels, conditions, np.array([c[0] for c in cands]), ctrl.degraded_tol, NEW_VIOLATION_TOL)
    i_best = 0
    for i in range(1, len(cands)):
        if better(errs[i], errs[i_best]):
            i_best = i
    tau, info, status, kept, n_pass, n_clipped, n_sat = cands[i_best]
    info.update(saturated=n_sat, saturation_passes=n_pass, saturation_clipped=n_clipped, saturation_kept=kept)
    return tau, info, status


class _Passes:
    """A step's re-solves (:func:`resolve`), each set of fixed joints and torques solved once: a
    release trial often returns to the set of the pass before it, or to no joint fixed (steps
    2-5's own answer, ``first``). Holds what every pass of the step shares: the contact conditions
    and, on the fast path, the compiled pass's rows (:func:`pass_rows`)."""

    __slots__ = ("ctrl", "robot", "contacts", "force_tasks", "t", "Z", "conditions", "rows", "memo")

    def __init__(self, ctrl: AnalyticController, robot, contacts: list, force_tasks: list, t: StepTerms,
                 Z: np.ndarray | None, conditions, first: tuple[np.ndarray, dict, str]):
        self.ctrl, self.robot, self.contacts, self.force_tasks = ctrl, robot, contacts, force_tasks
        self.t, self.Z, self.conditions = t, Z, conditions
        self.rows: tuple | None = None  # made at the first pass
        k = t.W.shape[0]
        self.memo: dict[bytes, tuple[np.ndarray, dict, str] | None] = {
            _key(np.zeros(k, dtype=bool), np.zeros(k)): first}

    def solve(self, fixed: np.ndarray, tau_fixed: np.ndarray) -> tuple[np.ndarray, dict, str] | None:
        """:func:`resolve` over the joints not ``fixed``, or the earlier answer for the same set."""
        key = _key(fixed, tau_fixed)
        if key not in self.memo:
            if self.rows is None and self.Z is not None:
                self.rows = pass_rows(self.ctrl, self.robot, self.contacts, self.force_tasks, self.t, self.conditions)
            self.memo[key] = resolve(self.ctrl, self.robot, self.contacts, self.force_tasks, self.t, fixed, tau_fixed,
                                     self.Z, self.rows)
        return self.memo[key]


def _key(fixed: np.ndarray, tau_fixed: np.ndarray) -> bytes:
    """A re-solve's inputs that vary within a step: the fixed joints (bool (k,)) and their torques."""
    return fixed.tobytes() + tau_fixed[fixed].tobytes()


def resolve(ctrl: AnalyticController, robot, contacts: list, force_tasks: list, t: StepTerms, fixed: np.ndarray,
            tau_fixed: np.ndarray, Z: np.ndarray | None,
            rows: tuple | None = None) -> tuple[np.ndarray, dict, str] | None:
    """Steps 2-5 over the joints not ``fixed`` (bool (k,)), the fixed ones at ``tau_fixed`` (k,)
    (21)-(40): (τ (k,), info, status), or None when a decomposition failed or τ is not finite.
    ``Z``: null(W)'s basis (the fast path: W_f⁺ from it, :func:`restricted_pinv`), or None;
    ``rows``: :func:`pass_rows` of the step (the fast path's compiled pass), or None."""
    free = ~fixed
    try:
        if Z is not None and rows is not None and free.any():  # the fast path: the pass compiled
            solved = pass_compiled(ctrl, t, Z, free, tau_fixed, rows)
            if solved is not None:
                return solved if np.all(np.isfinite(solved[0])) else None
        tr = t.restricted(free, tau_fixed)
        wpz = None if Z is None else restricted_pinv(tr.W, Z, free, ctrl.rank_tol)
        tau_free, info, status = ctrl._torque(robot, contacts, force_tasks, tr, wpz)
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(tau_free)):
        return None
    tau = tau_fixed.copy()
    tau[free] = tau_free
    return tau, info, status


def pass_rows(ctrl: AnalyticController, robot, contacts: list, force_tasks: list, t: StepTerms,
              conditions) -> tuple | None:
    """What every compiled pass of a step shares (:func:`pass_compiled`): the fast path's rows
    (``ctrl._rows``), the contact-force tasks' rows and targets (Cf, tf), the V.A rows Ci, the
    contact conditions (C, d, fz_col; ``conditions``, :func:`condition_rows`' or None) and whether
    the reaction-force control runs; None off the fast path's rows."""
    r = ctrl._rows
    if r is None:
        return None
    m = t.G.shape[0]
    use = ctrl.internal_forces or force_tasks
    Cf, tf = (r.Cf, r.tf) if use else (np.zeros((0, m)), np.zeros(0))
    Ci = ctrl._internal_rows(robot, contacts) if ctrl.internal_forces and m else np.zeros((0, m))
    clamp_on = conditions is not None
    C, d, fz = conditions if clamp_on else (np.zeros((0, m)), np.zeros(0), np.zeros(0, dtype=np.int64))
    return r, Cf, tf, np.ascontiguousarray(Ci), C, d, fz, clamp_on


def pass_compiled(ctrl: AnalyticController, t: StepTerms, Z: np.ndarray, free: np.ndarray, tau_fixed: np.ndarray,
                  rows: tuple) -> tuple[np.ndarray, dict, str] | None:
    """:func:`resolve` by the compiled pass (``analytic_pass.resolve_pass``): steps 2-5 over
    the ``free`` joints on the fast path's rows (``rows``: :func:`pass_rows`); None where the
    kernel leaves W_f⁺ to the reference's ``pinv_sym`` (then :func:`resolve` goes on by
    ``AnalyticController._torque``)."""
    r, Cf, tf, Ci, C, d, fz, clamp_on = rows
    st, tau, n_active, err, rank = resolve_pass(
        t.W, t.PhiS, t.G, t.f0, t.qdd0, t.X, t.F, t.lev, r.Jt, r.zero, r.rt, r.post, Z, free, tau_fixed, Cf, tf,
        Ci, C, d, fz, clamp_on, ctrl.rank_tol, ctrl._rcond, ctrl.clamp_iterations)
    if st:
        return None
    return (tau, *solve_info(rank, (n_active, err) if clamp_on else None))
