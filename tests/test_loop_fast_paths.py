"""The closed loop's per-step fast paths against the straightforward computations they replace.

Each fast path must give the very numbers of the code it replaced (bit for bit): the contact
schedule's cached active set against a scan of every window, the skipped unchanged gains
against setting them, the simulator's compiled state read and step inputs against numpy,
its contact forces against ``mj_contactForce``, the placements read after a step against a
kinematics pass of the step's start state (also for RK4, several steps a call, a reset and a
diverged step), and the one-call step readout against the separate readers. The compiled
finiteness check is numpy's; the compiled grasp wrench (a 6×6 elimination) equals numpy's
solve to rounding.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from wbc.behaviour import Behaviour, ContactSchedule
from wbc.errors import ConfigError
from wbc.metrics import all_finite, fallen
from wbc.runner import RunConfig
from wbc.runner.loop import Loop
from wbc.runner.setup import setup
from wbc.sim import Simulator, build_scene
from wbc.sim.contact_readout import grasp_wrench
from wbc.sim.scene import SolverSettings
from wbc.tasks import FrameTask


@pytest.fixture(scope="module")
def talos_scene(talos):  # talos: conftest's
    return build_scene(talos)


# ---------------------------------------------------------------------- the contact schedule
class _Contact:
    """A stand-in contact: records its anchorings and ramps."""

    def __init__(self, name: str) -> None:
        self.name, self.ramp, self.anchored = name, 1.0, 0

    def anchor(self, robot) -> None:
        self.anchored += 1


def _scan(windows, t, T, previous):
    """The schedule's rule over every window: (contacts, ramps, newly active indices, active set)."""
    out, ramps, new, now = [], [], [], set()
    for i, (c, t0, t1, ramp_in) in enumerate(windows):
        if not (t0 <= t < t1):
            continue
        now.add(i)
        if i not in previous:
            new.append(i)
        up = 1.0 if (not ramp_in or T == 0) else min(1.0, (t - t0) / T)
        down = 1.0 if (T == 0 or math.isinf(t1)) else min(1.0, (t1 - t) / T)
        out.append(c)
        ramps.append(max(0.0, min(up, down)))
    return out, ramps, new, now


@pytest.mark.parametrize("seed", range(3))
def test_schedule_span_equals_a_scan_of_every_window(seed):
    rng = np.random.default_rng(seed)
    contacts = [_Contact(f"c{k}") for k in range(4)]
    sched = ContactSchedule(0.1 if seed else 0.0)
    windows = []
    for _ in range(12):
        c = contacts[rng.integers(4)]
        t0 = float(rng.choice([0.0, *np.round(rng.uniform(0, 3, 3), 3)]))
        t1 = math.inf if rng.random() < 0.3 else t0 + float(np.round(rng.uniform(0.001, 1.0), 3))
        ramp = bool(rng.random() < 0.7)
        sched.add(c, t0, t1, ramp_in=ramp)
        windows.append((c, t0, t1, ramp))
    times = list(np.arange(0, 4000) * 1e-3) + [2.5, 0.1, 3.2]  # 1 kHz, then jumps back and forth
    previous: set[int] = set()
    anchored = {c.name: 0 for c in contacts}
    for t in times:
        want, ramps, new, previous = _scan(windows, t, sched.transition, previous)
        for i in new:
            anchored[windows[i][0].name] += 1
        got = sched.active(t, None)
        assert got == want
        # a contact in two active windows takes the ramp of its last one (the scan's order)
        last = {id(c): r for c, r in zip(want, ramps, strict=True)}
        assert [c.ramp for c in got] == [last[id(c)] for c in got]
        assert {c.name: c.anchored for c in contacts} == anchored
    assert sum(anchored.values()) > 12  # windows opened (and were anchored) along the way


def test_schedule_added_window_is_seen():
    sched = ContactSchedule(0.0)
    a, b = _Contact("a"), _Contact("b")
    sched.add(a, 0.0)
    assert sched.active(0.5, None) == [a]
    sched.add(b, 0.2)  # added later (a wipe's hand contact): the cached span is dropped
    assert sched.active(0.5, None) == [a, b] and b.anchored == 1


# ---------------------------------------------------------------------- gains
class _Gains(Behaviour):
    name = "gains_probe"


