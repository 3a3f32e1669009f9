"""The model update's cost: pinocchio's frame path against the compiled one (``wbc.frames``,
the default).

Talos, the stand problem's frames: both soles (plane contacts: LOCAL Jacobian and drift), the
torso and the pelvis (orientation tasks: LOCAL_WORLD_ALIGNED Jacobian and drift). Each sample
state is the nominal posture with v = ``--noise`` · N(0, 1). Timed in the same run, the
variants interleaved sample by sample (their order rotating) so that the machine's load
reaches them alike:

- ``bare``: ``pin.computeAllTerms`` alone, the floor of any update;
- ``update_default`` / ``update_compiled``: ``robot.update(q, v)`` and the step's requests of
  those frames' Jacobians and drifts, on pinocchio's frame path (``compiled_frames=False``) and
  on the compiled one;
- ``frames_default`` / ``frames_compiled``: the frame part alone, after one ``computeAllTerms``:
  ``updateFramePlacements`` and the pinocchio frame calls, against the compiled call (which also
  copies A, nle, g, b, Jcom and com, as the update's own copies do on pinocchio's path).

Also recorded: the largest difference between the two paths' Jacobians, drifts, placements
and CoM drift over the sampled states (``max_abs_difference``).

    python benchmarks/bench_model_update.py [--samples 20000] [--warmup 500] [--out PATH]

Writes JSON (median, p99, mean, max in µs; ratios of medians and of p99s) to
benchmarks/results/model_update.json, with the CPU and the load average: on a shared machine,
other jobs' load changes the numbers more than the code does, hence the ratios of one run.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

import wbc
from wbc.report import cpu_name

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import stats  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
LOCAL, LWA = pin.ReferenceFrame.LOCAL, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
VARIANTS = ("bare", "update_default", "update_compiled", "frames_default", "frames_compiled")


def stand_frames(robot: wbc.RobotModel) -> list[tuple[int, pin.ReferenceFrame]]:
    """(frame id, reference frame) of the stand problem's requests."""
    fid = robot.frame_id
    return [(fid(robot.foot("left")), LOCAL), (fid(robot.foot("right")), LOCAL),
            (fid(robot.profile.torso), LWA), (fid(robot.base_frame), LWA)]


