"""What an off-policy run's particles and critics made of its own replay buffer: the predictive
reward of the transitions (the run's own form: the logit (1/K) sum_k l_k, or the negated cost
(1/K) sum_k softplus(l_k)) pushed in windows of env steps, under a checkpoint's particles, beside
the checkpoint's critics' value of the same pairs (their min Q(s, a)), the falls and the env's own
reward in each window, and the particles' logit at the absorbing state and on the expert's
pairs, and the critics' value of the absorbing state beside the one its reward implies,
r(s_a) / (1 - gamma). For reading a collapse in a learning curve: a reward that rose where the
return fell is the discriminator being fooled; a reward that fell with it leaves the critics,
and critics that valued the collapse's pairs above the run's good ones, under a checkpoint from
before the agent went there, were extrapolating.

    .venv-interop/bin/python scripts/offpolicy-replay-rewards.py RUN_DIR CHECKPOINT DEMOS [FROM:TO ...]

RUN_DIR holds replay.bin (the cell's own, kept beside its checkpoints while it runs, not
committed); CHECKPOINT is one of the run's checkpoints; windows are in thousands of env steps
(default: 50k windows). Needs numpy and safetensors. It re-implements the particles' forward
pass (normalise and clip at 5, then tanh layers, weights stored [out, in]); the mean sigma it
prints on the expert's pairs should be near the run's metrics.csv expert_accuracy there.
"""

import json
import sys

import numpy as np
from safetensors import safe_open
from safetensors.numpy import load_file

CLIP = 5.0


def particle_logits(path, x):
    """Every particle's logit of the rows of x, [K, rows]."""
    tensors = load_file(path)
    with safe_open(path, "np") as f:
        config = json.loads(f.metadata()["config"])
    disc = config["disc"]
    mean, var = tensors["disc_norm.mean"], tensors["disc_norm.var"]
    if disc.get("norm_floor", "epsilon") == "epsilon":
        std = np.sqrt(var + 1e-8)
    else:
        std = np.sqrt(np.maximum(var, 1e-2))
    z = np.clip((x - mean) / std, -CLIP, CLIP)
    return np.array([mlp(tensors, f"disc.{k}", z, np.tanh)[:, 0] for k in range(disc["particles"])])


def reward_of_logits(logits, form):
    """Each particle's reward from its logits, in the run's form ("logit": the logit itself; else
    the cost's negation, softplus(l) = -log(1 - D))."""
    return logits if form == "logit" else np.logaddexp(0.0, logits)


def read_replay(run, obs_dim, act_dim):
    """RUN/replay.bin as (obs, actions, env reward, next obs), float64; observations carry the
    absorbing indicator after the env's obs_dim values (src/rl/replay.rs's record layout)."""
    width = obs_dim + 1
    record = 2 * width + act_dim + 2
    r = np.fromfile(f"{run}/replay.bin", dtype=np.float32).reshape(-1, record).astype(np.float64)
    return (r[:, :width], r[:, width:width + act_dim], r[:, width + act_dim],
            r[:, width + act_dim + 1:2 * width + act_dim + 1])


def mlp(tensors, name, x, activation):
    """Net `name` (layers `name.l<i>`, weights stored [out, in], `activation` between them) on
    the rows of x."""
    layers = sum(1 for k in tensors if k.startswith(f"{name}.l") and k.endswith(".weight"))
    h = x
    for i in range(layers):
        h = h @ tensors[f"{name}.l{i}.weight"].T + tensors[f"{name}.l{i}.bias"]
        if i < layers - 1:
            h = activation(h)
    return h


def relu(x):
    return np.maximum(x, 0.0)


def critics_min(tensors, obs, act):
    """The twin critics' min Q(s, a) of the rows (observations with their absorbing indicator)."""
    x = np.concatenate([obs, act], 1)
    return np.minimum(*(mlp(tensors, f"sac.q{i}", x, relu)[:, 0] for i in range(2)))


def absorbing_values(tensors, absorbing, act_dim, reward, gamma):
    """The critics' min Q(s_a, a) at the zero action, at the actor's squashed mean and over
    uniform actions, against reward / (1 - gamma), from a checkpoint's tensors."""
    q = lambda a: critics_min(tensors, np.repeat(absorbing, len(a), 0), a)
    mode = np.tanh(mlp(tensors, "sac.actor", absorbing, relu)[:, :act_dim])
    uniform = np.random.default_rng(0).uniform(-1, 1, (2000, act_dim))
    print(f"critics at the absorbing state: Q(s_a, 0) {q(np.zeros((1, act_dim)))[0]:+.1f},"
          f" Q(s_a, actor's mean {np.round(mode[0], 3).tolist()}) {q(mode)[0]:+.1f},"
          f" mean over uniform actions {q(uniform).mean():+.1f};"
          f" its reward implies {reward / (1 - gamma):+.1f}")


def main():
    run, checkpoint, demos = sys.argv[1:4]
    demo = load_file(demos)
    obs_dim, act_dim = demo["obs"].shape[1], demo["actions"].shape[1]
    width = obs_dim + 1  # the absorbing indicator
    obs, act, env_reward, nxt = read_replay(run, obs_dim, act_dim)
    with safe_open(checkpoint, "np") as f:
        config = json.loads(f.metadata()["config"])
    form = config.get("reward", "logit")
    # Each particle's reward, then their mean, as the loop forms it.
    reward = reward_of_logits(particle_logits(checkpoint, np.concatenate([obs, act], 1)), form).mean(0)

    expert = np.concatenate([demo["obs"], np.zeros((len(demo["obs"]), 1)), demo["actions"]], 1)
    le = particle_logits(checkpoint, expert)
    absorbing = np.zeros((1, width + act_dim))
    absorbing[0, obs_dim] = 1.0
    la = particle_logits(checkpoint, absorbing)[:, 0]
    print(f"{checkpoint}: expert pairs' mean logit {le.mean():+.3f} (mean sigma {(1 / (1 + np.exp(-le))).mean():.3f}),"
          f" absorbing state's logit {la.mean():+.2f} (particles {np.round(la, 2).tolist()})")
    tensors = load_file(checkpoint)
    absorbing_values(tensors, absorbing[:, :width], act_dim, reward_of_logits(la, form).mean(), config["sac"]["gamma"])

    # Rows are pushes, not env steps: each fall pushes one extra (absorbing) transition.
    step_of_row = np.cumsum(obs[:, obs_dim] == 0)
    windows = [tuple(float(v) * 1000 for v in w.split(":")) for w in sys.argv[4:]]
    if not windows:
        windows = [(a, a + 50_000) for a in range(0, int(step_of_row[-1]), 50_000)]
    print(f"| env steps | {form} reward, live pairs (p10, p90) | critics' min Q(s, a) | falls | env reward per step |")
    print("|---|---|---|---|---|")
    for a, b in windows:
        rows = (step_of_row > a) & (step_of_row <= b)
        live = rows & (obs[:, obs_dim] == 0)
        if not live.any():
            print(f"| {a / 1000:.0f}k-{b / 1000:.0f}k | no transitions | | | |")
            continue
        falls = int((live & (nxt[:, obs_dim] == 1)).sum())
        m = reward[live]
        q = critics_min(tensors, obs[live], act[live])
        print(f"| {a / 1000:.0f}k-{b / 1000:.0f}k | {m.mean():+.3f} ({np.percentile(m, 10):+.2f}, {np.percentile(m, 90):+.2f})"
              f" | {q.mean():+.1f} | {falls} | {env_reward[live].mean():.2f} |")


if __name__ == "__main__":
    main()
