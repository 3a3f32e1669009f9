"""Behaviours written relative to the robot (issue 16, item 3).

* On Talos every scaled constant is the Talos number written in the behaviour (the scaling
  factor is exactly 1), e.g. the walk's step length 0.16 m.
* On g1 every behaviour builds with its constants scaled by g1's size, or is refused with a
  one-line reason (:class:`wbc.errors.BehaviourRefused`) before anything is simulated.
* A refusal reaches the bench as a failed row with its reason.
* Pushes in body weights; a short run's metrics.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import wbc
from wbc.behaviour import discover, load_behaviour
from wbc.body_size import TALOS, body_size
from wbc.errors import BehaviourRefused, ConfigError
from wbc.matrix import Cell, Condition, parse_condition
from wbc.runner import Log, RunConfig, parse_push, run, setup

BEHAVIOURS = sorted(discover())


def _as_tuple(x):
    return tuple(x) if isinstance(x, tuple) else (x,)


@pytest.mark.parametrize("name", BEHAVIOURS)
def test_talos_constants_unchanged(name):
    cls = discover()[name]
    b = cls(wbc.load_robot("talos"))
    for attr in cls.scaled_constants():
        np.testing.assert_allclose(_as_tuple(getattr(b, attr)), _as_tuple(getattr(cls, attr)), rtol=0, atol=1e-9,
                                   err_msg=f"{name}.{attr}")
    assert b.duration == pytest.approx(cls.duration, abs=1e-9)


def test_talos_numbers_written_in_the_behaviours():
    """A few of today's Talos numbers, as the issue names them, read back from built behaviours."""
    talos = wbc.load_robot
    walk = load_behaviour("walk")(talos("talos"))
    assert walk.step_length == pytest.approx(0.16, abs=1e-9)
    assert walk.t_ss == pytest.approx(0.6, abs=1e-9)
    assert walk.ramp_force == pytest.approx(1000.0, abs=1e-9)
    wipe = load_behaviour("wipe_window")(talos("talos"))
    assert wipe.wall_x == pytest.approx(0.78, abs=1e-9)
    assert wipe.hand_frame == "gripper_right_fingertips"
    assert (wipe.hand_y, wipe.hand_z, wipe.normal_force) == pytest.approx((-0.25, 1.05, 20.0), abs=1e-9)
    jump = load_behaviour("jump")(talos("talos"))
    assert (jump.squat_depth, jump.takeoff_velocity, jump.break_force) == pytest.approx((0.08, 0.5, 1000.0), abs=1e-9)
    assert jump.feasibility["peak_ratio"] < 1.0  # Talos is not refused
    climb = load_behaviour("climb_ladder")(talos("talos"))
    assert climb.rung_spacing == pytest.approx(0.22, abs=1e-9) and climb.duration == pytest.approx(34.5, abs=1e-9)
    assert climb.grasp_frames["left"] == "left_grasp_wrist"
    r = climb.robot  # the grasp frame at the wrist centre: the arm_left_7 link's origin, as before
    np.testing.assert_allclose(r.placement("left_grasp_wrist").translation,
                               r.placement("arm_left_7_link").translation, atol=1e-12)


@pytest.mark.parametrize("name", BEHAVIOURS)
def test_every_behaviour_builds_on_g1_or_is_refused_with_a_reason(name):
    cls = discover()[name]
    g1 = wbc.load_robot("g1")
    size = body_size(g1)
    try:
        b = cls(g1)
    except BehaviourRefused as exc:
        msg = str(exc)
        assert msg.startswith(f"{name}:") and "\n" not in msg and "g1" in msg
        return
    # built: the constants are g1's, not Talos's
    for attr, kind in cls.scaled_constants().items():
        want = np.array(_as_tuple(getattr(cls, attr)), float) * size.factor(kind)
        np.testing.assert_allclose(_as_tuple(getattr(b, attr)), want, rtol=1e-12, err_msg=f"{name}.{attr}")
    if "t_ss" in cls.scaled_constants():
        assert b.t_ss == pytest.approx(cls.t_ss * math.sqrt(size.com_height / TALOS.com_height), rel=1e-12)
    assert b.duration > 0 and math.isfinite(b.duration)


