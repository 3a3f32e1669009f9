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

The problem given to either is the ``stand`` (or ``one_foot``) behaviour's, translated task by task by the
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

Each part runs in double support (the ``stand`` behaviour) and in single support (``one_foot``
from 0.1 s after the right contact is broken; the run is cut there, so its outcome judges the
shortened behaviour, not the behaviour); the first ``--warmup`` counted steps are dropped:

* ``same_states``: in one closed loop (our default QP's command applied), at every state,
  our whole step (``robot.update`` on a model of its own + ``compute``), the reference's whole
  step (its own model update and solve, on its own model and data) and pinocchio's
  ``computeAllTerms`` (the unit that travels between pinocchio builds: 3.8.0's takes 1.8×
  4.1.0's here) run in an order drawn afresh at each step (seeded), each timed whole. Also
  their agreement: the largest torque difference and the CoM acceleration difference.
* ``replay``: the states of one closed loop, recorded and replayed with no simulator step in
  between, the three interleaved in blocks of 25 states (the order drawn afresh per block:
  warm caches), on the wall clock and on the thread's CPU clock (time preempted by other jobs
  not counted). Loading a state's task references into our live task objects (``_replay.live``,
  what a behaviour does before the step) runs before our clock starts; the reference's step
  reads the recorded objects itself and is timed whole.
* ``closed_loop``: each controller applied in its own run, its step as the log records it
  (ours: update + build + solve; the reference's: its compute, which does its own model
  update; the runner's update of our model, which the reference does not use, is not
  counted).

In ``same_states`` and ``replay``, ``ratio_wbc_over_<reference>`` is our step over the
reference's: state by state (its median and p99) and of the medians (``of_medians``), against
issue #14's bound (:data:`TARGET_RATIO`: ≤ 0.75 × PlaCo's, ≤ 0.55 × TSID's; ``target_met``).

Each reference is installed apart from the project's dependencies:

