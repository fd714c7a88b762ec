"""Seconds per 1000 env steps of imitation's GAIL with an sb3-contrib TRPO generator on Hopper-v5.

    python scripts/anchor/imitation_gail.py DEMOS.safetensors ROUNDS

The generator collects 1000 steps per round (one env), the discriminator sees 1000 expert pairs
per update, and torch runs on one thread (its fastest setting on these small nets). Prints one
JSON line: {"seconds_per_1000_steps": ..., "rounds": ...}. Used by scripts/bench-anchor.sh.
"""
import json
import sys
import time

import gymnasium as gym
import numpy as np
import torch
from imitation.algorithms.adversarial.gail import GAIL
from imitation.data import types
from imitation.rewards.reward_nets import BasicRewardNet
from imitation.util.networks import RunningNorm
from safetensors.numpy import load_file
from sb3_contrib import TRPO
from stable_baselines3.common.vec_env import DummyVecEnv

torch.set_num_threads(1)
STEPS_PER_ROUND = 1000


def expert_transitions(path):
    d = load_file(path)
    obs, acts = d["obs"].astype(np.float32), d["actions"].astype(np.float32)
    lengths = d["episode_lengths"].astype(int)
    next_obs, dones = np.empty_like(obs), np.zeros(len(obs), dtype=bool)
    start = 0
    for n in lengths:
        next_obs[start : start + n - 1] = obs[start + 1 : start + n]
        next_obs[start + n - 1] = obs[start + n - 1]
        dones[start + n - 1] = True
        start += n
    return types.Transitions(obs=obs, acts=acts, infos=np.array([{}] * len(obs)), next_obs=next_obs, dones=dones)


def main():
    demos, rounds = sys.argv[1], int(sys.argv[2])
    venv = DummyVecEnv([lambda: gym.make("Hopper-v5")])
    venv.seed(0)
    learner = TRPO("MlpPolicy", venv, n_steps=STEPS_PER_ROUND, batch_size=STEPS_PER_ROUND, seed=0, verbose=0)
    reward_net = BasicRewardNet(venv.observation_space, venv.action_space, normalize_input_layer=RunningNorm)
    gail = GAIL(
        demonstrations=expert_transitions(demos),
        demo_batch_size=STEPS_PER_ROUND,
        gen_replay_buffer_capacity=STEPS_PER_ROUND,
        n_disc_updates_per_round=5,
        venv=venv,
        gen_algo=learner,
        reward_net=reward_net,
        allow_variable_horizon=True,
    )
    gail.train(STEPS_PER_ROUND * 2)  # warm-up: allocations and first-call costs
    start = time.perf_counter()
    gail.train(STEPS_PER_ROUND * rounds)
    seconds = time.perf_counter() - start
    print(json.dumps({"seconds_per_1000_steps": seconds / rounds, "rounds": rounds}))


if __name__ == "__main__":
    main()
