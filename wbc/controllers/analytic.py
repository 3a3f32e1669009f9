"""The paper's analytic controller: contact-consistent operational-space control.

Park & Khatib (2006), equations (19)-(40), in this project's sign (f: environment on robot).

One step, with k actuated joints, Γ = Sᵀτ and the contact dynamics of ``wbc.dynamics``:

1. Levels, by ``priority`` only (no task is special-cased by its type): tasks of equal
   priority are stacked. Priorities below ``wbc.tasks.POSTURE_PRIORITY`` are strict levels;
   from it on (``PostureTask``'s default) they are null-space posture levels (step 3). For
   a strict level with stacked Jacobian J: Λ, J̄ᵀ, μ, p from (15)-(18); F = Λ f* + μ + p
   (21); X = J̄ᵀ Sᵀ (23).
2. The torque minimising the acceleration energy ½ τᵀ W τ, W = S A⁻¹ (I − Pc) Sᵀ (27),
   subject to X τ = F: τ = X# F with X# = W⁺ Xᵀ (X W⁺ Xᵀ)⁻¹ (29)-(30). W⁺, not W: the
   W-weighted form is not the minimiser. W is rank deficient in multi-contact; its
   pseudo-inverse (rank threshold ``rank_tol``) returns the minimiser of least 2-norm.
   Lower levels act in the null space of the levels above: τ += Nᵀ z with
   Nᵀ = I − X# X (32), solved level by level (recursive null-space projection).
3. Posture in the null space (32)-(34): Γ0 asks a posture level's rows for their f* from
   the zero-torque acceleration, as if alone (for a posture of every actuated joint,
   Γ0 = W⁺ r); τ += Nᵀ Γ0. It is projected, not compensated for the levels above, so it
   meets its f* only where they leave it room (docs/priorities.md).
4. Internal forces (section V.A): torques in the null space of W change only the contact
   wrenches. With two or more contacts they set the contact-force tasks' targets, then
   zero the foot moments except about the axis joining the feet (``wbc.internal_forces``).
5. Reaction-force control (35)-(40): the expected wrenches (35) are checked against the
   contact conditions; violated rows are selected (S_c), driven to their boundary by
   Γ_contact (38)-(40) using the acceleration-energy (+ small 2-norm) inverse, and the
   disturbance to the tasks is compensated in the null space of the contact-force
   control. Rows that the correction pushes out are added and the step repeats.
6. Torque limits, by the same device as the reaction-force control: a selection of the
   saturated rows. When some |τ_j| > τ_max,j, those joints are fixed at their limit,
   τ = E_s τ_s + E_f τ_f (E: columns of the identity), and steps 2-5 are solved again over
   the free joints τ_f with the fixed torques moved into the known terms: W_f = E_fᵀ W E_f
   (27), X_f = X E_f (23), each level's X_f τ_f = F − X E_s τ_s (21), the wrenches
   f = G E_f τ_f + (f₀ + G E_s τ_s) (9), q̈₀ + Φ Sᵀ E_s τ_s (10) for the posture (33). So the
   levels are met as well as the free joints can, in priority order and in the same
   acceleration-energy metric, and the reaction-force control runs again on the re-solved
   torque: the contact conditions are enforced after the re-solve as they are before it.
   Joints the re-solve pushes over their limit are fixed too and the pass repeats. Once no joint
   is over, the fixed joints are offered release one at a time (as an active-set method drops a
   constraint): the one least over its limit in step 5 first, each joint once (no cycling); a
   joint whose re-solve with it free puts its torque inside its limit is freed, that re-solve
   is a candidate and the passes go on from it (``saturation_release=False``: never released).
   Every pass and release trial counts towards ``saturation_iterations``; a pass whose solve
   fails or is not finite ends the passes, the candidates so far kept. The candidates: the
   plain clip of step 5's τ; the clip followed by the reaction-force control (35)-(40) over
   the joints it left free (which restores the contact conditions the clip broke and keeps
   the task forces the clip left); each pass's τ (with any joint still over clipped: the last
   safety). Each is scored in priority order, the contact conditions' violation first, then
   each strict level's max |J q̈ + J̇v − f*| (errors within tolerance count as 0), and the
   first best is kept: the command is never worse, in that order, than the clip it replaces.
   Guarantees: |τ| <= τ_max always; the contact conditions hold to the clamp's accuracy
   when the kept candidate needed no clip (``info["saturation_clipped"] == 0``); when no
   joint is over its limit step 6 does nothing (bit-identical to the step without limits).
   ``info``: ``saturated`` (joints at their limit), ``saturation_kept`` (``clip``,
   ``clip+clamp`` or ``re-solve``), ``saturation_passes`` (of the kept candidate),
   ``saturation_released`` (joints freed before the kept re-solve),
   ``saturation_clipped``, ``task_acc_error`` (after step 6). The status is ``degraded`` when
   the limits bound and the tasks are missed (also when the clamp acted), ``clamped`` when
   they are met with the clamp active.
   What it does not do: in double support a leg joint fixed at its limit takes away
   internal-force freedom (null(W_f) shrinks), so the re-solve may meet the tasks only with
   wrenches far outside the contact conditions; the clamp then costs the tasks more than
   the clip did, and the clip+clamp candidate is kept (the tasks missed as much as by the
   clip). A release is tried only once no joint is over its limit and while passes remain, a
   joint is offered it once, and no joint is fixed below its limit: this is not the bounded
   least-squares optimum that the QP controller computes.

Two paths build the same step (``fast``). The fast path (the default) reads the tasks' and
contacts' rows (J, f* − J̇v; Jc, J̇c v; the contacts' placements; the contact-force targets) from
the QP controller's compiled terms (``wbc.controllers.analytic_terms``: one compiled call for the
built-in tasks and contacts, a user's task by its Python ``terms``) and runs steps 1-5 in one
compiled call (``analytic_pass.first_step``: those terms, the V.A rows, then
``analytic_kernel.first_solve``, numba; its arguments in one address table, kept between steps):
the contact dynamics, each strict level's X and F, W⁺ from one Cholesky of W + ZZᵀ with Z an
orthonormal basis of null(W) taken from the contact geometry (null(W) = Jc,uᵀ null(Jc,bᵀ): the
torques that change only the contact wrenches), the motion torque and the reaction-force control;
a saturation pass is one compiled call too (``analytic_pass.resolve_pass``: W_f⁺ from the same
basis). The reference path (``fast=False``) computes them from the tasks' Python terms with
``wbc.dynamics``, an eigen-decomposition of W and numpy. Step 6's logic
(``analytic_saturation``), the candidates' scores, the free-joint terms and the internal-force rows
are one code for both. Where the kernel cannot vouch for the
reference's answer (a near-singular A or Λc⁻¹, W's spectrum too close to ``rank_tol``) the step
runs on the reference path (on the tasks' Python terms) and says why
(``info["fast_fallback"]``); ``info["path"]`` is ``fast`` or ``reference``. While the base's split
is kept (``Controller._split_kept``: the same objects, the tasks' revisions unchanged) the fast path
takes the last step's levels and terms table again; an unsaturated step skips step 6.

Near-singular mass matrices (links of zero inertia and no armature: iCub's A has condition
≈ 4e18, romeo's is singular): ``wbc.dynamics`` factorises A + δ I on the joint rows, δ a
rotor inertia of ``wbc.linalg.INERTIA_FLOOR_RTOL`` times A's largest joint diagonal entry,
whenever A's Cholesky pivots say it is near-singular (``INERTIA_RCOND``); ``info["inertia_floor"]``
reports δ. A well-conditioned A (Talos, G1) is factorised as it is. The controller's model is
then the robot with that rotor inertia: on a real robot with no rotor inertia the joint without
inertia accelerates more than the controller expects.

Failures: a failed factorisation or decomposition (``LinAlgError``, from non-finite terms)
and a non-finite torque raise :class:`~wbc.controllers.base.NumericalFailure`, which the
base's template turns into the shared fallback command. Rank and conditioning thresholds
are those of ``wbc.linalg``.

Contact transitions (section IV) are the contacts' ramps: the normal-force upper bound
``contact.fz_upper()`` grows from 0 after a contact is made and shrinks to 0 before it is
broken; the reaction-force control keeps fz under it. Contact drift stabilisation: a
contact's ``kp``/``kd`` turn the constraint Jc q̈ + J̇c v = 0 into = −kp e − kd ė.
"""

