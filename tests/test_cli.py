"""The ``wbc`` command: list, run (JSON output, bad names and values), report."""

import io
import json
import os
import re
import subprocess
import sys
import time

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
        (("run", "stand", "--push", "-0.1bw"), "--push"),
        (("run", "stand", "--duration", "0"), "--duration"),
        (("report", "/nonexistent/dir"), "results.csv"),
    ],
)
def test_bad_input_exits_nonzero_with_a_clear_message(args, needle):
    p = wbc(*args)
    assert p.returncode != 0
    assert needle in p.stderr, p.stderr
    assert "Traceback" not in p.stderr


def main_(args, capsys):
    """``wbc ARGS`` in this process: (exit status, stdout, stderr)."""
    from wbc.cli import main

    try:
        code = main(list(args))
    except SystemExit as exc:  # argparse's own refusals
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("args, needle", [
    (("--duration", "-1"), "--duration must be positive"),
    (("--timeout", "-1"), "--timeout must be positive"),
    (("--timeout", "nan"), "--timeout must be positive"),
    (("--workers", "0"), "--workers must be >= 1"),
    (("--conditions", "mu=0"), "mu must be positive"),
    (("--conditions", "mass=x%"), "not a number"),
    (("--controllers", "QP"), "did you mean 'qp'"),
    (("--robots", "G1"), "did you mean 'g1'"),
    (("--tasks", "Walk"), "did you mean 'walk'"),
    (("--tags", "nope"), "unknown behaviour tag"),
])
def test_bench_refuses_bad_values_with_exit_2_and_writes_nothing(tmp_path, capsys, args, needle):
    out = tmp_path / "out"
    base = ["bench", "--controllers", "analytic", "--conditions", "push=0", "--out", str(out)]
    if args[0] != "--tags":
        base += ["--tasks", "stand"]
    code, _, err = main_([*base, *args], capsys)
    assert code == 2, err
    assert any(needle in line for line in err.splitlines()), err  # on one line (argparse adds its usage)
    assert "Traceback" not in err
    assert not out.exists()


def test_bench_out_naming_a_file_and_a_damaged_table_are_one_line_errors(tmp_path, capsys):
    f = tmp_path / "file.txt"
    f.write_text("x")
    code, _, err = main_(["bench", "--tasks", "stand", "--controllers", "analytic", "--out", str(f)], capsys)
    assert code == 2 and "is a file" in err and len(err.strip().splitlines()) == 1, err
    d = tmp_path / "d"
    d.mkdir()
    (d / "results.csv").write_text("a,b\n1,2\n")
    for args in (["report", str(d)], ["bench", "--tasks", "stand", "--controllers", "analytic", "--out", str(d)]):
        code, _, err = main_(args, capsys)
        assert code == 2 and "not a wbc results table" in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize("source, needle", [
    ("class Broken(:\n    pass\n", "SyntaxError"),
    ("import wbc_no_such_module\n", "No module named 'wbc_no_such_module'"),
    ("raise RuntimeError('bad file')\n", "bad file"),
])
def test_a_behaviour_file_that_does_not_load_is_one_line(tmp_path, capsys, monkeypatch, source, needle):
    path = tmp_path / "mine.py"
    path.write_text(source)
    code, _, err = main_(["run", str(path)], capsys)
    assert code == 2 and needle in err and "mine.py" in err and "line" in err, err
    assert len(err.strip().splitlines()) == 1
    # the same file among the built-in behaviours (WBC_TASKS_PATH): list and bench say so too
    monkeypatch.setenv("WBC_TASKS_PATH", str(tmp_path))
    for args in (["list"], ["bench", "--quick", "--out", str(tmp_path / "out")]):
        code, _, err = main_(args, capsys)
        assert code == 2 and needle in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "out").exists()


