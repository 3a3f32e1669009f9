"""The QP controller's step beside PlaCo's or TSID's, on the same problem, states and machine, in one run.

Issue #4 sets the step target (≤ 100 µs) against figures of other whole-body QP controllers
"measured here": TSID about 175 µs, PlaCo about 115 µs. This script measures a reference
controller's step in the same run as ours, so that the two are compared as ratios and not
against a remembered figure. Both references are C++ with Python bindings and solve the same
kind of problem, an inverse-dynamics QP with eiquadprog:

* PlaCo (https://github.com/Rhoban/placo; ``--reference placo``, the default), over (q̈, f, τ);
* TSID (https://github.com/stack-of-tasks/tsid; ``--reference tsid``), over (q̈, f) with
  four point forces per sole, its task-space inverse dynamics ``InverseDynamicsFormulationAccForce``
  solved by ``SolverHQuadProgFast``.

The problem given to either is the ``stand`` behaviour's, translated task by task by the
library's adapters (``wbc.controllers.peers``, the ``tsid`` and ``placo`` controllers; here
:class:`PlacoMirror`, :class:`TsidMirror` hold their formulations): the CoM task, the torso and pelvis orientation
tasks, the posture task, with our gains and weights; both soles as unilateral rectangular
contacts held with our contact gains; friction μ shrunk by our friction margin (0.2); torque
limits. Neither can take our acceleration energy or internal-force choice, so each gets its own
regulariser at the weight of our acceleration energy (1e-7): PlaCo's torque cost (its default,
1e-3, competes with the tasks and, measured, lets the CoM sag 0.43 m in 3 s of standing), and
TSID's force regularisation toward our reference split of the weight (at TSID's
usual 1e-5 it biases the CoM acceleration by 7.7e-3 m/s², at 1e-7 by 1.5e-4). The torques then
differ by what the internal forces' choice changes (TSID: 5.9 N·m; PlaCo: 1.5 N·m, measured when
TSID's reference was the equal share of the weight), and the CoM accelerations agree. Against
our QP with the internal forces regularised toward the same split (``SPLIT``), TSID's torques
agree to 0.4 N·m (``agreement`` in the JSON).

Parts:

* ``same_states``: in one closed loop (our default QP's command applied), at every state,
  our whole step (``robot.update`` on a model of its own + ``compute``) and the reference's
  whole step (its own model update and solve, on its own model and data) run in an order
  drawn afresh at each step (seeded), each timed whole; per step the ratio ours / reference.
  Also their agreement: the largest torque difference and the CoM acceleration difference;
  and pinocchio's ``computeAllTerms`` at the same states, the unit that travels between
  pinocchio builds (3.8.0's takes 1.8× 4.1.0's here: 23.7 against 13.1 µs, side by side).
* ``replay``: the states of one closed loop, recorded and replayed in order with no
  simulator step in between, all of ours, then all of the reference's: warm caches.
* ``closed_loop``: each controller applied in its own ``stand`` run, its step as the log
  records it (ours: update + build + solve; the reference's: its compute, which does its own
  model update; the runner's update of our model, which the reference does not use, is not
  counted).

Each reference is installed apart from the project's dependencies:

* PlaCo 0.10.2 requires pinocchio 3.8.0 exactly (the project allows pinocchio 3.4 to 4.x; on
  3.8.0 its tests pass but two, whose reference, example-robot-data's own loader 5.0.0, fails
  there on ``pin.WITH_COLLISION``)::

      python3 -m venv .venv-reference && . .venv-reference/bin/activate
      pip install -e ".[reference]"
      python benchmarks/bench_reference.py [--steps 3000] [--warmup 200]

  Writes benchmarks/results/reference_step.json.
* TSID runs on the project's own pinocchio (4.1.0), but not from its PyPI wheels: tsid 1.10.0's
  bindings crash in ``RobotWrapper``'s constructor with pinocchio 4.0.0 and 4.1.0 (MemoryError,
  then heap corruption), and libtsid 1.10.0 has wheels for CPython 3.14 only.
  ``benchmarks/build_tsid.py`` builds TSID 1.10.0 from its source distribution, with its Python
  bindings, against the pinocchio and eigenpy installed (about 3 minutes on 2 cores)::

      python3 -m venv .venv-tsid && . .venv-tsid/bin/activate
      pip install -e ".[dev]" && python benchmarks/build_tsid.py
      python benchmarks/bench_reference.py --reference tsid

  Writes benchmarks/results/reference_step_tsid.json.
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
from wbc.controllers import make_controller, peers
from wbc.controllers.base import Command, Controller, register
from wbc.controllers.peers import placo as peer_placo
from wbc.controllers.peers import tsid as peer_tsid
from wbc.errors import ConfigError
from wbc.report import cpu_name
from wbc.runner import RunConfig, run

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_qp_step import TARGET_US, _behaviour, _live, _stats, record_stand  # noqa: E402

#: our robots on the compiled frame path: the QP's compiled task and contact terms
COMPILED_FRAMES = True

RESULTS = Path(__file__).resolve().parent / "results"
REGULARISATION = peers.REGULARISATION
FRICTION_MARGIN = peers.FRICTION_MARGIN
PLACO_HINT = peer_placo.HINT
TSID_HINT = peer_tsid.HINT
_import_placo = peer_placo.import_placo
_import_tsid = peer_tsid.import_tsid


class Mirror:
    """A peer's formulation (:mod:`wbc.controllers.peers`) holding the same tasks and contacts
    as a wbc step: built from the first step's (active) tasks and contacts; later steps copy
    the task references into it.

    :meth:`step` is the reference's whole step at (q, v): references, its own model update,
    its solve. After it, ``tau`` (na,), ``qdd`` (nv,) and ``ok`` read the result.
    """

    name = ""
    formulation: type[peers.Formulation] = peers.Formulation

    def __init__(self, robot, contacts, tasks) -> None:
        self.robot = robot
        self.contacts = list(contacts)
        self.f = self.formulation(robot, peers.PeerOptions())
        self.f.update(robot, self.contacts, tasks)

    def step(self, q: np.ndarray, v: np.ndarray, tasks=None) -> None:
        if tasks is not None:
            self.f.update(self.robot, self.contacts, tasks)
        self.ok = self.f.solve(q, v)
        self.tau, self.qdd = self.f.tau, self.f.qdd

    tau: np.ndarray
    qdd: np.ndarray
    ok: bool

    def wrenches(self) -> list[np.ndarray]:
        """The contact wrenches of the last step, as ours: environment on robot, contact frame."""
        return self.f.wrenches()


class PlacoMirror(Mirror):
    """PlaCo's ``DynamicsSolver`` (:class:`wbc.controllers.peers.placo.PlacoFormulation`)."""

    name = "placo"
    formulation = peer_placo.PlacoFormulation


