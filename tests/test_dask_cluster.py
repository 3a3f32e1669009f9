"""A real Dask cluster: ``dask scheduler`` and ``dask worker`` as separate processes, started by
their own commands, and a small matrix swept through ``wbc bench --scheduler``."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

from wbc.bench import read_table

distributed = pytest.importorskip("distributed")
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _dask_command() -> str:
    exe = os.path.join(os.path.dirname(sys.executable), "dask")
    exe = exe if os.path.exists(exe) else shutil.which("dask")
    if not exe:
        pytest.skip("the `dask` command is not installed (pip install 'wbc[dask]')")
    return exe


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is not None:
        return
    os.killpg(proc.pid, signal.SIGTERM)  # its own session: the process and the children it spawned
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


@pytest.fixture
def cluster(tmp_path):
    """(scheduler address, client) of a scheduler and one worker process, torn down afterwards."""
    dask = _dask_command()
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([ROOT, *filter(None, [env.get("PYTHONPATH")])])  # the worker imports wbc
    sfile = tmp_path / "scheduler.json"
    logs = {name: open(tmp_path / f"{name}.log", "w") for name in ("scheduler", "worker")}
    procs = []
    try:
        procs.append(subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                       "--scheduler-file", str(sfile)], env=env, stdout=logs["scheduler"],
                                      stderr=subprocess.STDOUT, start_new_session=True))
        t0 = time.time()
        while not sfile.exists() or not sfile.read_text().strip():
            assert procs[0].poll() is None, (tmp_path / "scheduler.log").read_text()
            assert time.time() - t0 < 120, "the scheduler did not start"
            time.sleep(0.2)
        address = json.loads(sfile.read_text())["address"]
        procs.append(subprocess.Popen([dask, "worker", address, "--nworkers", "1", "--nthreads", "1",
                                       "--no-dashboard", "--name", "wbc-test-worker",
                                       "--local-directory", str(tmp_path / "worker")],
                                      env=env, stdout=logs["worker"], stderr=subprocess.STDOUT,
                                      start_new_session=True))
        client = distributed.Client(address, timeout=60)
        try:
            client.wait_for_workers(1, timeout=180)
            yield address, client
        finally:
            client.close()
    finally:
        for p in reversed(procs):
            _stop(p)
        for fh in logs.values():
            fh.close()


def test_bench_sweeps_a_small_matrix_on_a_dask_cluster(cluster, tmp_path):
    address, client = cluster
    (worker,) = client.scheduler_info()["workers"].values()
    assert worker["name"] == "wbc-test-worker"
    before = sum(client.run(lambda dask_worker: dask_worker.state.executed_count).values())
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "wbc.cli", "bench", "--scheduler", address, "--tasks", "stand",
           "--controllers", "analytic", "qp", "--conditions", "nominal", "push=50", "--duration", "0.2",
           "--no-filmstrips", "--out", str(out)]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([ROOT, *filter(None, [os.environ.get("PYTHONPATH")])]))
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=900)
    assert p.returncode == 0, p.stderr
    rows = read_table(str(out / "results.csv"))
    assert sorted((r["controller"], r["condition"]) for r in rows) == [
        ("analytic", "nominal"), ("analytic", "push=50"), ("qp", "nominal"), ("qp", "push=50")]
    assert all(r["success"] == "True" and float(r["step_us_median"]) > 0 for r in rows), rows
    # the cells ran on the cluster's worker process, one task each, not in the bench process
    after = sum(client.run(lambda dask_worker: dask_worker.state.executed_count).values())
    assert after - before == 4
    assert json.loads((out / "settings.json").read_text())["scheduler"] == address
    assert (out / "report.md").exists()


def test_bench_with_an_unreachable_scheduler_fails_with_an_error(tmp_path):
    p = subprocess.run([sys.executable, "-m", "wbc.cli", "bench", "--scheduler", "tcp://127.0.0.1:9",
                        "--tasks", "stand", "--controllers", "analytic", "--conditions", "nominal",
                        "--duration", "0.1", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=300,
                       env=dict(os.environ, DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT="3s"))
    assert p.returncode == 2 and "cannot reach the Dask scheduler" in p.stderr, p.stderr
    assert "Traceback" not in p.stderr
    assert not read_table(str(tmp_path / "results.csv"))  # nothing ran elsewhere instead
