"""The native vector env: N wheels stepped on arrays, driven by a random policy.

    python examples/vector_env.py [--quick] [--num-envs N]

``gym.make_vec(..., vectorization_mode="vector_entry_point")`` gives tire-env's own
batched env (env i seeded seed + i behaves as a single env with that seed); Gymnasium's
autoreset starts a new stop the step after one ends.
"""

import argparse

import gymnasium as gym
import numpy as np

import tire_env  # noqa: F401


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="16 envs, 300 steps")
    ap.add_argument("--num-envs", type=int, default=None)
    args = ap.parse_args(argv)
    n = args.num_envs or (16 if args.quick else 256)
    steps = 300 if args.quick else 2000

    envs = gym.make_vec("tire_env/ABS-v0", num_envs=n, vectorization_mode="vector_entry_point",
                        initial_speed=(30 / 3.6, 60 / 3.6), randomize=True)
    obs, info = envs.reset(seed=0)
    envs.action_space.seed(0)
    done, efficiencies = 0, []
    for _ in range(steps):
        obs, rewards, terminated, truncated, info = envs.step(envs.action_space.sample())
        assert obs.shape == (n, *envs.single_observation_space.shape)
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rewards))
        if "episode_metrics" in info:
            mask = info["_episode_metrics"]
            efficiencies += list(info["episode_metrics"]["efficiency"][mask])
        done += int(np.sum(terminated | truncated))
    envs.close()
    mean = float(np.mean(efficiencies)) if efficiencies else float("nan")
    print(f"{n} envs x {steps} steps: {done} stops, mean efficiency of a random policy {mean:.3f}")
    assert done > 0 and len(efficiencies) > 0
    return {"stops": done, "mean_efficiency": mean}


if __name__ == "__main__":
    main()