* PlaCo 0.10.2 requires pinocchio 3.8.0 exactly (the project allows pinocchio 3.4 to 4.x; on
  3.8.0 its tests pass but two, whose reference, example-robot-data's own loader 5.0.0, fails
  there on ``pin.WITH_COLLISION``)::

      python3 -m venv .venv-reference && . .venv-reference/bin/activate
      pip install -e ".[reference]"
      python benchmarks/bench_reference.py [--steps 3000] [--warmup 200] [--supports double,single]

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
from wbc.runner import RunConfig, run

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _replay import T_BREAK, live, record, record_stand  # noqa: E402
from _timing import interleave, load_average, machine, ratio, stats, write_json  # noqa: E402
from bench_qp_step import TARGET_US, _behaviour  # noqa: E402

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
    as a wbc step: built at the first step; each step copies that step's contacts, motion and
    force tasks into it (the formulation adds and removes what changed: the right foot's
    contact of ``one_foot``).

    :meth:`step` is the reference's whole step at (q, v): references, its own model update,
    its solve. After it, ``tau`` (na,), ``qdd`` (nv,) and ``ok`` read the result.
    """

    name = ""
    formulation: type[peers.Formulation] = peers.Formulation

    def __init__(self, robot, contacts, tasks) -> None:
        self.robot = robot
        self.f = self.formulation(robot, peers.PeerOptions())
        self.f.update(robot, list(contacts), _active(tasks), _force(tasks))

    def step(self, q: np.ndarray, v: np.ndarray, contacts, tasks) -> None:
        self.f.update(self.robot, contacts, _active(tasks), _force(tasks))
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
#: our QP with the internal forces regularised toward the weight split, as the references do
SPLIT = {"force_reference": "split", "internal_forces": False}
#: the default output file of each reference
OUTPUTS = {"placo": RESULTS / "reference_step.json", "tsid": RESULTS / "reference_step_tsid.json"}
#: issue #14's bound on our step over the reference's (medians, same states, same run)
TARGET_RATIO = {"placo": 0.75, "tsid": 0.55}
#: the behaviour of each support and the time its counted steps start from [s]
SUPPORTS = {"double": ("stand", 0.0), "single": ("one_foot", T_BREAK + 0.1)}
#: the contacts in each support
N_CONTACTS = {"double": 2, "single": 1}


def mirror_class(reference: str) -> type[Mirror]:
    if reference not in MIRRORS:
        raise ConfigError(f"unknown reference {reference!r}; valid references: {', '.join(MIRRORS)}")
    return MIRRORS[reference]


def _version(reference: str) -> str:
    return peers.PEERS[reference][0].library_version() or "unknown"


def _active(tasks) -> list:
    return [t for t in tasks if t.active and t.role == "motion"]


def _force(tasks) -> list:
    return [t for t in tasks if t.active and t.role == "force"]


def _mirror_at(cls: type[Mirror], robot, state) -> Mirror:
    """A mirror built at a recorded state (q, v, (contacts, tasks)); ``robot`` is updated there."""
    q, v, (contacts, tasks) = state
    robot.update(q, v)
    return cls(robot, contacts, tasks)


def _config(support: str, controller: str, steps: int, warmup: int, options: dict | None = None) -> RunConfig:
    """The run of ``support``: its behaviour, long enough for ``warmup + steps`` counted steps."""
    if support not in SUPPORTS:
        raise ConfigError(f"unknown support {support!r}; valid supports: {', '.join(SUPPORTS)}")
    task, t_from = SUPPORTS[support]
    return RunConfig(task=task, controller=controller, duration=t_from + (steps + warmup) * 1e-3,
                     controller_options=options or {})


@register("bench-reference")
class ReferenceController(Controller):
    """A reference's step as a wbc controller (for the closed-loop run)."""

    def __init__(self, reference: str = "placo") -> None:
        super().__init__()
        self.cls = mirror_class(reference)
        self.mirror: Mirror | None = None

    def compute(self, robot, contacts, tasks) -> Command:
        t0 = time.perf_counter()
        contacts = list(contacts)
        if self.mirror is None:
            self.mirror = self.cls(robot, contacts, tasks)
            t0 = time.perf_counter()  # construction is not a step
        m = self.mirror
        m.step(robot.q, robot.v, contacts, tasks)
        t1 = time.perf_counter()
        return Command(np.array(m.tau, dtype=float), np.array(m.qdd, dtype=float), m.wrenches(),
                       "ok" if m.ok else "failed", {"build": 0.0, "solve": t1 - t0}, {"solver": m.name})


@register("bench-wbc-and-reference")
class WbcAndReference(Controller):
    """At each state, our default QP's whole step, the reference's and pinocchio's
    ``computeAllTerms``, in a seeded random order, each on a model of its own; our command is
    applied. Each step's contact count is kept (the single-support steps are counted)."""

    last: WbcAndReference | None = None

    def __init__(self, reference: str = "placo") -> None:
        super().__init__()
        self.cls = mirror_class(reference)
        self.qp = make_controller("qp")
        self.own = wbc.load_robot("talos", compiled_frames=COMPILED_FRAMES)
        self.mirror: Mirror | None = None
        self.rng = np.random.default_rng(0)
        self.times: list[tuple[float, float, float]] = []  # (ours, the reference's, computeAllTerms) [s]
        self.cat_data = self.own.model.createData()
        self.n_contacts: list[int] = []
        self.dtau: list[float] = []
        self.dcom_acc: list[float] = []
        self.ok: list[bool] = []
        WbcAndReference.last = self

    def compute(self, robot, contacts, tasks) -> Command:
        contacts, tasks = list(contacts), list(tasks)
        if self.mirror is None:
            self.mirror = self.cls(robot, contacts, tasks)
        m = self.mirror
        q, v = robot.q, robot.v
        cmd = None
        t = [0.0, 0.0, 0.0]
        for who in self.rng.permutation(3):
            t0 = time.perf_counter()
            if who == 0:
                self.own.update(q, v)
                cmd = self.qp.compute(self.own, contacts, tasks)
            elif who == 1:
                m.step(q, v, contacts, tasks)
            else:
                pin.computeAllTerms(self.own.model, self.cat_data, q, v)
            t[who] = time.perf_counter() - t0
        self.times.append((t[0], t[1], t[2]))
        self.n_contacts.append(len(contacts))
        self.ok.append(m.ok and cmd.ok)
        self.dtau.append(float(np.max(np.abs(cmd.tau - m.tau))))
        self.dcom_acc.append(float(np.linalg.norm(robot.Jcom @ (cmd.qdd - m.qdd))))
        return cmd


