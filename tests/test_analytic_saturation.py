"""Step 6's bookkeeping (``wbc.controllers.analytic_saturation``, ``analytic_limits``): the
candidates' compiled scores against numpy's formulas on seeded terms, and the re-solves kept per
step (each set of fixed joints solved once) against a step that solves every pass and release
trial afresh, on saturated states of Talos on one foot, both paths."""

from __future__ import annotations

import numpy as np
import pytest

import wbc
from wbc.controllers import analytic_saturation
from wbc.controllers.analytic import AnalyticController
from wbc.controllers.analytic_limits import StepTerms, level_errors, scores


def _numpy_scores(t: StepTerms, levels: list, conditions, tau: np.ndarray, degraded_tol: float,
                  violation_tol: float) -> list[float]:
    """The scores' definition in numpy, one candidate: max(C f − d, 0) of f = G τ + f0, then per
    level max |J q̈ + J̇v − f*| at q̈ = PhiS τ + q̈0, each 0 within its tolerance."""
    qdd = t.PhiS @ tau + t.qdd0
    out = []
    if conditions is not None:
        C, d, _ = conditions
        viol = max(float(np.max(C @ (t.G @ tau + t.f0) - d)), 0.0)
        out.append(viol if viol > violation_tol else 0.0)
    for J, dJ, fs in levels:
        err = float(np.max(np.abs(J @ qdd + dJ - fs)))
        out.append(err if err > degraded_tol * (1.0 + float(np.max(np.abs(fs - dJ)))) else 0.0)
    return out


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("with_conditions", [True, False])
def test_scores_equal_numpy(seed, with_conditions):
    """Seeded terms, three levels and five candidates, tolerances set between the candidates' errors
    (some entries zeroed, some not): the compiled scores equal the numpy formulas to round-off, and
    level_errors equals them at the candidates' q̈."""
    rng = np.random.default_rng(seed)
    k, nv, m, n = 9, 15, 6, 10
    t = StepTerms(np.eye(k), rng.standard_normal((nv, k)), rng.standard_normal((m, k)), rng.standard_normal(m),
                  rng.standard_normal(nv), np.zeros((0, k)), np.zeros(0), np.zeros(1, dtype=np.int64), [])
    levels = []
    for r in (3, 1, 6):  # met at τ = 0 up to 0.01: small candidates within the tolerance, large ones not
        J, dJ = rng.standard_normal((r, nv)), rng.standard_normal(r)
        levels.append((J, dJ, J @ t.qdd0 + dJ + 0.01 * rng.standard_normal(r)))
    C = rng.standard_normal((n, m))
    d = C @ t.f0 + 1.0  # met with a margin at τ = 0
    conditions = (C, d, np.zeros(n, dtype=np.int64)) if with_conditions else None
    taus = rng.standard_normal((5, k)) * np.array([0.01, 0.1, 1.0, 10.0, 100.0])[:, None]
    # tolerances between the candidates' errors: the small ones fall within, the large ones not
    degraded_tol, violation_tol = 0.05, 0.5
    got = scores(t, levels, conditions, taus, degraded_tol, violation_tol)
    want = np.array([_numpy_scores(t, levels, conditions, tau, degraded_tol, violation_tol) for tau in taus])
    assert got.shape == want.shape == (5, len(levels) + with_conditions)
    assert np.count_nonzero(want == 0.0) >= 1 and np.count_nonzero(want) >= 1  # both sides of a tolerance
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-12)
    for tau in taus:
        qdd = t.PhiS @ tau + t.qdd0
        want_err = [float(np.max(np.abs(J @ qdd + dJ - fs))) for J, dJ, fs in levels]
        np.testing.assert_allclose(level_errors(levels, qdd), want_err, rtol=1e-13, atol=1e-12)


def _one_foot(robot: wbc.RobotModel) -> tuple[list, list]:
    """Talos on its left foot at the nominal placements (CoM beside the stance foot): CoM, torso
    orientation, the right foot's pose, posture; most steps clamp, many saturate."""
    lx, ly = robot.sole_size
    contacts = [wbc.PlaneContact(robot.foot("left"), lx, ly)]
    com = wbc.ComTask()
    com.set_reference(robot.com)
    torso = wbc.FrameTask(robot.profile.torso, "orientation", kp=50.0)
    torso.set_reference(robot.placement(robot.profile.torso))
    foot = wbc.FrameTask(robot.foot("right"), "pose")
    foot.set_reference(robot.placement(robot.foot("right")))
    return contacts, [com, torso, wbc.PostureTask(robot), foot]


@pytest.mark.parametrize("fast", [True, False])
def test_each_fixed_set_solved_once_changes_nothing(fast, monkeypatch):
    """Talos on one foot, seeded velocities: step 6 that takes a repeated set of fixed joints from
    its earlier re-solve (or, for no joint fixed, from steps 2-5) gives the torques and step-6 info
    of step 6 re-solving every pass and trial afresh, bit for bit on the reference path and to
    round-off on the fast path (whose no-joint-fixed answer comes from first_solve, not the pass
    kernel). The repeated sets occur: both kinds of hit are counted."""
    r = wbc.load_robot("talos")
    q = r.q_nominal.copy()
    r.update(q, np.zeros(r.nv))
    contacts, tasks = _one_foot(r)
    rng = np.random.default_rng(0)
    hits = {"earlier pass": 0, "no joint fixed": 0}
    orig = analytic_saturation._Passes.solve

    def counted(self, fixed, tau_fixed):
        if analytic_saturation._key(fixed, tau_fixed) in self.memo:
            hits["no joint fixed" if not fixed.any() else "earlier pass"] += 1
        return orig(self, fixed, tau_fixed)

    def afresh(self, fixed, tau_fixed):
        if self.rows is None and self.Z is not None:
            self.rows = analytic_saturation.pass_rows(self.ctrl, self.robot, self.contacts, self.force_tasks,
                                                      self.t, self.conditions)
        return analytic_saturation.resolve(self.ctrl, self.robot, self.contacts, self.force_tasks, self.t, fixed,
                                           tau_fixed, self.Z, self.rows)

    kept, plain = AnalyticController(fast=fast), AnalyticController(fast=fast)
    saturated = 0
    for _ in range(40):
        r.update(q, 0.01 * rng.standard_normal(r.nv))
        with monkeypatch.context() as mp:
            mp.setattr(analytic_saturation._Passes, "solve", counted)
            a = kept.compute(r, contacts, tasks)
        with monkeypatch.context() as mp:
            mp.setattr(analytic_saturation._Passes, "solve", afresh)
            b = plain.compute(r, contacts, tasks)
        assert a.info["path"] == b.info["path"] == ("fast" if fast else "reference")
        saturated += a.info["saturated"] > 0
        if fast:
            np.testing.assert_allclose(a.tau, b.tau, rtol=0, atol=1e-12 * (1 + np.abs(b.tau).max()))
        else:
            np.testing.assert_array_equal(a.tau, b.tau)
        assert a.status == b.status
        for key in ("saturated", "saturation_kept", "saturation_passes", "saturation_released", "saturation_clipped",
                    "clamped_rows"):
            assert a.info.get(key) == b.info.get(key), key
    assert saturated >= 5
    assert hits["earlier pass"] >= 1 and hits["no joint fixed"] >= 1, hits
