"""Scores of a run, measured from the world (true contact wrenches, true placements).

Every metric is computed from a :class:`wbc.runner.Log`; none reads the controller's
belief except where named ``expected``. The fall rule (:func:`fallen`) lives here too: the
runner applies it to each state as the run goes, and :func:`fall_time` to a log.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .jit import warm

FALL_HEIGHT_FRACTION = 0.7  # a base below this fraction of its nominal height has fallen
SAT_FRACTION = 0.99  # |τ| at or above this fraction of its limit counts as saturated
MIN_FZ = 5.0  # [N] a true normal force below this is "not loaded": no friction/CoP verdict


def _standing(finite, z, nominal_height: float):
    """The one fall rule, negated: a state stands when it is ``finite`` and its base origin's
    height ``z`` [m] is at least :data:`FALL_HEIGHT_FRACTION` of the nominal height [m]
    (bools and floats, or arrays of them)."""
    return finite & (z >= FALL_HEIGHT_FRACTION * nominal_height)


def fallen_states(q: np.ndarray, nominal_height: float) -> np.ndarray:
    """The fall rule per state: (k,) True where q (k, nq) is not finite or its base origin is
    below :data:`FALL_HEIGHT_FRACTION` of the nominal height [m] (pinocchio order)."""
    q = np.atleast_2d(q)
    return ~_standing(np.all(np.isfinite(q), axis=1), q[:, 2], nominal_height)


@njit(cache=True)
def all_finite(x) -> bool:  # pragma: no cover - compiled
    """Whether every entry of the float array x (n,) is finite: ``np.isfinite(x).all()`` in one
    compiled pass, without its temporary (the loop asks it of every state and command)."""
    for v in x:
        if not math.isfinite(v):
            return False
    return True


def warm_up() -> None:
    """Compile (or load) :func:`all_finite` for a contiguous array, saying so on a cold start."""
    def run() -> None:
        all_finite(np.zeros(1))

    warm("the fall check", run, (all_finite,))


def fallen(q: np.ndarray, nominal_height: float) -> bool:
    """:func:`fallen_states` of one state q (nq,), without the arrays (the loop asks every step)."""
    return not _standing(all_finite(q), float(q[2]), nominal_height)


def fall_time(log) -> float | None:
    """Time [s] of the first logged state that the fall rule judges fallen, or None."""
    bad = fallen_states(log.q[: log.n], log.nominal_height) if log.n else np.zeros(0, bool)
    return float(log.t[int(np.argmax(bad))]) if bad.any() else None


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else math.nan


def contact_condition_metrics(log, key: str) -> dict:
    """Friction ratio, CoP margin, violation fraction, slip and tilt of one foot or hand."""
    params = log.contact_params.get(key)
    if params is None:
        return {}
    w = log.wrench[key]
    planned = log.planned[key]
    loaded = planned & (w[:, 2] > MIN_FZ)
    out: dict = {}
    if not loaded.any():
        return out
    f = w[loaded]
    mu = params["mu"]
    ratio = np.hypot(f[:, 0], f[:, 1]) / (mu * f[:, 2])
    out["friction_ratio_max"] = float(ratio.max())
    viol = ratio > 1.0
    if params["kind"] == "plane":
        cop_x = -f[:, 4] / f[:, 2]
        cop_y = f[:, 3] / f[:, 2]
        margin = np.minimum(params["lx"] / 2 - np.abs(cop_x), params["ly"] / 2 - np.abs(cop_y))
        out["cop_margin_min_m"] = float(margin.min())
        viol |= margin < 0
    # planned contact with no or negative true normal force is a violation (unilaterality)
    lost = planned & ~(w[:, 2] > 0)
    out["violation_fraction"] = float((viol.sum() + lost.sum()) / max(planned.sum(), 1))
    # slip and tilt over each contact window (from when the contact is loaded)
    pos, rot = log.pos[key], log.rot[key]
    slip = tilt = 0.0
    idx = np.flatnonzero(loaded)
    if idx.size:
        breaks = np.flatnonzero(np.diff(idx) > 1)
        starts = np.r_[idx[0], idx[breaks + 1]]
        ends = np.r_[idx[breaks], idx[-1]]
        for s, e in zip(starts, ends, strict=True):
            d = np.linalg.norm(pos[s : e + 1, :2] - pos[s, :2], axis=1)
            slip = max(slip, float(d.max()))
            z0 = rot[s, :, 2]
            cosang = np.clip(rot[s : e + 1, :, 2] @ z0, -1.0, 1.0)
            tilt = max(tilt, float(np.degrees(np.arccos(cosang)).max()))
    out["slip_mm"] = slip * 1e3
    out["tilt_deg"] = tilt
    return out


def compute_metrics(log) -> dict:
    """All scalar metrics of a run (NaN where not applicable)."""
    m: dict = {"duration_s": float(log.t[-1] + log.dt) if log.n else 0.0}
    m["time_to_fall_s"] = log.t_fall if log.fell else None
    ok = ~np.isnan(log.com_ref[:, 0])
    e = log.com[ok] - log.com_ref[ok]
    m["com_rms_m"] = _rms(np.linalg.norm(e, axis=1)) if ok.any() else math.nan
    m["com_max_m"] = float(np.linalg.norm(e, axis=1).max()) if ok.any() else math.nan
    for key in log.frames:
        ref = log.pos_ref[key]
        okr = ~np.isnan(ref[:, 0]) & ~log.planned[key]  # tracking while the frame is a task, not a contact
        if okr.any():
            d = np.linalg.norm(log.pos[key][okr] - ref[okr], axis=1)
            m[f"{key}_rms_m"] = _rms(d)
            m[f"{key}_max_m"] = float(d.max())
    viol, fr, cop, slip, tilt = [], [], [], [], []
    for key in log.frames:
        cm = contact_condition_metrics(log, key)
        for k, v in cm.items():
            m[f"{key}_{k}"] = v
        if cm:
            viol.append(cm["violation_fraction"])
            fr.append(cm["friction_ratio_max"])
            slip.append(cm["slip_mm"])
            tilt.append(cm["tilt_deg"])
            if "cop_margin_min_m" in cm and key.startswith("foot_"):  # the sole's CoP, as the issue asks
                cop.append(cm["cop_margin_min_m"])
    m["friction_ratio_max"] = max(fr) if fr else math.nan
    m["cop_margin_min_m"] = min(cop) if cop else math.nan
    m["violation_fraction"] = max(viol) if viol else math.nan
    m["slip_mm_max"] = max(slip) if slip else math.nan
    m["tilt_deg_max"] = max(tilt) if tilt else math.nan
    tau = log.tau
    m["torque_rms"] = _rms(tau)
    tmax = log.tau_max
    if tmax is not None and tau.size:
        m["saturated_fraction"] = float(np.mean(np.any(np.abs(tau) >= SAT_FRACTION * tmax, axis=1)))
    # largest torque jump at contact switches (±20 steps around a change of the planned set)
    planned = np.column_stack([log.planned[k] for k in log.frames]) if log.frames else np.zeros((log.n, 0))
    switch = np.flatnonzero(np.any(np.diff(planned, axis=0) != 0, axis=1)) + 1 if log.n > 1 else np.array([], int)
    jumps = np.abs(np.diff(tau, axis=0)).max(axis=1) if log.n > 1 else np.zeros(0)
    dmax = 0.0
    for s in switch:
        lo, hi = max(0, s - 20), min(len(jumps), s + 20)
        if hi > lo:
            dmax = max(dmax, float(jumps[lo:hi].max()))
    m["dtau_switch_max"] = dmax
    st = log.step_time * 1e6
    m["step_us_median"] = float(np.median(st)) if st.size else math.nan
    m["step_us_p99"] = float(np.percentile(st, 99)) if st.size else math.nan
    m["controller_failures"] = int(np.count_nonzero(log.status >= 3))
    m["wall_time_s"] = float(log.wall_time)
    m["rtf"] = real_time_factor(m["duration_s"], m["wall_time_s"])
    return m


def real_time_factor(simulated_s: float, wall_s: float) -> float:
    """Simulated time over the wall time of the loop that played it [-] (NaN without a wall
    time). The loop's wall time (:attr:`wbc.runner.Log.wall_time`) counts every control step,
    MuJoCo's steps and the per-step callbacks, not the setup (model loading, scene building)."""
    return float(simulated_s / wall_s) if wall_s > 0 and math.isfinite(wall_s) else math.nan
