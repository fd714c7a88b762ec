"""Train Stable-Baselines3's PPO on Hopper-v5 rewarded by a zoo BGAIL model's predictive cost.

    zoo serve --checkpoints checkpoints &          # serves checkpoints/hopper-bgail.safetensors
    python clients/python/sb3_ppo_example.py --model hopper-bgail --steps 4096 --alpha 0.5

Needs stable-baselines3 (and so torch), gymnasium[mujoco] and numpy. Prints the env's own
(true) return of the episodes PPO finished, next to the learned reward it was trained on.
"""
import argparse

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback

from zoo_reward import ZooReward


class TrueReturns(BaseCallback):
    """Collects the env's own returns (info["env_reward"]) per finished episode."""

    def __init__(self):
        super().__init__()
        self.returns, self._current = [], 0.0

    def _on_step(self):
        info, done = self.locals["infos"][0], self.locals["dones"][0]
        self._current += info["env_reward"]
        if done:
            self.returns.append(self._current)
            self._current = 0.0
        return True


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--url", default="http://127.0.0.1:8080")
    p.add_argument("--model", default="hopper-bgail")
    p.add_argument("--steps", type=int, default=4096)
    p.add_argument("--alpha", type=float, default=0.0, help="pessimism: reward - alpha * std across particles")
    args = p.parse_args()
    env = ZooReward(gym.make("Hopper-v5"), args.url, args.model, alpha=args.alpha)
    model = PPO("MlpPolicy", env, n_steps=1024, batch_size=64, seed=0, verbose=0)
    callback = TrueReturns()
    model.learn(total_timesteps=args.steps, callback=callback)
    r = np.array(callback.returns)
    print(f"{len(r)} episodes; true return first 5 {r[:5].mean():.1f}, last 5 {r[-5:].mean():.1f}")


if __name__ == "__main__":
    main()
