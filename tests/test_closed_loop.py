"""Closed loop in MuJoCo (Talos, 1 kHz, μ = 0.7): the issues' standing and one-foot checks.

The QP controller's own closed-loop checks (200 N push, one foot at μ = 0.3) are in
test_qp_closed_loop.py; the walk in test_walk.py.
"""

import numpy as np
import pytest

from wbc.runner import RunConfig, run


@pytest.mark.parametrize("controller", ["analytic", "qp"])
def test_stands_10_s_and_survives_a_100_n_push(controller):
    res = run(RunConfig(task="stand", controller=controller, push=100.0, mu=0.7))
    s = res.summary()
    assert s["success"], s["failure"]
    assert s["metrics"]["duration_s"] == pytest.approx(10.0, abs=2e-3)
    # CoM at rest within 2 mm of its reference (before the push, and 4 s after it)
    assert s["metrics"]["com_error_rest_max_m"] < 2e-3
    # the push did move the CoM: the disturbance was real
    assert s["metrics"]["push_com_excursion_m"] > 2e-3
    print(f"{controller}: CoM error at rest {s['metrics']['com_error_rest_max_m'] * 1e3:.3f} mm, "
          f"push excursion {s['metrics']['push_com_excursion_m'] * 1e3:.1f} mm, step {s['step_time_us']}")


def test_analytic_one_foot_sequence():
    res = run(RunConfig(task="one_foot", controller="analytic", mu=0.7))
    s = res.summary()
    assert s["success"], s["failure"]
    assert s["metrics"]["right_foot_lift_m"] > 0.045
    assert s["metrics"]["left_foot_slip_m"] < 2e-3
    # the right foot carried no load after the break
    log = res.log
    after = log.t > 2.4
    assert log.wrench["foot_right"][after, 2].max() < 1.0


@pytest.mark.slow
def test_one_foot_sequence_on_the_model_world():
    """The same sequence on the model's own rigid-contact dynamics (no MuJoCo): the broken
    contact is released by the world as the schedule says, and the foot rises."""
    res = run(RunConfig(task="one_foot", controller="analytic", world="model"))
    s = res.summary()
    assert s["success"], s["failure"]
    assert s["metrics"]["right_foot_lift_m"] > 0.045
    assert s["metrics"]["left_foot_slip_m"] < 1e-6  # a rigid contact does not slip
    log = res.log
    after = log.t > 2.4  # the right contact is broken at 2.3 s
    assert not log.touch["foot_right"][after].any()
    assert np.abs(log.wrench["foot_right"][after]).max() == 0.0


def test_the_loop_freezes_the_collector_and_leaves_it_as_it_was():
    """run() freezes the objects alive after the setup for its loop (the on_step callback sees a
    freeze count) and unfreezes them after it; a caller's own freeze is left as it is (not
    added to, not undone)."""
    import gc

    seen: list[int] = []
    cfg = RunConfig(task="stand", controller="qp", duration=0.02)
    assert gc.get_freeze_count() == 0
    run(cfg, on_step=lambda i, t, world, cmd: seen.append(gc.get_freeze_count()))
    assert seen and min(seen) > 0 and gc.get_freeze_count() == 0
    gc.freeze()
    try:
        mine = gc.get_freeze_count()
        seen.clear()
        run(cfg, on_step=lambda i, t, world, cmd: seen.append(gc.get_freeze_count()))
        # (frozen objects freed in between leave the permanent generation: the count only falls)
        assert seen and 0 < min(seen) <= max(seen) <= mine and 0 < gc.get_freeze_count() <= mine
    finally:
        gc.unfreeze()