class TsidMirror(Mirror):
    """TSID's inverse dynamics (:class:`wbc.controllers.peers.tsid.TsidFormulation`)."""

    name = "tsid"
    formulation = peer_tsid.TsidFormulation


MIRRORS: dict[str, type[Mirror]] = {"placo": PlacoMirror, "tsid": TsidMirror}
_IMPORTS = {"placo": _import_placo, "tsid": _import_tsid}
#: the default output file of each reference
#: our QP with the internal forces regularised toward the weight split, as the references do
SPLIT = {"force_reference": "split", "internal_forces": False}
OUTPUTS = {"placo": RESULTS / "reference_step.json", "tsid": RESULTS / "reference_step_tsid.json"}


def mirror_class(reference: str) -> type[Mirror]:
    if reference not in MIRRORS:
        raise ConfigError(f"unknown reference {reference!r}; valid references: {', '.join(MIRRORS)}")
    return MIRRORS[reference]


def _version(reference: str) -> str:
    return peers.PEERS[reference][0].library_version() or "unknown"


def _active(tasks) -> list:
    return [t for t in tasks if t.active and t.role == "motion"]


def _mirror_at(cls: type[Mirror], robot, state) -> Mirror:
    """A mirror built at a recorded state (q, v, (contacts, tasks)); ``robot`` is updated there."""
    q, v, (contacts, tasks) = state
    robot.update(q, v)
    return cls(robot, contacts, _active(tasks))


