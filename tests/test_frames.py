"""The compiled frame path (``wbc.frames``) against pinocchio's own frame functions.

On seeded random states of Talos, G1 and iCub (floating base) and of Talos with a fixed base,
the kernel's placements, Jacobians and classical drifts in LOCAL, LOCAL_WORLD_ALIGNED and
WORLD, for frames on every kind of joint (the universe, the free-flyer, limbs), agree with
``updateFramePlacements``, ``getFrameJacobian`` and ``getFrameClassicalAcceleration`` computed
on a separate ``pin.Data``, and the CoM drift with ``centerOfMass(q, v, 0)``, to 1e-12. Then
the RobotModel integration: the opt-in switch, registration on first use, the views that
follow the buffer, and no allocation in the compiled code.
"""

from __future__ import annotations

import copy
import pickle
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest
from numba import njit
from numba.core.runtime import _nrt_python, rtsys

import wbc
from wbc.errors import ModelError
from wbc.frames import FrameKernel, compose

REFS = (pin.ReferenceFrame.LOCAL, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED, pin.ReferenceFrame.WORLD)
SEEDS = range(4)
TOL = 1e-12


@pytest.fixture(scope="module", params=("talos", "g1", "icub", "talos_fixed"))
def any_robot(request) -> wbc.RobotModel:
    if request.param == "talos_fixed":
        talos = wbc.load_robot("talos")
        return wbc.from_urdf(talos.urdf_path, talos.srdf_path, floating=False)
    return wbc.load_robot(request.param)


def _sample_frames(robot: wbc.RobotModel) -> list[int]:
    """Frame 0 (the universe), the base's frames, the profile's frames, and a seeded sample."""
    m = robot.model
    fids = {0, robot.frame_id(robot.base_frame)}
    if robot.profile is not None:
        fids |= {robot.frame_id(f) for f in (*robot.profile.feet.values(), *robot.profile.hands.values(),
                                             robot.profile.torso)}
    rng = np.random.default_rng(7)
    fids |= {int(f) for f in rng.choice(m.nframes, size=min(12, m.nframes), replace=False)}
    return sorted(fids)


def _reference(robot, q, v):
    """pinocchio's own results at (q, v), on a data of its own."""
    m = robot.model
    d = m.createData()
    pin.computeAllTerms(m, d, q, v)
    pin.updateFramePlacements(m, d)
    dc = m.createData()
    pin.centerOfMass(m, dc, q, v, np.zeros(m.nv))
    return d, dc.acom[0].copy()


def test_kernel_matches_pinocchio_frame_functions(any_robot, random_state):
    r = any_robot
    m = r.model
    data = m.createData()
    pin.computeAllTerms(m, data, r.q_nominal, np.zeros(r.nv))
    pin.computeSubtreeMasses(m, data)
    fk = FrameKernel(m, data, floating=r.floating, inv_mass=1.0 / data.mass[0])
    fids = _sample_frames(r)
    assert any(m.frames[f].parentJoint == 0 for f in fids)  # a frame fixed in the world
    for f in fids:
        for ref in REFS:
            fk.register(f, int(ref))
    worst = dict(J=0.0, drift=0.0, oMf=0.0, com=0.0)
    for seed in SEEDS:
        q, v, _ = random_state(r, seed)
        pin.computeAllTerms(m, data, q, v)
        fk.compose()
        d, acom = _reference(r, q, v)
        for f in fids:
            for ref in REFS:
                s = fk.slot(f, int(ref))
                J = pin.getFrameJacobian(m, d, f, ref)
                a = pin.getFrameClassicalAcceleration(m, d, f, ref).vector
                assert np.abs(J).max() > 0 or m.frames[f].parentJoint == 0  # values, not zeros
                worst["J"] = max(worst["J"], np.abs(fk.jacobians[s] - J).max())
                worst["drift"] = max(worst["drift"], np.abs(fk.drifts[s] - a).max())
            worst["oMf"] = max(worst["oMf"], np.abs(data.oMf[f].homogeneous - d.oMf[f].homogeneous).max())
        worst["com"] = max(worst["com"], np.abs(fk.com_drift - acom).max())
        assert np.abs(acom).max() > 1e-3  # v accelerates the CoM: a value, not zeros
    assert max(worst.values()) <= TOL, worst


