"""PPO from plain stable-baselines3 on tire_env/ABS-v0 (no tire-env training code).

    python examples/train_ppo_sb3.py [--quick] [--timesteps N]

The env is a Gymnasium env like any other: SB3's ``make_vec_env`` wraps four copies
with ``Monitor``; the observation is already scaled to order one, so no normalisation
is needed. ``tire-env train`` adds domain randomisation, held-out evaluation and
checkpoints on top of this (docs/controllers-and-rl.md).
"""

import argparse

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

import tire_env  # noqa: F401


def evaluate(model, surface: str, kmh: float) -> dict:
    env = gym.make("tire_env/ABS-v0", surface=surface, initial_speed=kmh / 3.6)
    obs, info = env.reset(seed=123)
    while True:
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return info["episode_metrics"]


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one rollout (a smoke run)")
    ap.add_argument("--timesteps", type=int, default=None)
    args = ap.parse_args(argv)
    steps = args.timesteps or (512 if args.quick else 200_000)

    venv = make_vec_env("tire_env/ABS-v0", n_envs=4, seed=0,
                        env_kwargs={"surface": "wet_asphalt", "initial_speed": (40 / 3.6, 100 / 3.6)})
    model = PPO("MlpPolicy", venv, n_steps=128, batch_size=128, seed=0, verbose=0,
                device="cpu")
    model.learn(total_timesteps=steps)
    kmh = 50.0 if args.quick else 80.0
    m = evaluate(model, "wet_asphalt", kmh)
    print(f"after {steps} steps: wet asphalt {kmh:g} km/h efficiency {m['efficiency']:.3f}, "
          f"stop {m['stopping_distance']:.1f} m")
    assert model.num_timesteps >= steps
    assert np.isfinite(m["efficiency"]) and 0.0 < m["efficiency"] <= 1.0
    return m


if __name__ == "__main__":
    main()