@register("bench-reference")
class ReferenceController(Controller):
    """A reference's step as a wbc controller (for the closed-loop run)."""

    def __init__(self, reference: str = "placo") -> None:
        super().__init__()
        self.cls = mirror_class(reference)
        self.mirror: Mirror | None = None

    def compute(self, robot, contacts, tasks) -> Command:
        t0 = time.perf_counter()
        tasks = _active(tasks)
        if self.mirror is None:
            self.mirror = self.cls(robot, list(contacts), tasks)
            t0 = time.perf_counter()  # construction is not a step
        m = self.mirror
        m.step(robot.q, robot.v, tasks)
        t1 = time.perf_counter()
        return Command(np.array(m.tau, dtype=float), np.array(m.qdd, dtype=float), m.wrenches(),
                       "ok" if m.ok else "failed", {"build": 0.0, "solve": t1 - t0}, {"solver": m.name})


@register("bench-wbc-and-reference")
class WbcAndReference(Controller):
    """At each state, our default QP's whole step and the reference's, in a seeded random
    order, each on a model of its own; our command is applied."""

    last: WbcAndReference | None = None

    def __init__(self, reference: str = "placo") -> None:
        super().__init__()
        self.cls = mirror_class(reference)
        self.qp = make_controller("qp")
        self.own = wbc.load_robot("talos", compiled_frames=COMPILED_FRAMES)
        self.mirror: Mirror | None = None
        self.rng = np.random.default_rng(0)
        self.t_wbc: list[float] = []
        self.t_ref: list[float] = []
        self.t_cat: list[float] = []  # pinocchio's computeAllTerms at the same states (a data of its own)
        self.cat_data = self.own.model.createData()
        self.dtau: list[float] = []
        self.dcom_acc: list[float] = []
        self.ok: list[bool] = []
        WbcAndReference.last = self

    def compute(self, robot, contacts, tasks) -> Command:
        contacts, tasks = list(contacts), list(tasks)
        active = _active(tasks)
        if self.mirror is None:
            self.mirror = self.cls(robot, contacts, active)
        m = self.mirror
        q, v = robot.q, robot.v
        cmd = None
        for who in self.rng.permutation(3):
            t0 = time.perf_counter()
            if who == 0:
                self.own.update(q, v)
                cmd = self.qp.compute(self.own, contacts, tasks)
                self.t_wbc.append(time.perf_counter() - t0)
            elif who == 1:
                m.step(q, v, active)
                self.t_ref.append(time.perf_counter() - t0)
            else:
                pin.computeAllTerms(self.own.model, self.cat_data, q, v)
                self.t_cat.append(time.perf_counter() - t0)
        self.ok.append(m.ok and cmd.ok)
        self.dtau.append(float(np.max(np.abs(cmd.tau - m.tau))))
        self.dcom_acc.append(float(np.linalg.norm(robot.Jcom @ (cmd.qdd - m.qdd))))
        return cmd


def measure_same_states(steps: int, warmup: int, reference: str = "placo") -> dict:
    cfg = RunConfig(task="stand", controller="bench-wbc-and-reference", duration=(steps + warmup) * 1e-3,
                    controller_options={"reference": reference})
    res = run(cfg)
    c = WbcAndReference.last
    tw, tr, tc = (np.asarray(a[warmup:]) for a in (c.t_wbc, c.t_ref, c.t_cat))
    ratio = tw / tr
    return {
        "task": "stand", "success": bool(res.outcome.success), "failure": res.outcome.failure, "steps": int(tw.size),
        "wbc_step": _stats(tw), f"{reference}_step": _stats(tr), "pinocchio_computeAllTerms": _stats(tc),
        "over_computeAllTerms_median": {"wbc": float(np.median(tw) / np.median(tc)),
                                        reference: float(np.median(tr) / np.median(tc))},
        f"ratio_wbc_over_{reference}": {"median": float(np.median(ratio)), "p99": float(np.percentile(ratio, 99))},
        "both_ok_steps": int(np.count_nonzero(c.ok[warmup:])),
        "agreement": {
            "tau_max_abs_diff_Nm": {"median": float(np.median(c.dtau[warmup:])), "max": float(np.max(c.dtau[warmup:]))},
            "com_acceleration_diff_m_s2": {"median": float(np.median(c.dcom_acc[warmup:])),
                                           "max": float(np.max(c.dcom_acc[warmup:]))},
        },
    }


