"""The ``wbc`` command: list, run (JSON output, bad names and values), report."""

import json
import subprocess
import sys

import pytest


def wbc(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "wbc.cli", *args], capture_output=True, text=True, timeout=timeout)


def test_list_shows_behaviours_and_controllers():
    p = wbc("list")
    assert p.returncode == 0, p.stderr
    for name in ("stand", "walk", "jump", "climb_ladder", "wipe_window", "analytic", "qp"):
        assert name in p.stdout


def test_run_json_prints_one_object():
    p = wbc("run", "walk", "--json", "--duration", "0.5", "--controller", "qp")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    for key in ("task", "controller", "robot", "success", "fell", "failure", "metrics", "step_time_us"):
        assert key in out
    assert out["task"] == "walk" and out["controller"] == "qp" and out["robot"] == "talos"
    assert isinstance(out["success"], bool) and isinstance(out["fell"], bool)
    assert out["step_time_us"]["median"] > 0 and out["step_time_us"]["p99"] >= out["step_time_us"]["median"]


@pytest.mark.parametrize(
    "args, needle",
    [
        (("run", "wlak"), "walk"),  # unknown behaviour: the message names the valid ones
        (("run", "stand", "--controller", "mpc"), "analytic"),
        (("run", "stand", "--robot", "tlaos"), "talos"),
        (("run", "stand", "--mu", "-1"), "--mu"),
        (("run", "stand", "--push", "abc"), "--push"),
        (("run", "stand", "--duration", "0"), "--duration"),
        (("report", "/nonexistent/dir"), "results.csv"),
    ],
)
def test_bad_input_exits_nonzero_with_a_clear_message(args, needle):
    p = wbc(*args)
    assert p.returncode != 0
    assert needle in p.stderr, p.stderr
    assert "Traceback" not in p.stderr