def test_kernel_leaves_unregistered_frames_alone(talos, random_state):
    m = talos.model
    data = m.createData()
    pin.computeAllTerms(m, data, talos.q_nominal, np.zeros(talos.nv))
    fk = FrameKernel(m, data, floating=True, inv_mass=1.0 / talos.mass)
    sole = talos.frame_id(talos.foot("left"))
    other = talos.frame_id(talos.foot("right"))
    fk.register(sole)  # placement only: no slot
    assert fk.slot(sole, int(pin.LOCAL)) == -1 and fk.has_frame(sole) and not fk.has_frame(other)
    before = data.oMf[other].homogeneous
    q, v, _ = random_state(talos, 1)
    pin.computeAllTerms(m, data, q, v)
    fk.compose()
    ref = m.createData()
    pin.framesForwardKinematics(m, ref, q)
    assert np.abs(data.oMf[sole].homogeneous - ref.oMf[sole].homogeneous).max() <= TOL
    assert np.array_equal(data.oMf[other].homogeneous, before)  # not composed
    assert not np.allclose(before, ref.oMf[other].homogeneous)


def test_kernel_refuses_bad_input(talos):
    m = talos.model
    with pytest.raises(ModelError, match="mimic"):
        FrameKernel(SimpleNamespace(nv=3, nvExtended=4), None, floating=True, inv_mass=1.0)
    fk = FrameKernel(m, m.createData(), floating=True, inv_mass=1.0 / talos.mass)
    with pytest.raises(ModelError, match="out of range"):
        fk.register(m.nframes)
    with pytest.raises(ModelError, match="LOCAL_WORLD_ALIGNED"):
        fk.register(1, 7)


# --------------------------------------------------------------------------- RobotModel
@pytest.fixture(scope="module")
def pair():
    """Talos twice: pinocchio's frame path and the compiled one (the default)."""
    return wbc.load_robot("talos", compiled_frames=False), wbc.load_robot("talos")


def test_compiled_path_is_the_default_and_agrees_with_pinocchios(pair, random_state):
    default, compiled = pair
    assert not default.compiled_frames and compiled.compiled_frames and compiled.compiled_frames_supported
    frames = [default.foot("left"), default.foot("right"), default.profile.torso, default.base_frame]
    for seed in SEEDS:
        q, v, _ = random_state(default, seed)
        default.update(q, v)
        compiled.update(q, v)
        for f in frames:
            for ref in REFS:
                assert np.abs(compiled.jacobian(f, ref) - default.jacobian(f, ref)).max() <= TOL
                assert np.abs(compiled.drift(f, ref) - default.drift(f, ref)).max() <= TOL
            assert np.abs(compiled.placement(f).homogeneous - default.placement(f).homogeneous).max() <= TOL
        assert np.array_equal(compiled.com_drift, default.com_drift)  # both sum R·x in one order
        for name in ("A", "nle", "g", "b", "Jcom", "com"):  # the rest of the update is unchanged
            assert np.array_equal(getattr(compiled, name), getattr(default, name)), name


def test_frames_are_registered_on_first_use(random_state):
    r = wbc.load_robot("g1", compiled_frames=True)
    fk = r._frames
    assert fk.frames == []  # nothing is composed until asked for
    sole, hand = r.foot("left"), r.hand("right")
    q, v, _ = random_state(r, 2)
    r.update(q, v)
    J = r.jacobian(sole, pin.LOCAL)  # first use, mid-step: composed at once for this step
    ref = r.model.createData()
    pin.computeAllTerms(r.model, ref, q, v)
    assert np.abs(J - pin.getFrameJacobian(r.model, ref, r.frame_id(sole), pin.LOCAL)).max() <= TOL
    r.placement(hand)
    assert fk.frames == [r.frame_id(sole), r.frame_id(hand)]
    assert fk.slots == [(r.frame_id(sole), int(pin.LOCAL))]  # the hand's placement only
    r.register_frame(hand, pin.LOCAL_WORLD_ALIGNED)
    assert fk.slots[-1] == (r.frame_id(hand), int(pin.LOCAL_WORLD_ALIGNED))
    # switched off: the default path again, same values
    J1 = r.jacobian(sole, pin.LOCAL).copy()
    r.use_compiled_frames(False)
    assert not r.compiled_frames and np.abs(r.jacobian(sole, pin.LOCAL) - J1).max() <= TOL


