"""The back-ends by name: which are installed, and a back-end object of a name."""

from __future__ import annotations

from ..errors import ConfigError, SolverNotFound
from .daqp_backend import DaqpSolver
from .problem import QpProblem, Solution
from .proxsuite_backend import ProxsuiteSolver
from .qpsolvers_backend import QPSOLVERS_KNOWN, QPSOLVERS_NAMES, QpsolversSolver


def qpsolvers_installed() -> list[str]:
    """The solvers qpsolvers finds installed here (empty without qpsolvers)."""
    try:
        import qpsolvers
    except ImportError:
        return []
    return list(qpsolvers.available_solvers)


def available_solvers() -> list[str]:
    """Back-end names that work here: ``proxsuite`` (if installed) and every installed
    qpsolvers solver (the five wbc names plainly, any other as ``qpsolvers:<name>``)."""
    out = []
    try:
        import proxsuite  # noqa: F401

        out.append("proxsuite")
    except ImportError:
        pass
    try:
        import daqp

        if hasattr(daqp, "Model"):
            out.append("daqp-native")
    except ImportError:
        pass
    for s in qpsolvers_installed():
        out.append(s if s in QPSOLVERS_NAMES else f"qpsolvers:{s}")
    return out


def make_solver(name: str = "proxsuite", settings: str | dict | None = "default", *,
                options: dict | None = None, **kw):
    """The back-end object ``name`` (see the module docstring); raises SolverNotFound."""
    if not isinstance(name, str):
        raise ConfigError(f"solver must be a name, got {name!r}")
    available = available_solvers()
    if name == "proxsuite":
        if "proxsuite" not in available:
            raise SolverNotFound("QP solver", name, available, hint="Install it with: pip install proxsuite")
        return ProxsuiteSolver(settings, options=options, **kw)
    if name == "daqp-native":
        if "daqp-native" not in available:
            raise SolverNotFound("QP solver", name, available, hint="Install it with: pip install daqp")
        return DaqpSolver(settings, options=options, **kw)
    sub = name.split(":", 1)[1] if name.startswith("qpsolvers:") else name
    if sub in qpsolvers_installed():
        return QpsolversSolver(sub, settings, options=options, **kw)
    if sub in QPSOLVERS_KNOWN:
        hint = f"{sub!r} is not installed; install it with: pip install qpsolvers[{sub}]"
    else:
        hint = ("Solvers qpsolvers can drive: " + ", ".join(QPSOLVERS_KNOWN)
                + "; install one with: pip install qpsolvers[NAME]")
    raise SolverNotFound("QP solver", name, available, hint=hint)


def solve_qp(problem: QpProblem, solver: str = "proxsuite", settings: str | dict | None = "default",
             *, options: dict | None = None) -> Solution:
    """Solve ``problem`` once with back-end ``solver`` (a fresh, cold solver object)."""
    return make_solver(solver, settings, options=options).solve(problem)


__all__ = ["available_solvers", "make_solver", "qpsolvers_installed", "solve_qp"]
