#!/usr/bin/env python3
"""Writes checkpoints/README.md: every shipped imitation policy, with the run it came from, its
50-episode return (the run's own evaluation, and a re-evaluation on another seed) and ratio to
the expert, its size, and the commands that evaluate, serve and render it.

    python3 scripts/shelf-table.py [NEW_EVAL_SEED]     (standard library only; needs target/release/zoo)

Re-evaluates each checkpoint over 50 episodes from NEW_EVAL_SEED (default 20261216).
"""
import csv
import glob
import json
import os
import subprocess
import sys

import safetensors_file

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
TASKS = [("hopper", "Hopper-v5"), ("walker2d", "Walker2d-v5"), ("halfcheetah", "HalfCheetah-v5"), ("ant", "Ant-v5"), ("humanoid", "Humanoid-v5")]
ALGOS = ["bgail", "gail", "bgail-sac", "gail-sac"]
seed = sys.argv[1] if len(sys.argv) > 1 else "20261216"


def metadata(path):
    return safetensors_file.read_header(path).get("__metadata__", {})


def run_folder(task, cell, meta):
    """The folder of the run a checkpoint came from: the grid's cell, or one moved to a variant
    when the grid re-ran its task, told apart by the last deterministic return they recorded."""
    candidates = [f"results/{task}/{cell}"] + sorted(
        os.path.relpath(os.path.join(v, task, cell), ROOT)
        for v in glob.glob(os.path.join(ROOT, "results", "variants", "*"))
    )
    for run in candidates:
        metrics = os.path.join(ROOT, run, "metrics.csv")
        if not os.path.exists(os.path.join(ROOT, run, "eval.json")) or not os.path.exists(metrics):
            continue
        with open(metrics) as f:
            rows = list(csv.DictReader(f))
        if rows and rows[-1]["eval_return"] == f"{float(meta['eval_return']):.3f}":
            return run
    sys.exit(f"no evaluated run folder of {task}/{cell} ends at the checkpoint's eval_return {meta['eval_return']}")


rows = []
for task, env_id in TASKS:
    expert = json.load(open(os.path.join(ROOT, "results", task, "expert.json")))
    for algo in ALGOS:
        ckpt = os.path.join("checkpoints", f"{task}-{algo}.safetensors")
        if not os.path.exists(os.path.join(ROOT, ckpt)):
            continue
        meta = metadata(os.path.join(ROOT, ckpt))
        run = run_folder(task, f"{algo}-s{meta['seed']}", meta)
        recorded = json.load(open(os.path.join(ROOT, run, "eval.json")))
        out = subprocess.run([os.path.join(ROOT, "target/release/zoo"), "eval", "--checkpoint", ckpt, "--episodes", "50",
                              "--seed", seed, "--json"], cwd=ROOT, capture_output=True, text=True, check=True)
        again = json.loads(out.stdout.strip().splitlines()[-1])
        size = os.path.getsize(os.path.join(ROOT, ckpt)) / 1e6
        if algo.endswith("-sac"):
            protocol = "off-policy"
        elif json.loads(meta.get("config", "{}")).get("protocol", "figure2") == "figure2":
            protocol = "Figure 2"
        else:
            protocol = "Table 1"
        rows.append(
            f"| {env_id} | {algo} | {protocol}: [`{run}`]({os.path.relpath(os.path.join(ROOT, run), os.path.join(ROOT, 'checkpoints'))}), "
            f"{int(meta['env_steps']) / 1e6:.2f} M steps | {recorded['mean']:.2f} ± {recorded['std']:.2f} "
            f"({recorded['mean'] / expert['mean']:.2f}×) | {again['mean']:.2f} ± {again['std']:.2f} "
            f"({again['mean'] / expert['mean']:.2f}×) | {size:.1f} MB |"
        )
HEADER = """# Shipped models

Each on-policy imitation policy here is the median run of its task and algorithm under Figure 2's
protocol (the middle of 5 seeds, 3 on Ant, by the 50-episode evaluation at the end of the run),
and each off-policy `bgail-sac` one the middle of 3 at the off-policy grid's budget; all trained
from the 25 (Humanoid: 240) expert trajectories in `experts/`. Its run folder holds its learning
curve (`metrics.csv`) and the 50-episode evaluation it shipped with (`eval.json`); the
re-evaluation from another seed checks that the file still plays as recorded.
Ratios are to zoo's expert on the same 50-episode evaluation (`results/<task>/expert.json`).
The experts themselves are in `experts/<task>.safetensors`.

Made by `python3 scripts/shelf-table.py`, which re-evaluates every checkpoint.

"""

COMMANDS = """
Every model is used the same way (its name is the file's, without `.safetensors`); for example
Hopper's BGAIL:

```sh
zoo eval --checkpoint checkpoints/hopper-bgail.safetensors --episodes 50       # 50 deterministic episodes
zoo serve                                                                      # serves every model here: GET /models, POST /act, POST /cost
curl -s localhost:8080/act -d '{"model": "hopper-bgail", "obs": [[1.25, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]], "deterministic": true}'
zoo render --checkpoint checkpoints/hopper-bgail.safetensors --out hopper.gif  # MuJoCo's renderer, headless (EGL)
```

The request and response shapes are in [docs/http.md](../docs/http.md).
"""

table = [f"| task | algorithm | protocol and run | 50 episodes (its run's evaluation) | 50 episodes from seed {seed} | size |",
         "|---|---|---|---|---|---|"] + rows
with open(os.path.join(ROOT, "checkpoints", "README.md"), "w") as f:
    f.write(HEADER + "\n".join(table) + "\n" + COMMANDS)
print(f"checkpoints/README.md: {len(rows)} models")
