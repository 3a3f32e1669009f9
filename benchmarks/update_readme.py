"""Rewrite the README's results section from a ``wbc bench`` output folder.

    python benchmarks/update_readme.py [benchmarks/results/quick]

The section lies between the ``<!-- results:start -->`` and ``<!-- results:end -->`` markers.
"""

from __future__ import annotations

import json
import os
import sys

from wbc.bench import read_table
from wbc.report import largest_push, push_recovery, summary_table

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
START, END = "<!-- results:start -->", "<!-- results:end -->"


def section(out: str) -> str:
    rel = os.path.relpath(out, ROOT)
    rows = read_table(os.path.join(out, "results.csv"))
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
    return f"""{START}
## Results (`--quick`, this machine)

Made by {made_by}: {len(rows)} runs, {n_ok} succeeded
({wall:.0f} s of run time over {settings.get("workers")} workers). Full report:
[{rel}/report.md]({rel}/report.md). Every number is measured from MuJoCo (true contact wrenches
and placements). `analytic_plain` is the paper's controller without reaction-force control
(35)-(40) and without the internal-force choice: the baseline that shows what those recover.
Largest push survived (stand, 0.1 s lateral push on the torso): {pushes}.

{summary_table(rows)}

![success against push size]({rel}/plots/push_recovery.png)
![contact forces, friction ratio and CoP against their bounds]({rel}/plots/contact_forces.png)

Step times are wall-clock Python times of one control step (model update + build + solve) on a
shared, noisy machine: compare ratios within the table. The per-part splits are in
`benchmarks/results/analytic_step.json` and `qp_step.json` (with the QP variants timed on the
same states), the solver comparisons in `solvers_eliminated.json` (the default problem form)
and `solvers.json` (equalities kept), the full behaviour runs in `behaviours.json`.
{END}"""


def main() -> None:
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(ROOT, "benchmarks", "results", "quick")
    path = os.path.join(ROOT, "README.md")
    text = open(path).read()
    if START in text:
        head, rest = text.split(START, 1)
        tail = rest.split(END, 1)[1]
    else:  # first time: the section goes before "## Using it"
        head, tail = text.split("## Results", 1)[0], "\n\n## Using it" + text.split("## Using it", 1)[1]
    with open(path, "w") as fh:
        fh.write(head + section(out) + tail)
    print(f"updated {path}")


if __name__ == "__main__":
    main()
