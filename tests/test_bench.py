"""The benchmark harness: a tiny matrix, its table/report/plots, resuming, failures as rows, Dask."""

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import pytest

from wbc.bench import (
    COLUMNS,
    BenchConfig,
    Cell,
    build_matrix,
    default_budget,
    machine_slowness,
    parse_condition,
    plan,
    read_table,
    run_bench,
    select_tasks,
)
from wbc.controllers.base import _REGISTRY, Command, Controller, register
from wbc.errors import ConfigError, UnknownNameError
from wbc.metrics import real_time_factor
from wbc.report import aggregate, push_recovery, shifted_geometric_mean, write_report
from wbc.results import is_timeout, make_row, row_settings, settings_id


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("bench"))
    cfg = BenchConfig(tasks=["stand", "one_foot"], controllers=["analytic", "qp"], conditions=["push=50"],
                      duration=0.6, out=out, workers=2, progress=False, filmstrips=False)
    rows = run_bench(cfg)
    return out, rows


def test_tiny_matrix_table_report_and_plots_agree(tiny):
    out, rows = tiny
    table = read_table(os.path.join(out, "results.csv"))
    assert len(table) == 4
    assert {(r["task"], r["controller"]) for r in table} == {
        (t, c) for t in ("stand", "one_foot") for c in ("analytic", "qp")
    }
    with open(os.path.join(out, "results.csv")) as fh:
        assert next(csv.reader(fh)) == COLUMNS
    report = open(os.path.join(out, "report.md")).read()
    for r in table:
        # every row's verdict is in the per-behaviour table of the report
        assert f"## {r['task']}" in report
        assert float(r["step_us_median"]) > 0
        assert float(r["duration_s"]) == pytest.approx(0.6, abs=2e-3) or r["fell"] == "True"
        # the loop's real-time factor: the loop is part of the run, so its wall time is at most the row's
        assert float(r["rtf"]) >= float(r["duration_s"]) / (float(r["wall_time_s"]) + 1e-3)
    for section in ("# wbc benchmark report", "CPU:", "dependencies:", "## Push recovery", "## Aggregate",
                    "## Known limitations"):
        assert section in report
    for png in ("com_stand.png", "contact_forces.png", "push_recovery.png", "compute_time.png"):
        path = os.path.join(out, "plots", png)
        assert os.path.getsize(path) > 1000, png
        assert f"plots/{png}" in report
    # the stand rows feed the push-recovery curve
    curve = push_recovery(table)
    for ctrl in ("analytic", "qp"):
        stand = [r for r in table if r["task"] == "stand" and r["controller"] == ctrl][0]
        assert curve[ctrl][50.0] == (stand["success"] == "True")  # Talos rows: keyed by the controller alone


def _rtf_row(task, controller, robot, condition, seed, rtf):
    summary = {"success": True, "fell": False, "failure": None,
               "metrics": {"duration_s": 2.0, "wall_time_s": 2.0 / rtf if rtf else 0.0, "rtf": rtf}}
    return make_row((task, controller, robot, condition, str(seed)), {"wbc": "test"}, summary, None, 9.0)