def test_g1_wipe_window_uses_a_derived_hand_tip_frame():
    g1 = wbc.load_robot("g1")
    b = load_behaviour("wipe_window")(g1)
    assert b.hand_frame == "right_hand_tip"
    # its z axis points from the hand frame's origin back to the wrist (into the hand)
    M = g1.placement(b.hand_frame)
    first = g1.model.njoints - len(g1.joint_names)
    wrist = g1.data.oMi[wbc.motion.ik.arm_joints(g1, "right")[-1] + first].translation
    back = (wrist - M.translation) / np.linalg.norm(wrist - M.translation)
    np.testing.assert_allclose(M.rotation[:, 2], back, atol=1e-9)
    np.testing.assert_allclose(M.translation, g1.placement(g1.hand("right")).translation, atol=1e-12)


def _weak_legs(robot: wbc.RobotModel, factor: float) -> wbc.RobotModel:
    legs = wbc.motion.ik.leg_joints(robot)
    robot.tau_max[legs] *= factor
    return robot


def test_refusals():
    # legs too weak to push off: Talos's push needs 0.47 of the knee's limit, so a fifth refuses
    with pytest.raises(BehaviourRefused, match="too weak to push off.*leg_.*_4_joint"):
        load_behaviour("jump")(_weak_legs(wbc.load_robot("talos"), 0.2))
    # Romeo: the planned push passes the knee's limit, though a push at the limits would take off
    with pytest.raises(BehaviourRefused, match=r"romeo: the planned push needs 1\.\d+× the torque limit of "
                       r"LKneePitch.*could reach up to 0\.9\d m/s \(0\.43 needed\)"):
        load_behaviour("jump")(wbc.load_robot("romeo"))
    # no right hand
    r = wbc.load_robot("g1")
    r.profile = dataclasses.replace(r.profile, hands={})
    with pytest.raises(BehaviourRefused, match="wipe_window: g1 has no right hand"):
        load_behaviour("wipe_window")(r)


def test_a_refusal_is_a_failed_bench_row_with_its_reason(monkeypatch):
    import importlib

    from wbc.bench import run_cell

    runner_setup = importlib.import_module("wbc.runner.setup")  # the module (the package exports its function)

    real = runner_setup.load_robot
    monkeypatch.setattr(runner_setup, "load_robot", lambda name, **kw: _weak_legs(real(name, **kw), 0.2))
    cell = Cell("jump", "analytic", "talos", Condition("nominal"))
    row = run_cell(cell, {"duration_s": 0.01, "timeout_s": None})
    assert row["success"] is False
    assert row["failure"].startswith("refused: jump: talos's legs are too weak to push off")
    with pytest.raises(BehaviourRefused):  # a single run raises it, before simulating
        run(RunConfig(task="jump", robot="talos", duration=0.01))


def test_push_in_body_weights():
    assert parse_push("150") == (150.0, None)
    assert parse_push("0.3bw") == (0.0, 0.3)
    assert parse_push(" 0.25BW ") == (0.0, 0.25)
    for bad in ("-1", "abc", "nanbw", "-0.1bw"):
        with pytest.raises(ConfigError, match="push"):
            parse_push(bad)
    with pytest.raises(ConfigError, match="not both"):
        RunConfig(push=10.0, push_bw=0.1).validate()
    with pytest.raises(ConfigError, match="push_bw"):
        RunConfig(push_bw=-0.1).validate()
    assert parse_condition("push=0.3bw").kwargs == {"push_bw": 0.3}
    assert parse_condition("push=150").kwargs == {"push": 150.0}
    for name, weight in (("talos", TALOS.weight), ("g1", None)):
        s = setup(RunConfig(task="stand", robot=name, push_bw=0.1, world="model", duration=0.01))
        w = weight if weight is not None else body_size(s.robot_true).weight
        assert s.behaviour.push == pytest.approx(0.1 * w, rel=1e-12)
        (push,) = s.behaviour.disturbances()
        assert push.force[1] == pytest.approx(0.1 * w, rel=1e-12)