def run(samples: int, warmup: int, noise: float, seed: int) -> dict:
    default = wbc.load_robot("talos", compiled_frames=False)
    compiled = wbc.load_robot("talos", compiled_frames=True)
    frames = stand_frames(default)
    for f, ref in frames:
        compiled.register_frame(f, ref)  # as the behaviour's first step would
    m = default.model
    d_bare, d_frames = m.createData(), m.createData()
    kernel_robot = wbc.load_robot("talos", compiled_frames=True)  # its kernel, on its own data
    for f, ref in frames:
        kernel_robot.register_frame(f, ref)
    kernel = kernel_robot._frames
    rng = np.random.default_rng(seed)
    q = default.q_nominal.copy()
    vs = noise * rng.standard_normal((warmup + samples, m.nv))

    def bare(v):
        pin.computeAllTerms(m, d_bare, q, v)

    def update_default(v):
        default.update(q, v)
        for f, ref in frames:
            default.jacobian(f, ref)
            default.drift(f, ref)

    def update_compiled(v):
        compiled.update(q, v)
        for f, ref in frames:
            compiled.jacobian(f, ref)
            compiled.drift(f, ref)

    def frames_default(v):
        pin.updateFramePlacements(m, d_frames)
        for f, ref in frames:
            pin.getFrameJacobian(m, d_frames, f, ref)
            pin.getFrameClassicalAcceleration(m, d_frames, f, ref)

    def frames_compiled(v):
        kernel.compose()

    fns = {"bare": bare, "update_default": update_default, "update_compiled": update_compiled,
           "frames_default": frames_default, "frames_compiled": frames_compiled}
    setup = {"frames_default": lambda v: pin.computeAllTerms(m, d_frames, q, v),
             "frames_compiled": lambda v: pin.computeAllTerms(m, kernel_robot.data, q, v)}
    times = {k: np.empty(samples, dtype=np.int64) for k in VARIANTS}
    clock = time.perf_counter_ns
    load0 = os.getloadavg()
    for i in range(warmup + samples):
        v = vs[i]
        for j in range(len(VARIANTS)):
            name = VARIANTS[(i + j) % len(VARIANTS)]
            if name in setup:
                setup[name](v)
            fn = fns[name]
            t0 = clock()
            fn(v)
            t1 = clock()
            if i >= warmup:
                times[name][i - warmup] = t1 - t0
    load1 = os.getloadavg()

    # the two paths' agreement on the sampled states and on seeded random ones
    diff = dict(jacobian=0.0, drift=0.0, placement=0.0, com_drift=0.0)
    states = [(q, vs[i]) for i in range(0, warmup + samples, max(1, (warmup + samples) // 50))]
    prng = np.random.default_rng(seed + 1)
    lo, hi = m.lowerPositionLimit.copy(), m.upperPositionLimit.copy()
    lo[:3], hi[:3] = -0.5, 0.5
    pin.seed(seed + 1)
    states += [(pin.randomConfiguration(m, lo, hi), prng.standard_normal(m.nv)) for _ in range(50)]
    for qs, v in states:
        default.update(qs, v)
        compiled.update(qs, v)
        def gap(key, a, b):
            diff[key] = max(diff[key], float(np.abs(a - b).max()))

        for f, ref in frames:
            gap("jacobian", compiled.jacobian(f, ref), default.jacobian(f, ref))
            gap("drift", compiled.drift(f, ref), default.drift(f, ref))
            gap("placement", compiled.placement(f).homogeneous, default.placement(f).homogeneous)
        gap("com_drift", compiled.com_drift, default.com_drift)

    st = {k: stats(times[k], scale=1e-3) for k in VARIANTS}

    def ratio(a: str, b: str) -> dict[str, float]:
        return {"median": st[a]["median_us"] / st[b]["median_us"], "p99": st[a]["p99_us"] / st[b]["p99_us"]}

    return {
        "benchmark": "model update, Talos, the stand problem's frames: default frame path vs compiled",
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "samples": samples,
        "warmup": warmup,
        "velocity_noise": noise,
        "seed": seed,
        "frames": [{"frame": m.frames[f].name, "ref": str(ref).rsplit(".", 1)[-1]} for f, ref in frames],
        "timings": st,
        "ratios": {
            "update_default_over_compiled": ratio("update_default", "update_compiled"),
            "update_compiled_over_bare": ratio("update_compiled", "bare"),
            "update_default_over_bare": ratio("update_default", "bare"),
            "frames_default_over_compiled": ratio("frames_default", "frames_compiled"),
        },
        "max_abs_difference": {**diff, "states": len(states)},
        "machine": {
            "cpu": cpu_name(),
            "load_average_before": list(load0),
            "load_average_after": list(load1),
            "python": platform.python_version(),
            "numpy": np.__version__,
            "pinocchio": pin.__version__,
            "wbc": wbc.__version__,
        },
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=20000)
    ap.add_argument("--warmup", type=int, default=500)
    ap.add_argument("--noise", type=float, default=0.1, help="velocity noise std [m/s, rad/s]")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=RESULTS / "model_update.json")
    args = ap.parse_args(argv)
    if args.samples < 1:
        ap.error("--samples must be >= 1")
    result = run(args.samples, args.warmup, args.noise, args.seed)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    print(f"{args.samples} samples -> {args.out}  ({result['machine']['cpu']})")
    for k in VARIANTS:
        s = result["timings"][k]
        print(f"  {k:16s} median {s['median_us']:7.2f} µs   p99 {s['p99_us']:7.2f} µs")
    for k, r in result["ratios"].items():
        print(f"  {k:30s} median {r['median']:5.2f}   p99 {r['p99']:5.2f}")
    print(f"  max |compiled - default|: {result['max_abs_difference']}")
    print(f"  load average {result['machine']['load_average_before']} -> {result['machine']['load_average_after']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