def _versus(reference: str, ours, theirs, cat) -> dict:
    """The statistics of our step, the reference's and computeAllTerms on the same states, and
    our step over the reference's (state by state, and of the medians) against its bound."""
    r = ratio(ours, theirs)
    return {"wbc_step": stats(ours), f"{reference}_step": stats(theirs), "pinocchio_computeAllTerms": stats(cat),
            "over_computeAllTerms_median": {"wbc": float(np.median(ours) / np.median(cat)),
                                            reference: float(np.median(theirs) / np.median(cat))},
            f"ratio_wbc_over_{reference}": r, "target_ratio": TARGET_RATIO[reference],
            "target_met": bool(r["of_medians"] <= TARGET_RATIO[reference])}


def measure_same_states(steps: int, warmup: int, reference: str = "placo", support: str = "double") -> dict:
    """In one closed loop of ``support`` (our default QP's command applied), at every state,
    our whole step and the reference's (and computeAllTerms) in an order drawn afresh per step;
    the first ``warmup`` steps of the support counted are dropped."""
    res = run(_config(support, "bench-wbc-and-reference", steps, warmup, {"reference": reference}))
    c = WbcAndReference.last
    n = np.asarray(c.n_contacts)
    t_step = np.arange(n.size) * res.config.dt  # the controller is asked once a step, from t = 0
    keep = np.flatnonzero((n == N_CONTACTS[support]) & (t_step >= SUPPORTS[support][1] - 1e-9))[warmup:]
    t = np.asarray(c.times)[keep]
    dtau, dcom = np.asarray(c.dtau)[keep], np.asarray(c.dcom_acc)[keep]
    return {
        "task": SUPPORTS[support][0], "support": support, "success": bool(res.outcome.success),
        "failure": res.outcome.failure, "steps": int(keep.size), **_versus(reference, t[:, 0], t[:, 1], t[:, 2]),
        "both_ok_steps": int(np.count_nonzero(np.asarray(c.ok)[keep])),
        "agreement": {
            "tau_max_abs_diff_Nm": {"median": float(np.median(dtau)), "max": float(np.max(dtau))},
            "com_acceleration_diff_m_s2": {"median": float(np.median(dcom)), "max": float(np.max(dcom))},
        },
    }


