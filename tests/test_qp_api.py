"""The QP package's public surface: configuration, ``build``, ``cmd.info["path"]``, failures.

* Flat options map one to one onto the frozen configuration groups; bad ones fail at
  construction naming the valid choices.
* ``build`` returns the problem the controller solves: solved by another back-end and
  expanded by the variable map, it gives the controller's command, and the dynamics hold
  for the map's slices (checked against the robot's own matrices).
* The compiled V.A internal-force terms equal a numpy computation of them from
  ``internal_force_rows`` and an SVD null space (this file's reference implementation).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_qp import _hard_request, _state

import wbc
from wbc.controllers import make_controller
from wbc.controllers.base import FallbackPolicy
from wbc.controllers.qp import (
    OPTION_GROUPS,
    Formulation,
    Limits,
    QpConfig,
    QpController,
    SolverConfig,
    Weights,
    build,
)
from wbc.controllers.qp.costs import internal_force_terms
from wbc.errors import ConfigError, UnknownNameError
from wbc.internal_forces import internal_force_rows
from wbc.solvers import make_solver
from wbc.tasks import Task


def test_flat_options_map_to_the_config_groups():
    flat = {"solver": "quadprog", "settings": "tight", "formulation": "full", "hierarchy": True, "hard_tasks": "com",
            "internal_weight": 1e-3, "energy": "plain", "cone": "cwc", "friction_margin": 0.1, "joint_limits": True,
            "hold_steps": 3}
    ctrl = make_controller("qp", **flat)
    cfg = ctrl.config
    assert cfg == QpConfig(solver=SolverConfig(solver="quadprog", settings="tight"),
                           formulation=Formulation(formulation="full", hierarchy=True, hard_tasks=("com",)),
                           weights=Weights(internal_weight=1e-3, energy="plain"),
                           limits=Limits(cone="cwc", friction_margin=0.1, joint_limits=True),
                           fallback=FallbackPolicy(hold_steps=3))
    assert ctrl.fallback.hold_steps == 3 and ctrl.form == "full"
    # every group field is a flat option, and nothing else is
    groups = (SolverConfig, Formulation, Weights, Limits, FallbackPolicy)
    names = {f.name for g in groups for f in dataclasses.fields(g)}
    assert set(OPTION_GROUPS) == names
    assert QpController(config=cfg).config is cfg


def test_bad_configuration_names_the_valid_choices():
    with pytest.raises(UnknownNameError, match="friction_margin"):
        QpController(friction_margn=0.1)
    with pytest.raises(UnknownNameError, match="'eliminated'"):
        Formulation(formulation="eliminate")
    with pytest.raises(ConfigError, match=r"\[0, 1\)"):
        Limits(friction_margin=1.0)
    with pytest.raises(ConfigError, match="not both"):
        QpController(config=QpConfig(), solver="quadprog")
    with pytest.raises(ConfigError, match="QpConfig.weights"):
        QpConfig(weights=Limits())
    with pytest.raises(dataclasses.FrozenInstanceError):
        QpConfig().weights.internal_weight = 1.0


def _dynamics_residual(robot, contacts, qdd, f, tau) -> float:
    Jc = np.vstack([c.terms(robot).J for c in contacts])
    return float(np.max(np.abs(robot.A @ qdd + robot.nle - robot.S.T @ tau - Jc.T @ f)))


@pytest.mark.parametrize("options", ({}, {"compiled": False}, {"formulation": "reduced"}, {"formulation": "full"},
                                     {"internal_forces": False, "force_reference": "split"}),
                         ids=lambda o: ",".join(f"{k}={v}" for k, v in o.items()) or "default")
def test_build_returns_the_problem_the_controller_solves(talos, options):
    config = QpConfig.from_options(**options)
    worst = 0.0
    for support in ("double", "single"):
        for seed in range(2):
            contacts, tasks = (_state if seed == 0 else _hard_request)(talos, seed, support)
            prob, var = build(talos, contacts, tasks, config)
            cmd = QpController(config).compute(talos, contacts, tasks)
            assert cmd.ok, cmd.info
            assert (var.Z is not None) == (QpController(config).form == "eliminated")
            assert prob.n == (var.Z.shape[1] if var.Z is not None else var.n)
            sol = make_solver("quadprog").solve(prob)  # another back-end than the controller's
            assert sol.found
            x = var.expand(sol.x)
            qdd = x[var.qdd]
            f = np.concatenate([x[s] for s in var.forces])
            tau = var.torque(x)
            if var.tau is not None:
                np.testing.assert_allclose(tau, x[var.tau], atol=1e-9)
            assert _dynamics_residual(talos, contacts, qdd, f, tau) < 1e-6
            worst = max(worst, float(np.max(np.abs(tau - cmd.tau))), float(np.max(np.abs(qdd - cmd.qdd))))
    assert worst < 1e-4, worst


def test_info_path_names_the_build(talos):
    contacts, tasks = _state(talos, 1, "double")
    for options, path in (({}, "compiled"), ({"compiled": False}, "numpy"), ({"hierarchy": True}, "numpy"),
                          ({"formulation": "reduced"}, "numpy")):
        cmd = QpController(**options).compute(talos, contacts, tasks)
        assert cmd.ok and cmd.info["path"] == path, (options, cmd.info)
    lx, ly = talos.sole_size
    twins = [wbc.PlaneContact(talos.foot("left"), lx, ly, name=n) for n in ("a", "b")]
    for c in twins:
        c.anchor(talos)
    cmd = QpController().compute(talos, twins, tasks)
    assert cmd.info["path"] == "numpy:declined-dependent-rows", cmd.info


class _TypeBroken(Task):
    def __init__(self):
        super().__init__(3, name="typo")

    def jacobian(self, robot):
        return robot.no_such_attribute  # a programming error

    def drift(self, robot):
        return np.zeros(3)

    def error(self, robot):
        return np.zeros(3), np.zeros(3)


def test_a_programming_error_raises_and_a_failed_solve_is_the_shared_fallback(talos):
    contacts, tasks = _state(talos, 0, "double")
    qp = QpController()
    with pytest.raises(AttributeError):
        qp.compute(talos, contacts, [*tasks, _TypeBroken()])
    assert qp.failures == 0
    strict = QpController(config=QpConfig(fallback=FallbackPolicy(hold_steps=0)))
    assert strict.compute(talos, contacts, tasks).ok
    for c in contacts:
        c.f_min = 3000.0  # 6000 N up through legs limited to 100-300 N·m
    cmd = strict.compute(talos, contacts, tasks)
    assert cmd.info["fallback"] == "gravity" and strict.failures == 1 and cmd.info["path"] == "compiled"
    assert cmd.status == ("infeasible" if cmd.info["solve_status"] == "infeasible" else "failed"), cmd.info
    assert np.all(np.isfinite(cmd.tau)) and np.all(np.abs(cmd.tau) <= talos.tau_max + 1e-12)


def _numpy_internal_terms(robot, contacts, lay, w_int, w_tb, k0):
    """The V.A terms from their definition: w_int CᵀC on f with C = internal_force_rows, and
    w_tb Kᵀ T Tᵀ K (g: w_tb Kᵀ T Tᵀ k0), T = Jc,uᵀ N2, N2 an orthonormal basis of
    null([Jc,bᵀ; C]) by SVD (T Tᵀ does not depend on which basis)."""
    nv, nb, m = robot.nv, robot.n_base, lay.m
    C = internal_force_rows(robot, contacts)
    Jc = np.vstack([c.terms(robot).J for c in contacts])
    H = np.zeros((lay.n, lay.n))
    H[nv : nv + m, nv : nv + m] = w_int * (C.T @ C)
    M = np.vstack([Jc[:, :nb].T, C])
    _, sv, Vt = np.linalg.svd(M)
    N2 = Vt[int(np.count_nonzero(sv > 1e-9 * sv[0])) :].T
    T = Jc[:, nb:].T @ N2
    TK = T.T @ lay.K
    H += w_tb * (TK.T @ TK)
    g = w_tb * (TK.T @ (T.T @ k0))
    return H, g


@pytest.mark.parametrize("formulation", ("reduced", "full"))
def test_the_compiled_internal_force_terms_equal_their_numpy_definition(talos, formulation):
    worst = 0.0
    for seed in range(3):
        for kind in ("soles", "ladder"):
            contacts, tasks = _state(talos, seed, "double")
            if kind == "ladder":
                contacts = [wbc.LineContact(c.frame, talos.sole_size[1]) for c in contacts]
                contacts += [wbc.PointContact(talos.hand(s)) for s in ("left", "right")]
                for c in contacts:
                    c.anchor(talos)
            qp = QpController(formulation=formulation, internal_weight=1e-2, tie_break_weight=1e-3)
            assert qp.compute(talos, contacts, tasks).ok
            lay = qp.layout
            assert lay.two_planes == (kind == "soles")
            H, g = np.zeros_like(lay.H), np.zeros_like(lay.g)
            internal_force_terms(lay, H, g, lay.k0)
            H_ref, g_ref = _numpy_internal_terms(talos, contacts, lay, 1e-2, 1e-3, lay.k0)
            assert np.max(np.abs(H_ref)) > 0
            worst = max(worst, float(np.max(np.abs(H - H_ref)) / np.max(np.abs(H_ref))),
                        float(np.max(np.abs(g - g_ref)) / max(float(np.max(np.abs(g_ref))), 1e-12)))
    assert worst < 1e-9, worst
