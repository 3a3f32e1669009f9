"""The climb_ladder behaviour (tasks/climb_ladder.py, the paper's V.D): build and first second.

* The plan: a Ladder prop, the feet climbing from the ground to rung 2 one limb at a time,
  the hands regrasping one rung up per cycle, all within the behaviour's duration; the
  initial posture (inverse kinematics) has the soles flat on the ground, the hands on their
  rung and nothing but the soles touching the scene.
* Relative to the robot: the hands' rung from Talos's grasp height scaled by the shoulder
  height; g1's initial posture reached (after the IK's retries), a rung out of reach refused.
* The first second with each controller: the grasps are made (MuJoCo welds), nothing
  falls or touches the ladder, and two runs with the same seed give the same q and τ.

The full climb (34.5 s simulated) is a benchmark, not a test.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from wbc.behaviour import load_behaviour
from wbc.body_size import TALOS
from wbc.errors import BehaviourRefused
from wbc.robot import load_robot
from wbc.runner import RunConfig, run
from wbc.sim import Simulator
from wbc.sim.props import Ladder

CONTROLLERS = ("analytic", "qp")


@pytest.fixture(scope="module")
def behaviour():
    return load_behaviour("climb_ladder")(load_robot("talos"))


def test_plan_climbs_two_rungs_one_limb_at_a_time(behaviour):
    b = behaviour
    assert isinstance(b.ladder, Ladder) and b.props() == [b.ladder]
    assert 60.0 <= 90.0 - np.degrees(b.ladder.incline) <= 75.0  # a stair-ladder, from the ground
    assert b.t_check <= type(b).duration
    for s in ("left", "right"):
        holds = b.foot_holds[s]
        assert holds[0].index == -1 and holds[-1].index >= b.target_rung >= 2
        assert [h.index for h in holds] == list(range(-1, holds[-1].index + 1))  # one rung at a time
        assert b.hand_holds[s][-1].index > b.hand_holds[s][0].index
    # one limb at a time: the swing windows (feet and hands) never overlap
    windows = sorted((w[0], w[1]) for s in ("left", "right") for w in (*b.foot_swings[s], *b.hand_swings[s]))
    assert all(a[1] <= c[0] + 1e-9 for a, c in zip(windows[:-1], windows[1:], strict=True))
    # rung contacts are line contacts along the rung, grasps bilateral with a force bound
    for s in ("left", "right"):
        assert b.rung_contacts[s].kind == "line"
        g = b.hand_contacts[s]
        assert g.bilateral and np.isfinite(g.f_max)


def test_initial_posture_stands_at_the_ladder_with_the_hands_on_a_rung(behaviour):
    b = behaviour
    r = b.robot
    assert b.ik_residual < 1e-4
    r.update(b.q0, np.zeros(r.nv))
    for s in ("left", "right"):
        sole = r.placement(r.foot(s))
        assert abs(sole.translation[2]) < 1e-4 and sole.rotation[2, 2] > 1 - 1e-6
        hand = r.placement(r.hand(s)).translation
        np.testing.assert_allclose(hand, b.hand_target(s, b.hand_rung0), atol=1e-3)
    sim = Simulator(load_robot("talos"), props=b.props())
    sim.reset(b.q0)
    touching = set(sim.ground_contacts())
    soles = {sim.scene.body_name(sim.scene.frame_body[r.foot(s)]) for s in ("left", "right")}
    assert touching <= soles, touching - soles


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_first_second_grasps_and_is_deterministic(controller):
    cfg = dict(task="climb_ladder", controller=controller, duration=1.0, seed=3)
    a = run(RunConfig(**cfg))
    b = run(RunConfig(**cfg))
    assert a.log.failure is None, a.log.failure
    assert not a.log.fell
    assert not a.log.other_ground_contact.any()
    m = a.summary()["metrics"]
    assert m["grasps"] == 2 and "missed_grasps" not in m
    assert m["com_max_m"] < 0.01
    np.testing.assert_allclose(a.log.q, b.log.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.log.tau, b.log.tau, rtol=0, atol=1e-9)


def test_talos_grasps_rung_5_at_its_written_com_height(behaviour):
    """On Talos the rung chosen by the scaled grasp height is the written one, and the first IK
    reaches: the CoM stays at the written 0.88 m (Talos's posture is unchanged)."""
    assert behaviour.hand_rung0 == type(behaviour).hand_rung0 == 5
    assert behaviour.stance_com_height == behaviour.com_height == 0.88


@pytest.fixture(scope="module")
def g1_ladder():
    return load_behaviour("climb_ladder")(load_robot("g1"))


def test_g1_hands_grasp_the_rung_at_talos_grasp_height_scaled_by_the_shoulder(g1_ladder):
    b = g1_ladder
    size = b.size
    # Talos grasps rung 5 of its ladder: 6 spacings of 0.22 m along rails 0.5 rad from the vertical
    z_talos = 6 * 0.22 * np.cos(0.5)
    z = z_talos * size.shoulder_height / TALOS.shoulder_height
    rise = b.rung_spacing * np.cos(b.incline)
    assert abs(b.ladder.rung_position(b.hand_rung0)[2] - z) <= 0.5 * rise + 1e-12
    assert b.hand_rung0 == 4


def test_g1_initial_posture_reaches_its_rung_within_tolerance(g1_ladder):
    """g1's initial posture: the default IK cycles (its level-2 Gauss-Newton steps alternate,
    the hands 1-2 mm off) or straightens the knees into their limits; blocking the joints at
    their limits and damping level 2 reaches, with the CoM lowered by at most 10 %. Checked by
    forward kinematics and in MuJoCo (only the soles touch the scene)."""
    b = g1_ladder
    r = b.robot
    h_scaled = type(b).com_height * b.size.factor("length")
    assert b.com_height == pytest.approx(h_scaled, rel=1e-12)
    assert 0.9 * h_scaled - 1e-12 <= b.stance_com_height < h_scaled
    assert b.ik_residual < 1e-6
    m = r.model
    assert np.all(b.q0[7:] >= m.lowerPositionLimit[7:]) and np.all(b.q0[7:] <= m.upperPositionLimit[7:])
    d = m.createData()
    pin.framesForwardKinematics(m, d, b.q0)
    for s in ("left", "right"):
        sole = d.oMf[r.frame_id(r.foot(s))]
        np.testing.assert_allclose(sole.translation, b.sole_target(s, -1), atol=1e-6)
        np.testing.assert_allclose(sole.rotation, np.eye(3), atol=1e-6)
        hand = d.oMf[r.frame_id(r.hand(s))].translation
        np.testing.assert_allclose(hand, b.hand_target(s, b.hand_rung0), atol=1e-6)
    np.testing.assert_allclose(pin.centerOfMass(m, d, b.q0), [0.0, 0.0, b.stance_com_height], atol=1e-6)
    sim = Simulator(load_robot("g1"), props=b.props())
    sim.reset(b.q0)
    soles = {sim.scene.body_name(sim.scene.frame_body[r.foot(s)]) for s in ("left", "right")}
    assert set(sim.ground_contacts()) <= soles
    # the default IK alone misses at this CoM height (what the retry is for)
    b.posture_at(-1, b.hand_rung0, np.array([0.0, 0.0, b.stance_com_height]))
    assert b.ik_residual > b.reach_tol
    b.posture_at(-1, b.hand_rung0, np.array([0.0, 0.0, b.stance_com_height]), ik_robust=True)
    assert b.ik_residual < 1e-6


def test_a_rung_out_of_reach_is_refused_before_the_run():
    """g1's arms do not reach Talos's rung 5 (the hands 7-10 cm short at every CoM height tried)."""
    cls = load_behaviour("climb_ladder")

    class HighRung(cls):  # type: ignore[misc, valid-type]
        def _hand_rung(self):
            return 5

    with pytest.raises(BehaviourRefused, match=r"^climb_ladder: no posture of g1 .* rung 5 .*out of reach\)$"):
        HighRung(load_robot("g1"))
