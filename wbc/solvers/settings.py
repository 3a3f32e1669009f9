"""Tolerance settings: named groups (``SETTINGS``) and their translation to each back-end's
own option names (``OPTION_NAMES``)."""

from __future__ import annotations

from ..errors import ConfigError, UnknownNameError

#: Named tolerance groups. ``eps_abs``: absolute primal and dual residual (same units as the
#: problem rows, here N, N·m and m/s²); ``eps_rel``: relative part; ``max_iter``: iterations.
#: "default" is what the QP controller needs for its forces to stay within 1 N of the tight
#: solve (measured in benchmarks/bench_solvers.py); "loose" shows why that matters.
SETTINGS: dict[str, dict[str, float]] = {
    "tight": {"eps_abs": 1e-10, "eps_rel": 0.0, "max_iter": 10_000},
    "default": {"eps_abs": 1e-8, "eps_rel": 0.0, "max_iter": 1_000},
    "loose": {"eps_abs": 1e-3, "eps_rel": 0.0, "max_iter": 1_000},
}


def _daqp_options(s: dict) -> dict:
    # an exact active-set method: eps_abs is its primal feasibility tolerance; its dual
    # tolerance (default 1e-12) is kept, it decides the active set
    return {"primal_tol": max(s["eps_abs"], 1e-12), "iter_limit": int(s["max_iter"])}


def _osqp_options(s: dict) -> dict:
    # An ADMM stops on residuals of its scaled problem: at the same eps_abs it leaves the
    # weakly curved directions of the QP controller's problems (internal forces) tens of
    # newtons away (measured: 10-150 N at 1e-8), so its tolerance is taken 100× tighter.
    # polishing: one active-set refinement at the end.
    return {"eps_abs": s["eps_abs"] * 1e-2, "eps_rel": s["eps_rel"] * 1e-2, "max_iter": int(s["max_iter"]) * 100,
            "polishing": True, "verbose": False}


def _clarabel_options(s: dict) -> dict:
    eps = max(s["eps_abs"], 1e-10)  # an interior-point method stops short of 1e-10 in double
    return {"tol_gap_abs": eps, "tol_gap_rel": eps, "tol_feas": eps, "tol_ktratio": min(1e-6, eps * 100),
            "max_iter": int(min(s["max_iter"], 200)), "verbose": False}


def _proxqp_options(s: dict) -> dict:
    return {"eps_abs": s["eps_abs"], "eps_rel": s["eps_rel"], "max_iter": int(s["max_iter"])}


#: How a settings group becomes each back-end's options.
OPTION_NAMES = {
    "proxsuite": _proxqp_options,
    "proxqp": _proxqp_options,
    "daqp": _daqp_options,
    "daqp-native": _daqp_options,
    "osqp": _osqp_options,
    "clarabel": _clarabel_options,
    "quadprog": lambda s: {},  # an exact active-set method: no tolerance to set
}


def _settings(settings: str | dict | None) -> dict:
    if settings is None:
        settings = "default"
    if isinstance(settings, str):
        if settings not in SETTINGS:
            raise UnknownNameError("settings group", settings, SETTINGS)
        return dict(SETTINGS[settings])
    if isinstance(settings, dict):
        base = dict(SETTINGS[settings.get("group", "default")]) if "group" in settings else dict(SETTINGS["default"])
        unknown = set(settings) - set(base) - {"group"}
        if unknown:
            raise ConfigError(f"unknown tolerance settings {sorted(unknown)}; valid: {sorted(base)}")
        base.update({k: v for k, v in settings.items() if k != "group"})
        return base
    raise ConfigError(f"settings must be a group name ({', '.join(SETTINGS)}) or a dict, got {settings!r}")


__all__ = ["OPTION_NAMES", "SETTINGS"]
