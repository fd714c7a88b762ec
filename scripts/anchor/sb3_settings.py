"""zoo's SAC generator settings, as Stable-Baselines3 takes them, shared by the anchor scripts:
twin 2x256 ReLU critics and a 2x256 actor, rates 3e-4, the temperature learned from 1.0 towards
an entropy of -|A|, batch 256, tau 0.005, gamma 0.99, one gradient step per env step unless told
more (as zoo's Hopper presets take two), on CPU.
"""
from stable_baselines3 import SAC


def zoo_sac(env, seed, learning_starts, cls=SAC, gradient_steps=1):
    return cls(
        "MlpPolicy",
        env,
        learning_rate=3e-4,
        buffer_size=1_000_000,
        learning_starts=learning_starts,
        batch_size=256,
        tau=0.005,
        gamma=0.99,
        train_freq=1,
        gradient_steps=gradient_steps,
        ent_coef="auto_1.0",
        target_entropy="auto",
        policy_kwargs=dict(net_arch=[256, 256]),
        seed=seed,
        device="cpu",
    )