def test_returned_arrays_are_views_that_follow_the_update(pair, random_state):
    _, r = pair
    sole = r.foot("right")
    r.jacobian(sole, pin.LOCAL)
    r.drift(sole, pin.LOCAL)
    r.update(*random_state(r, 0)[:2])
    J, a, c = r.jacobian(sole, pin.LOCAL), r.drift(sole, pin.LOCAL), r.com_drift
    J0, a0, c0 = J.copy(), a.copy(), c.copy()
    assert J.flags.c_contiguous and J.shape == (6, r.nv) and a.shape == (6,)
    r.update(*random_state(r, 1)[:2])
    # the same arrays, overwritten in place: no new array per step
    assert r.jacobian(sole, pin.LOCAL) is J and r.drift(sole, pin.LOCAL) is a and r.com_drift is c
    assert not np.allclose(J, J0) and not np.allclose(a, a0) and not np.allclose(c, c0)


@njit
def _allocates(n):  # the control: a compiled function that does allocate
    return np.empty(n)


def test_compiled_code_allocates_nothing_and_compiles_once(pair, random_state):
    _, r = pair
    _nrt_python.memsys_enable_stats()
    try:
        def allocations():
            return rtsys.get_allocation_stats().alloc

        _allocates(3)  # compiled before counting
        n0 = allocations()
        _allocates(3)
        assert allocations() == n0 + 1  # the counter sees numba's allocations
        n0 = allocations()
        for seed in SEEDS:
            r.update(*random_state(r, seed)[:2])
            r._frames.compose()
        assert allocations() == n0
    finally:
        _nrt_python.memsys_disable_stats()
    assert len(compose.signatures) == 1  # one specialisation, made when the robot was built


def test_base_velocity_changes_the_drift_as_pinocchio_says(pair):
    """An independent case: a pure base spin ω about z at q nominal; every frame's LWA classical
    drift is then the centripetal ω × (ω × r), r the frame's offset from the base origin."""
    _, r = pair
    q = r.q_nominal
    v = np.zeros(r.nv)
    w = 1.5  # [rad/s]
    v[5] = w  # angular z of the base, in the base frame (upright base: the world's z too)
    r.update(q, v)
    R0, p0 = r.placement(r.base_frame).rotation, r.placement(r.base_frame).translation
    assert np.abs(R0[:, 2] - [0, 0, 1]).max() < 1e-12  # the nominal base is upright
    sole = r.foot("left")
    rel = r.placement(sole).translation - p0
    omega = np.array([0.0, 0.0, w])
    expected = np.cross(omega, np.cross(omega, rel))
    assert np.abs(r.drift(sole, pin.LOCAL_WORLD_ALIGNED)[:3] - expected).max() <= 1e-12
    assert np.abs(r.drift(sole, pin.LOCAL_WORLD_ALIGNED)[3:]).max() <= 1e-12


