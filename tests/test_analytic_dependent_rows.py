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


@pytest.mark.parametrize("name", ["talos", "g1"])
def test_force_task_with_internal_forces_equals_the_reference(name, record_property):
    """The wipe behaviour's contact set: both feet and a hand on a pane (its whole wrench set by a
    contact-force task, the section V.A rows between the feet; on odd seeds a foot's whole wrench
    set too, so that the force tasks leave the V.A rows no freedom). The internal-force step inverts the
    V.A rows in the force task's null space relative to the unprojected rows' largest singular
    value; the fast path bounds it (‖·‖_F) for its QR shortcut: torques equal the reference's.
    The contact conditions' clamp (35)-(40) is off and the torque limits lifted: on these made-up
    states it would bind twenty rows, where the reference itself moves beyond TOL at round-off
    (``tests/test_analytic_fast.py`` covers the clamp)."""
    r = wbc.load_robot(name)
    r.tau_max = np.full(r.na, np.inf)
    worst = 0.0
    for seed in range(6):
        q, v = _state(r, seed)
        r.update(q, v)
        hand = wbc.PlaneContact(r.hand("right"), 0.04, 0.04, mu=0.6)
        hand.internal_force_choice = False
        contacts = [*_feet(r), hand]
        push = wbc.ContactForceTask(hand, [0.0, 0.0, 20.0 + 5.0 * seed, 0.0, 0.0, 0.0], weight=1.0)
        tasks = [*_tasks(r, seed), push, wbc.PostureTask(r)]
        if seed % 2:  # the lighter foot's whole wrench set too (wipe's split): V.A is left no freedom
            tasks.append(wbc.ContactForceTask(contacts[1], [0.0, 0.0, 150.0, 0.0, 0.0, 0.0], weight=1.0))
        fast = AnalyticController(reaction_force_control=False).compute(r, contacts, tasks)
        ref = AnalyticController(fast=False, reaction_force_control=False).compute(r, contacts, tasks)
        assert fast.info["path"] == "fast" and ref.info["path"] == "reference"
        worst = max(worst, float(np.max(np.abs(fast.tau - ref.tau))) / (1.0 + float(np.max(np.abs(ref.tau)))))
        for wf, wr in zip(fast.wrenches, ref.wrenches, strict=True):  # the expected contact wrenches (9)
            np.testing.assert_allclose(wf, wr, atol=1e-7 * (1.0 + np.abs(wr).max()))
    _report(record_property, f"fast_vs_reference_rel_force_task[{name}]", worst)
    assert worst <= TOL