def measure_replay(steps: int, warmup: int, reference: str = "placo") -> dict:
    """The states of one closed loop (our default QP applied), recorded, then replayed in
    order with no simulator step in between: all of ours, then all of the reference's, each
    on a model of its own. Warm caches: what each step costs when nothing else runs between."""
    cls = mirror_class(reference)
    states = record_stand(steps + warmup).states
    robot = wbc.load_robot("talos", compiled_frames=COMPILED_FRAMES)
    qp = make_controller("qp")
    load = _live(states)  # one set of task objects, as the closed loop keeps them
    tw, tr = [], []
    for i, (q, v, _) in enumerate(states):
        contacts, tasks = load(i)
        t0 = time.perf_counter()
        robot.update(q, v)
        qp.compute(robot, contacts, tasks)
        tw.append(time.perf_counter() - t0)
    mirror = _mirror_at(cls, robot, states[0])
    ok = 0
    for q, v, (_contacts, tasks) in states:
        active = _active(tasks)
        t0 = time.perf_counter()
        mirror.step(q, v, active)
        tr.append(time.perf_counter() - t0)
        ok += mirror.ok
    data = robot.model.createData()
    tc = []
    for q, v, _ in states:
        t0 = time.perf_counter()
        pin.computeAllTerms(robot.model, data, q, v)
        tc.append(time.perf_counter() - t0)
    tw, tr, tc = (np.asarray(a[warmup:]) for a in (tw, tr, tc))
    return {"task": "stand", "steps": int(tw.size), "wbc_step": _stats(tw), f"{reference}_step": _stats(tr),
            "pinocchio_computeAllTerms": _stats(tc),
            "over_computeAllTerms_median": {"wbc": float(np.median(tw) / np.median(tc)),
                                            reference: float(np.median(tr) / np.median(tc))},
            f"ratio_of_medians_wbc_over_{reference}": float(np.median(tw) / np.median(tr)),
            f"{reference}_ok_steps": int(ok)}


def measure_agreement(steps: int, reference: str = "placo", options: dict | None = None, every: int = 10) -> dict:
    """How far the reference's command is from our QP's (``options``) at every ``every``-th
    state of a closed loop of ``steps`` steps (our default QP applied): the largest torque,
    wrench and CoM acceleration differences. With ``force_reference="split"`` (and
    ``internal_forces=False``) our QP regularises the internal forces toward the same split
    as TSID's mirror does, so the two solve the same problem."""
    states = record_stand(steps).states[::every]
    robot = wbc.load_robot("talos")
    qp = make_controller("qp", **(options or {}))
    mirror = _mirror_at(mirror_class(reference), robot, states[0])
    dtau = dwrench = dcom = 0.0
    ok = 0
    for q, v, (contacts, tasks) in states:
        robot.update(q, v)
        cmd = qp.compute(robot, contacts, tasks)
        mirror.step(q, v, _active(tasks))
        ok += bool(mirror.ok and cmd.ok)
        dtau = max(dtau, float(np.max(np.abs(cmd.tau - mirror.tau))))
        dwrench = max(dwrench, max(float(np.max(np.abs(a - b))) for a, b in zip(cmd.wrenches, mirror.wrenches(),
                                                                                  strict=True)))
        dcom = max(dcom, float(np.linalg.norm(robot.Jcom @ (cmd.qdd - mirror.qdd))))
    return {"options": options or {}, "states": len(states), "both_ok": ok, "tau_max_abs_diff_Nm": dtau,
            "wrench_max_abs_diff": dwrench, "com_acceleration_diff_m_s2": dcom}


def measure_closed_loop(controller: str, steps: int, warmup: int, options: dict | None = None) -> dict:
    cfg = RunConfig(task="stand", controller=controller, duration=(steps + warmup) * 1e-3,
                    controller_options=options or {})
    # ours on the compiled frame path (the behaviour puts the controller's robot on it)
    res = run(cfg, behaviour_cls=_behaviour("stand", COMPILED_FRAMES and controller == "qp"))
    log = res.log
    keep = slice(warmup, log.n)
    step = log.time_build + log.time_solve
    if controller == "qp":
        step = step + log.time_update
    return {"task": "stand", "success": bool(res.outcome.success), "failure": res.outcome.failure,
            "controller_failures": int(res.controller_failures), "metrics": res.outcome.metrics,
            "step": _stats(step[keep])}


