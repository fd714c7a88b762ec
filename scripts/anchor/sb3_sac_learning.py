"""How fast Stable-Baselines3's SAC learns a MuJoCo task on the env's own reward, with the
generator settings of zoo's `[gail-sac]` preset, to set beside `zoo expert --algo sac`.

    python scripts/anchor/sb3_sac_learning.py ENV_ID SEED STEPS OUT_DIR

Settings as zoo's: twin 2x256 ReLU critics and a 2x256 actor, actor and critic rates 3e-4, the
temperature from 1.0 at 1e-3 towards an entropy of -|A|, batch 256, tau 0.005, gamma 0.99, one
gradient step per env step after 5000 random ones, one env, one torch thread. SB3 ties the
temperature's rate to the others', so a subclass sets it after each of SB3's rate updates.

Every 5000 env steps it runs 5 deterministic episodes (the squashed mean) on a separate env, as
zoo's runs do, and appends `env_steps,eval_return,wall_s` to OUT_DIR/metrics.csv. At the end it
writes OUT_DIR/eval.json, 50 deterministic episodes in zoo's `zoo eval --json` shape.
"""
import json
import os
import sys
import time

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback

from sb3_settings import zoo_sac

ALPHA_LR = 1e-3
EVAL_EVERY = 5000


class SacWithAlphaRate(SAC):
    def _update_learning_rate(self, optimizers):
        super()._update_learning_rate(optimizers)
        if self.ent_coef_optimizer is not None:
            for group in self.ent_coef_optimizer.param_groups:
                group["lr"] = ALPHA_LR


def episodes(model, env, n, seed):
    returns, lengths = [], []
    for i in range(n):
        obs, _ = env.reset(seed=seed + i)
        total, length, done = 0.0, 0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            length += 1
            done = terminated or truncated
        returns.append(total)
        lengths.append(length)
    return np.array(returns), np.array(lengths)


class Evaluate(BaseCallback):
    def __init__(self, env, path, seed):
        super().__init__()
        self.env, self.path, self.seed, self.start = env, path, seed, time.perf_counter()

    def _on_step(self):
        if self.num_timesteps % EVAL_EVERY == 0:
            returns, _ = episodes(self.model, self.env, 5, 10_000 * self.seed + self.num_timesteps)
            with open(self.path, "a") as f:
                f.write(f"{self.num_timesteps},{returns.mean():.3f},{time.perf_counter() - self.start:.1f}\n")
        return True


def main():
    env_id, seed, steps, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    torch.set_num_threads(1)
    os.makedirs(out, exist_ok=True)
    metrics = os.path.join(out, "metrics.csv")
    with open(metrics, "w") as f:
        f.write("env_steps,eval_return,wall_s\n")
    env, eval_env = gym.make(env_id), gym.make(env_id)
    model = zoo_sac(env, seed, learning_starts=5000, cls=SacWithAlphaRate)
    model.learn(steps, callback=Evaluate(eval_env, metrics, seed))
    returns, lengths = episodes(model, eval_env, 50, 1_000_000 + seed)
    summary = {
        "env": env_id,
        "episodes": 50,
        "mean": float(returns.mean()),
        "std": float(returns.std()),
        "min": float(returns.min()),
        "max": float(returns.max()),
        "mean_length": float(lengths.mean()),
    }
    with open(os.path.join(out, "eval.json"), "w") as f:
        f.write(json.dumps(summary) + "\n")
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
