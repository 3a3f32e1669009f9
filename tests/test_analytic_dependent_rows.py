"""A strict level whose rows depend on each other, as the humanoid behaviours stack them (CoM,
torso and pelvis orientation at one priority in double support: with both feet fixed, the pelvis
and the two torso joints leave one of the nine directions unreachable). Λ⁻¹ (15) and X W⁺ Xᵀ (29)
of that level are singular; the fast path inverts them by a pivoted Cholesky where the split is
clear (``wbc.linalg_compiled.psd_pinv_clear``) and must still equal the reference path, whose
eigen-decompositions drop the same eigenvalue, on seeded states of Talos and G1."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from test_analytic import _feet, _report, _state, _tasks

import wbc
from wbc.controllers.analytic import AnalyticController
from wbc.dynamics import contact_dynamics
from wbc.linalg import TASK_LAMBDA_RCOND
from wbc.linalg_compiled import psd_pinv_clear, psd_top_bound

TOL = 1e-9  # relative to 1 + max|τ| [-], as tests/test_analytic_fast.py


@pytest.mark.parametrize(("name", "dependent"), [("talos", 1), ("g1", 3)])
def test_dependent_rows_take_the_pivoted_inverse_and_equal_the_reference(name, dependent, record_property):
    """Talos: CoM, torso and pelvis orientation (one dependent direction, the behaviours' level).
    G1's three waist joints leave that level full rank: a second torso-orientation task with its
    own reference joins it (three dependent directions, conflicting references)."""
    r = wbc.load_robot(name)
    worst, shortcut = 0.0, 0
    for seed in range(6):
        q, v = _state(r, seed)
        r.update(q, v)
        contacts = _feet(r)
        tasks = _tasks(r, seed)
        pelvis = wbc.FrameTask(r.base_frame, "orientation", kp=50.0)
        tilt = pin.exp3(0.02 * np.random.default_rng(seed).standard_normal(3))
        pelvis.set_reference(r.placement(r.base_frame).rotation @ tilt)
        tasks.append(pelvis)
        if dependent == 3:
            again = wbc.FrameTask(r.profile.torso, "orientation", kp=30.0, name="torso again")
            again.set_reference(r.placement(r.profile.torso).rotation)
            tasks.append(again)
        level = list(tasks)
        tasks.append(wbc.PostureTask(r))
        # the level's Λ⁻¹ = J Φ Jᵀ (15): eigenvalues at round-off, the pivoted inverse applies
        J = np.vstack([t.jacobian(r) for t in level])
        Phi = contact_dynamics(r, contacts).Phi
        Linv = J @ Phi @ J.T
        w = np.linalg.eigvalsh(Linv)
        assert w[dependent - 1] < 1e-12 * w[-1] < w[dependent] * 1e-6, w  # that many dependent directions
        shortcut += psd_pinv_clear(Linv, TASK_LAMBDA_RCOND, w[-1], psd_top_bound(Linv))[0]
        fast = AnalyticController().compute(r, contacts, tasks)
        ref = AnalyticController(fast=False).compute(r, contacts, tasks)
        assert fast.info["path"] == "fast" and ref.info["path"] == "reference"
        worst = max(worst, float(np.max(np.abs(fast.tau - ref.tau))) / (1.0 + float(np.max(np.abs(ref.tau)))))
        np.testing.assert_allclose(fast.qdd, ref.qdd, atol=1e-8 * (1 + np.abs(ref.qdd).max()))
    _report(record_property, f"fast_vs_reference_rel_dependent[{name}]", worst)
    assert shortcut == 6
    assert worst <= TOL
