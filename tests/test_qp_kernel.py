"""The QP controller's compiled build (wbc.controllers.qp.kernel) against the general path.

The kernel builds, in compiled code, the problem the general (numpy) path builds for the
default configuration; the two must give the same reduced problem (to rounding) and the
same command (to the problem's conditioning) on seeded states, with no inequality active
and with contact rows active, on one or two soles and with hands on the ladder's and the
window's contacts, for each option the kernel serves. Where it does not serve a step (a
configuration it does not fit, dependent equality rows), the general path must take it.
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
    """Feet only (the two soles' closed form of the internal-force choice, or one sole),
    and sets for the generic path: feet on lines with the hands on point contacts (as on
    the ladder), and a hand out of the choice under a contact-force task (as at the window)."""
    for support in ("double", "single"):
        for seed in range(4):
            yield f"{support}/{seed}/free", lambda s=seed, sp=support: _state(talos, s, sp)
            yield f"{support}/{seed}/hard", lambda s=seed, sp=support: _hard_request(talos, s, sp, mu=0.5)
    for seed in range(3):
        yield f"ladder/{seed}", lambda s=seed: _with_hands(talos, s, lines=True)
        yield f"window/{seed}", lambda s=seed: _with_hands(talos, s, lines=False)


def _with_hands(talos, seed, *, lines):
    contacts, tasks = _state(talos, seed, "double")
    if lines:
        contacts = [wbc.LineContact(c.frame, talos.sole_size[1], mu=0.7, mu_torsion=0.02) for c in contacts]
    hands = [wbc.PointContact(talos.hand(s), mu=0.6) for s in (("left", "right") if lines else ("left",))]
    for c in (*contacts, *hands):
        c.anchor(talos)
    if not lines:
        hands[0].internal_force_choice = False
        tasks = [*tasks, ContactForceTask(hands[0], np.array([0.0, 0.0, 20.0]), components=[2], weight=1e-2)]
    return [*contacts, *hands], tasks


@pytest.mark.parametrize("options", OPTIONS, ids=lambda o: ",".join(f"{k}={v}" for k, v in o.items()) or "default")
def test_the_compiled_build_equals_the_general_path(talos, options):
    worst = {"H": 0.0, "C": 0.0, "tau": 0.0, "f": 0.0}
    active = 0
    modes = set()
    for name, make in _cases(talos):
        contacts, tasks = make()
        fast, ref = _pair(**options)
        a, b = fast.compute(talos, contacts, tasks), ref.compute(talos, contacts, tasks)
        assert fast.layout.kernel is not None, name  # the kernel served the step
        assert ref.layout.kernel is None, name
        assert a.status == b.status == "ok", (name, a.info, b.info)
        active += a.info["active_rows"] > 0
        modes.add(int(fast.layout.kernel.mode))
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
    # every internal-force path of the kernel ran (none when the option is off)
    assert modes == ({0} if options.get("internal_forces") is False else {0, 1, 2}), modes
    # the same problems to rounding; their solutions as close as their conditioning allows
    # (measured ~1e-11 relative, 2e-9 without the internal-force terms, which leave the
    # internal forces of four contacts weakly determined)
    assert worst["H"] < 1e-12 and worst["C"] < 1e-12, worst
    assert worst["tau"] < 1e-7 and worst["f"] < 1e-7, worst


def _problem(lay):
    from wbc.solvers import QpProblem

    return QpProblem.unchecked(lay.H, lay.g, lay.A, lay.b, lay.C[: lay.n_in0], lay.l[: lay.n_in0], lay.u[: lay.n_in0])


def _rel(a, b) -> float:
    return float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(b))), 1e-12))


def test_a_closed_loop_second_is_the_same_with_either_build():
    """One simulated second of standing, compiled build against the general path: the same
    torques at every step up to rounding (they are solutions of the same QPs). The model is the
    world: the subject is the controller's two paths, not the contact physics."""
    from wbc.runner import RunConfig, run

    logs = [run(RunConfig(task="stand", controller="qp", duration=1.0, controller_options={"compiled": c},
                          world="model"))
            for c in (True, False)]
    ta, tb = (r.log.tau for r in logs)
    assert ta.shape == tb.shape and ta.shape[0] >= 1000
    assert float(np.max(np.abs(ta - tb))) < 1e-6 * float(np.max(np.abs(tb)))


def test_configurations_the_kernel_does_not_serve_take_the_general_path(talos):
    contacts, tasks = _state(talos, 1, "double")
    for kw in ({"hierarchy": True}, {"formulation": "reduced"}, {"force_reference": "split", "internal_forces": False},
               {"torque_weight": 1e-6}, {"hard_tasks": ("com",)}):
        fast, ref = _pair(**kw)
        a, b = fast.compute(talos, contacts, tasks), ref.compute(talos, contacts, tasks)
        assert a.ok and b.ok, kw
        assert fast.layout.kernel is None, kw
        np.testing.assert_allclose(a.tau, b.tau, rtol=0, atol=1e-12)


def test_steps_the_kernel_declines_fall_back_to_the_general_path(talos):
    """Two contacts on one sole: dependent equality rows. The kernel declines; the command
    is the general path's (which keeps the equalities)."""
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


def test_the_kernel_is_compiled_at_construction_for_the_types_a_step_passes(talos):
    """The warm-up at construction compiles the very specialisation the steps call: a step
    adds no signature (a new one would be compiled inside the control loop)."""
    from wbc.controllers.qp import kernel as qp_kernel

    QpController()
    before = list(qp_kernel.build_eliminated.signatures)
    assert len(before) >= 1
    for support in ("double", "single"):
        contacts, tasks = _state(talos, 0, support)
        ctrl = QpController()
        assert ctrl.compute(talos, contacts, tasks).ok
        assert ctrl.layout.kernel is not None
    assert list(qp_kernel.build_eliminated.signatures) == before
