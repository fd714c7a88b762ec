"""What the two grids have left to run, projected from what their cells took so far.

    python3 scripts/grid-left.py [--bench TASK=SECONDS ...]

Reads results/ (each cell's metrics.csv and eval.json) and prints, per grid, every cell not yet
finished with its projected hours, and the totals. A running cell is projected at the pace of
its last 10% of rows (wall_s counts only the time it ran, across resumes); a cell not started at
the mean pace of the finished cells of its task and algorithm, or failing those at the recent
pace of a running one. Where a task has neither:
- Table 1: its BGAIL's pace times the algorithm's ratio to BGAIL in Figure 2's cells of the same
  task (the same nets and env, 1000 or 5000 pairs an iteration);
- off-policy: the pace of the last task with finished cells, times the ratio of the two tasks'
  `zoo bench offpolicy --steps 1000` CPU-seconds, which --bench gives (TASK=SECONDS, both tasks).

The plan is the grid scripts' own (scripts/table1-grid.sh, scripts/offpolicy-grid.sh); keep the
two in step. Both grids run one cell at a time side by side; when one ends, the other is taken to
run two at a time.
"""

import argparse
import csv
import functools
import statistics
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "results"
SMALL = ["hopper", "walker2d", "halfcheetah", "ant"]

# (task, algorithm, seeds, units): units are iterations in Table 1 and env steps off-policy.
TABLE1 = [(t, a, 5 if a != "gail-vanilla" else 3, 501) for t in SMALL for a in ("bgail", "gail", "gail-vanilla")]
TABLE1 += [("humanoid", a, 1, 1501) for a in ("bgail", "gail", "gail-vanilla")]


def offpolicy_plan():
    plan = []
    for task in ["hopper", "halfcheetah", "walker2d", "ant", "humanoid"]:
        preset = tomllib.loads((ROOT / f"models/{task}.toml").read_text())
        for algo in ("bgail-sac", "gail-sac"):
            plan.append((task, algo, 1 if task == "humanoid" else 3, preset[algo]["total_steps"]))
    return plan


@functools.cache
def rows(cell):
    with open(cell / "metrics.csv") as f:
        return tuple(csv.DictReader(f))


def seed_cells(task_dir, algo):
    """The cells of `algo` in a task's folder, `<algo>-s<seed>` (not `gail-sac-s0` for `gail`)."""
    return sorted(c for c in task_dir.glob(f"{algo}-s*") if c.name[len(algo) + 2:].isdigit())


def pace(cell, unit, recent):
    """Seconds per unit (a metrics.csv column: iteration or env_steps), over the whole run or over
    its last tenth of rows."""
    r = rows(cell)
    b = r[-1]
    if not recent:
        return float(b["wall_s"]) / int(b[unit])
    a = r[-max(2, len(r) // 10)]
    return (float(b["wall_s"]) - float(a["wall_s"])) / (int(b[unit]) - int(a[unit]))


def finished_paces(task_dir, algo, unit):
    return [pace(c, unit, False) for c in seed_cells(task_dir, algo) if (c / "eval.json").exists()]


def running_pace(task_dir, algo, unit):
    """The recent pace of a running cell of this task and algorithm, if one has rows."""
    for c in seed_cells(task_dir, algo):
        if not (c / "eval.json").exists() and (c / "metrics.csv").exists() and len(rows(c)) >= 20:
            return pace(c, unit, True)
    return None


def figure2_ratio(task, algo):
    """Wall per env step of Figure 2's `algo` cells on `task` over that of its BGAIL cells."""
    per_step = lambda a: statistics.mean(finished_paces(RESULTS / task, a, "env_steps"))
    return per_step(algo) / per_step("bgail")


def project(unit, plan, base, bench):
    left, last_known = [], {}
    for task, algo, seeds, units in plan:
        known = finished_paces(base / task, algo, unit)
        if known:
            last_known[algo] = (task, statistics.mean(known))
        for seed in range(seeds):
            cell = base / task / f"{algo}-s{seed}"
            if (cell / "eval.json").exists():
                continue
            done = int(rows(cell)[-1][unit]) if (cell / "metrics.csv").exists() else 0
            if done:
                p, how = pace(cell, unit, True), f"running, {done} of {units} done, at its recent pace"
            elif known:
                p, how = statistics.mean(known), f"at the mean of {len(known)} finished"
            elif running := running_pace(base / task, algo, unit):
                p, how = running, f"at the recent pace of its running {algo} seed"
            elif unit == "iteration":
                bgail = finished_paces(base / task, "bgail", unit) or [pace(base / task / "bgail-s0", unit, False)]
                ratio = figure2_ratio(task, algo)
                p, how = statistics.mean(bgail) * ratio, f"BGAIL's pace x {ratio:.2f} (Figure 2's {algo} / bgail on {task})"
            else:
                src, src_pace = last_known[algo]
                if task not in bench or src not in bench:
                    raise SystemExit(f"{task}'s {algo} has no finished cell: give --bench {task}=S --bench {src}=S"
                                     " (zoo bench offpolicy --env TASK --steps 1000, CPU-seconds per 1000 steps)")
                p = src_pace * bench[task] / bench[src]
                how = f"{src}'s {algo} pace x {bench[task] / bench[src]:.2f} (bench)"
            hours = p * (units - done) / 3600
            left.append((f"{task}/{algo}-s{seed}", hours, how))
    return left


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bench", action="append", default=[], help="TASK=CPU-seconds per 1000 off-policy steps")
    args = ap.parse_args()
    bench = {k: float(v) for k, v in (b.split("=") for b in args.bench)}
    totals = {}
    for name, unit, plan, base in [("Table 1", "iteration", TABLE1, RESULTS / "table1"),
                                   ("Off-policy", "env_steps", offpolicy_plan(), RESULTS)]:
        left = project(unit, plan, base, bench)
        totals[name] = sum(h for _, h, _ in left)
        print(f"## {name}: {len(left)} cells left, {totals[name]:.1f} cell-hours")
        for cell, hours, how in left:
            print(f"- {cell}: {hours:.1f} h ({how})")
    t, o = totals["Table 1"], totals["Off-policy"]
    side_by_side = min(t, o) + abs(t - o) / 2
    print(f"In all {t + o:.1f} cell-hours; about {side_by_side:.1f} h of wall with one cell of each grid side by side"
          " and two of whichever grid is left once the other is done")


if __name__ == "__main__":
    main()
