"""Where a HalfCheetah off-policy run's training episodes turned the cheetah onto its back, and
what the run's particles made of those states.

    .venv-interop/bin/python scripts/halfcheetah-flips.py RUN_DIR [--from STEPS] [CHECKPOINT ...]

RUN_DIR holds replay.bin (a cell's own while it runs, or rebuilt by `zoo buffer unpack --run DIR`
from a committed pack). HalfCheetah never terminates, so the buffer is whole 1000-step episodes
of 18 observation values (the env's 17 and the absorbing indicator, always 0 here): the second
value is the root's pitch, and past 90 degrees (|pitch| > pi/2) the cheetah is counted as on its
back; it prints how many episodes of the whole pack tipped past 90 degrees and were back under it
at their last step, and how many went over (past 2.5 rad) and whether any of those came back. Prints each episode after
--from (default 100 000 steps) that went past 90 degrees, its env return and the share of its steps on its back; then, under each CHECKPOINT, the
predictive reward of the replayed pairs from --from on, upright against on its back, with the
particles' spread (their standard deviation, 0 at K = 1) and the expert's pairs for scale.
Needs numpy and safetensors.
"""

import argparse
import importlib.util
import json
from pathlib import Path

import numpy as np
from safetensors import safe_open
from safetensors.numpy import load_file

OBS, ACT, EPISODE = 17, 6, 1000
WIDTH = OBS + 1
RECORD = 2 * WIDTH + ACT + 2
PITCH = 1
# Past this pitch (143 degrees) no episode in the packs read came back: the cheetah is over.
OVER = 2.5
DEMOS = Path(__file__).resolve().parent.parent / "checkpoints/experts/halfcheetah-demos.safetensors"

# The particles' forward pass is the one offpolicy-replay-rewards.py writes out.
_spec = importlib.util.spec_from_file_location("replay_rewards", Path(__file__).with_name("offpolicy-replay-rewards.py"))
replay_rewards = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(replay_rewards)


def per_particle_reward(checkpoint, x):
    """Every particle's reward of the rows of x, [K, rows], in the run's own form."""
    with safe_open(checkpoint, "np") as f:
        form = json.loads(f.metadata()["config"]).get("reward", "logit")
    logits = replay_rewards.particle_logits(checkpoint, x)
    return logits if form == "logit" else np.logaddexp(0.0, logits)


def env_steps(checkpoint):
    with safe_open(checkpoint, "np") as f:
        return int(f.metadata()["env_steps"])


def main():
    p = argparse.ArgumentParser()
    p.add_argument("run")
    p.add_argument("checkpoints", nargs="*")
    p.add_argument("--from", dest="start", type=int, default=100_000)
    p.add_argument("--demos", default=str(DEMOS))
    args = p.parse_args()

    r = np.fromfile(f"{args.run}/replay.bin", dtype="<f4").reshape(-1, RECORD).astype(np.float64)
    obs, act, env_reward = r[:, :WIDTH], r[:, WIDTH:WIDTH + ACT], r[:, WIDTH + ACT]
    if obs[:, OBS].any() or len(r) % EPISODE:
        raise SystemExit(f"{args.run}/replay.bin is not whole HalfCheetah episodes without absorbing rows")
    on_back = np.abs(obs[:, PITCH]) > np.pi / 2

    pitch = np.abs(obs[:, PITCH]).reshape(-1, EPISODE)
    tipped = pitch.max(1) > np.pi / 2
    over = pitch.max(1) > OVER
    righted = sum((pitch[e, np.argmax(pitch[e] > OVER):] < np.pi / 2).any() for e in np.where(over)[0])
    tipped_only = tipped & ~over
    furthest = np.degrees(pitch[tipped_only].max()) if tipped_only.any() else 0.0
    print(f"whole pack, {len(pitch)} episodes: {int(tipped_only.sum())} tipped past 90 degrees but not past {OVER} rad"
          f" (the furthest {furthest:.0f} degrees), {int((pitch[tipped_only, -1] < np.pi / 2).sum())} of them under 90"
          f" at their last step; {int(over.sum())} went past {OVER} rad, {righted} of them back under 90 later in the episode")

    episodes = [e for e in range(len(r) // EPISODE) if e * EPISODE >= args.start]
    flipped = 0
    print(f"| episode ending at | env return | steps on its back | first at step |")
    print("|---|---|---|---|")
    for e in episodes:
        s = slice(e * EPISODE, (e + 1) * EPISODE)
        if on_back[s].any():
            flipped += on_back[s].mean() > 0.5
            print(f"| {(e + 1) * EPISODE} | {env_reward[s].sum():.1f} | {on_back[s].mean():.2f}"
                  f" | {int(np.argmax(on_back[s]))} |")
    returns = env_reward[: len(r) // EPISODE * EPISODE].reshape(-1, EPISODE).sum(1)[episodes]
    backs = on_back.reshape(-1, EPISODE).mean(1)[episodes]
    print(f"{len(episodes)} episodes from {args.start}: {int((backs > 0).sum())} went past 90 degrees,"
          f" {flipped} spent over half their steps on its back; {int((returns < 1000).sum())} returned"
          f" under 1000, {int(((returns < 1000) & (backs > 0.5)).sum())} of them on its back")

    rows = np.arange(len(r)) >= args.start
    x = np.concatenate([obs[rows], act[rows]], 1)
    back = on_back[rows]
    demo = load_file(args.demos)
    expert = np.concatenate([demo["obs"], np.zeros((len(demo["obs"]), 1)), demo["actions"]], 1)
    for checkpoint in args.checkpoints:
        k = per_particle_reward(checkpoint, x)
        reward, spread = k.mean(0), k.std(0)
        upright_median = np.median(reward[~back])
        print(f"{checkpoint} (at {env_steps(checkpoint)} steps): predictive reward upright {reward[~back].mean():.3f} ({(~back).sum()} pairs),"
              f" on its back {reward[back].mean():.3f} ({back.sum()} pairs, p10 {np.percentile(reward[back], 10):.2f},"
              f" p90 {np.percentile(reward[back], 90):.2f}, {np.mean(reward[back] > upright_median):.2f} of them above"
              f" the upright median); expert pairs {per_particle_reward(checkpoint, expert).mean(0).mean():.3f};"
              f" particles' spread upright {spread[~back].mean():.3f}, on its back {spread[back].mean():.3f}")


if __name__ == "__main__":
    main()
