"""The peers (TSID, PlaCo) as wbc controllers.

Where a peer is installed: on the stand problem it commands what our QP commands when both solve
the same problem (the same regularisation: torques within 2 N·m, wrenches within 5 N), and it
walks the first second of ``walk`` through its first contact switch, its expected wrenches
checked against MuJoCo's. Where it is not (CI: the project's own environment has neither), those
tests skip with the install command, and the tests below them check what runs everywhere: an
unavailable peer asked by name is the install hint, the approximations each adapter states, the
results table's unkeyed pinocchio version.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.behaviour import load_behaviour
from wbc.controllers import make_controller
from wbc.controllers.base import _REGISTRY, _UNAVAILABLE, Controller, register
from wbc.controllers.peers import PEERS, placo, tsid
from wbc.controllers.peers.common import key_of
from wbc.controllers.peers.placo import PlacoController
from wbc.controllers.peers.tsid import TsidController
from wbc.errors import ConfigError, UnknownNameError
from wbc.runner import RunConfig, run

#: our QP under each peer's regularisation: TSID's forces toward the reference split (SPLIT),
#: PlaCo's torque cost at the acceleration energy's weight
SAME_PROBLEM = {
    "tsid": {"force_reference": "split", "internal_forces": False},
    "placo": {"internal_forces": False, "torque_weight": 1e-7, "acceleration_energy": 0.0},
}


def _need(peer: str):
    if not PEERS[peer][0].usable():
        pytest.skip(f"{peer} is not installed here: {PEERS[peer][0].HINT}")


@register("test-peer-beside-qp")
class _Beside(Controller):
    """Our QP (``options``) and a peer at every state of a closed loop; our QP's command applied.
    Keeps, every ``every`` steps, the largest torque and wrench differences."""

    last: _Beside | None = None

    def __init__(self, peer: str, options: dict, every: int = 10) -> None:
        super().__init__()
        self.qp = make_controller("qp", **options)
        self.peer = make_controller(peer)
        self.every = every
        self.i = 0
        self.dtau: list[float] = []
        self.dwrench: list[float] = []
        self.ok: list[bool] = []
        _Beside.last = self

    def compute(self, robot, contacts, tasks):
        ours = self.qp.compute(robot, contacts, tasks)
        if self.i % self.every == 0:
            theirs = self.peer.compute(robot, contacts, tasks)
            self.ok.append(ours.ok and theirs.status == "ok")
            self.dtau.append(float(np.max(np.abs(ours.tau - theirs.tau))))
            self.dwrench.append(max(float(np.max(np.abs(a - b))) for a, b in
                                    zip(ours.wrenches, theirs.wrenches, strict=True)))
        self.i += 1
        return ours


@pytest.mark.parametrize("peer", ["tsid", "placo"])
def test_peer_agrees_with_our_qp_on_stand(peer):
    """The stand problem (CoM, torso and pelvis orientations, posture; two soles), our QP applied
    in MuJoCo: at every 10th of 300 states the peer's torques are within 2 N·m of our
    QP's and its wrenches within 5 N, our QP regularised as the peer is."""
    _need(peer)
    res = run(RunConfig(task="stand", controller="test-peer-beside-qp", duration=0.3,
                        controller_options={"peer": peer, "options": SAME_PROBLEM[peer]}))
    c = _Beside.last
    assert res.log.failure is None, res.log.failure
    assert len(c.ok) == 30 and all(c.ok)
    assert max(c.dtau) < 2.0, max(c.dtau)
    assert max(c.dwrench) < 5.0, max(c.dwrench)


