"""Rewrite the README's results section from a ``wbc bench`` output folder.

    python benchmarks/update_readme.py [benchmarks/results/quick]

The section lies between the ``<!-- results:start -->`` and ``<!-- results:end -->`` markers.
"""

from __future__ import annotations

import argparse
import glob
import json
import os

from wbc.bench import read_table
from wbc.report import largest_push, push_recovery, rtf_section, summary_table

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
START, END = "<!-- results:start -->", "<!-- results:end -->"


def section(out: str) -> str:
    rel = os.path.relpath(out, ROOT)
    rows = read_table(os.path.join(out, "results.csv"))
    if not rows:
        raise SystemExit(f"update_readme: {out}/results.csv has no rows: nothing to report")
    with open(os.path.join(out, "settings.json")) as fh:
        settings = json.load(fh)
    cmds = settings.get("commands") or [settings.get("command", "")]
    made = []  # the commands in order, a repeated one once with its count
    for c in cmds:
        if made and made[-1][0] == c:
            made[-1][1] += 1
        else:
            made.append([c, 1])
    made_by = "; then ".join(f"`{c}`" + (f" ({k} times)" if k > 1 else "") for c, k in made)
    curve = push_recovery(rows)
    pushes = ", ".join(f"{c} {largest_push(v):g} N" for c, v in sorted(curve.items()))
    n_ok = sum(r["success"] == "True" for r in rows)
    wall = sum(float(r["wall_time_s"] or 0) for r in rows)
    rtf = "\n".join(rtf_section(rows, heading="###"))
    strips = sorted(os.path.basename(p) for p in glob.glob(os.path.join(out, "plots", "filmstrip_*.png")))
    films = "".join(f"\n![{n[len('filmstrip_'):-4]}: key frames with each controller]({rel}/plots/{n})" for n in strips)
    return f"""{START}
## Results (`--quick`, this machine)

Made by {made_by}: {len(rows)} runs, {n_ok} succeeded
({wall:.0f} s of run time over {settings.get("workers")} workers). Full report:
[{rel}/report.md]({rel}/report.md). Every number is measured from MuJoCo (true contact wrenches
and placements). `analytic_plain` is the paper's controller without reaction-force control
(35)-(40) and without the internal-force choice: the baseline that shows what those recover.
Largest push survived (stand, 0.1 s lateral push on the torso): {pushes}.

{summary_table(rows)}

{rtf}
![success against push size]({rel}/plots/push_recovery.png)
![contact forces, friction ratio and CoP against their bounds]({rel}/plots/contact_forces.png){films}

Step times are wall-clock Python times of one control step (model update + build + solve) on a
shared, noisy machine: compare ratios within the table. The per-part splits are in
`benchmarks/results/analytic_step.json` and `qp_step.json` (with the QP variants timed on the
same states), the solver comparisons in `solvers_eliminated.json` (the default problem form)
and `solvers.json` (equalities kept), the full behaviour runs in `behaviours.json`, and the
steps of PlaCo and TSID beside ours on the same problem in `reference_step.json` and
`reference_step_tsid.json` (`benchmarks/bench_reference.py`, each reference in an environment of
its own: `pip install -e ".[reference]"` for PlaCo, which pins pinocchio 3.8.0;
`python benchmarks/build_tsid.py` for TSID, built from source against pinocchio 4.1.0), the step
against the model's size and a custom task's cost in `scaling.json`
(`benchmarks/bench_scaling.py`), and each behaviour's real-time factor, both controllers, in
`loop.json` (`benchmarks/bench_loop.py`).
{END}"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("out", nargs="?", default=os.path.join(ROOT, "benchmarks", "results", "quick"),
                    help="a `wbc bench` output folder (default: benchmarks/results/quick)")
    out = ap.parse_args().out
    for need in ("settings.json", "results.csv"):
        if not os.path.isfile(os.path.join(out, need)):
            ap.error(f"{out!r} is not a `wbc bench` output folder (it has no {need})")
    path = os.path.join(ROOT, "README.md")
    text = open(path).read()
    if START in text:
        head, rest = text.split(START, 1)
        tail = rest.split(END, 1)[1]
    else:  # first time: the section goes before "## Using it"
        head, tail = text.split("## Results", 1)[0], "\n\n## Using it" + text.split("## Using it", 1)[1]
    new = head + section(out) + tail  # all of it before the file is touched: a failure leaves it whole
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        fh.write(new)
    os.replace(tmp, path)
    print(f"updated {path}")


if __name__ == "__main__":
    main()
