"""The QP controller's compiled build (wbc.controllers.qp_kernel) against the general path.

The kernel builds, in compiled code, the problem the general (numpy) path builds for the
default configuration; the two must give the same reduced problem and the same command on
seeded states, with no inequality active and with contact rows active, in double and single
support, for each option the kernel serves. Where it does not serve a step (a layout it
does not fit, dependent equality rows, coincident contacts), the general path must take it.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_qp import _dynamics_residual, _hard_request, _state

import wbc
from wbc.controllers.qp import QpController
from wbc.tasks import ContactForceTask

OPTIONS = ({}, {"internal_forces": False}, {"energy": "plain"}, {"torque_limits": False}, {"joint_limits": True},
           {"cone": "cwc"}, {"friction_margin": 0.0}, {"solver": "proxsuite"})


def _pair(**kw) -> tuple[QpController, QpController]:
    return QpController(**kw), QpController(compiled=False, **kw)


def _cases(talos):
    for support in ("double", "single"):
        for seed in range(4):
            yield f"{support}/{seed}/free", lambda s=seed, sp=support: _state(talos, s, sp)
            yield f"{support}/{seed}/hard", lambda s=seed, sp=support: _hard_request(talos, s, sp, mu=0.5)


@pytest.mark.parametrize("options", OPTIONS, ids=lambda o: ",".join(f"{k}={v}" for k, v in o.items()) or "default")
def test_the_compiled_build_equals_the_general_path(talos, options):
    worst = {"H": 0.0, "C": 0.0, "tau": 0.0, "f": 0.0}
    active = 0
    for name, make in _cases(talos):
        contacts, tasks = make()
        fast, ref = _pair(**options)
        a, b = fast.compute(talos, contacts, tasks), ref.compute(talos, contacts, tasks)
        assert fast.layout.kernel is not None, name  # the kernel served the step
        assert ref.layout.kernel is None, name
        assert a.status == b.status == "ok", (name, a.info, b.info)
        active += a.info["active_rows"] > 0
        # the reduced problems: the general path's, reduced by EqualityElimination
        kb, lay = fast.layout.kernel, ref.layout
        p = lay.elim.reduce(_problem(lay))
        worst["H"] = max(worst["H"], _rel(kb.Hz, p.H), _rel(kb.gz, p.g))
        worst["C"] = max(worst["C"], _rel(kb.Cz, p.C), _rel(np.nan_to_num(kb.uz), np.nan_to_num(p.u)))
        worst["tau"] = max(worst["tau"], _rel(a.tau, b.tau), _rel(a.qdd, b.qdd))
        worst["f"] = max(worst["f"], _rel(np.concatenate(a.wrenches), np.concatenate(b.wrenches)))
        assert _dynamics_residual(talos, contacts, a) < 1e-6, name
    print(f"{options}: compiled vs general, relative {worst}, {active} states with active rows")
    assert active >= 4  # the hard requests do meet the contact conditions
    assert max(worst.values()) < 1e-9, worst


def _problem(lay):
    from wbc.solvers import QpProblem

    return QpProblem.unchecked(lay.H, lay.g, lay.A, lay.b, lay.C[: lay.n_in0], lay.l[: lay.n_in0], lay.u[: lay.n_in0])


def _rel(a, b) -> float:
    return float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(b))), 1e-12))


def test_a_closed_loop_second_is_the_same_with_either_build():
    """One simulated second of standing, compiled build against the general path: the same
    torques at every step up to rounding (they are solutions of the same QPs)."""
    from wbc.runner import RunConfig, run

    logs = [run(RunConfig(task="stand", controller="qp", duration=1.0, controller_options={"compiled": c}))
            for c in (True, False)]
    ta, tb = (r.log.tau for r in logs)
    assert ta.shape == tb.shape and ta.shape[0] >= 1000
    assert float(np.max(np.abs(ta - tb))) < 1e-6 * float(np.max(np.abs(tb)))


def test_configurations_the_kernel_does_not_serve_take_the_general_path(talos):
    contacts, tasks = _state(talos, 1, "double")
    force = ContactForceTask(contacts[0], np.array([0, 0, 400.0, 0, 0, 0]), components=[2])
    for kw, extra in (({"hierarchy": True}, []), ({"formulation": "reduced"}, []), ({"force_reference": "split",
                      "internal_forces": False}, []), ({"torque_weight": 1e-6}, []), ({"hard_tasks": ("com",)}, []),
                      ({}, [force])):
        fast, ref = _pair(**kw)
        a, b = fast.compute(talos, contacts, tasks + extra), ref.compute(talos, contacts, tasks + extra)
        assert a.ok and b.ok, kw
        assert fast.layout.kernel is None, kw
        np.testing.assert_allclose(a.tau, b.tau, rtol=0, atol=1e-12)


def test_steps_the_kernel_declines_fall_back_to_the_general_path(talos):
    """Two contacts on one sole: dependent equality rows, and coincident centres for the
    internal-force choice. The kernel declines; the command is the general path's."""
    _, tasks = _state(talos, 2, "double")
    lx, ly = talos.sole_size
    contacts = [wbc.PlaneContact(talos.foot("left"), lx, ly, name=n) for n in ("a", "b")]
    for c in contacts:
        c.anchor(talos)
    for kw in ({}, {"internal_forces": False}):
        fast, ref = _pair(**kw)
        a, b = fast.compute(talos, contacts, tasks), ref.compute(talos, contacts, tasks)
        assert fast.layout.kernel is not None, kw  # the layout fits: the step declined it
        assert a.status == b.status, (kw, a.info, b.info)
        np.testing.assert_allclose(a.tau, b.tau, rtol=0, atol=1e-12)