from __future__ import annotations

import time

import numpy as np

from ..contacts import split
from ..dynamics import contact_dynamics, task_dynamics
from ..errors import ConfigError
from ..internal_forces import InternalRows, internal_force_rows
from ..linalg import (
    INTERNAL_RCOND,
    POSTURE_RCOND,
    TASK_RCOND,
    W_RANK_RTOL,
    WEIGHTED_RCOND,
    pinv,
    pinv_sym,
    top_eig,
    weighted_inverse,
)
from ..tasks import POSTURE_PRIORITY
from .analytic_kernel import clamp, motion_torque
from .analytic_limits import (
    NEW_VIOLATION_TOL,
    UNSATURATED,
    VIOLATION_TOL,
    StepTerms,
    condition_rows,
    level_errors,
    level_scale,
    solve_info,
)
from .analytic_saturation import saturate
from .analytic_terms import AnalyticTerms, StepRows, fast_terms, force_rows
from .base import Command, Controller, FallbackPolicy, NumericalFailure, register


def _stacked_terms(robot, level: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(J, J̇v, f*) of a level's tasks, stacked."""
    terms = [t.terms(robot) for t in level]
    if len(terms) == 1:
        return terms[0].J, terms[0].drift, terms[0].f_star
    return (np.vstack([tt.J for tt in terms]), np.concatenate([tt.drift for tt in terms]),
            np.concatenate([tt.f_star for tt in terms]))


@register("analytic")
class AnalyticController(Controller):
    """Park & Khatib (2006) contact-consistent control.

    Args:
        reaction_force_control: enforce the contact conditions by (35)-(40).
        internal_forces: the section V.A internal-force choice in multi-contact.
        rank_tol: relative eigenvalue threshold of W's pseudo-inverse.
        clamp_iterations: active-set passes of the reaction-force control.
        saturation_iterations: passes of the torque-limit re-solve (step 6) before the final
            clip; each pass fixes at least one more joint at its limit, or offers one fixed joint
            release. 0: the plain clip (the path before step 6 existed), no other candidate.
        saturation_release: offer the fixed joints release once the passes leave no joint over
            its limit (step 6); False: a joint once fixed stays fixed.
        clamp_margin: where the clamp drives a violated row c·f <= d: to c·f = d − margin·|c_fz|·f_z
            (f_z: the contact's normal force before the clamp, 0 if it pulled) [-]. 0, the default,
            is the paper's choice: the boundary itself.
        regularisation: weight of the 2-norm of torque beside the acceleration energy in the
            clamp's inverse (relative to W's mean eigenvalue), > 0.
        task_rcond: relative singular-value threshold of each level's (X W⁺ Xᵀ) inverse.
        degraded_tol: the status is ``degraded`` (not ``ok``) when the model's task
            acceleration misses f* by more than ``degraded_tol · (1 + max|f* − J̇v|)`` [m/s², rad/s²].
        fast: build the step's terms and W⁺ by the compiled kernel (``analytic_kernel``);
            False: by ``wbc.dynamics`` and an eigen-decomposition (the reference path). Steps
            2-6 are the same code on both; ``info["path"]`` says which built the step.
    """

    def __init__(
        self,
        *,
        reaction_force_control: bool = True,
        internal_forces: bool = True,
        rank_tol: float = W_RANK_RTOL,
        clamp_iterations: int = 8,
        saturation_iterations: int = 8,
        clamp_margin: float = 0.0,
        regularisation: float = 1e-6,
        task_rcond: float = TASK_RCOND,
        degraded_tol: float = 1e-6,
        saturation_release: bool = True,
        fast: bool = True,
        fallback: FallbackPolicy | None = None,
    ) -> None:
        super().__init__(fallback=fallback)
        if rank_tol <= 0 or rank_tol >= 1:
            raise ConfigError(f"rank_tol must be in (0, 1), got {rank_tol}")
        if not degraded_tol > 0:
            raise ConfigError(f"degraded_tol must be > 0, got {degraded_tol}")
        if clamp_iterations < 1:
            raise ConfigError(f"clamp_iterations must be >= 1, got {clamp_iterations}")
        self.reaction_force_control = reaction_force_control
        self.internal_forces = internal_forces
        self.rank_tol = rank_tol
        self.clamp_iterations = int(clamp_iterations)
        if int(saturation_iterations) != saturation_iterations or saturation_iterations < 0:
            raise ConfigError(f"saturation_iterations must be an integer >= 0, got {saturation_iterations}")
        self.saturation_iterations = int(saturation_iterations)
        if not 0.0 <= clamp_margin < 1.0:
            raise ConfigError(f"clamp_margin must be in [0, 1), got {clamp_margin}")
        self.clamp_margin = float(clamp_margin)
        if not float(regularisation) > 0.0:  # the clamp's Q = W + ε I must be positive definite (W has a null space)
            raise ConfigError(f"regularisation must be > 0, got {regularisation}")
        self.regularisation = float(regularisation)
        self.task_rcond = float(task_rcond)
        self.degraded_tol = float(degraded_tol)
        self.saturation_release = bool(saturation_release)
        self.fast = bool(fast)
        self._compiled = False  # set per step: the path it runs on
        self._terms = AnalyticTerms()  # the fast path's compiled task and contact terms
        self._rows: StepRows | None = None  # this step's (None: the tasks' Python terms)
        self._ci: np.ndarray | None = None  # this step's V.A rows
        self._ci_made: tuple | None = None  # (buffer, count) of the V.A rows the compiled step made
        self._at_first: tuple = (None,)  # the first solve's (τ, q̈, largest level error, f* scale)
        self._va: InternalRows | None = None  # the V.A layout of the last contact set off the compiled terms
        self._levels: tuple | None = None  # the last step's AnalyticController.levels
        # the compiled step's thresholds and tolerances (first_solve's rcond)
        self._rcond = np.array([self.task_rcond, POSTURE_RCOND, INTERNAL_RCOND, WEIGHTED_RCOND, self.clamp_margin,
                                self.regularisation, VIOLATION_TOL, NEW_VIOLATION_TOL])

    # ------------------------------------------------------------------ the step
    @staticmethod
    def levels(motion: list) -> tuple[list[list], list[list]]:
        """(the strict levels, the null-space posture levels) of the motion tasks, by priority only.

        Tasks of equal priority form one level (stacked), highest priority (lowest number)
        first. Priorities below :data:`~wbc.tasks.POSTURE_PRIORITY` are strict levels, each
        solved exactly in the null space of the levels above (29)-(32). Priorities from
        ``POSTURE_PRIORITY`` on (``PostureTask``'s default) are null-space posture levels
        (32)-(34): each one's Γ0 asks for its own accelerations as if alone and is then
        projected into the null space of the strict levels (not compensated for them, and
        not ordered among themselves: their torques add).
        """
        by_prio: dict[int, list] = {}
        for t in motion:
            by_prio.setdefault(t.priority, []).append(t)
        strict = [by_prio[p] for p in sorted(by_prio) if p < POSTURE_PRIORITY]
        posture = [by_prio[p] for p in sorted(by_prio) if p >= POSTURE_PRIORITY]
        return strict, posture

    def _step(self, robot, contacts: list, motion: list, force: list) -> Command:
        try:
            return self._solve(robot, contacts, motion, force)
        except np.linalg.LinAlgError as exc:  # a factorisation or decomposition failed (non-finite terms)
            raise NumericalFailure(f"analytic step: {exc}", info={"exception": "LinAlgError"}) from exc

    def _solve(self, robot, contacts: list, motion: list, force_tasks: list) -> Command:
        t0 = time.perf_counter()
        kept = self._split_kept and self._levels is not None  # the last step's objects, unchanged
        if not kept:
            self._levels = self.levels(motion)
        strict, posture = self._levels  # type: ignore[misc]
        # the fast path: every built-in task's and contact's rows by one compiled call (J̇v folded
        # into f*: the levels' (J, 0, f* − J̇v)); a user's task joins them by its Python terms
        self._ci = self._ci_made = None
        step_rows = self._rows = (self._terms.rows(robot, contacts, strict, posture, force_tasks, kept) if self.fast
                                  else None)
        built = fast_terms(self, robot, contacts, step_rows) if step_rows is not None else None
        # this step's clamp: compiled, or numpy (a fallback is the whole reference)
        self._compiled = compiled = isinstance(built, tuple)
        if step_rows is not None and isinstance(built, tuple) and built[3] == 0:  # no joint over: step 6 idle
            t_build = time.perf_counter()
            tau, info, status = built[2]
            info.update(UNSATURATED)
            info["path"] = "fast"
            _, qdd, error, f_scale = self._at_first  # the first solve's τ: its q̈, errors, wrenches are known
            f = built[4]
            return self._command(tau, qdd, [f[s] for s in step_rows.parts], status, info, error, f_scale, t0,
                                 t_build)
        path, floor, wpz = "reference", 0.0, None
        n_over = None  # the joints over their limit, where the kernel counted them (-1: τ not finite)
        f_first = None  # the first solve's wrenches, where the kernel formed them
        if compiled:
            terms, wpz, first, n_over, f_first = built  # type: ignore[misc]
            levels = step_rows.levels  # type: ignore[union-attr]
            path = "fast"
            t_build = time.perf_counter()
        else:  # the reference path, on the tasks' Python terms
            levels = [_stacked_terms(robot, level) for level in strict]  # (J, J̇v, f*) per strict level
            rows = []  # null-space posture levels: (J, J̇v, f*, J is every actuated joint)
            for level in posture:
                J, dJ, fs = _stacked_terms(robot, level)
                rows.append((J, dJ, fs, J.shape[0] == robot.na and bool(np.array_equal(J, robot.S))))
            self._rows = None
            terms, floor = self._reference_terms(robot, contacts, levels, rows)
            t_build = time.perf_counter()
            first = self._torque(robot, contacts, force_tasks, terms, wpz)
        if n_over == -1 or (n_over is None and not np.all(np.isfinite(first[0]))):
            # a NaN/inf in a reference, a gain or a model term: a failure status, not NaN torques
            raise NumericalFailure("non-finite torque (check the task references and gains)",
                                   timings={"build": t_build - t0})
        if n_over == 0:  # no joint over its limit: step 6 does nothing
            tau, info, status = first
            info.update(UNSATURATED)
        else:
            tau, info, status = saturate(self, robot, contacts, force_tasks, terms, levels, first,
                                         None if wpz is None else wpz[1])
        info["path"] = path
        if built is not None and path == "reference":
            info["fast_fallback"] = built  # why the compiled terms were not used
        if floor:  # a near-singular A, factorised with a rotor-inertia floor (wbc.linalg)
            info["inertia_floor"] = floor
        if path == "fast" and tau is self._at_first[0]:  # the first solve's τ: its q̈, errors, wrenches are known
            _, qdd, error, f_scale = self._at_first
            f = f_first if f_first is not None else terms.wrenches(tau)
        else:
            qdd = terms.qdd(tau)
            error = max(level_errors(levels, qdd), default=0.0)
            f_scale = max((level_scale(dJ, fs) for _, dJ, fs in levels), default=0.0)
            f = terms.wrenches(tau)
        wrenches = split(contacts, f, copy=False)  # a fresh array: its views
        return self._command(tau, qdd, wrenches, status, info, error, f_scale, t0, t_build)

    def _command(self, tau: np.ndarray, qdd: np.ndarray, wrenches: list, status: str, info: dict, err: float,
                 f_scale: float, t0: float, t_build: float) -> Command:
        """The step's command: ``info["task_acc_error"]`` = ``err``, the largest of the strict
        levels' errors, and the status ``degraded`` where it exceeds ``degraded_tol · (1 + f_scale)``."""
        t_end = time.perf_counter()
        info["task_acc_error"] = err
        # the tasks were not all met (saturation, a conflicting lower level, a singular
        # task): say so, as base.STATUSES documents; a clamp alone is "clamped", a clamp at
        # saturated actuators that misses the tasks is "degraded"
        if err > self.degraded_tol * (1.0 + f_scale) and (status == "ok" or info["saturated"]):
            status = "degraded"
        return Command(tau, qdd, wrenches, status, {"build": t_build - t0, "solve": t_end - t_build}, info)

    @staticmethod
    def _reference_terms(robot, contacts: list, levels: list, rows: list) -> tuple[StepTerms, float]:
        """(the step's terms, the inertia floor δ) by ``wbc.dynamics`` (the reference path)."""
        S = robot.S
        cd = contact_dynamics(robot, contacts)
        PhiS = cd.Phi @ S.T  # (nv, k): q̈ per unit τ
        W = S @ PhiS  # (27)
        W = 0.5 * (W + W.T)
        X, F = [], []
        for J, dJ, fs in levels:
            td = task_dynamics(cd, robot, J, dJ)
            F.append(td.Lambda @ fs + td.mu + td.p)  # (21)
            X.append(td.JbarT @ S.T)  # (23)
        G = -cd.JcbarT @ S.T  # (m, k): wrench per unit τ, from (9)
        lev = np.cumsum([0] + [x.shape[0] for x in X]).astype(np.int64)
        Xa = np.vstack(X) if X else np.zeros((0, W.shape[0]))
        Fa = np.concatenate(F) if F else np.zeros(0)
        return StepTerms(W, PhiS, G, cd.mu_c + cd.p_c, cd.qdd_0, Xa, Fa, lev, rows), cd.inertia_floor

    def _torque(self, robot, contacts: list, force_tasks: list, t: StepTerms,
                wpz: tuple | None = None) -> tuple[np.ndarray, dict, str]:
        """Steps 2-5 over the actuated joints of ``t`` (all, or the free ones of a saturation pass):
        (τ (k,), info, status). ``wpz``: (W⁺, null(W) basis) if known (the compiled terms'),
        else from ``pinv_sym``."""
        k = t.W.shape[0]
        if k == 0:  # every joint saturated: nothing left to solve
            return np.zeros(0), {"w_rank": 0}, "ok"
        if wpz is not None:  # the fast path: W⁺ and null(W) from the kernel, steps 2-4 compiled
            Wp, Z = wpz
            tau = self._motion_compiled(robot, contacts, force_tasks, t, Wp, Z)
        else:
            Wp, Z = pinv_sym(t.W, self.rank_tol)[::2]
            tau = self._motion(robot, contacts, force_tasks, t, Wp, Z)
        clamped = None
        if self.reaction_force_control and contacts:
            tau, n_active, task_err = self._clamp(contacts, t.G, t.f0, t.W, tau, t.X)
            clamped = (n_active, task_err)
        return (tau, *solve_info(k - int(Z.shape[1]), clamped))

    def _motion(self, robot, contacts: list, force_tasks: list, t: StepTerms, Wp: np.ndarray,
                Z: np.ndarray) -> np.ndarray:
        """Steps 2-4 over the k joints of ``t``: τ (k,) of the strict levels, the posture and the
        internal forces, with W⁺ (k, k) and null(W)'s basis Z (k, z)."""
        k = t.W.shape[0]
        tau = np.zeros(k)
        NT = np.eye(k)  # Nᵀ of the levels so far
        for i, (X, F) in enumerate(t.levels()):
            Xh = X if i == 0 else X @ NT
            # lower levels: the threshold is relative to the unprojected level (see weighted_inverse)
            Xs = weighted_inverse(Xh, Wp, self.task_rcond, None if i == 0 else top_eig(X, Wp))  # (29)
            tau += (Xs @ (F - X @ tau)) if i == 0 else NT @ (Xs @ (F - X @ tau))
            NT = NT - (Xs @ Xh if i == 0 else NT @ Xs @ Xh)  # (32)
        for rows in t.posture:
            tau += NT @ self._posture_torque(rows, t, Wp)  # (34): Γ = Σ J̄ᵀF + Nᵀ Γ0
        # keep the motion part only: torques in null(W) are spent on internal forces below
        if Z.shape[1]:
            tau -= Z @ (Z.T @ tau)
        # internal forces (section V.A) and contact-force tasks, in null(W)
        if Z.shape[1] and (self.internal_forces or force_tasks):
            tau += self._internal(robot, contacts, force_tasks, t.G, Z, t.G @ tau + t.f0)
        return tau

    @staticmethod
    def _posture_torque(rows: tuple, t: StepTerms, Wp: np.ndarray) -> np.ndarray:
        """Γ0 (k,) of the null-space posture level (33): the least-norm torque giving the level's
        stacked rows (J, J̇v, f*) their f* from the zero-torque acceleration q̈0,
        J Φ Sᵀ Γ0 = f* − J q̈0 − J̇v."""
        J, dJ, fs, all_joints = rows
        Y = J @ t.PhiS  # (rows, k): the rows' accelerations per unit τ
        r = fs - J @ t.qdd0 - dJ
        if all_joints and Y.shape[1] == Y.shape[0]:
            return Wp @ r  # every actuated joint, all free: Y = S Φ Sᵀ = W, whose pseudo-inverse we have
        return np.linalg.pinv(Y, rcond=POSTURE_RCOND) @ r

    # ------------------------------------------------------------------ pieces
    def _internal(self, robot, contacts, force_tasks, G, Z, f_task) -> np.ndarray:
        """τ_int in null(W): contact-force targets first, then the section V.A moments."""
        GZ = G @ Z  # internal wrench directions
        z = np.zeros(Z.shape[1])
        N = np.eye(Z.shape[1])
        C, targets = force_rows(contacts, force_tasks, G.shape[0])
        if C.shape[0]:
            M = C @ GZ
            Mp = pinv(M, INTERNAL_RCOND)
            z = Mp @ (targets - C @ f_task)
            N = N - Mp @ M
        if self.internal_forces:
            Ci = internal_force_rows(robot, contacts)
            if Ci.shape[0]:
                CGZ = Ci @ GZ
                M = CGZ @ N
                # threshold relative to the unprojected rows: rows the force tasks already fix get no inverse
                ref = float(np.linalg.norm(CGZ, 2)) if C.shape[0] else None
                z = z + N @ (pinv(M, INTERNAL_RCOND, ref) @ (-(Ci @ (f_task + GZ @ z))))
        return Z @ z

    def _motion_compiled(self, robot, contacts, force_tasks, t: StepTerms, Wp, Z) -> np.ndarray:
        """Steps 2-4 of :meth:`_torque` by the compiled ``motion_torque`` (the fast path's first solve)."""
        k, m = t.W.shape[0], t.G.shape[0]
        lev, X, F = t.lev, t.X, t.F
        nv = t.PhiS.shape[0]
        post = np.zeros((len(t.posture), 3), dtype=np.int64)
        r0 = 0
        for i, (J, _, _, every) in enumerate(t.posture):
            # 1: Y = W (all free); 2: Y = W's free columns, its null space Z's (a saturation pass)
            post[i] = (r0, r0 + J.shape[0], 0 if not (every and J.shape[1] == nv) else 1 if k == J.shape[0] else 2)
            r0 += J.shape[0]
        if t.posture:
            Jp = np.vstack([p[0] for p in t.posture])
            dJp = np.concatenate([p[1] for p in t.posture])
            fsp = np.concatenate([p[2] for p in t.posture])
        else:
            Jp, dJp, fsp = np.zeros((0, nv)), np.zeros(0), np.zeros(0)
        use = Z.shape[1] and (self.internal_forces or force_tasks)
        if not use:
            Cf, tf, Ci = np.zeros((0, m)), np.zeros(0), np.zeros((0, m))
        else:
            Cf, tf = (self._rows.Cf, self._rows.tf) if self._rows is not None else force_rows(contacts, force_tasks,
                                                                                             m)
            Ci = self._internal_rows(robot, contacts) if self.internal_forces else np.zeros((0, m))
        return motion_torque(Wp, Z, X, F, lev, t.PhiS, t.qdd0, Jp, dJp, fsp, post, t.G, t.f0, Cf, tf,
                             np.ascontiguousarray(Ci), self.task_rcond, POSTURE_RCOND, INTERNAL_RCOND)

    def _internal_rows(self, robot, contacts) -> np.ndarray:
        """The section V.A rows (r, m) (``internal_force_rows``), once per step (the re-solves
        share them). On the compiled terms the fast step made them (``analytic_pass.first_step``);
        off them, the rows at the robot's placements with the contact set's layout kept
        (:class:`~wbc.internal_forces.InternalRows`, while the same contacts come back)."""
        if self._ci is None and self._ci_made is not None:
            ci, n = self._ci_made
            self._ci = ci[:n]
        if self._ci is None:
            va = self._va
            if va is None or va.contacts != contacts:
                self._va = va = InternalRows(contacts)
            else:
                va.follow()
            self._ci = np.ascontiguousarray(internal_force_rows(robot, contacts, layout=va.layout))
        return self._ci

    def _clamp(self, contacts, G, f0, W, tau, X):
        """Reaction-force control (35)-(40) by an active set over the condition rows; X (r_s, k):
        the strict levels stacked."""
        C, d, fz_col = condition_rows(contacts)
        if self._compiled:  # the same active set, compiled
            return clamp(C, d, fz_col, np.ascontiguousarray(G), f0, np.ascontiguousarray(W), tau, X,
                         self.clamp_margin, self.regularisation, self.clamp_iterations, VIOLATION_TOL,
                         NEW_VIOLATION_TOL, WEIGHTED_RCOND)
        CG = C @ G
        f = G @ tau + f0
        # the clamp drives a row to its boundary, or clamp_margin × its normal-force term inside
        rows = np.arange(C.shape[0])
        inset = self.clamp_margin * np.abs(C[rows, fz_col]) * np.maximum(f[fz_col], 0.0)
        viol = C @ f - d
        active = viol > VIOLATION_TOL
        if not active.any():
            return tau, 0, 0.0
        k = W.shape[0]
        Q = W + self.regularisation * max(np.trace(W) / k, 1e-12) * np.eye(k)
        Qinv = np.linalg.inv(Q)
        X_top = top_eig(X, Qinv)
        tau_task = tau
        for _ in range(self.clamp_iterations):
            A = CG[active]
            target = d[active] - inset[active]
            resid = target - C[active] @ (G @ tau_task + f0)
            A_s = weighted_inverse(A, Qinv)  # (39)
            dtau = A_s @ resid  # (40)
            if X.shape[0]:
                N1 = np.eye(k) - A_s @ A
                XN = X @ N1
                # relative to the unprojected tasks: a task the clamp leaves no room for is not
                # "compensated" by inverting round-off
                dtau = dtau + N1 @ (weighted_inverse(XN, Qinv, WEIGHTED_RCOND, X_top) @ (-(X @ dtau)))
            tau_new = tau_task + dtau
            viol = C @ (G @ tau_new + f0) - d
            newly = (viol > NEW_VIOLATION_TOL) & ~active
            if not newly.any():
                break
            active |= newly
        err = float(np.max(np.abs(X @ (tau_new - tau_task)))) if X.shape[0] else 0.0
        return tau_new, int(active.sum()), err


@register("analytic_plain")
class PlainAnalyticController(AnalyticController):
    """The analytic controller without reaction-force control (35)-(40), without the section V.A
    internal-force choice and without the torque-limit re-solve (step 6: its torques are clipped,
    ``saturation_iterations=0``): the baseline that shows what those recover."""

    def __init__(self, **kw) -> None:
        kw.setdefault("reaction_force_control", False)
        kw.setdefault("internal_forces", False)
        kw.setdefault("saturation_iterations", 0)
        super().__init__(**kw)
