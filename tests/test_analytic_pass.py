"""Step 6's compiled pass (``wbc.controllers.analytic_pass``): the terms over the free joints
against numpy's indexing of the same formulas, and a pass by the compiled kernel against the same
pass composed in Python (``StepTerms.restricted``, ``restricted_pinv``, ``AnalyticController._torque``) on seeded
saturated states of Talos and G1."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from test_analytic import _feet, _state, _tasks
from test_analytic_limits import _limits

import wbc
from wbc.controllers import analytic_saturation
from wbc.controllers.analytic import AnalyticController
from wbc.controllers.analytic_pass import restrict


@pytest.mark.parametrize("seed", range(4))
def test_restrict_matches_numpy_indexing(seed):
    """(27), (9), (10), (23), (21) over the free joints: E_fᵀ W E_f, G E_f, f0 + G E_s τ_s, ... by
    np.ix_ and boolean columns, to round-off."""
    rng = np.random.default_rng(seed)
    k, nv, m, r = 12, 18, 12, 7
    B = rng.standard_normal((k, k))
    W, PhiS, G = B @ B.T, rng.standard_normal((nv, k)), rng.standard_normal((m, k))
    f0, qdd0 = rng.standard_normal(m), rng.standard_normal(nv)
    X, F = rng.standard_normal((r, k)), rng.standard_normal(r)
    free = rng.random(k) < 0.6
    tau = rng.standard_normal(k)
    s = ~free
    want = (W[np.ix_(free, free)], PhiS[:, free], G[:, free], f0 + G[:, s] @ tau[s], qdd0 + PhiS[:, s] @ tau[s],
            X[:, free], F - X[:, s] @ tau[s])
    got = restrict(W, PhiS, G, f0, qdd0, X, F, free, tau)
    for a, b in zip(got, want, strict=True):
        assert a.shape == b.shape
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * (1 + np.abs(b).max()))


@pytest.mark.parametrize("name", ["talos", "g1"])
@pytest.mark.parametrize("support", ["double", "single"])
def test_compiled_pass_equals_the_python_pass(name, support, monkeypatch):
    """Seeded states with three joints bound at 60 % of their unlimited torque: the step with its
    passes compiled equals the step whose passes go through StepTerms.restricted,
    restricted_pinv and AnalyticController._torque (the route before the compiled pass) to 1e-10 · (1 + max|τ|), its
    status and step-6 info the same; the compiled pass ran on every state."""
    r = wbc.load_robot(name)
    calls = {"n": 0}
    orig = analytic_saturation.pass_compiled

    def counted(ctrl, *args):
        out = orig(ctrl, *args)
        calls["n"] += out is not None
        return out

    saturated = 0
    for seed in range(6):
        q, v = _state(r, seed)
        r.update(q, v)
        contacts = _feet(r) if support == "double" else _feet(r, ("left",))
        tasks = _tasks(r, seed) if support == "double" else _tasks(r, seed, swing="right")
        tasks.append(wbc.PostureTask(r))
        real = r.tau_max.copy()
        try:
            r.tau_max = np.full(r.na, np.inf)
            free = AnalyticController(fast=False).compute(r, contacts, tasks).tau
            r.tau_max = _limits(r, free, 3, 0.6)
            r.update(q, v)
            with monkeypatch.context() as mp:
                mp.setattr(analytic_saturation, "pass_compiled", counted)
                n0 = calls["n"]
                fast = AnalyticController().compute(r, contacts, tasks)
                ran = calls["n"] - n0
            with monkeypatch.context() as mp:
                mp.setattr(analytic_saturation, "pass_compiled", lambda ctrl, *a: None)
                python = AnalyticController().compute(r, contacts, tasks)
        finally:
            r.tau_max = real
        assert fast.info["path"] == python.info["path"] == "fast"
        if fast.info["saturation_passes"]:
            saturated += 1
            assert ran >= 1
        scale = 1.0 + float(np.max(np.abs(python.tau)))
        np.testing.assert_allclose(fast.tau, python.tau, rtol=0, atol=1e-10 * scale)
        assert fast.status == python.status
        for key in ("saturated", "saturation_kept", "saturation_passes", "saturation_released", "clamped_rows"):
            assert fast.info.get(key) == python.info.get(key), key
    assert saturated >= 3  # the limits bind: the passes ran


@pytest.mark.slow
def test_a_cold_start_compiles_the_analytic_kernels_once_and_says_so(tmp_path):
    """In a fresh numba cache, importing the analytic controller compiles its kernels and says so
    on stderr; a second process on that cache loads them silently."""
    code = "import wbc.controllers.analytic\n"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path), "PYTHONPATH": ":".join(sys.path)}
    first = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=1800)
    assert first.returncode == 0, first.stderr
    assert "wbc: compiled" in first.stderr and "the analytic controller" in first.stderr, first.stderr
    second = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=1800)
    assert second.returncode == 0, second.stderr
    assert "the analytic controller" not in second.stderr, second.stderr


@pytest.mark.parametrize("support", ["double", "single"])
def test_python_frame_path_gives_the_compiled_frame_paths_command(support):
    """A robot off the compiled frame path (its rows by the tasks' Python terms, the V.A rows by
    ``internal_force_rows``) and one on it (the compiled terms, the V.A rows inside the compiled
    call) give the fast path the same torque and wrenches on seeded states, internal forces and
    the reaction-force control on."""
    robots = [wbc.load_robot("talos", compiled_frames=cf) for cf in (True, False)]
    assert robots[0].frame_kernel is not None and robots[1].frame_kernel is None
    for seed in range(4):
        cmds = []
        for r in robots:
            q, v = _state(r, seed)
            r.update(q, v)
            contacts = _feet(r) if support == "double" else _feet(r, ("left",))
            tasks = _tasks(r, seed) if support == "double" else _tasks(r, seed, swing="right")
            tasks.append(wbc.PostureTask(r))
            cmds.append(AnalyticController().compute(r, contacts, tasks))
        a, b = cmds
        assert a.info["path"] == b.info["path"] == "fast"
        scale = 1.0 + float(np.max(np.abs(b.tau)))
        np.testing.assert_allclose(a.tau, b.tau, rtol=0, atol=1e-9 * scale)
        for wa, wb in zip(a.wrenches, b.wrenches, strict=True):
            np.testing.assert_allclose(wa, wb, rtol=0, atol=1e-7 * (1 + np.abs(wb).max()))