def test_short_run_metrics():
    """A run of fewer steps than the robot has joints (5 < 32): the torque limits are not trimmed
    with the per-step arrays, and the metrics are computed (the saturation fraction too)."""
    res = run(RunConfig(task="stand", robot="talos", world="model", duration=0.005))
    log = res.log
    assert log.n == 5 < res.log.tau_max.shape[0] == 32
    assert log.tau.shape == (5, 32) and log.pos["foot_left"].shape == (5, 3)
    summary = res.summary()
    assert summary["metrics"]["saturated_fraction"] == 0.0  # standing: no joint at its limit
    assert summary["metrics"]["duration_s"] == pytest.approx(0.005)


def test_log_finish_trims_only_the_per_step_arrays():
    r = wbc.load_robot("talos")
    log = Log(40, r, {"foot_left": r.foot("left")}, tau_max=r.tau_max.copy())
    log.extra["traceback"] = np.array(["..."])
    log.extra["per_run"] = np.arange(40.0)  # a 40-row array that is not per step
    log.n = 0
    log.finish()
    assert log.t.shape == (0,) and log.q.shape == (0, r.nq) and log.wrench["foot_left"].shape == (0, 6)
    assert log.tau_max.shape == (32,) and log.extra["traceback"].shape == (1,) and log.extra["per_run"].shape == (40,)


def test_a_model_mismatch_does_not_rescale_the_behaviour():
    """The runner scales the behaviour to the world's robot: with the controller's link masses
    × 1.1 the walk's ramp force stays Talos's 1000 N (scaled to the controller's model it would be
    1100 N)."""
    from wbc.runner import scaled_model

    s = setup(RunConfig(task="walk", robot="talos", mass_scale=1.1, world="model", duration=0.01))
    assert s.robot.mass == pytest.approx(1.1 * TALOS.mass, rel=1e-12)
    assert s.behaviour.ramp_force == pytest.approx(1000.0, abs=1e-9)
    direct = load_behaviour("walk")(scaled_model(wbc.load_robot("talos"), 1.1))
    assert direct.ramp_force == pytest.approx(1100.0, rel=1e-12)


def test_a_derived_frame_the_behaviour_logs_is_placed_by_the_world():
    """g1's derived hand tip is added to the controller's model by wipe_window; the runner adds it
    to the world's model too, and MuJoCo places it where pinocchio does."""
    s = setup(RunConfig(task="wipe_window", robot="g1", controller="qp", duration=0.01))
    assert s.log.frames["hand_right"] == "right_hand_tip"
    assert s.robot_true.model.existFrame("right_hand_tip")
    q0, _ = s.behaviour.initial_state()
    s.robot_true.update(q0, np.zeros(s.robot_true.nv))
    R, p = s.world.frame_placement("right_hand_tip")
    M = s.robot_true.placement("right_hand_tip")
    np.testing.assert_allclose(p, M.translation, atol=1e-6)
    np.testing.assert_allclose(R, M.rotation, atol=1e-6)


@pytest.mark.slow
def test_a_legs_only_robot_walks_with_its_pelvis_turning():
    """talos_legs (no upper body): the walk's one trunk task holds the pelvis's roll and pitch
    only, and the QP controller walks past the third swing (held in yaw too it rolled and fell
    at 2.43 s); Talos keeps its torso and pelvis tasks in three axes."""
    legs = load_behaviour("walk")(wbc.load_robot("talos_legs"))
    trunk = [t for t in legs.tasks if t.name in ("torso", "pelvis")]
    assert [(t.name, t.dim) for t in trunk] == [("pelvis", 2)]
    talos = load_behaviour("walk")(wbc.load_robot("talos"))
    trunk = sorted((t.name, t.dim) for t in talos.tasks if t.name in ("torso", "pelvis"))
    assert trunk == [("pelvis", 3), ("torso", 3)]
    res = run(RunConfig(task="walk", controller="qp", robot="talos_legs", duration=3.2))
    s = res.summary()
    assert not s["fell"], s["failure"]
    assert s["metrics"]["com_max_m"] < 0.01
