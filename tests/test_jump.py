"""The jump behaviour (tasks/jump.py, the paper's V.C): its plan, its helpers (wbc.motion), and the first second.

The full jump (4.6 s simulated) runs in the benchmarks, not here.

* The plan meets the issue: a planned flight well over 60 ms, contacts broken exactly at the end
  of the push with a ramp to zero, none active in flight (CoM task off, feet tasks on), both made
  with a ramp from zero at the planned touch-down, the soles back on their take-off placements
  then, 2 s of standing after the recovery.
* The take-off is feasible within the Talos leg torque limits (quasi-static estimate).
* The trunk lean that cancels the take-off spin leans forward in the squat.
* The metrics read a log as documented (synthetic log).
* In the first second (both controllers) the robot squats on both feet, and a run cut
  before the flight is a clean failure with the reason.
"""

from __future__ import annotations

import sys
from types import SimpleNamespace

import numpy as np
import pytest

from wbc.behaviour import load_behaviour
from wbc.motion.jump import lean_at, push_feasibility
from wbc.motion.measure import jump_metrics
from wbc.robot import load_robot

CONTROLLERS = ("analytic", "qp")


@pytest.fixture(scope="module")
def jump():
    cls = load_behaviour("jump")
    return cls, sys.modules[cls.__module__], cls(load_robot("talos"))


def test_plan_meets_the_issue(jump):
    cls, _, b = jump
    p = b.profile
    assert cls.default_robot == "talos"
    assert p.flight_time >= 0.09  # 60 ms needed, margin for the measured flight
    assert cls.duration == pytest.approx(p.t_end + 2.0, abs=1e-3)
    eps = 1e-3
    # push: both contacts, their fz bound ramping to 0 exactly at the end of the push
    contacts, tasks = b.update(p.t_takeoff - eps)
    assert len(contacts) == 2 and all(0.0 < c.ramp <= eps / b.takeoff_transition + 1e-9 for c in contacts)
    assert b.com_task in tasks
    # flight: no contact, no CoM task, the feet controlled
    for t in (p.t_takeoff, 0.5 * (p.t_takeoff + p.t_touchdown), p.t_touchdown - eps):
        contacts, tasks = b.update(t)
        assert contacts == []
        assert b.com_task not in tasks
        assert all(ft in tasks for ft in b.foot_tasks.values())
    # the soles are lifted in flight and back on their take-off placements at the touch-down
    mid = 0.5 * (p.t_takeoff + p.t_touchdown)
    for side, sw in b.swing.items():
        assert sw(mid)[0][2] - b.sole0[side].translation[2] == pytest.approx(b.foot_clearance, abs=1e-9)
        pos, vel, _ = sw(p.t_touchdown)
        assert np.allclose(pos, b.sole0[side].translation) and np.allclose(vel, 0.0)
    # landing: both contacts made at the planned touch-down with a ramp from 0, low CoM gain
    contacts, tasks = b.update(p.t_touchdown)
    assert len(contacts) == 2 and all(c.ramp == 0.0 for c in contacts)
    assert b.com_task in tasks and b.com_task.kp[0] == pytest.approx(b.com_kp_land)
    assert not any(ft in tasks for ft in b.foot_tasks.values())
    contacts, _ = b.update(p.t_touchdown + b.landing_transition + eps)
    assert all(c.ramp == 1.0 for c in contacts)
    b.update(p.t_touchdown + b.gain_recover + eps)
    assert b.com_task.kp[0] == pytest.approx(b.com_kp)


def test_takeoff_is_within_the_torque_limits(jump):
    _, _, b = jump
    f = push_feasibility(b.robot, b.profile, n=12)
    assert f["peak_ratio"] < 0.8, f
    assert f["v_max"] > 2.0 * b.takeoff_velocity, f


def test_lean_leans_forward_in_the_squat(jump):
    _, _, b = jump
    th = lean_at(b.lean, -b.squat_depth, 0.0, 0.0)[0]
    assert 0.05 < th < 0.2
    assert lean_at(b.lean, 0.0, 0.0, 0.0)[0] == 0.0


def test_metrics_on_a_synthetic_log(jump):
    _, _, _ = jump
    n, dt, mass = 1000, 1e-3, 90.0
    t = np.arange(n) * dt
    air = (t >= 0.4) & (t < 0.48)  # an 80 ms flight
    air |= (t >= 0.5) & (t < 0.505)  # a 5 ms bounce
    wrench = np.zeros((n, 6))
    wrench[:, 2] = np.where(air, 0.0, mass * 9.81 / 2)
    right = wrench.copy()
    wrench[600, 2] = 900.0  # the landing peak, on the left foot
    q = np.zeros((n, 39))
    q[:, 6] = 1.0
    com = np.zeros((n, 3))
    com[:, 2] = 0.87 + 0.01 * np.exp(-(t - 0.45) ** 2 / 1e-3)
    com[t > 0.7, 2] = 0.87
    log = SimpleNamespace(n=n, dt=dt, t=t, q=q, com=com, base_height=com[:, 2] + 0.14,
                          touch={"foot_left": ~air, "foot_right": ~air},
                          wrench={"foot_left": wrench, "foot_right": right})
    m = jump_metrics(log, mass)
    assert m["flight_time_s"] == pytest.approx(0.08)
    assert m["takeoff_s"] == pytest.approx(0.4) and m["touchdown_s"] == pytest.approx(0.48)
    assert m["rebound_air_s"] == pytest.approx(0.005)
    assert m["landing_impact_N"] == pytest.approx(900.0 + mass * 9.81 / 2)
    assert m["com_height_gain_m"] == pytest.approx(0.01, rel=1e-3)
    assert 0.0 < m["settle_time_s"] <= 0.7 - 0.48 + 1e-9
    assert m["base_pitch_max_rad"] == 0.0


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_first_second_squats_and_a_cut_run_says_why(controller, first_second):
    """(Its determinism is tests/test_behaviours.py's, on the same run.)"""
    a = first_second("jump", controller)
    assert a.log.failure is None and a.log.n == 1000
    assert not a.log.fell
    # squatting, both feet down; cut before the flight, the verdict says so
    assert a.log.com[-1, 2] < a.log.com[0, 2] - 0.03
    assert a.log.touch["foot_left"].all() and a.log.touch["foot_right"].all()
    assert not a.outcome.success and "flight" in a.outcome.failure