@pytest.mark.parametrize("peer", ["tsid", "placo"])
def test_peer_walks_through_a_contact_switch(peer):
    """The first second of ``walk`` in MuJoCo with the peer applied: 0.7 s of double support,
    the right sole's contact ramped down and broken, then single support. No failure, no fall;
    at the end the left sole carries the weight in MuJoCo, and the peer's expected normal force
    on it is MuJoCo's to 15 %."""
    _need(peer)
    counts: list[int] = []
    expected: list[float] = []

    def probe(i, t, world, cmd):
        counts.append(len(cmd.wrenches))
        expected.append(float(cmd.wrenches[0][2]) if len(cmd.wrenches) == 1 else np.nan)

    res = run(RunConfig(task="walk", controller=peer, duration=1.0), on_step=probe)
    log = res.log
    assert log.failure is None, log.failure
    assert not log.fell and res.controller_failures == 0
    assert counts[0] == 2 and counts[-1] == 1  # the contact switch happened
    weight = res.log.wrench["foot_left"][-50:, 2].mean() / (wbc.load_robot("talos").mass * 9.81)
    assert weight > 0.9, weight
    true_fz = log.wrench["foot_left"][-50:, 2]
    assert np.allclose(np.asarray(expected[-50:]), true_fz, rtol=0.15), (expected[-1], true_fz[-1])
    assert any("left_foot" in a for a in res.approximations)
    assert res.summary()["metrics"]["approximations"] == "; ".join(res.approximations)


@pytest.mark.parametrize("peer", ["tsid", "placo"])
def test_a_contact_broken_and_made_again_is_solved(peer):
    """A sole's contact broken, then made again with a ramp, and a task switched off and on: each
    step solves (PlaCo 0.10.2 hangs when a task removed from its problem is added back, so its
    adapter never removes one), and with the contact back the wrenches are the first step's."""
    _need(peer)
    robot = wbc.load_robot("talos")
    b = load_behaviour("stand")(robot)
    q, v = b.initial_state()
    robot.update(q, v)
    ctrl = make_controller(peer)
    contacts, tasks = b.update(0.0)
    first = ctrl.compute(robot, contacts, tasks)
    assert first.status == "ok"
    assert ctrl.compute(robot, contacts[:1], tasks[:1]).status == "ok"
    contacts[1].ramp = 0.0
    ramped = ctrl.compute(robot, contacts, tasks)
    assert ramped.status == "ok" and abs(ramped.wrenches[1][2]) < 0.05 * abs(ramped.wrenches[0][2])
    contacts[1].ramp = 1.0
    again = ctrl.compute(robot, contacts, tasks)
    assert again.status == "ok"
    for a, b_ in zip(again.wrenches, first.wrenches, strict=True):
        np.testing.assert_allclose(a, b_, atol=1e-6 * robot.mass * 9.81)


def test_tsid_task_targets_are_ours():
    """TSID's desired accelerations of our CoM, frame and posture tasks, at a state off the
    references with velocities, are ours (TSID's own errors and gains, our references). A pose
    whose rotation is off too differs at second order (TSID's log6 couples the two errors)."""
    _need("tsid")
    robot = wbc.load_robot("talos")
    rng = np.random.default_rng(3)
    q = robot.q_nominal.copy()
    q[7:] += 0.05 * rng.standard_normal(robot.na)
    v = 0.2 * rng.standard_normal(robot.nv)
    robot.update(q, v)
    com = wbc.ComTask(kp=50.0, axes="xz")
    com.set_reference(robot.com + [0.02, 0.0, -0.01], [0.1, 0.0, 0.0], [0.3, 0.0, 0.2])
    foot = wbc.FrameTask(robot.foot("right"), "pose", kp=np.array([400.0, 400, 400, 300, 300, 300]))
    M = robot.placement(robot.foot("right"))
    foot.set_reference(pin.SE3(M.rotation, M.translation + [0.01, 0.02, 0.03]),
                       [0.1, 0.0, 0.2, 0.0, 0.1, 0.0], [0.5, 0.0, 0.0, 0.0, 0.0, 0.3])
    torso = wbc.FrameTask(robot.profile.torso, "orientation", axes="xy", kp=100.0)
    torso.set_reference(pin.rpy.rpyToMatrix(0.05, -0.03, 0.0))
    posture = wbc.PostureTask(robot)
    f = tsid.TsidFormulation(robot, make_controller("tsid").options)
    tasks = [com, foot, torso, posture]
    f.update(robot, [], tasks)
    f.solve(q, v)
    for t in tasks:
        h = f._tasks.built[key_of(t)]
        theirs = np.asarray(h.task.getDesiredAcceleration)
        rows = {"com": getattr(t, "idx", None), "frame": getattr(t, "rows", None),
                "posture": getattr(t, "joint_idx", None)}[h.kind]
        theirs = theirs if theirs.size == t.dim else theirs[rows]  # TSID gives the masked rows only, or all
        np.testing.assert_allclose(theirs, t.desired_acceleration(robot), rtol=1e-6, atol=1e-6)
    tilted = wbc.FrameTask(robot.foot("left"), "pose", kp=400.0)
    M = robot.placement(robot.foot("left"))
    tilted.set_reference(pin.SE3(M.rotation @ pin.rpy.rpyToMatrix(0.0, 0.05, 0.0), M.translation + [0.03, 0.0, 0.0]))
    f.update(robot, [], [*tasks, tilted])
    f.solve(q, v)
    theirs = np.asarray(f._tasks.built[key_of(tilted)].task.getDesiredAcceleration)
    ours = tilted.desired_acceleration(robot)
    np.testing.assert_allclose(theirs[3:], ours[3:], rtol=1e-6, atol=1e-6)  # the rotation error: log3 in both
    gap = np.linalg.norm(theirs[:3] - ours[:3])
    assert 0 < gap < 0.05 * np.linalg.norm(ours[:3]), (theirs, ours)