def test_set_task_gains_skips_only_unchanged_gains(talos):
    b = _Gains(talos)
    task = FrameTask(talos.foot("left"), "pose", kp=10.0)
    ref = FrameTask(talos.foot("left"), "pose", kp=10.0)
    calls = []
    set_gains = task.set_gains
    task.set_gains = lambda kp, kd=None: (calls.append(kp), set_gains(kp, kd))  # type: ignore[method-assign]
    for kp in [(400.0,) * 6, (400.0,) * 6, (300.0, 300.0, 300.0, 400.0, 400.0, 400.0), 250.0, 250.0, (400.0,) * 6]:
        b.set_task_gains(task, kp)
        ref.set_gains(np.array(kp) if isinstance(kp, tuple) else kp)
        np.testing.assert_array_equal(task.kp, ref.kp)
        np.testing.assert_array_equal(task.kd, ref.kd)
    assert len(calls) == 4  # the repeats skipped


# ---------------------------------------------------------------------- the simulator's kernels
def test_state_read_equals_numpy(talos_scene):
    sim = Simulator(talos_scene)
    rng = np.random.default_rng(0)
    for _ in range(20):
        qpos, qvel = sim.data.qpos.copy(), rng.normal(size=sim.model.nv)
        quat = rng.normal(size=4)
        qpos[3:7] = quat / np.linalg.norm(quat)
        qpos[7:] += rng.normal(scale=0.1, size=qpos.size - 7)
        sim.set_state_mj(qpos, qvel)
        t, q, v = sim.state()
        R9 = np.empty(9)
        mujoco.mju_quat2Mat(R9, qpos[3:7])
        np.testing.assert_array_equal(q, qpos[sim._q_from])
        np.testing.assert_array_equal(v[:3], qvel[:3] @ R9.reshape(3, 3))  # bit for bit
        np.testing.assert_array_equal(v[3:], qvel[sim._v_from])


def test_non_finite_torque_raises_and_keeps_the_start_state(talos_scene, talos):
    sim = Simulator(talos_scene)
    sim.step(np.zeros(talos.na))
    start = sim._qpos_start.copy()
    R, p = np.empty((1, 3, 3)), np.empty((1, 3))
    sim.step_start_placements([talos.foot("left")], R, p)
    tau = np.zeros(talos.na)
    tau[3] = np.nan
    with pytest.raises(ConfigError, match="not finite"):
        sim.step(tau)
    assert not sim.data.ctrl.any()
    np.testing.assert_array_equal(sim._qpos_start, start)
    R2, p2 = np.empty((1, 3, 3)), np.empty((1, 3))
    sim.step_start_placements([talos.foot("left")], R2, p2)
    np.testing.assert_array_equal(R2, R)
    np.testing.assert_array_equal(p2, p)


def test_contact_forces_equal_mj_contact_force():
    s = setup(RunConfig(task="climb_ladder", controller="qp", duration=0.2))
    loop, sim = Loop(s), s.world
    m, d = sim.model, sim.data
    seen = 0
    for i in range(s.n):
        assert loop.step(i)
        sim._contact_step = -1  # read the step again
        F = sim._contact_inputs()[0]
        f6 = np.zeros(6)
        for k in range(d.ncon):
            mujoco.mj_contactForce(m, d, k, f6)
            np.testing.assert_array_equal(F[k], f6)
        seen += d.ncon
    assert seen > 4 * s.n  # feet and hands on the rungs and the ground


# ---------------------------------------------------------------------- placements after the step
def _start_kinematics(sim, qpos, frames):
    kin = mujoco.MjData(sim.model)
    kin.qpos[:] = qpos
    mujoco.mj_kinematics(sim.model, kin)
    sids = [sim.scene.site_id(f) for f in frames]
    return kin.site_xmat[sids].reshape(-1, 3, 3), kin.site_xpos[sids]


@pytest.mark.parametrize("integrator, nstep", [("implicitfast", 1), ("implicitfast", 2), ("rk4", 1)])
def test_step_start_placements_equal_a_kinematics_pass(talos, integrator, nstep):
    sim = Simulator(build_scene(talos, settings=SolverSettings(integrator=integrator)))
    assert sim.keeps_step_start == (integrator != "rk4")
    frames = [talos.foot("left"), talos.foot("right"), talos.hand("left")]
    R, p = np.empty((3, 3, 3)), np.empty((3, 3))
    sim.step_start_placements(frames, R, p)  # after the reset: the reset state's
    R0, p0 = np.empty((3, 3, 3)), np.empty((3, 3))
    sim.frame_placements(frames, R0, p0)
    np.testing.assert_array_equal(R, R0)
    np.testing.assert_array_equal(p, p0)
    rng = np.random.default_rng(1)
    for _ in range(5):
        qpos = sim.data.qpos.copy()
        sim.step(rng.normal(scale=5.0, size=talos.na), nstep=nstep)
        sim.step_start_placements(frames, R, p)
        Rk, pk = _start_kinematics(sim, qpos, frames)
        np.testing.assert_array_equal(R, Rk)
        np.testing.assert_array_equal(p, pk)