def _settings(reference: str) -> dict:
    common = {"friction_margin": FRICTION_MARGIN, "torque_limits": True}
    if reference == "placo":
        return {"torque_cost": REGULARISATION, "contacts": "unilateral planar, hard frame tasks", **common}
    return {"force_regularisation": REGULARISATION,
            "force_reference": "our reference split of the weight (wbc.controllers.base.reference_split)",
            "contacts": "Contact6d, four corner forces, motion at priority 0", "solver": "SolverHQuadProgFast",
            **common}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--reference", choices=sorted(MIRRORS), default="placo",
                    help="the controller measured beside ours (default: placo)")
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--warmup", type=int, default=200)
    ap.add_argument("--out", type=Path, default=None,
                    help="output JSON (default: benchmarks/results/reference_step.json for PlaCo, "
                         "reference_step_tsid.json for TSID)")
    args = ap.parse_args()
    ref = args.reference
    out_path = args.out or OUTPUTS[ref]
    try:
        _IMPORTS[ref]()
    except ConfigError as exc:
        print(f"bench_reference: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    label = {"placo": "PlaCo", "tsid": "TSID"}[ref]
    load0 = os.getloadavg()
    t0 = time.time()
    same = measure_same_states(args.steps, args.warmup, ref)
    r = same[f"ratio_wbc_over_{ref}"]
    print(f"same states (stand, {same['steps']} steps, {time.time() - t0:.0f} s): wbc step median "
          f"{same['wbc_step']['median_us']:.1f} µs p99 {same['wbc_step']['p99_us']:.1f} | {label} median "
          f"{same[f'{ref}_step']['median_us']:.1f} µs p99 {same[f'{ref}_step']['p99_us']:.1f} | ratio median "
          f"{r['median']:.2f} p99 {r['p99']:.2f} | computeAllTerms "
          f"{same['pinocchio_computeAllTerms']['median_us']:.1f} µs"
          f" | torque difference median "
          f"{same['agreement']['tau_max_abs_diff_Nm']['median']:.2f} N·m, CoM acceleration difference max "
          f"{same['agreement']['com_acceleration_diff_m_s2']['max']:.2e} m/s², both ok {same['both_ok_steps']}")
    t0 = time.time()
    replay = measure_replay(args.steps, args.warmup, ref)
    print(f"replay (no simulator between, {replay['steps']} steps, {time.time() - t0:.0f} s): wbc step median "
          f"{replay['wbc_step']['median_us']:.1f} µs p99 {replay['wbc_step']['p99_us']:.1f} | {label} median "
          f"{replay[f'{ref}_step']['median_us']:.1f} µs p99 {replay[f'{ref}_step']['p99_us']:.1f} | ratio of medians "
          f"{replay[f'ratio_of_medians_wbc_over_{ref}']:.2f} | computeAllTerms "
          f"{replay['pinocchio_computeAllTerms']['median_us']:.1f} µs")
    agreement = {"default": measure_agreement(min(args.steps, 1000), ref),
                 "split": measure_agreement(min(args.steps, 1000), ref, SPLIT)}
    for k, a in agreement.items():
        print(f"agreement with our QP ({k}, {a['states']} states): torques within {a['tau_max_abs_diff_Nm']:.2f} N·m, "
              f"wrenches within {a['wrench_max_abs_diff']:.2f}, CoM accelerations within "
              f"{a['com_acceleration_diff_m_s2']:.2e} m/s², both ok {a['both_ok']}")
    loops = {}
    for name, ctrl, options in (("wbc", "qp", None), (ref, "bench-reference", {"reference": ref})):
        t0 = time.time()
        loops[name] = out = measure_closed_loop(ctrl, args.steps, args.warmup, options)
        print(f"closed loop {name:5s}: step median {out['step']['median_us']:.1f} µs p99 {out['step']['p99_us']:.1f}"
              f" | success {out['success']} ({time.time() - t0:.0f} s)")
    doc = {
        "benchmark": f"the QP controller's step beside {label}'s on the same problem (stand, Talos, MuJoCo 1 kHz)",
        "reference": ref,
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "steps": args.steps, "warmup": args.warmup, "target_us": TARGET_US,
        f"{ref}_settings": _settings(ref),
        "same_states": same, "replay": replay, "closed_loop": loops, "agreement": agreement,
        "machine": {
            "cpu": cpu_name(), "cpu_count": os.cpu_count(),
            "load_average_before": list(load0), "load_average_after": list(os.getloadavg()),
            "python": platform.python_version(), "numpy": np.__version__, "pinocchio": pin.__version__,
            ref: _version(ref),
        },
    }
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(json.dumps(doc, indent=2))
    print(f"wrote {out_path}")


if __name__ == "__main__":
    main()