# ---------------------------------------------------------------------- everywhere


@pytest.mark.parametrize("peer", sorted(PEERS))
def test_an_unavailable_peer_is_its_install_hint(peer, monkeypatch):
    """A peer that cannot run here, asked by name, is an UnknownNameError that ends with the
    command that installs it (its absence simulated where it is installed)."""
    module, _ = PEERS[peer]
    monkeypatch.delitem(_REGISTRY, peer, raising=False)
    monkeypatch.setitem(_UNAVAILABLE, peer, module.HINT)
    with pytest.raises(UnknownNameError) as e:
        make_controller(peer)
    msg = str(e.value)
    assert msg.startswith(f"unknown controller {peer!r}") and msg.endswith(module.HINT)
    assert "qp" in msg and "\n" not in msg


def test_the_cli_names_the_install_command_of_a_missing_peer():
    """``wbc run stand --controller <peer>`` where the peer is missing: exit status 2, one line
    with the install command (no traceback)."""
    missing = [p for p, (m, _) in PEERS.items() if not m.usable()]
    if not missing:
        pytest.skip("every peer is installed here")
    peer = missing[0]
    res = subprocess.run([sys.executable, "-m", "wbc", "run", "stand", "--controller", peer, "--duration", "0.01"],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 2, res.stderr
    err = res.stderr.strip()
    assert PEERS[peer][0].HINT in err and "Traceback" not in err and len(err.splitlines()) == 1


def test_a_peer_library_missing_at_construction_is_a_config_error(monkeypatch):
    """Built directly where its library cannot be imported, an adapter raises the install hint."""
    monkeypatch.setitem(sys.modules, "placo", None)  # import placo -> ImportError
    with pytest.raises(ConfigError, match="pip install -e"):
        PlacoController()
    monkeypatch.setitem(sys.modules, "tsid", None)
    with pytest.raises(ConfigError, match="build_tsid.py"):
        TsidController()


def _contacts(robot):
    lx, ly = robot.sole_size
    return [wbc.PlaneContact(robot.foot("left"), lx, ly, name="left_foot"),
            wbc.LineContact(robot.foot("right"), ly, name="right_rung"),
            wbc.PointContact(robot.hand("left"), bilateral=True, f_max=300.0, name="left_grasp")]


def test_each_adapter_states_what_its_library_cannot_express(talos):
    """The approximations, without either library: TSID's line and bilateral contacts, PlaCo's
    missing normal-force bounds and contact-force targets, and a task type neither knows."""

    class Lean(wbc.ComTask):  # a task of the user's own: no library equivalent
        pass

    contacts = _contacts(talos)
    force = wbc.ContactForceTask(contacts[0], np.zeros(6), components=[0, 1], name="split")
    tasks = [wbc.ComTask(), Lean(name="lean"), wbc.PostureTask(talos), force]
    t = TsidController.limitations(tasks, contacts)
    p = PlacoController.limitations(tasks, contacts)
    assert any("'right_rung'" in n and "line contact" in n for n in t)
    assert any("'left_grasp'" in n and "bilateral" in n for n in t)
    assert any("'lean'" in n and "left out" in n for n in t) and any("'lean'" in n and "left out" in n for n in p)
    assert not any("'split'" in n for n in t)  # TSID takes a force task (its regularisation)
    assert any("'split'" in n and "left out" in n for n in p)
    assert any("'left_foot'" in n and "normal-force" in n for n in p)
    assert not any("'com'" in n or "'posture'" in n for n in t + p)  # what both express exactly
    assert t == sorted(set(t)) and p == sorted(set(p))


def test_our_controllers_approximate_nothing():
    assert make_controller("qp").approximations() == [] and make_controller("analytic").approximations() == []


def test_the_benchmark_asks_for_the_peers_by_name():
    """The default matrix holds our controllers only; a peer that cannot run here, named, is the
    install hint before anything runs."""
    from wbc.matrix import BenchConfig, build_matrix

    cells = build_matrix(BenchConfig(tasks=["stand"], conditions=["nominal"]))
    assert sorted({c.controller for c in cells}) == ["analytic", "analytic_plain", "qp"]
    missing = [p for p, (m, _) in PEERS.items() if not m.usable()]
    if missing:
        with pytest.raises(UnknownNameError, match="install|build_tsid"):
            build_matrix(BenchConfig(tasks=["stand"], controllers=[missing[0]], conditions=["nominal"]))


def test_rows_of_another_pinocchio_are_not_stale(tmp_path):
    """A row's settings record the environment's pinocchio, outside the hash: the PlaCo
    environment's rows (pinocchio 3.8.0) and ours share one table; a peer's version is keyed."""
    from wbc import bench
    from wbc.matrix import BenchConfig, build_matrix
    from wbc.results import settings_difference, settings_id

    cfg = BenchConfig(tasks=["stand"], controllers=["qp"], conditions=["nominal"], out=str(tmp_path))
    cell = build_matrix(cfg)[0]
    s = bench.cell_settings(cell, cfg, load_behaviour("stand"))
    assert s["pinocchio"] == pin.__version__ and "peer" not in s
    other = {**s, "pinocchio": "3.8.0"}
    assert settings_id(other) == settings_id(s) and settings_difference(other, s) == "same settings"
    assert settings_id({**s, "peer": "placo 0.10.2"}) != settings_id({**s, "peer": "placo 0.10.3"})


def test_the_adapters_import_no_library_until_built():
    """Importing wbc's controllers (which registers the peers) imports neither library."""
    code = ("import sys; import wbc.controllers as c; c.available_controllers(); "
            "print(any(m in sys.modules for m in ('tsid', 'placo')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
    assert (importlib.util.find_spec("placo") is not None) == placo.usable()


def test_the_report_states_each_peers_approximations_per_behaviour():
    """The notes of a behaviour's rows, per controller, each once, split where a note begins
    (a note may hold "; " itself)."""
    import json

    from wbc.report import approximations_lines

    notes = ["contact 'a': one; two", "task 'b': three"]
    rows = [{"task": "walk", "controller": "tsid", "extra": json.dumps({"approximations": "; ".join(notes)})},
            {"task": "walk", "controller": "tsid", "extra": json.dumps({"approximations": notes[1]})},
            {"task": "walk", "controller": "qp", "extra": "{}"}]
    lines = approximations_lines(rows)
    assert lines[2] == "- tsid: " + "; ".join(notes) and len(lines) == 4
    assert approximations_lines(rows[2:]) == []
