"""The climb_ladder behaviour (tasks/climb_ladder.py, the paper's V.D): build and first second.

* The plan: a Ladder prop, the feet climbing from the ground to rung 2 one limb at a time,
  the hands regrasping one rung up per cycle, all within the behaviour's duration; the
  initial posture (inverse kinematics) has the soles flat on the ground, the hands on their
  rung and nothing but the soles touching the scene.
* The first second with each controller: the grasps are made (MuJoCo welds), nothing
  falls or touches the ladder, and two runs with the same seed give the same q and τ.

The full climb (34.5 s simulated) is a benchmark, not a test.
"""

from __future__ import annotations

import numpy as np
import pytest

from wbc.behaviour import load_behaviour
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
