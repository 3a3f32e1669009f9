"""The library's layers import downward only (docs/architecture.md).

Every module of ``wbc`` is given a layer by its dotted name; an import (at module level or inside a
function) of a higher layer, of a sibling layer it must not see, or of the top-level behaviours in
``tasks/`` fails this test. A new module must be placed in the table below, so the table stays the
map of the code.
"""

from __future__ import annotations

import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PKG = ROOT / "wbc"

# (prefix, layer): the longest matching prefix wins. Lower numbers are lower layers.
LAYERS: list[tuple[str, str]] = [
    ("wbc.errors", "base"),
    ("wbc.linalg", "base"),
    ("wbc.linalg_compiled", "base"),
    ("wbc.linalg_qr", "base"),
    ("wbc.jit", "base"),
    ("wbc.robot", "model"),
    ("wbc.frames", "model"),
    ("wbc.robots", "model"),
    ("wbc.model", "model"),
    ("wbc.contacts", "terms"),
    ("wbc.internal_forces", "terms"),
    ("wbc.tasks", "terms"),
    ("wbc.task_references", "terms"),
    ("wbc.dynamics", "terms"),
    ("wbc.ik", "terms"),
    ("wbc.motion", "terms"),
    ("wbc.body_size", "terms"),
    ("wbc.trajectories", "terms"),
    ("wbc.solvers", "solvers"),
    ("wbc.controllers", "controllers"),
    ("wbc.controllers.peers", "controllers"),  # TSID and PlaCo as controllers (imported lazily)
    ("wbc.sim", "sim"),
    ("wbc.behaviour", "bench"),
    ("wbc.humanoid", "bench"),
    ("wbc.runner", "bench"),
    ("wbc.loop", "bench"),
    ("wbc.metrics", "bench"),
    ("wbc.bench", "bench"),
    ("wbc.matrix", "bench"),
    ("wbc.results", "bench"),
    ("wbc.report", "bench"),
    ("wbc.plots", "bench"),
    ("wbc.cli", "cli"),
    ("wbc.__main__", "cli"),
]

# what each layer may import (besides itself)
MAY_IMPORT: dict[str, set[str]] = {
    "base": set(),
    "model": {"base"},
    "terms": {"base", "model"},
    "solvers": {"base"},
    "controllers": {"base", "model", "terms", "solvers"},
    "sim": {"base", "model", "terms"},  # the world sees the model, never a controller
    "bench": {"base", "model", "terms", "solvers", "controllers", "sim"},
    "cli": {"base", "model", "terms", "solvers", "controllers", "sim", "bench"},
}


def layer_of(module: str) -> str | None:
    best = None
    for prefix, layer in LAYERS:
        if (module == prefix or module.startswith(prefix + ".")) and (best is None or len(prefix) > len(best[0])):
            best = (prefix, layer)
    return best[1] if best else None


def module_name(path: pathlib.Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _is_module(name: str) -> bool:
    path = ROOT.joinpath(*name.split("."))
    return path.with_suffix(".py").exists() or (path / "__init__.py").exists()


def imports_of(source: str, module: str, is_package: bool) -> list[str]:
    """Absolute names of every module ``source`` imports (relative imports resolved)."""
    tree = ast.parse(source)
    package = module if is_package else module.rpartition(".")[0]
    out: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.extend(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            out.append(target)
            # `from . import qp_kernel` imports a submodule
            out.extend(f"{target}.{a.name}" for a in node.names if _is_module(f"{target}.{a.name}"))
    return out


def violations(module: str, imported: list[str]) -> list[str]:
    mine = layer_of(module)
    if module == "wbc":
        return []  # the package's __init__ re-exports the public API of every layer
    if mine is None:
        return [f"{module} has no layer: add it to tests/test_layers.py and docs/architecture.md"]
    bad = []
    for name in imported:
        top = name.split(".")[0]
        if top == "tasks" or name.startswith("wbc_behaviour_"):
            bad.append(f"{module} imports the top-level behaviours ({name})")
        if top == "mujoco" and mine not in ("sim", "bench", "cli"):
            bad.append(f"{module} ({mine}) imports mujoco: only the world (wbc.sim) may")
        if top != "wbc" or name == "wbc":
            continue
        theirs = layer_of(name)
        if theirs is None:  # a name imported from a module (from .x import Name): check the module
            continue
        if theirs != mine and theirs not in MAY_IMPORT[mine]:
            bad.append(f"{module} ({mine}) imports {name} ({theirs})")
    return bad


def test_every_module_imports_only_the_layers_below_it():
    found = []
    for path in sorted(PKG.rglob("*.py")):
        module = module_name(path)
        found += violations(module, imports_of(path.read_text(), module, path.name == "__init__.py"))
    assert not found, "\n".join(found)


@pytest.mark.parametrize(("module", "is_pkg", "source", "expected"), [
    ("wbc.controllers.qp", True, "from ...sim import simulator", "imports wbc.sim"),
    ("wbc.controllers.analytic", False, "def f():\n    import mujoco", "imports mujoco"),
    ("wbc.sim.simulator", False, "from ..controllers import make_controller", "imports wbc.controllers"),
    ("wbc.tasks", False, "from .runner import run", "imports wbc.runner"),
    ("wbc.runner", False, "import tasks.stand", "top-level behaviours"),
    ("wbc.newthing", False, "import numpy", "has no layer"),
])
def test_the_checker_catches_a_bad_import(module, is_pkg, source, expected):
    found = violations(module, imports_of(source, module, is_pkg))
    assert any(expected in v for v in found), found


def test_the_checker_passes_a_good_import():
    src = "from ..contacts import Contact\nfrom ..solvers import QpProblem\nfrom .base import Command"
    assert violations("wbc.controllers.analytic", imports_of(src, "wbc.controllers.analytic", False)) == []
