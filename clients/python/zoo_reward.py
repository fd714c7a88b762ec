"""Gymnasium wrappers that reward with a running `zoo serve`'s predictive cost.

BGAIL's discriminator particles give a learned reward, -(1/K) sum_k log D_k(s, a), and their
spread across the K particles for free. These wrappers replace each step's reward by the
`reward` that `POST /cost` returns for the (observation, action) pair the step was taken from,
optionally made pessimistic: reward - alpha * std (as imitation's AddSTDRewardWrapper does for
reward ensembles).

    import gymnasium as gym
    from zoo_reward import ZooReward

    env = ZooReward(gym.make("Hopper-v5"), "http://127.0.0.1:8080", model="hopper-bgail", alpha=0.5)

`ZooRewardVector` wraps a vector env and asks for all its sub-envs' rewards in one request. The
env's own reward stays available as `info["env_reward"]`.

Needs only the standard library, numpy and gymnasium. Actions are clipped to the action space
before they are scored, as the env applies them and as zoo's discriminator saw the expert's.
"""
import json
import urllib.request

import gymnasium as gym
import numpy as np


class ZooCost:
    """A client of one model's `/cost` on a running `zoo serve`."""

    def __init__(self, url, model, timeout=30.0):
        self.url = url.rstrip("/") + "/cost"
        self.model = model
        self.timeout = timeout

    def __call__(self, obs, actions):
        """(reward, std) per row of `obs` [N, obs_dim] and `actions` [N, act_dim]."""
        body = json.dumps(
            {"model": self.model, "obs": np.asarray(obs, dtype=float).tolist(), "actions": np.asarray(actions, dtype=float).tolist()}
        ).encode()
        request = urllib.request.Request(self.url, data=body, headers={"Content-Type": "application/json"})
        try:
            with urllib.request.urlopen(request, timeout=self.timeout) as reply:
                answer = json.loads(reply.read())
        except urllib.error.HTTPError as e:
            raise RuntimeError(f"zoo serve refused /cost ({e.code}): {json.loads(e.read()).get('error')}") from None
        return np.asarray(answer["reward"], dtype=float), np.asarray(answer["std"], dtype=float)


def _clip(space, action):
    return np.clip(np.asarray(action, dtype=float), space.low, space.high)


class ZooReward(gym.Wrapper):
    """One env, rewarded with reward - alpha * std from `/cost` for each step's (obs, action)."""

    def __init__(self, env, url, model, alpha=0.0, timeout=30.0):
        super().__init__(env)
        self.cost = ZooCost(url, model, timeout)
        self.alpha = float(alpha)
        self._obs = None

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._obs = obs
        return obs, info

    def step(self, action):
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        pair = (self._obs[None, :], _clip(self.action_space, action)[None, :])
        obs, env_reward, terminated, truncated, info = self.env.step(action)
        reward, std = self.cost(*pair)
        info = dict(info, env_reward=env_reward, zoo_std=float(std[0]))
        self._obs = obs
        return obs, float(reward[0] - self.alpha * std[0]), terminated, truncated, info


class ZooRewardVector(gym.vector.VectorWrapper):
    """A vector env whose sub-envs are rewarded in one `/cost` request per step.

    With Gymnasium's default next-step autoreset, the step after an episode ends only resets that
    sub-env; its reward stays 0, as the env returns it, and no pair is scored for it.
    """

    def __init__(self, env, url, model, alpha=0.0, timeout=30.0):
        super().__init__(env)
        self.cost = ZooCost(url, model, timeout)
        self.alpha = float(alpha)
        self._obs = None
        self._resetting = None

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._obs = obs
        self._resetting = np.zeros(self.num_envs, dtype=bool)
        return obs, info

    def step(self, actions):
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        space = self.single_action_space
        clipped = np.clip(np.asarray(actions, dtype=float), space.low, space.high)
        scored = ~self._resetting
        obs, env_reward, terminated, truncated, info = self.env.step(actions)
        reward = np.zeros(self.num_envs)
        std = np.zeros(self.num_envs)
        if scored.any():
            r, s = self.cost(self._obs[scored], clipped[scored])
            reward[scored], std[scored] = r, s
        info = dict(info, env_reward=env_reward, zoo_std=std)
        self._obs = obs
        self._resetting = np.logical_or(terminated, truncated)
        return obs, reward - self.alpha * std, terminated, truncated, info