def test_the_report_shows_each_behaviours_real_time_factor_per_controller(tmp_path):
    rows = [_rtf_row("stand", "qp", "talos", "nominal", 0, 4.25), _rtf_row("stand", "analytic", "talos", "nominal",
                                                                               0, 2.5),
            _rtf_row("stand", "qp", "talos", "nominal", 1, 9.0),  # a later seed: the lowest is shown
            _rtf_row("stand", "qp", "talos", "push=50", 0, 7.0),  # not nominal: not shown
            _rtf_row("walk", "qp", "talos", "nominal", 0, 3.125), _rtf_row("stand", "qp", "g1", "nominal", 0, 6.0),
            _rtf_row("stand", "qp", "talos", "push=0", 0, 5.0),  # nominal is preferred where both are
            _rtf_row("jump", "qp", "talos", "push=0", 0, 1.5)]  # push=0 where there is no nominal row
    with open(tmp_path / "results.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)
    assert float(read_table(str(tmp_path / "results.csv"))[0]["rtf"]) == 4.25
    report = open(write_report(str(tmp_path))).read()
    section = report.split("## Real-time factor (nominal condition)")[1].split("\n## ")[0]
    lines = [ln for ln in section.splitlines() if ln.startswith("| ")]
    assert lines == ["| behaviour | analytic | qp |", "| jump | – | 1.50× |", "| stand | 2.50× | 4.25× |",
                     "| stand (g1) | – | 6.00× |", "| walk | – | 3.12× |"]
    # a table written before the column existed: read with it empty, shown as –
    legacy = [c for c in COLUMNS if c != "rtf"]
    with open(tmp_path / "results.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=legacy, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows[:1])
    assert read_table(str(tmp_path / "results.csv"))[0]["rtf"] == ""
    assert "| stand | – |" in open(write_report(str(tmp_path))).read()


def test_real_time_factor_is_simulated_over_loop_wall_time():
    assert real_time_factor(3.0, 0.5) == 6.0
    assert math.isnan(real_time_factor(3.0, 0.0))


def test_report_rebuilds_from_the_table(tiny):
    out, _ = tiny
    os.remove(os.path.join(out, "report.md"))
    p = subprocess.run([sys.executable, "-m", "wbc.cli", "report", out], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "## stand" in open(os.path.join(out, "report.md")).read()


def test_killed_sweep_resumes_without_redoing_finished_rows(tmp_path):
    out = str(tmp_path)
    cmd = [sys.executable, "-m", "wbc.cli", "bench", "--tasks", "stand", "--controllers", "analytic",
           "--conditions", "push=0", "push=10", "push=20", "--duration", "0.3", "--workers", "1", "--no-filmstrips",
           "--out", out]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    path = os.path.join(out, "results.csv")
    t0 = time.time()
    while time.time() - t0 < 300:
        if len(read_table(path)) >= 1:
            break
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    first = read_table(path)
    assert 1 <= len(first) < 3, "the sweep was to be killed midway"
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    final = read_table(path)
    assert len(final) == 3
    assert final[: len(first)] == first  # finished rows kept as they were, not redone
    assert len({r["condition"] for r in final}) == 3
    # --rerun redoes them
    p = subprocess.run(cmd + ["--rerun"], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    assert len(read_table(path)) == 3


class RaisingController(Controller):
    """A controller that raises from compute: a bug in a user's controller."""

    def compute(self, robot, contacts, tasks) -> Command:
        raise RuntimeError("boom inside the controller")


@pytest.fixture
def raising_controller():
    """Register RaisingController for one test only (other modules parametrize over the registry)."""
    register("raises_test")(RaisingController)
    yield "raises_test"
    _REGISTRY.pop("raises_test", None)


def test_a_controller_that_raises_is_a_failed_row_and_the_sweep_goes_on(tmp_path, raising_controller):
    cfg = BenchConfig(tasks=["stand"], controllers=["raises_test", "analytic"], conditions=["nominal"],
                      duration=0.2, out=str(tmp_path), workers=1, progress=False,
                      filmstrips=False)
    with ThreadPoolExecutor(1) as ex:  # in-process, so the test's registration is visible
        rows = run_bench(cfg, executor=ex)
    by = {r["controller"]: r for r in rows}
    assert by["raises_test"]["success"] == "False"
    assert "boom inside the controller" in by["raises_test"]["failure"]
    assert by["analytic"]["success"] == "True"


def test_dask_local_cluster_runs_a_tiny_matrix(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        cfg = BenchConfig(tasks=["stand"], controllers=["analytic"], conditions=["nominal"], duration=0.2,
                          out=str(tmp_path), scheduler=cl.scheduler_address, progress=False,
                          filmstrips=False)
        rows = run_bench(cfg)
    assert len(rows) == 1 and rows[0]["success"] == "True"


def test_matrix_and_conditions():
    cells = build_matrix(BenchConfig(quick=True))
    assert {c.task for c in cells} >= {"stand", "walk"}
    full = build_matrix(BenchConfig(tasks=["stand"], controllers=["analytic"]))
    names = {c.condition.name for c in full}
    assert {"mu=1.0", "mu=0.5", "mu=0.3", "push=300", "mass=+10%", "mass=-10%", "latency=1"} <= names
    assert parse_condition("mass=-10%").kwargs == {"mass_scale": pytest.approx(0.9)}
    with pytest.raises(ConfigError):
        parse_condition("gravity=3")
    with pytest.raises(UnknownNameError):
        build_matrix(BenchConfig(tasks=["nope"]))


def test_shifted_geometric_mean():
    assert shifted_geometric_mean([5.0, 5.0]) == pytest.approx(5.0)
    # exp(mean(log([10, 110]))) - 10 = sqrt(1100) - 10
    assert shifted_geometric_mean([0.0, 100.0]) == pytest.approx(1100 ** 0.5 - 10)


# ---------------------------------------------------------------------- settings, resume, budgets, interruption


def _one_stand(out, **kw):
    """A one-cell sweep, in-process (a thread), of ``stand × analytic × push=0``."""
    base = dict(tasks=["stand"], controllers=["analytic"], conditions=["push=0"], duration=0.2, out=str(out),
                workers=1, progress=False, filmstrips=False)
    base.update(kw)
    with ThreadPoolExecutor(1) as ex:
        return run_bench(BenchConfig(**base), executor=ex)


def test_a_resume_under_other_settings_refuses_then_reruns_never_keeping_a_stale_row(tmp_path):
    rows = _one_stand(tmp_path, duration=0.2)
    assert float(rows[0]["duration_s"]) == pytest.approx(0.2, abs=2e-3)
    path = os.path.join(tmp_path, "results.csv")
    before = open(path).read()
    # same settings: reused, nothing runs
    assert _one_stand(tmp_path, duration=0.2) == rows
    # another duration: refused with the difference and --rerun named, the table untouched
    with pytest.raises(ConfigError, match=r"duration_s 0\.2 → 0\.3.*--rerun"):
        _one_stand(tmp_path, duration=0.3)
    assert open(path).read() == before
    # --rerun: the row is made again under the new settings, not kept
    rows = _one_stand(tmp_path, duration=0.3, rerun=True)
    assert len(rows) == 1 and float(rows[0]["duration_s"]) == pytest.approx(0.3, abs=2e-3)
    assert row_settings(rows[0])["duration_s"] == 0.3
    report = open(os.path.join(tmp_path, "report.md")).read()
    assert "## Settings" in report and "| stand | 1 | 0.1.0 |" in report and "| 0.3 |" in report


def _fake_row(settings, failure=""):
    return {"task": "stand", "controller": "analytic", "robot": "talos", "condition": "push=0", "seed": "0",
            "success": "False" if failure else "True", "failure": failure, "settings": json.dumps(settings),
            "settings_id": settings_id(settings) if settings else ""}


def test_plan_reuses_matching_rows_retries_timeouts_and_names_each_difference():
    cell = Cell("stand", "analytic", "talos", parse_condition("push=0"))
    new = {"wbc": "0.1.0", "behaviour_sha": "abc", "duration_s": 10.0, "run": {"dt": 0.001}}
    # the budget is recorded but does not identify a row
    assert plan([cell], [_fake_row({**new, "timeout_s": 5.0})], {cell: new}, rerun=False) == ([], set())
    # a timeout under the same settings is run again
    todo, drop = plan([cell], [_fake_row(new, "timeout: wall-clock budget of 5 s exceeded")], {cell: new}, False)
    assert todo == [cell] and drop == {cell.key}
    # a controller failure under the same settings is a result: kept
    assert plan([cell], [_fake_row(new, "fell")], {cell: new}, False) == ([], set())
    for old, needle in [({**new, "wbc": "0.0.9"}, "wbc 0.0.9 → 0.1.0"),
                        ({**new, "behaviour_sha": "def"}, "behaviour_sha def → abc"),
                        ({**new, "run": {"dt": 0.002}}, 'run {"dt": 0.002} → {"dt": 0.001}'),
                        ({}, "made before settings were recorded")]:
        with pytest.raises(ConfigError, match="--rerun") as exc:
            plan([cell], [_fake_row(old)], {cell: new}, False)
        assert needle in str(exc.value)
        assert plan([cell], [_fake_row(old)], {cell: new}, rerun=True) == ([cell], {cell.key})


def test_a_timeout_is_its_own_outcome_and_a_resume_retries_it(tmp_path):
    rows = _one_stand(tmp_path, timeout_s=1e-6)  # the runner checks its budget on the first step
    assert len(rows) == 1 and is_timeout(rows[0]) and rows[0]["success"] == "False"
    report = open(os.path.join(tmp_path, "report.md")).read()
    assert "1 past their wall-clock budget" in report and "⏱ timeout" in report
    (a,) = aggregate(rows)
    assert a["runs"] == 0 and a["timeouts"] == 1  # not counted in the success rate
    rows = _one_stand(tmp_path)  # default budget: the same settings, the timeout retried
    assert len(rows) == 1 and rows[0]["success"] == "True" and not is_timeout(rows[0])
    assert row_settings(rows[0])["timeout_s"] >= 300


def test_default_budget_scales_with_simulated_time_and_slowness():
    assert default_budget(10.0, 1.0) == 600
    assert default_budget(10.0, 3.0) == 1200
    assert default_budget(20.0, 1.0) > default_budget(10.0, 1.0)
    assert 1.0 <= machine_slowness(reps=1) < 1e3


def test_legacy_and_damaged_tables(tmp_path):
    path = tmp_path / "results.csv"
    path.write_text("task,controller\nstand,qp\n")
    with pytest.raises(ConfigError, match="not a wbc results table"):
        read_table(str(path))
    path.write_text(",".join(COLUMNS) + "\n" + "stand,qp,talos,nominal,0,True\n")
    with pytest.raises(ConfigError, match="damaged"):
        read_table(str(path))
    # a table of the version before settings: readable, and its rows are refused on resume
    legacy = [c for c in COLUMNS if c not in ("settings", "settings_id")]
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(legacy)
        w.writerow(["stand", "analytic", "talos", "push=0", "0", "True"] + [""] * (len(legacy) - 6))
    assert read_table(str(path))[0]["settings"] == ""
    with pytest.raises(ConfigError, match="made before settings were recorded"):
        _one_stand(tmp_path)


def test_tags_select_behaviours_and_quick_falls_back_to_its_list():
    class B:
        def __init__(self, *tags):
            self.tags = tags

    known = {"a": B("quick"), "b": B("push"), "c": B()}
    assert select_tasks(BenchConfig(quick=True), known) == ["a"]
    assert select_tasks(BenchConfig(tags=["push", "quick"]), known) == ["a", "b"]
    with pytest.raises(UnknownNameError, match="'push'"):
        select_tasks(BenchConfig(tags=["psuh"]), known)
    untagged = {"stand": B(), "walk": B(), "other": B()}
    assert select_tasks(BenchConfig(quick=True), untagged) == ["stand", "walk"]  # QUICK_TASKS while untagged
    assert {c.task for c in build_matrix(BenchConfig(tags=["push"]))} == {"stand"}


@pytest.mark.parametrize("cfg, needle", [
    (dict(duration=-1.0), "--duration"),
    (dict(timeout_s=-1.0), "--timeout"),
    (dict(timeout_s=math.inf), "--timeout"),
    (dict(conditions=["mu=0"]), "mu must be positive"),
    (dict(conditions=["push=-5"]), "push must be >= 0"),
    (dict(conditions=["mass=-100%"]), "mass_scale"),
    (dict(conditions=["latency=1.5"]), "integer"),
    (dict(conditions=["vnoise=nan"]), "finite"),
    (dict(conditions=["gravity=3"]), "valid forms"),
    (dict(controllers=["QP"]), "did you mean 'qp'"),
    (dict(robots=["Talos"]), "did you mean 'talos'"),
    (dict(tasks=["Stand"]), "did you mean 'stand'"),
])
def test_bad_values_are_refused_before_anything_is_written(tmp_path, cfg, needle):
    out = tmp_path / "out"
    base = dict(tasks=["stand"], controllers=["analytic"], conditions=["push=0"], out=str(out), progress=False)
    with pytest.raises(ConfigError if "did you mean" not in needle else UnknownNameError) as exc:
        run_bench(BenchConfig(**{**base, **cfg}))
    assert needle in str(exc.value)
    assert not out.exists()


def _sweep_cmd(out, n=4):
    return [sys.executable, "-m", "wbc.cli", "bench", "--tasks", "stand", "--controllers", "analytic",
            "--conditions", *[f"push={10 * i}" for i in range(n)], "--duration", "0.3", "--workers", "2",
            "--no-filmstrips", "--out", str(out)]


def _group_gone(pgid, within=20.0) -> bool:
    t0 = time.time()
    while time.time() - t0 < within:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.2)
    return False


@pytest.mark.parametrize("sig, to_group", [(signal.SIGINT, True), (signal.SIGTERM, False)])
def test_a_signal_stops_the_sweep_keeps_rows_and_a_resume_completes(tmp_path, sig, to_group):
    """SIGINT as a terminal's Ctrl-C sends it (to the whole group), SIGTERM to the main process only."""
    cmd = _sweep_cmd(tmp_path)
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    path = os.path.join(tmp_path, "results.csv")
    t0 = time.time()
    while time.time() - t0 < 400 and not read_table(path):
        time.sleep(0.2)
    assert read_table(path), "no row within 400 s"
    (os.killpg if to_group else os.kill)(proc.pid, sig)
    _, err = proc.communicate(timeout=30)
    assert _group_gone(proc.pid), "workers left behind"
    assert proc.returncode == 128 + sig
    assert "Traceback" not in err, err
    assert "rows kept" in err and "run the same command again to resume" in err
    kept = read_table(path)  # every row whole: the table reads back
    assert 1 <= len(kept) < 4
    if sig == signal.SIGTERM:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
        assert p.returncode == 0, p.stderr
        assert p.stderr.startswith(f"wbc bench: {4 - len(kept)} runs to do ({len(kept)} of 4 already in the table) "
                                   "on 2 workers; results in")
        final = read_table(path)
        assert len(final) == 4 and final[: len(kept)] == kept


def test_an_uncapped_cell_plays_the_behaviours_own_duration(monkeypatch):
    """Without --duration a cell's run gets no duration, so the runner plays the behaviour's own,
    scaled to the robot (wbc.humanoid.HumanoidBehaviour.fit_to_robot); with --duration it gets the
    cap, and only then is the cap part of the row's key. Talos's keys stay as they were."""
    import wbc.runner
    from wbc.behaviour import load_behaviour
    from wbc.bench import cell_settings, run_cell

    played = []

    def fake_run(cfg, **kw):
        played.append(cfg.duration)
        raise RuntimeError("stop here")  # a failed row; the duration was seen

    monkeypatch.setattr(wbc.runner, "run", fake_run)
    cell = Cell("walk", "qp", "g1", parse_condition("nominal"), 0)
    bcls = load_behaviour("walk")
    free = cell_settings(cell, BenchConfig(), bcls)
    capped = cell_settings(cell, BenchConfig(duration=0.5), bcls)
    assert "duration_capped" not in free and capped["duration_capped"] is True
    assert free["duration_scaled_to"] == "g1" and "duration_scaled_to" not in capped
    on_talos = cell_settings(Cell("walk", "qp", "talos", parse_condition("nominal"), 0), BenchConfig(), bcls)
    assert "duration_capped" not in on_talos and "duration_scaled_to" not in on_talos  # keys as before
    assert free["duration_s"] == bcls.duration and capped["duration_s"] == 0.5
    for settings in (free, capped):
        row = run_cell(cell, {**settings, "timeout_s": 60.0})
        assert row["success"] is False or row["success"] == "False"
    assert played == [None, 0.5]