def test_video_into_a_missing_folder_or_without_a_renderer_fails_before_simulating(tmp_path, capsys):
    t0 = time.perf_counter()
    code, _, err = main_(["run", "stand", "--video", str(tmp_path / "no" / "such" / "v.gif")], capsys)
    assert code == 2 and "does not exist" in err and len(err.strip().splitlines()) == 1, err
    code, _, err = main_(["run", "stand", "--video", str(tmp_path / "v.avi")], capsys)
    assert code == 2 and ".gif or .mp4" in err, err
    assert time.perf_counter() - t0 < 60  # nothing simulated
    # MuJoCo reads MUJOCO_GL when it is imported: a fresh process
    env = {**os.environ, "MUJOCO_GL": "bogus"}
    p = subprocess.run([sys.executable, "-m", "wbc.cli", "run", "stand", "--video", str(tmp_path / "v.gif")],
                       capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 2 and "MUJOCO_GL=bogus" in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


def test_mp4_without_imageio_names_the_install(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio", None)  # `import imageio` now raises ImportError
    code, _, err = main_(["run", "stand", "--video", str(tmp_path / "v.mp4")], capsys)
    assert code == 2 and 'pip install "imageio[ffmpeg]"' in err, err
    assert not (tmp_path / "v.mp4").exists()


def test_list_into_a_pipe_closed_early_is_quiet():
    p = subprocess.Popen([sys.executable, "-m", "wbc.cli", "list"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.readline()
    p.stdout.close()  # `wbc list | head -1`
    err = p.stderr.read().decode()
    p.wait(timeout=120)
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
    assert p.returncode == 0


def test_run_text_summary_has_units(capsys):
    code, out, err = main_(["run", "stand", "--duration", "0.2"], capsys)
    assert code == 0, err
    lines = dict(line.strip().split(None, 1) for line in out.splitlines()[1:])
    assert re.fullmatch(r"0\.20 s", lines["duration"])
    assert re.fullmatch(r"-?\d+\.\d mm", lines["com_rms"])
    assert re.fullmatch(r"\d+\.\d\d \(of μ\)", lines["friction_ratio_max"])
    assert re.fullmatch(r"\d+\.\d N·m", lines["torque_rms"])
    assert re.fullmatch(r"median \d+ µs, p99 \d+ µs", lines["step"].removeprefix("time").strip())


def test_run_progress_bar_draws_simulated_time():
    from wbc.cli import RunProgress, format_metric

    buf = io.StringIO()
    bar = RunProgress(2.0, stream=buf)
    bar(0, 0.0, None, None)
    bar._last = -1.0
    bar(64, 1.0, None, None)
    bar.close()
    assert "t =   1.00 / 2.00 s simulated" in buf.getvalue() and "#" * 15 + "." * 15 in buf.getvalue()
    assert buf.getvalue().endswith("\n")
    assert format_metric("com_rms_m", 0.00123) == "1.2 mm"
    assert format_metric("violation_fraction", 0.0125) == "1.2 %"
    assert format_metric("controller_failures", 3) == "3"


def test_import_wbc_leaves_thread_limits_alone_and_set_thread_limits_sets_them():
    code = ("from threadpoolctl import threadpool_info as i; import numpy, scipy.linalg; "
            "n = lambda: {p['filepath']: p['num_threads'] for p in i()}; "
            "a = n(); import wbc; b = n(); "
            "wbc.set_thread_limits(); c = n(); print(set(b.values()) == {2} and b.items() >= a.items(), "
            "set(c.values()))")
    env = {**os.environ, "OMP_NUM_THREADS": "2", "OPENBLAS_NUM_THREADS": "2"}
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert p.stdout.split() == ["True", "{1}"], p.stderr


def test_run_push_in_body_weights(monkeypatch, capsys):
    """``--push 0.05bw`` reaches the run as body weights (push_bw), and ``--push 150`` as newtons."""
    from wbc import runner

    seen = []

    def fake_run(cfg, **kw):
        seen.append(cfg)
        raise SystemExit(0)

    monkeypatch.setattr(runner, "run", fake_run)
    for arg in ("0.05bw", "150"):
        main_(("run", "stand", "--push", arg, "--duration", "0.01", "--json"), capsys)
    assert (seen[0].push, seen[0].push_bw) == (0.0, 0.05)
    assert (seen[1].push, seen[1].push_bw) == (150.0, None)
