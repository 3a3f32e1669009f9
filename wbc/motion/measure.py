"""Measurements from a run's log: runs of a flag, the length of a sampled path, a jump's figures.

They read only the simulator's side of a :class:`wbc.runner.Log` (contact flags, true wrenches,
CoM, base) — the world's account of the run, not the controller's.
"""

from __future__ import annotations

import math

import numpy as np

G = 9.81


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index pairs of the runs of True in a boolean array (n,)."""
    if not mask.size:
        return []
    d = np.diff(np.r_[0, mask.astype(np.int8), 0])
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def longest_run(mask: np.ndarray) -> int:
    """Length (samples) of the longest run of True in a boolean array (n,); 0 when there is none."""
    if not mask.any():
        return 0
    edges = np.diff(np.r_[0, mask.astype(np.int8), 0])
    return int(np.max(np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)))


def path_length(p: np.ndarray, every: int) -> float:
    """Length [m] of a sampled path p (n, k), subsampled every ``every`` samples (the last sample
    always kept), so that a vibration faster than the subsampling does not count."""
    if len(p) < 2:
        return 0.0
    q = p[::every]
    if (len(p) - 1) % every:
        q = np.vstack([q, p[-1]])
    return float(np.sum(np.linalg.norm(np.diff(q, axis=0), axis=1)))


def jump_metrics(log, mass: float, settle_band: float = 0.005, settle_speed: float = 0.02, g: float = G) -> dict:
    """Flight, height gain, landing impact and settling of a jump, from the simulator's log.

    ``flight_time_s``: the longest interval with neither sole in contact (MuJoCo contact flags),
    bounded by contact on both sides; ``takeoff_s``/``touchdown_s`` its ends; ``rebound_air_s``: the
    time with both soles off the ground after that touch-down (bounces); ``base_height_gain_m`` /
    ``com_height_gain_m``: highest minus initial height; ``landing_impact_N`` (and in body weights
    ``landing_impact_bw``, ``mass`` [kg]): the largest true sum of the soles' normal forces from the
    touch-down on; ``settle_time_s``: time from the touch-down after which the CoM stays within
    ``settle_band`` [m] of its final height and slower than ``settle_speed`` [m/s] (NaN if it
    never does); ``base_pitch_max_rad``: the largest |pitch| of the base. Reads ``log.n``, ``dt``,
    ``t``, ``q``, ``com``, ``base_height`` and the ``foot_left``/``foot_right`` entries of ``touch``
    and ``wrench``.
    """
    nan = math.nan
    out = {"flight_time_s": 0.0, "takeoff_s": nan, "touchdown_s": nan, "rebound_air_s": nan,
           "base_height_gain_m": nan, "com_height_gain_m": nan, "landing_impact_N": nan,
           "landing_impact_bw": nan, "settle_time_s": nan, "base_pitch_max_rad": nan}
    if not log.n:
        return out
    dt = log.dt
    out["base_height_gain_m"] = float(log.base_height.max() - log.base_height[0])
    out["com_height_gain_m"] = float(log.com[:, 2].max() - log.com[0, 2])
    qx, qy, qz, qw = log.q[:, 3], log.q[:, 4], log.q[:, 5], log.q[:, 6]
    pitch = np.arcsin(np.clip(2.0 * (qw * qy - qz * qx), -1.0, 1.0))
    out["base_pitch_max_rad"] = float(np.abs(pitch).max())
    air = ~(log.touch["foot_left"] | log.touch["foot_right"])
    bounded = [(a, b) for a, b in runs(air) if a > 0 and b < log.n]  # contact on both sides
    if not bounded:
        return out
    a, b = max(bounded, key=lambda ab: ab[1] - ab[0])
    out["flight_time_s"] = float((b - a) * dt)
    out["takeoff_s"] = float(log.t[a])
    out["touchdown_s"] = float(log.t[b])
    out["rebound_air_s"] = float(air[b:].sum() * dt)
    fz = log.wrench["foot_left"][b:, 2] + log.wrench["foot_right"][b:, 2]
    if fz.size:
        out["landing_impact_N"] = float(fz.max())
        out["landing_impact_bw"] = float(fz.max() / (mass * g))
    # settled: from some time on, the CoM height stays in a band around its final value and is slow
    com = log.com[b:]
    if com.shape[0] > 2:
        tail = max(1, int(round(0.2 / dt)))
        z_end = float(np.mean(com[-tail:, 2]))
        speed = np.linalg.norm(np.gradient(com, dt, axis=0), axis=1)
        bad = (np.abs(com[:, 2] - z_end) > settle_band) | (speed > settle_speed)
        if not bad[-1]:
            last_bad = np.flatnonzero(bad)
            k = int(last_bad[-1]) + 1 if last_bad.size else 0
            out["settle_time_s"] = float(k * dt)
    return out