def measure_replay(steps: int, warmup: int, reference: str = "placo", support: str = "double",
                   block: int = 25) -> dict:
    """The states of one closed loop of ``support`` (our default QP applied), recorded, then
    replayed with no simulator step in between: ours, the reference's and computeAllTerms,
    each on a model of its own, interleaved in blocks of ``block`` states (warm caches; the
    order drawn afresh per block). Wall and thread CPU times."""
    states = record(support, steps + warmup).states
    robot = wbc.load_robot("talos", compiled_frames=COMPILED_FRAMES)
    qp = make_controller("qp")
    load = live(states)  # one set of task objects, as the closed loop keeps them
    mirror = _mirror_at(mirror_class(reference), wbc.load_robot("talos"), states[0])
    data = robot.model.createData()
    ok = np.zeros(len(states), bool)

    def ours(i, live_objects):  # the state's references loaded by load(i), untimed (as in a loop)
        q, v, _ = states[i]
        robot.update(q, v)
        qp.compute(robot, *live_objects)

    def theirs(i):
        q, v, (contacts, tasks) = states[i]
        mirror.step(q, v, contacts, tasks)
        ok[i] = mirror.ok

    def cat(i):
        pin.computeAllTerms(robot.model, data, states[i][0], states[i][1])

    t = interleave({"wbc": ours, reference: theirs, "cat": cat}, len(states), block, prepare={"wbc": load})
    out = {"task": SUPPORTS[support][0], "support": support, "steps": len(states) - warmup, "block": block}
    for k, clock in enumerate(("wall", "cpu")):
        out[clock] = _versus(reference, *(t[n][warmup:, k] for n in ("wbc", reference, "cat")))
    out[f"{reference}_ok_steps"] = int(np.count_nonzero(ok[warmup:]))
    return out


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
        mirror.step(q, v, contacts, tasks)
        ok += bool(mirror.ok and cmd.ok)
        dtau = max(dtau, float(np.max(np.abs(cmd.tau - mirror.tau))))
        dwrench = max(dwrench, max(float(np.max(np.abs(a - b))) for a, b in zip(cmd.wrenches, mirror.wrenches(),
                                                                                  strict=True)))
        dcom = max(dcom, float(np.linalg.norm(robot.Jcom @ (cmd.qdd - mirror.qdd))))
    return {"options": options or {}, "states": len(states), "both_ok": ok, "tau_max_abs_diff_Nm": dtau,
            "wrench_max_abs_diff": dwrench, "com_acceleration_diff_m_s2": dcom}


def measure_closed_loop(controller: str, steps: int, warmup: int, options: dict | None = None,
                        support: str = "double") -> dict:
    """``controller`` applied in its own run of ``support``: its step as the log records it
    (ours: update + build + solve; the reference's: its compute, which does its own model
    update) over the support's counted steps."""
    cfg = _config(support, controller, steps, warmup, options)
    # ours on the compiled frame path (the behaviour puts the controller's robot on it)
    res = run(cfg, behaviour_cls=_behaviour(cfg.task, COMPILED_FRAMES and controller == "qp"))
    log = res.log
    keep = log.t >= SUPPORTS[support][1] - 1e-9
    if support == "single":
        keep &= ~log.planned["foot_right"]
    keep = np.flatnonzero(keep)[warmup:]
    step = log.time_build + log.time_solve
    if controller == "qp":
        step = step + log.time_update
    return {"task": cfg.task, "support": support, "success": bool(res.outcome.success),
            "failure": res.outcome.failure, "controller_failures": int(res.controller_failures),
            "metrics": res.outcome.metrics, "step": stats(step[keep])}


def _settings(reference: str) -> dict:
    common = {"friction_margin": FRICTION_MARGIN, "torque_limits": True}
    if reference == "placo":
        return {"torque_cost": REGULARISATION, "contacts": "unilateral planar, hard frame tasks", **common}
    return {"force_regularisation": REGULARISATION,
            "force_reference": "our reference split of the weight (wbc.controllers.base.reference_split)",
            "contacts": "Contact6d, four corner forces, motion at priority 0", "solver": "SolverHQuadProgFast",
            **common}


def _line(label: str, ref: str, r: dict) -> str:
    a, b, q = r["wbc_step"], r[f"{ref}_step"], r[f"ratio_wbc_over_{ref}"]
    return (f"wbc median {a['median_us']:.1f} µs p99 {a['p99_us']:.1f} | {label} median {b['median_us']:.1f} µs "
            f"p99 {b['p99_us']:.1f} | ratio of medians {q['of_medians']:.2f} (step by step: median {q['median']:.2f}"
            f" p99 {q['p99']:.2f}; bound {r['target_ratio']}) | computeAllTerms "
            f"{r['pinocchio_computeAllTerms']['median_us']:.1f} µs")


