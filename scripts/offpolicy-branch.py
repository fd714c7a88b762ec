#!/usr/bin/env python3
"""Branches an off-policy run at one of its checkpoints, with some SAC settings changed.

    scripts/offpolicy-branch.py RUN_DIR CHECKPOINT OUT_DIR [sac.KEY=VALUE ...]

e.g. `scripts/offpolicy-branch.py results/variants/offpolicy-1dbaf3f/hopper/bgail-sac-s1 ckpt-250 /tmp/branch sac.critic_lr=3e-4`.
OUT_DIR gets the checkpoint as `last.safetensors` (its tensors byte for byte, its recorded
config edited), the run's `replay.bin` and `metrics.csv`; `zoo train --resume --out OUT_DIR`
then continues it from the checkpoint's step, cutting the replay file and the metrics back to it.
With no KEY=VALUE the branch replays the original run bit for bit, which is the control.

It answers "what if this setting had been different from here on", on the run's own state:
the Adam moments, replay buffer and particles are the run's, and only the setting changes.
"""
import json
import shutil
import sys
from pathlib import Path

import safetensors_file


def main() -> None:
    if len(sys.argv) < 4:
        sys.exit(__doc__)
    run, ckpt, out = Path(sys.argv[1]), sys.argv[2], Path(sys.argv[3])
    source = run / (ckpt if ckpt.endswith(".safetensors") else f"{ckpt}.safetensors")
    if out.exists() and any(out.iterdir()):
        sys.exit(f"{out} is not empty: pick a new folder for the branch")
    header, body = safetensors_file.read(source)
    meta = header["__metadata__"]
    config = json.loads(meta["config"])
    for change in sys.argv[4:]:
        key, _, value = change.partition("=")
        section, _, name = key.partition(".")
        if section != "sac" or name not in config["sac"]:
            sys.exit(f"{key}: only sac.<setting> can change, one of {sorted(config['sac'])}")
        old = config["sac"][name]
        config["sac"][name] = type(old)(json.loads(value))
        print(f"{key}: {old} -> {config['sac'][name]}")
    meta["config"] = json.dumps(config, separators=(",", ":"))
    meta["sac"] = json.dumps(config["sac"], separators=(",", ":"))
    out.mkdir(parents=True, exist_ok=True)
    safetensors_file.write(out / "last.safetensors", header, body)
    for name in ["replay.bin", "metrics.csv"]:
        shutil.copyfile(run / name, out / name)
    print(f"{out}: branched from {source} at {meta['env_steps']} env steps")


if __name__ == "__main__":
    main()