def test_diverged_step_still_records_its_start_placements(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warning to ./MUJOCO_LOG.TXT
    s = setup(RunConfig(task="stand", controller="qp", duration=0.1))
    loop, sim, log = Loop(s), s.world, s.log
    for i in range(5):
        assert loop.step(i)
    qpos, qvel = sim.state_mj()[1:]
    qvel[:] = 1e12
    sim.set_state_mj(qpos, qvel)
    i = 5
    while True:
        qpos = sim.data.qpos.copy()  # the state the step starts from (MuJoCo resets its data when it diverges)
        if not loop.step(i):
            break
        i += 1
    assert "diverged" in log.failure and log.n == i + 1
    Rk, pk = _start_kinematics(sim, qpos, list(log.frames.values()))
    np.testing.assert_array_equal(log.frame_rot[i], Rk)
    np.testing.assert_array_equal(log.frame_pos[i], pk)
    assert np.isfinite(log.frame_pos[i]).all() and log.frame_pos[i].any()


def test_one_call_step_readout_equals_the_separate_readers():
    s = setup(RunConfig(task="climb_ladder", controller="qp", duration=0.3))
    loop, sim, rec = Loop(s), s.world, s.recorder
    frames, allowed = rec._frames, rec._allowed
    k = len(frames)
    for i in range(s.n):
        assert loop.step(i)
        R1, p1, w1, t1 = np.empty((k, 3, 3)), np.empty((k, 3)), np.empty((k, 6)), np.empty(k, dtype=bool)
        sim._contact_step = -1
        o1 = sim.step_measurements(frames, allowed, w1, t1, R1, p1)  # the compiled pass
        assert sim._contact_step == sim._nstep
        R2, p2, w2, t2 = np.empty((k, 3, 3)), np.empty((k, 3)), np.empty((k, 6)), np.empty(k, dtype=bool)
        sim._contact_step = -1
        sim.step_start_placements(frames, R2, p2)
        sim.contact_wrenches(frames, w2, t2)
        o2 = sim.contact_outside(allowed)
        for a, b in ((R1, R2), (p1, p2), (w1, w2), (t1, t2)):
            np.testing.assert_array_equal(a, b)
        assert o1 == o2
        np.testing.assert_array_equal(w1, s.log.frame_wrench[i])  # what the recorder logged
    assert sim.grasps  # the hands' grasp wrenches were part of it



def _separate_readers(sim, frames, allowed):
    k = len(frames)
    R, p, w, t = np.empty((k, 3, 3)), np.empty((k, 3)), np.empty((k, 6)), np.empty(k, dtype=bool)
    sim._contact_step = -1
    sim.step_start_placements(frames, R, p)
    sim.contact_wrenches(frames, w, t)
    return R, p, w, t, sim.contact_outside(allowed)


def test_one_call_step_readout_of_other_frames_sets_and_after_a_release():
    """The compiled pass's tables kept per (frames, allowed): a list of frames, another allowed
    set, a grasp released (its frame's row no longer counted) give the separate readers' numbers."""
    s = setup(RunConfig(task="climb_ladder", controller="qp", duration=0.1))
    loop, sim, rec = Loop(s), s.world, s.recorder
    for i in range(s.n - 4):
        assert loop.step(i)
    assert sim.grasps
    frames = list(rec._frames)
    cases = [(frames, rec._allowed), (frames[::-1], frozenset()), (tuple(frames[:2]), rec._allowed)]
    for step in range(4):
        if step == 2:
            for hand in list(sim.grasps):
                sim.release(hand)
        sim.step(s.log.tau[0])
        for fs, allowed in cases:
            k = len(fs)
            R1, p1, w1, t1 = np.empty((k, 3, 3)), np.empty((k, 3)), np.empty((k, 6)), np.empty(k, dtype=bool)
            sim._contact_step = -1
            o1 = sim.step_measurements(fs, allowed, w1, t1, R1, p1)
            *want, o2 = _separate_readers(sim, fs, allowed)
            for a, b in zip((R1, p1, w1, t1), want, strict=True):
                np.testing.assert_array_equal(a, b)
            assert o1 == o2
    assert not sim.grasps



def test_free_joint_jacobian_equals_mj_jac_site():
    """The compiled readout's hand-site Jacobian (its free-joint columns, from MuJoCo's cdof
    and subtree CoM) bit for bit MuJoCo's ``mj_jacSite``, at the states of a short climb."""
    from wbc.sim.contact_readout import _free_joint_jacobian

    s = setup(RunConfig(task="climb_ladder", controller="qp", duration=0.05))
    loop, sim = Loop(s), s.world
    m, d = sim.model, sim.data
    jb6 = np.empty((6, 6))
    for i in range(s.n):
        assert loop.step(i)
        for hand in sim.scene.hand_frames:
            sid = sim.scene.sites[hand]
            jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
            mujoco.mj_jacSite(m, d, jp, jr, sid)
            _free_joint_jacobian(d.cdof, d.subtree_com, d.site_xpos[sid], m.body_rootid[m.site_bodyid[sid]], jb6)
            np.testing.assert_array_equal(jb6, np.vstack([jp, jr])[:, :6])


# ---------------------------------------------------------------------- compiled checks and the grasp wrench
def test_all_finite_equals_numpy():
    rng = np.random.default_rng(5)
    for n in (1, 2, 7, 39, 64):
        x = rng.normal(size=n)
        assert all_finite(x) == bool(np.isfinite(x).all()) is True
        for bad in (np.nan, np.inf, -np.inf):
            for k in {0, n // 2, n - 1}:
                y = x.copy()
                y[k] = bad
                assert all_finite(y) is False
                if n >= 3:
                    assert fallen(np.abs(y) + 1.0, 0.5)  # not finite: fallen at any height
    q = np.zeros(10)
    q[2] = 0.7
    assert not fallen(q, 1.0) and fallen(q, 1.01)  # the height rule at its boundary (0.7 of nominal)


def test_grasp_wrench_kernel_equals_the_numpy_formula():
    """Random free-joint Jacobian columns (the MuJoCo form [[I, A], [0, R]] and a general
    invertible block) and random constraint rows: the kernel's wrench equals
    ``solve(Jb6ᵀ, J6ᵀ)ᵀ`` transposed times f, only the rows of the asked equality counted."""
    rng = np.random.default_rng(11)
    nv = 12
    for trial in range(200):
        jac = rng.normal(size=(6, nv))
        if trial % 2 == 0:
            R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
            jac[:3, :3], jac[3:, :3], jac[3:, 3:6] = np.eye(3), 0.0, R
        ne, eq = 9, 2
        ids = rng.integers(0, 4, size=ne + 3).astype(np.int32)
        ids[ne:] = eq  # rows past ne are not equality rows: not counted
        J = rng.normal(size=(ne + 3, nv))
        f = rng.normal(size=ne + 3)
        rows = np.flatnonzero(ids[:ne] == eq)
        out = np.empty(6)
        found = grasp_wrench(ids, J.reshape(-1), f, ne, eq, jac, out)
        assert found == (rows.size > 0)
        if rows.size == 0:
            np.testing.assert_array_equal(out, 0.0)
            continue
        K = np.linalg.solve(jac[:, :6].T, J[rows, :6].T).T
        np.testing.assert_allclose(out, K.T @ f[rows], rtol=1e-10, atol=1e-12 * np.abs(K.T @ f[rows]).max())


def test_contact_pairs_equal_mujocos_contacts():
    """The simulator's (robot body, environment geom) pairs against MuJoCo's contact list read
    here, every step of a short climb (feet on the ground and hands on a rung)."""
    s = setup(RunConfig(task="climb_ladder", controller="qp", duration=0.05))
    loop, sim = Loop(s), s.world
    m, d = sim.model, sim.data
    robot_geom = m.geom_bodyid > 0
    seen = set()
    for i in range(s.n):
        assert loop.step(i)
        want = set()
        for k in range(d.ncon):
            g1, g2 = (int(g) for g in d.contact[k].geom)
            if robot_geom[g1] != robot_geom[g2]:
                rg, og = (g2, g1) if robot_geom[g2] else (g1, g2)
                want.add((mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.geom_bodyid[rg])),
                          mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, og) or f"geom{og}"))
        assert sim.contact_pairs() == sorted(want)
        seen |= want
    assert len(seen) >= 2  # both soles on the ground at least