def test_a_copied_robot_reads_its_own_data(random_state):
    """A deep copy (or a pickle) of a compiled-path robot gets a kernel on its own data,
    with the same registrations, not the addresses of the original's."""
    r = wbc.load_robot("g1", compiled_frames=True)
    sole = r.foot("left")
    r.jacobian(sole, pin.LOCAL)
    r.placement(r.hand("left"))
    c = copy.deepcopy(r)
    assert c._frames is not r._frames and c._frames.data is c.data
    assert c._frames.frames == r._frames.frames and c._frames.slots == r._frames.slots
    q0, v0, _ = random_state(r, 0)
    q1, v1, _ = random_state(r, 1)
    r.update(q0, v0)
    c.update(q1, v1)
    ref = r.model.createData()
    pin.computeAllTerms(r.model, ref, q1, v1)
    J1 = pin.getFrameJacobian(r.model, ref, r.frame_id(sole), pin.LOCAL)
    assert np.abs(c.jacobian(sole, pin.LOCAL) - J1).max() <= TOL
    assert not np.allclose(r.jacobian(sole, pin.LOCAL), J1)  # the original keeps its own state
    p = pickle.loads(pickle.dumps(r._frames))
    assert p.frames == r._frames.frames and p.slots == r._frames.slots


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["analytic", "qp"])
def test_closed_loop_agrees_with_the_default_path(controller, monkeypatch):
    """The stand behaviour (with a push) on the compiled path: the same commands as on the
    default path, to the last-bit difference of the CoM drift's rounding carried by the loop
    (every frame a behaviour, its contacts or the controllers read is composed)."""
    import importlib

    from wbc import runner

    setup_module = importlib.import_module("wbc.runner.setup")  # where the runner loads its robots

    loaded = []

    def record(compiled: bool) -> np.ndarray:
        load = setup_module.load_robot

        def load_compiled(name=None):
            robot = load(name or "talos", compiled_frames=True)
            loaded.append(robot.compiled_frames)
            return robot

        if compiled:
            monkeypatch.setattr(setup_module, "load_robot", load_compiled)
        taus = []
        res = runner.run(runner.RunConfig(task="stand", controller=controller, duration=2.3, push=60.0, seed=3,
                                          world="model"),
                         on_step=lambda i, t, sim, cmd: taus.append(cmd.tau.copy()))
        monkeypatch.setattr(setup_module, "load_robot", load)
        assert res.log.failure is None
        return np.array(taus)

    default, compiled = record(False), record(True)
    assert loaded and all(loaded)  # the second run's robots were on the compiled path
    assert default.shape == compiled.shape and len(default) == 2300
    assert np.abs(compiled - default).max() <= 1e-6  # [N·m]; measured ~1e-9


def test_model_update_benchmark_measures_what_it_says(tmp_path):
    """benchmarks/bench_model_update.py on a few samples: every variant timed on every sample,
    the ratios of the same run, the two paths' agreement, the CPU and the load recorded."""
    import importlib.util
    import json
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_model_update.py"
    spec = importlib.util.spec_from_file_location("bench_model_update", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "model_update.json"
    assert mod.main(["--samples", "30", "--warmup", "3", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert set(res["timings"]) == set(mod.VARIANTS)
    assert all(t["median_us"] > 0 and t["p99_us"] >= t["median_us"] for t in res["timings"].values())
    r = res["ratios"]["update_default_over_compiled"]
    assert r["median"] == pytest.approx(res["timings"]["update_default"]["median_us"]
                                        / res["timings"]["update_compiled"]["median_us"])
    assert [f["frame"] for f in res["frames"]] == ["left_sole_link", "right_sole_link", "torso_2_link", "base_link"]
    diff = res["max_abs_difference"]
    assert max(diff["jacobian"], diff["drift"], diff["placement"], diff["com_drift"]) <= TOL and diff["states"] > 50
    assert "cpu" in res["machine"] and len(res["machine"]["load_average_before"]) == 3


def test_a_replaced_data_moves_the_kernel(random_state):
    """``wbc.motion.ik.add_frame`` adds a frame and replaces ``robot.data``: the next update
    moves the kernel onto the new data, with its registrations, and composes the new frame too."""
    from wbc.motion.ik import add_frame

    r = wbc.load_robot("g1", compiled_frames=True)
    sole = r.foot("left")
    r.jacobian(sole, pin.LOCAL)
    old = r._frames
    probe = add_frame(r, "probe", sole, (0.05, 0.0, 0.0))
    q, v, _ = random_state(r, 3)
    r.update(q, v)
    assert r._frames is not old and r._frames.data is r.data and r._frames.frames[0] == r.frame_id(sole)
    ref = r.model.createData()
    pin.computeAllTerms(r.model, ref, q, v)
    pin.updateFramePlacements(r.model, ref)
    for f in (sole, probe):
        fid = r.frame_id(f)
        assert np.abs(r.jacobian(f, pin.LOCAL) - pin.getFrameJacobian(r.model, ref, fid, pin.LOCAL)).max() <= TOL
        assert np.abs(r.placement(f).homogeneous - ref.oMf[fid].homogeneous).max() <= TOL
