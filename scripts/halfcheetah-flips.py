"""Where a HalfCheetah off-policy run's training episodes turned the cheetah onto its back, and
what the run's particles made of those states.

    .venv-interop/bin/python scripts/halfcheetah-flips.py RUN_DIR [--from STEPS] [CHECKPOINT ...]

RUN_DIR holds replay.bin (a cell's own while it runs, or rebuilt by `zoo buffer unpack --run DIR`
from a committed pack). HalfCheetah never terminates, so the buffer is whole 1000-step episodes
without absorbing rows. The observation's second value is the root's pitch; past 90 degrees
(|pitch| > pi/2) the cheetah is counted as on its back. Prints, over the whole pack, how many
episodes tipped past 90 degrees and were back under it at their last step, and how many went
over (past 2.5 rad) and whether any of those came back; then each episode after --from (default
100 000 steps) that went past 90 degrees, with its env return and the share of its steps on its
back; then, under each CHECKPOINT, the predictive reward of the replayed pairs from --from on,
upright against on its back, with the particles' spread (their standard deviation, 0 at K = 1)
and the expert's pairs for scale. Needs numpy and safetensors.
"""

import argparse
import importlib.util
import json
from pathlib import Path

import numpy as np
from safetensors import safe_open
from safetensors.numpy import load_file

OBS, ACT, EPISODE = 17, 6, 1000
PITCH = 1
# Past this pitch (143 degrees) no episode in the packs read came back: the cheetah is over.
OVER = 2.5
DEMOS = Path(__file__).resolve().parent.parent / "checkpoints/experts/halfcheetah-demos.safetensors"

# The replay reader and the particles' forward pass are offpolicy-replay-rewards.py's.
_spec = importlib.util.spec_from_file_location("replay_rewards", Path(__file__).with_name("offpolicy-replay-rewards.py"))
replay_rewards = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(replay_rewards)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("run")
    p.add_argument("checkpoints", nargs="*")
    p.add_argument("--from", dest="start", type=int, default=100_000)
    p.add_argument("--demos", default=str(DEMOS))
    args = p.parse_args()

    obs, act, env_reward, _ = replay_rewards.read_replay(args.run, OBS, ACT)
    if obs[:, OBS].any() or len(obs) % EPISODE:
        raise SystemExit(f"{args.run}/replay.bin is not whole HalfCheetah episodes without absorbing rows")
    pitch = np.abs(obs[:, PITCH]).reshape(-1, EPISODE)
    on_back = pitch > np.pi / 2

    tipped = on_back.any(1)
    over = pitch.max(1) > OVER
    righted = sum((pitch[e, np.argmax(pitch[e] > OVER):] < np.pi / 2).any() for e in np.where(over)[0])
    tipped_only = tipped & ~over
    furthest = np.degrees(pitch[tipped_only].max()) if tipped_only.any() else 0.0
    print(f"whole pack, {len(pitch)} episodes: {int(tipped_only.sum())} tipped past 90 degrees but not past {OVER} rad"
          f" (the furthest {furthest:.0f} degrees), {int((pitch[tipped_only, -1] < np.pi / 2).sum())} of them under 90"
          f" at their last step; {int(over.sum())} went past {OVER} rad, {righted} of them back under 90 later in the episode")

    late = np.arange(len(pitch)) * EPISODE >= args.start
    returns = env_reward.reshape(-1, EPISODE).sum(1)
    backs = on_back.mean(1)
    print("| episode ending at | env return | steps on its back | first at step |")
    print("|---|---|---|---|")
    for e in np.where(late & tipped)[0]:
        print(f"| {(e + 1) * EPISODE} | {returns[e]:.1f} | {backs[e]:.2f} | {int(np.argmax(on_back[e]))} |")
    low = late & (returns < 1000)
    print(f"{int(late.sum())} episodes from {args.start}: {int((late & tipped).sum())} went past 90 degrees,"
          f" {int((late & (backs > 0.5)).sum())} spent over half their steps on its back; {int(low.sum())} returned"
          f" under 1000, {int((low & (backs > 0.5)).sum())} of them on its back")

    rows = np.arange(len(obs)) >= args.start
    x = np.concatenate([obs[rows], act[rows]], 1)
    back = on_back.reshape(-1)[rows]
    demo = load_file(args.demos)
    expert = np.concatenate([demo["obs"], np.zeros((len(demo["obs"]), 1)), demo["actions"]], 1)
    for checkpoint in args.checkpoints:
        with safe_open(checkpoint, "np") as f:
            meta = f.metadata()
        form = json.loads(meta["config"]).get("reward", "logit")
        k = replay_rewards.reward_of_logits(replay_rewards.particle_logits(checkpoint, x), form)
        expert_reward = replay_rewards.reward_of_logits(replay_rewards.particle_logits(checkpoint, expert), form)
        reward, spread = k.mean(0), k.std(0)
        upright_median = np.median(reward[~back])
        print(f"{checkpoint} (at {meta['env_steps']} steps): predictive reward upright {reward[~back].mean():.3f}"
              f" ({(~back).sum()} pairs), on its back {reward[back].mean():.3f} ({back.sum()} pairs,"
              f" p10 {np.percentile(reward[back], 10):.2f}, p90 {np.percentile(reward[back], 90):.2f},"
              f" {np.mean(reward[back] > upright_median):.2f} of them above the upright median);"
              f" expert pairs {expert_reward.mean(0).mean():.3f};"
              f" particles' spread upright {spread[~back].mean():.3f}, on its back {spread[back].mean():.3f}")

if __name__ == "__main__":
    main()