def measure_support(ref: str, support: str, steps: int, warmup: int) -> dict:
    """Same states, replay and both closed loops of one support, printed as they finish."""
    label = {"placo": "PlaCo", "tsid": "TSID"}[ref]
    t0 = time.time()
    same = measure_same_states(steps, warmup, ref, support)
    print(f"{support} support, same states ({same['task']}, {same['steps']} steps, {time.time() - t0:.0f} s): "
          f"{_line(label, ref, same)} | torque difference median "
          f"{same['agreement']['tau_max_abs_diff_Nm']['median']:.2f} N·m, CoM acceleration difference max "
          f"{same['agreement']['com_acceleration_diff_m_s2']['max']:.2e} m/s², both ok {same['both_ok_steps']}")
    t0 = time.time()
    replay = measure_replay(steps, warmup, ref, support)
    for clock in ("wall", "cpu"):
        print(f"{support} support, replay ({replay['steps']} states, blocks of {replay['block']}, {clock} clock, "
              f"{time.time() - t0:.0f} s): {_line(label, ref, replay[clock])}")
    loops = {}
    for name, ctrl, options in (("wbc", "qp", None), (ref, "bench-reference", {"reference": ref})):
        t0 = time.time()
        loops[name] = out = measure_closed_loop(ctrl, steps, warmup, options, support)
        print(f"{support} support, closed loop {name:5s}: step median {out['step']['median_us']:.1f} µs p99 "
              f"{out['step']['p99_us']:.1f} | success {out['success']} ({time.time() - t0:.0f} s)")
    loops["ratio_of_medians_wbc_over_reference"] = loops["wbc"]["step"]["median_us"] / loops[ref]["step"]["median_us"]
    return {"same_states": same, "replay": replay, "closed_loop": loops}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--reference", choices=sorted(MIRRORS), default="placo",
                    help="the controller measured beside ours (default: placo)")
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--warmup", type=int, default=200)
    ap.add_argument("--supports", default="double,single", help="comma list of: " + ", ".join(SUPPORTS))
    ap.add_argument("--agreement-steps", type=int, default=1000,
                    help="closed-loop steps (at most --steps) whose every 10th state checks the agreement (0: skip)")
    ap.add_argument("--out", type=Path, default=None,
                    help="output JSON (default: benchmarks/results/reference_step.json for PlaCo, "
                         "reference_step_tsid.json for TSID)")
    args = ap.parse_args()
    ref = args.reference
    out_path = args.out or OUTPUTS[ref]
    supports = args.supports.split(",")
    try:
        _IMPORTS[ref]()
        for s in supports:
            _config(s, "qp", 1, 0)
    except ConfigError as exc:
        print(f"bench_reference: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    load0 = load_average()
    parts = {s: measure_support(ref, s, args.steps, args.warmup) for s in supports}
    agreement = {}
    if args.agreement_steps > 0:
        n = min(args.steps, args.agreement_steps)
        agreement = {"default": measure_agreement(n, ref), "split": measure_agreement(n, ref, SPLIT)}
    for k, a in agreement.items():
        print(f"agreement with our QP ({k}, {a['states']} states): torques within {a['tau_max_abs_diff_Nm']:.2f} N·m, "
              f"wrenches within {a['wrench_max_abs_diff']:.2f}, CoM accelerations within "
              f"{a['com_acceleration_diff_m_s2']:.2e} m/s², both ok {a['both_ok']}")
    label = {"placo": "PlaCo", "tsid": "TSID"}[ref]
    doc = {
        "benchmark": f"the QP controller's step beside {label}'s on the same problem (stand: double support; "
                     "one_foot after the break: single support; Talos, MuJoCo 1 kHz)",
        "reference": ref,
        "steps": args.steps, "warmup": args.warmup, "target_us": TARGET_US, "target_ratio": TARGET_RATIO[ref],
        f"{ref}_settings": _settings(ref),
        **parts, "agreement": agreement,
        "machine": machine(load0, **{ref: _version(ref)}),
    }
    write_json(out_path, doc)


if __name__ == "__main__":
    main()
