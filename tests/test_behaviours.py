"""Every behaviour × controller builds and runs its first second, deterministically."""

import numpy as np
import pytest

from wbc.behaviour import Behaviour, discover, load_behaviour
from wbc.controllers import available_controllers
from wbc.errors import ConfigError, UnknownNameError
from wbc.robot import load_robot
from wbc.runner import RunConfig, run

BEHAVIOURS = sorted(discover())
CONTROLLERS = available_controllers()


def test_the_five_behaviours_exist():
    for name in ("stand", "walk", "jump", "climb_ladder", "wipe_window"):
        assert name in BEHAVIOURS, f"{name} missing from {BEHAVIOURS}"


@pytest.mark.parametrize("controller", CONTROLLERS)
@pytest.mark.parametrize("task", BEHAVIOURS)
def test_first_second_is_deterministic(task, controller, first_second):
    a = first_second(task, controller)  # shared with the behaviour-specific tests
    b = run(RunConfig(task=task, controller=controller, duration=1.0, seed=first_second.seed))
    assert a.log.failure is None, a.log.failure
    assert a.log.n == b.log.n == 1000
    assert not a.log.fell
    np.testing.assert_allclose(a.log.q, b.log.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.log.tau, b.log.tau, rtol=0, atol=1e-9)
    assert np.all(np.isfinite(a.log.tau))
    summary = a.summary()
    for key in ("task", "controller", "robot", "success", "fell", "failure", "metrics", "step_time_us"):
        assert key in summary


def test_unknown_behaviour_lists_the_known_ones():
    with pytest.raises(UnknownNameError) as e:
        load_behaviour("stnad")
    assert "stand" in str(e.value)


@pytest.mark.parametrize("world", ["mujoco", "model"])
def test_behaviour_by_file_path(tmp_path, world):
    f = tmp_path / "my_behaviour.py"
    f.write_text(
        "from wbc.humanoid import HumanoidBehaviour\n"
        "class Lean(HumanoidBehaviour):\n"
        "    name = 'lean'\n"
        "    duration = 0.3\n"
        "    def build(self):\n"
        "        for c in self.feet.values():\n"
        "            self.schedule.add(c, 0.0, ramp_in=False)\n"
        "    def references(self, t):\n"
        "        self.com_task.set_reference(self.com0 + [0.01 * t, 0, 0])\n"
    )
    cls = load_behaviour(str(f))
    assert cls.name == "lean"
    res = run(RunConfig(task=str(f), controller="analytic", world=world), behaviour_cls=cls)
    assert res.outcome.success, res.outcome.failure
    assert res.log.n == 300


def test_bad_run_conditions_fail_clearly():
    for bad in (dict(mu=0.0), dict(push=-1.0), dict(duration=-1.0), dict(latency_steps=-1)):
        with pytest.raises(ConfigError):
            run(RunConfig(task="stand", controller="analytic", **bad))


@pytest.mark.parametrize("controller", CONTROLLERS)
@pytest.mark.parametrize("task", BEHAVIOURS)
def test_model_world_plays_every_behaviour_without_props(task, controller):
    """On the model world a behaviour without props plays (deterministically); one with props
    is refused with a one-line ConfigError naming them."""
    cls = load_behaviour(task)
    cfg = dict(task=task, controller=controller, duration=0.1, world="model")
    if cls.props is not Behaviour.props:  # it declares a scene
        with pytest.raises(ConfigError, match="model world has no props") as e:
            run(RunConfig(**cfg))
        assert "\n" not in str(e.value)
        return
    a, b = run(RunConfig(**cfg)), run(RunConfig(**cfg))
    assert a.log.failure is None and a.log.n == 100 and not a.log.fell
    np.testing.assert_array_equal(a.log.tau, b.log.tau)
    # the world is the controller's model: the true wrenches are the ones the controller expected
    log, weight = a.log, 9.81 * load_robot(a.config.robot).mass
    for k in log.frames:
        if log.planned[k][-1]:
            np.testing.assert_allclose(log.wrench[k][-1], log.expected[k][-1], rtol=0, atol=0.02 * weight)
    assert sum(log.wrench[k][-1, 2] for k in log.frames) > 0.5 * weight
