"""Seconds per 1000 env steps of Stable-Baselines3's SAC on a MuJoCo task, with zoo's SAC
settings: 2x256 ReLU nets, batch 256, GRADIENT_STEPS (default 1) gradient steps per env step, one
env, one torch thread.

    python scripts/anchor/sb3_sac.py ENV_ID STEPS [GRADIENT_STEPS]

It first fills the buffer with 1000 random steps and takes 300 updated ones, then times STEPS
more (each followed by its gradient steps). Prints one JSON line:
{"seconds_per_1000_steps": ..., "cpu_seconds_per_1000_steps": ..., "steps": ..., "gradient_steps": ...}.
Used by scripts/bench-anchor-sac.sh.
"""
import json
import sys
import time

import gymnasium as gym
import torch

from sb3_settings import zoo_sac

torch.set_num_threads(1)
env_id, steps = sys.argv[1], int(sys.argv[2])
gradient_steps = int(sys.argv[3]) if len(sys.argv) > 3 else 1
env = gym.make(env_id)
model = zoo_sac(env, seed=0, learning_starts=1000, gradient_steps=gradient_steps)
model.learn(1300)
wall, cpu = time.perf_counter(), time.process_time()
model.learn(steps, reset_num_timesteps=False)
wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
print(json.dumps({"seconds_per_1000_steps": wall / steps * 1000, "cpu_seconds_per_1000_steps": cpu / steps * 1000, "steps": steps, "gradient_steps": gradient_steps}))
