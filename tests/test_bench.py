"""The benchmark harness: a tiny matrix, its table/report/plots, resuming, failures as rows, Dask."""

import csv
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import pytest

from wbc.bench import COLUMNS, BenchConfig, build_matrix, parse_condition, read_table, run_bench
from wbc.controllers.base import _REGISTRY, Command, Controller, register
from wbc.errors import ConfigError, UnknownNameError
from wbc.report import push_recovery, shifted_geometric_mean


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("bench"))
    cfg = BenchConfig(tasks=["stand", "one_foot"], controllers=["analytic", "qp"], conditions=["push=50"],
                      duration=0.6, out=out, workers=2, progress=False)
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


def test_report_rebuilds_from_the_table(tiny):
    out, _ = tiny
    os.remove(os.path.join(out, "report.md"))
    p = subprocess.run([sys.executable, "-m", "wbc.cli", "report", out], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "## stand" in open(os.path.join(out, "report.md")).read()


def test_killed_sweep_resumes_without_redoing_finished_rows(tmp_path):
    out = str(tmp_path)
    cmd = [sys.executable, "-m", "wbc.cli", "bench", "--tasks", "stand", "--controllers", "analytic",
           "--conditions", "push=0", "push=10", "push=20", "--duration", "0.3", "--workers", "1", "--out", out]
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
                      duration=0.2, out=str(tmp_path), workers=1, progress=False)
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
                          out=str(tmp_path), scheduler=cl.scheduler_address, progress=False)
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
