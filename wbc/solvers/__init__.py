"""QP back-ends: native proxsuite (dense, warm-started, reused) and any qpsolvers solver.

A problem is data, handed to a back-end by name::

    minimise    ½ xᵀ H x + gᵀ x
    subject to  A x = b,    l <= C x <= u      (l, u may hold ±inf)

:class:`QpProblem` holds it; :func:`solve_qp` solves it once; :func:`make_solver` returns a
back-end object that a controller keeps between control steps:

* ``"proxsuite"``: proxsuite's dense ProxQP, called natively. One solver object per
  problem size, kept and reused: :meth:`ProxsuiteSolver.solve` calls ``update`` + ``solve``
  warm-started from the previous result, and builds a new object only for a size it has
  not seen (with a controller, that is when the contact set changes).
* ``"daqp-native"``: DAQP (a dual active-set method, exact up to rounding) called natively,
  one ``daqp.solve`` per problem, each starting from the previous active set of its size.

``EqualityElimination`` turns an equality-constrained QP into one over the null space of its
equalities (variable reduction), for any back-end.
* ``"daqp"``, ``"osqp"``, ``"quadprog"``, ``"clarabel"``, ``"proxqp"``, or
  ``"qpsolvers:<name>"`` for any solver qpsolvers knows: through
  ``qpsolvers.solve_problem``, warm-started by the previous x where the solver accepts it.

Tolerances come as named settings groups (:data:`SETTINGS`: ``"tight"``, ``"default"``,
``"loose"``), translated to each back-end's own option names (:data:`OPTION_NAMES`); a
dict of the groups' keys overrides them (``{"group": "tight", "max_iter": 50}``), and raw
back-end options go in ``options``.

A back-end never raises on a numerical failure: :class:`Solution` carries ``found`` and a
``status`` (``"solved"``, ``"infeasible"``, ``"max_iter"``, ``"failed"``). An unknown or
uninstalled back-end raises :class:`wbc.errors.SolverNotFound` with the list of available
ones and how to install the missing one.

The package: ``problem`` (QpProblem, Solution), ``settings`` (SETTINGS, OPTION_NAMES),
``elimination`` (EqualityElimination), one module per back-end (``proxsuite_backend``,
``daqp_backend``, ``qpsolvers_backend``) and ``registry`` (available_solvers, make_solver,
solve_qp).
"""

from .daqp_backend import DaqpSolver
from .elimination import EqualityElimination
from .problem import QpProblem, Solution
from .proxsuite_backend import ProxsuiteSolver
from .qpsolvers_backend import QPSOLVERS_KNOWN, QPSOLVERS_NAMES, QpsolversSolver
from .registry import available_solvers, make_solver, qpsolvers_installed, solve_qp
from .settings import OPTION_NAMES, SETTINGS

__all__ = [
    "OPTION_NAMES", "QPSOLVERS_KNOWN", "QPSOLVERS_NAMES", "SETTINGS", "DaqpSolver", "EqualityElimination",
    "ProxsuiteSolver", "QpProblem", "QpsolversSolver", "Solution", "available_solvers", "make_solver",
    "qpsolvers_installed", "solve_qp",
]
