"""The timing scripts of benchmarks/ measure what they say, on a few steps.

bench_qp_step's same-states comparison runs every variant on each state and applies the
first one's command; its replay recomputes the recorded closed-loop states with a fresh
controller, which must give the closed loop's torques: it times the same computation.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture(scope="module")
def bench_qp_step():
    spec = importlib.util.spec_from_file_location("bench_qp_step", BENCH / "bench_qp_step.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_same_states_times_every_variant_on_every_state(bench_qp_step):
    names = ["daqp-native/eliminated", "daqp-native/reduced"]
    out = bench_qp_step.measure_same_states(names, steps=30, warmup=5)
    assert out["success"] and out["steps"] == 30
    assert list(out["variants"]) == [*names, "analytic"]
    for r in out["variants"].values():
        assert r["ok_steps"] == 30
        assert r["compute"]["n"] == 30 and r["compute"]["median_us"] > 0
        assert r["compute"]["median_us"] >= r["solve"]["median_us"]
    assert out["variants"][names[0]]["ratio_to_first_median"] == 1.0
    # every variant was asked at every state (warm-up included)
    ctrl = bench_qp_step.SameStates.last
    assert len(ctrl.times[names[0]]) == len(ctrl.times[names[1]]) == 35


def test_closed_loop_whole_step_is_update_plus_compute(bench_qp_step):
    """The closed loop's whole step is timed around robot.update and controller.compute, one
    sample of each per counted step: it contains the older split (the runner's update plus the
    controller's build and solve) but for the timing wrapper's few clock reads."""
    out = bench_qp_step.measure("double", {}, steps=30, warmup=5)
    assert out["success"] and out["statuses"]["ok"] == 30
    tm = out["timings"]
    for k in ("model_update", "compute", "step", "step_cpu", "step_split"):
        assert tm[k]["n"] == 30 and tm[k]["median_us"] > 0, k
    assert tm["step"]["median_us"] > tm["compute"]["median_us"] > tm["build"]["median_us"]
    assert tm["step"]["median_us"] > 0.9 * tm["step_split"]["median_us"]


def test_replay_reproduces_the_closed_loop(bench_qp_step):
    out = bench_qp_step.measure_replay({"solver": "daqp-native"}, steps=40, warmup=5)
    assert out["steps"] == 40
    assert out["tau_max_diff_to_closed_loop"] <= 1e-9
    assert np.isfinite(out["step"]["median_us"]) and out["step"]["median_us"] > out["compute"]["median_us"]


def test_solver_recording_replays_the_controllers_commands():
    """bench_solvers records each step's problem through the public ``build``: solved again
    by the controller's back-end and expanded by the variable map, a recorded problem gives
    the torque the controller commanded at that step."""
    from wbc.runner import RunConfig, run

    mod = _module("bench_solvers")
    mod.RECORDED.clear()
    taus = []
    run(RunConfig(task="stand", controller="qp_recorded", duration=0.03,
                  controller_options={"solver": "daqp-native", "formulation": "eliminated"}),
        on_step=lambda i, t, sim, cmd: taus.append(cmd.tau.copy()))
    recs = mod.RECORDED
    assert len(recs) == len(taus) >= 30
    solver = mod.new_solver("daqp-native", eliminated=True)
    worst = 0.0
    for rec, tau in zip(recs, taus, strict=True):
        sol = solver.solve(rec["p"])
        assert sol.found
        assert rec["var"].Z is not None and rec["p"].n == rec["var"].Z.shape[1]
        worst = max(worst, float(np.max(np.abs(mod._torque(rec, sol.x) - tau))))
    assert worst < 1e-9, worst


def _installed(module: str) -> bool:
    return importlib.util.find_spec(module) is not None


def _module(name: str):
    spec = importlib.util.spec_from_file_location(name, BENCH / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize(("reference", "module", "hint"), [
    ("placo", "placo", ('pip install -e ".[reference]"', "pinocchio 3.8.0")),
    ("tsid", "tsid", ("benchmarks/build_tsid.py", "pinocchio 4")),
])
def test_reference_script_without_the_reference_says_how_to_install_it(tmp_path, reference, module, hint):
    """Where the reference is missing (the project's own environment), the script exits with
    status 2 and the command that installs it; where it is installed, it runs and writes."""
    import subprocess
    import sys

    res = subprocess.run([sys.executable, str(BENCH / "bench_reference.py"), "--reference", reference,
                          "--steps", "20", "--warmup", "5", "--out", str(tmp_path / "reference.json")],
                         capture_output=True, text=True, timeout=600)
    if _installed(module):
        assert res.returncode == 0, res.stderr
        assert (tmp_path / "reference.json").exists()
    else:
        assert res.returncode == 2
        for h in hint:
            assert h in res.stderr
        assert not (tmp_path / "reference.json").exists()


def test_reference_names_are_checked():
    from wbc.errors import ConfigError

    mod = _module("bench_reference")
    with pytest.raises(ConfigError, match="valid references: placo, tsid"):
        mod.mirror_class("tsdi")


def test_pypi_tsid_is_refused_on_pinocchio_4(monkeypatch):
    """PyPI's tsid wheels import, then crash in RobotWrapper with pinocchio 4: the script (the
    library's TSID adapter, which it imports) refuses them with the build command instead (a
    fake tsid module stands for them here)."""
    import sys
    import types

    from wbc.controllers.peers import tsid as adapter
    from wbc.errors import ConfigError

    mod = _module("bench_reference")
    assert mod._import_tsid is adapter.import_tsid
    monkeypatch.setitem(sys.modules, "tsid", types.ModuleType("tsid"))
    monkeypatch.setattr(adapter.pin, "__version__", "4.1.0")
    monkeypatch.setattr(adapter, "dist_version", lambda dist: "1.10.0" if dist == "tsid" else None)
    with pytest.raises(ConfigError, match=r"TSID 1.10.0 from PyPI crashes with pinocchio 4.1.0.*build_tsid.py"):
        mod._import_tsid()
    monkeypatch.setattr(adapter, "dist_version", lambda dist: "1.10.0")  # the build of build_tsid.py
    assert mod._import_tsid() is sys.modules["tsid"]


@pytest.mark.skipif(not _installed("placo"), reason="PlaCo is not installed (it needs an environment of its own: "
                    "pip install -e '.[reference]')")
def test_placo_mirror_solves_the_same_problem():
    """PlaCo, given the stand behaviour's tasks and contacts, commands what our QP commands
    to within the internal-force choice: the same CoM acceleration, close torques."""
    out = _module("bench_reference").measure_same_states(steps=50, warmup=5)
    assert out["success"] and out["both_ok_steps"] == 50
    assert out["agreement"]["com_acceleration_diff_m_s2"]["max"] < 1e-2
    assert out["agreement"]["tau_max_abs_diff_Nm"]["max"] < 10.0


@pytest.mark.skipif(not _installed("tsid"), reason="TSID is not installed (build it from source against this "
                    "pinocchio: python benchmarks/build_tsid.py)")
def test_tsid_mirror_solves_the_same_problem():
    """TSID, given the stand behaviour's tasks and contacts, solves our problem: with our
    internal forces regularised toward the same split as its force regularisation, the same
    torques to 2 N·m and wrenches to 5 N; with our paper's internal-force choice, the same
    CoM acceleration (the tasks), and torques apart by what the choice changes."""
    mod = _module("bench_reference")
    same = mod.measure_agreement(300, "tsid", mod.SPLIT)
    assert same["both_ok"] == same["states"] == 30
    assert same["tau_max_abs_diff_Nm"] < 2.0 and same["wrench_max_abs_diff"] < 5.0
    assert same["com_acceleration_diff_m_s2"] < 1e-3
    paper = mod.measure_agreement(300, "tsid")
    assert paper["both_ok"] == 30 and paper["com_acceleration_diff_m_s2"] < 1e-3
    assert paper["tau_max_abs_diff_Nm"] < 20.0


_LIBTSID_PYPROJECT = """[build-system]
build-backend = "cmeel"
requires = [
  "cmeel-boost ~= 1.90.0",
  "cmeel[build]",
  "eiquadprog[build]",
  "libpinocchio[build]"
]

[project]
name = "libtsid"
version = "1.10.0"

[tool.cmeel]
configure-args = [
  "-DBUILD_PYTHON_INTERFACE=OFF",
  "-DSUFFIX_SO_VERSION=OFF"
]
"""


def test_build_tsid_switches_the_bindings_on():
    """build_tsid's change to libtsid's pyproject (as libtsid 1.10.0 lays it out): the bindings
    on, their build requirements added, its own name; a layout it does not know is refused."""
    import tomllib

    mod = _module("build_tsid")
    cfg = tomllib.loads(mod.patch_pyproject(_LIBTSID_PYPROJECT))
    assert cfg["project"]["name"] == "tsid-local"
    assert "-DBUILD_PYTHON_INTERFACE=ON" in cfg["tool"]["cmeel"]["configure-args"]
    assert "-DBUILD_PYTHON_INTERFACE=OFF" not in cfg["tool"]["cmeel"]["configure-args"]
    assert cfg["build-system"]["requires"][-3:] == ["libpinocchio[build]", "eigenpy[build]", "pin[build]"]
    with pytest.raises(mod.BuildError, match="not laid out"):
        mod.patch_pyproject(_LIBTSID_PYPROJECT.replace('name = "libtsid"', 'name = "tsid"'))


def test_update_readme_leaves_the_readme_whole_when_it_fails(monkeypatch, tmp_path):
    """A folder that is no bench output, or one with no rows, is refused; a failure while
    making the section (the table, here) leaves README.md as it was."""
    mod = _module("update_readme")
    readme = Path(mod.ROOT) / "README.md"
    before = readme.read_bytes()
    monkeypatch.setattr("sys.argv", ["update_readme.py", str(tmp_path)])
    with pytest.raises(SystemExit) as exc:
        mod.main()
    assert exc.value.code == 2
    (tmp_path / "settings.json").write_text("{}")
    (tmp_path / "results.csv").write_text("")
    with pytest.raises(SystemExit, match="no rows"):  # a table with no row is no report
        mod.main()

    def broken(rows):
        raise RuntimeError("the table failed")

    monkeypatch.setattr("sys.argv", ["update_readme.py", str(BENCH / "results" / "quick")])
    monkeypatch.setattr(mod, "summary_table", broken)
    with pytest.raises(RuntimeError, match="the table failed"):
        mod.main()
    assert readme.read_bytes() == before
    assert not Path(str(readme) + ".tmp").exists()


# --------------------------------------------------------------------------- the shared timing helper
def _timing():
    import sys

    sys.path.insert(0, str(BENCH))
    return _module("_timing")


def test_stats_are_numpys_in_microseconds_and_none_when_empty():
    t = _timing()
    a = np.random.default_rng(0).lognormal(-8.0, 0.5, 501)
    s = t.stats(a)
    assert s["n"] == 501
    assert s["median_us"] == pytest.approx(np.median(a) * 1e6) and s["p99_us"] == pytest.approx(
        np.percentile(a, 99) * 1e6)
    assert s["min_us"] <= s["median_us"] <= s["p99_us"] <= s["max_us"] == pytest.approx(a.max() * 1e6)
    assert t.stats([2.0, 4.0], scale=1.0, suffix="")["mean"] == 3.0
    assert t.stats([])["median_us"] is None
    r = t.ratio([2.0, 6.0, 4.0], [1.0, 2.0, 4.0])
    assert r["median"] == 2.0 and r["of_medians"] == 2.0


def test_interleave_runs_every_variant_once_per_state_in_blocks_of_fresh_order():
    t = _timing()
    calls: list[tuple[str, int]] = []
    variants = {n: (lambda i, n=n: calls.append((n, i))) for n in "abc"}
    out = t.interleave(variants, n=40, block=4, seed=1)
    assert sorted(calls) == sorted((n, i) for n in "abc" for i in range(40))
    # within a block a variant plays its states in order, then the next variant its block
    orders = [tuple(n for n, _ in calls[k:k + 12:4]) for k in range(0, len(calls), 12)]
    assert all(calls[k][1] == calls[k + 3][1] - 3 for k in range(0, len(calls), 4))
    assert len(set(orders)) > 1  # the order is drawn afresh per block
    assert set(out) == set("abc") and out["a"].shape == (40, 2) and np.all(out["a"] >= 0)
    assert t.machine(t.load_average())["cpu"]

def test_interleave_prepares_untimed_and_passes_the_prepared_value():
    import time

    t = _timing()
    seen: list[tuple[int, object]] = []

    def slow_load(i):  # 20 ms of loading that must stay out of the step's time
        time.sleep(0.02)
        return ("state", i)

    out = t.interleave({"a": lambda i, arg: seen.append((i, arg)), "b": lambda i: None}, n=6, block=3,
                       prepare={"a": slow_load})
    assert seen == [(i, ("state", i)) for i in range(6)]
    assert np.all(out["a"][:, 0] < 0.01)  # the 20 ms sleep was not timed
    with pytest.raises(KeyError, match="prepare names no variant"):
        t.interleave({"a": lambda i: None}, n=2, prepare={"z": slow_load})


# --------------------------------------------------------------------------- the new measurements
def test_scaling_growth_recovers_a_power_law():
    mod = _module("bench_scaling")
    nv = {"g1": 35, "talos": 38, "talos_full": 50}
    g = mod.growth(nv, {k: 2.0 * v ** 1.5 for k, v in nv.items()})
    assert g["relative_to"] == "g1" and g["power_law_exponent"] == pytest.approx(1.5)
    assert g["time_ratio"]["talos_full"] == pytest.approx((50 / 35) ** 1.5)


def test_scaling_times_both_controllers_with_and_without_the_custom_task():
    mod = _module("bench_scaling")
    both = mod.measure(["talos", "g1"], steps=20, warmup=5, block=5)  # the two robots' variants interleaved
    assert set(both) == {"talos", "g1"} and both["g1"]["nv"] == 35
    out = both["talos"]
    assert out["nv"] == 38 and out["steps"] == 20
    assert set(out["variants"]) == {"qp", "analytic", "qp+custom", "analytic+custom"}
    for v in out["variants"].values():
        assert v["ok_steps"] == 20
        for clock in ("step_wall", "step_cpu"):
            s = v[clock]
            assert s["n"] == 20 and 0 < s["min_us"] <= s["median_us"] <= s["max_us"]
    for c in ("qp", "analytic"):
        cost = out["custom_task_cost_us"][c]
        assert cost["cpu"] == pytest.approx(out["variants"][f"{c}+custom"]["step_cpu"]["median_us"]
                                            - out["variants"][c]["step_cpu"]["median_us"])


def test_the_docs_custom_task_is_the_examples_module():
    """docs/custom_tasks.md shows examples/hands_midpoint.py (its first code block is the file)."""
    import re

    doc = (BENCH.parent / "docs" / "custom_tasks.md").read_text(encoding="utf-8")
    block = re.findall(r"```python\n(.*?)```", doc, flags=re.S)[0]
    src = (BENCH.parent / "examples" / "hands_midpoint.py").read_text(encoding="utf-8")
    assert src.endswith(block) and "class HandsMidpointTask(wbc.Task)" in block


def test_loop_real_time_factor_is_simulated_over_loop_wall_time():
    mod = _module("bench_loop")
    out = mod.measure(["stand"], ["qp"], duration=0.05, repeats=2)
    r = out["stand"]["qp"]
    assert r["rtf"]["n"] == 2 and len(r["runs"]) == 2 and r["goal"] == 3.0
    assert r["rtf"]["min"] <= r["rtf"]["median"] <= r["rtf"]["max"]
    for run in r["runs"]:
        assert run["simulated_s"] == pytest.approx(0.05, abs=1e-3)
        assert run["rtf"] == pytest.approx(run["simulated_s"] / run["loop_wall_s"])
        assert run["rtf_cpu"] > 0
        assert 0.0 < run["probe_us"] < 1e4  # the machine's speed, read just before the run
    assert r["probe_us"]["n"] == 2 and r["probe_us"]["min"] <= r["probe_us"]["median"] <= r["probe_us"]["max"]
    assert r["met"] == (r["rtf"]["median"] >= 3.0)


def test_speed_probe_reads_the_workload_time():
    """The probe is the mean time of one call of its workload: blocks of four times the calls give
    the same figure (a total per block would read 4× more), and so does timing the workload by
    hand (within a factor of 2: the machine is shared and noisy)."""
    import time

    t = _module("_timing")
    t0 = time.thread_time()
    for _ in range(2000):
        t._probe_once()
    per_call = (time.thread_time() - t0) / 2000 * 1e6
    a = t.speed_probe(blocks=5, calls=100)
    b = t.speed_probe(blocks=5, calls=400)
    assert 0.0 < a and 0.0 < b
    assert 0.5 < a / b < 2.0 and 0.5 < a / per_call < 2.0


def test_loop_parts_time_every_collaborator_and_leave_the_rest_as_own():
    mod = _module("bench_loop")
    b = mod.parts("stand", "qp", 0.03)
    n = b["steps"]
    assert n == 30
    assert set(b["parts_us"]) == {label for label, _, _ in mod.PARTS} | {"fallen"}
    assert all(p["n"] == n for p in b["parts_us"].values())
    # the loop's own cost: the whole step less the model update, the controller and MuJoCo's step
    assert 0.0 < b["own_us"]["median"] < b["loop_us"]["median"]
    assert b["own_us"]["median"] < b["loop_us"]["median"] - b["parts_us"]["controller.compute"]["min"]
    assert 0.0 < b["finish_us_per_step"] < b["loop_us"]["median"]  # the log completed after the loop


def test_reference_ratios_are_the_quotients_of_the_samples():
    mod = _module("bench_reference")
    rng = np.random.default_rng(0)
    ours, theirs, cat = (rng.lognormal(m, 0.3, 200) for m in (-8.0, -7.5, -10.0))
    r = mod._versus("tsid", ours, theirs, cat)
    q = r["ratio_wbc_over_tsid"]
    assert q["of_medians"] == pytest.approx(r["wbc_step"]["median_us"] / r["tsid_step"]["median_us"])
    assert q["median"] == pytest.approx(np.median(ours / theirs)) and q["p99"] == pytest.approx(
        np.percentile(ours / theirs, 99))
    assert r["target_ratio"] == 0.55 and r["target_met"] == (q["of_medians"] <= 0.55)
    from wbc.errors import ConfigError

    with pytest.raises(ConfigError, match="valid supports: double, single"):
        mod._config("triple", "qp", 1, 0)


def test_analytic_kernel_bench_times_each_part_on_captured_states():
    """bench_analytic_kernel captures first_solve's arguments from real steps (every state on the
    fast path, the torques equal to the reference path's) and times first_solve and each part."""
    spec = importlib.util.spec_from_file_location("bench_analytic_kernel", BENCH / "bench_analytic_kernel.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = mod.run_support("double", states=4, repeat=2, noise=0.01, seed=0)
    assert out["states"] == 4 and out["first_solve_statuses"] == {"0": 4}
    assert out["shapes"] == {"nv": 38, "m": 12, "k": 32, "strict_rows": 6, "posture_rows": 32, "internal_rows": 4,
                             "condition_rows": 22}
    assert set(out["wall"]) == {"first_solve", "contact_terms", "level_terms", "null_basis", "pinv_null",
                                "motion_torque", "clamp"}
    for name, s in out["thread_time"].items():
        assert s["n"] == 4 and s["median_us"] > 0, name
    assert out["wall"]["first_solve"]["median_us"] > out["wall"]["clamp"]["median_us"]
    assert out["max_abs_dtau_fast_vs_reference_Nm"] <= 1e-8


def test_analytic_step_balanced_single_support_stands_over_the_stance_foot():
    """bench_analytic_step's ``balanced`` states put the CoM over the left sole (the ``nominal``
    single-support states have it beside it, the worst case the docstring names), and a few of them
    run on every variant with the two analytic paths' torques equal."""
    mod = _module("bench_analytic_step")
    inside = {}
    for balanced in (False, True):
        robot, state = mod._nominal("single", 3, 0.01, 0, balanced=balanced)
        q, v, contacts, tasks = state(0)
        robot.update(q, v)
        M = robot.placement(robot.foot("left"))
        local = M.rotation.T @ (robot.com - M.translation)
        inside[balanced] = bool(np.all(np.abs(local[:2]) < 0.5 * np.asarray(robot.sole_size)))
    assert inside == {False: False, True: True}
    out = mod.run_support("single", steps=6, warmup=2, noise=0.01, seed=0, states="balanced")
    assert out["states"] == "balanced" and out["wall"]["qp"]["n"] == 6
    assert out["max_abs_dtau_fast_vs_reference_Nm"] <= 1e-8
