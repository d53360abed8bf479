"""The shipped PPO policy (agents/data/ppo_abs_estimated.zip) against rule_based.

    python examples/evaluate_shipped_policy.py [--quick]

``load_policy()`` checks the policy's metadata against the env (id, observation mode and
fields, action type) and returns an object with the controllers' interface.
"""

import argparse

import gymnasium as gym

import tire_env  # noqa: F401
from agents.classical import make_controller
from agents.rl import load_policy


def stop(env, actor, surface: str, kmh: float) -> dict:
    obs, info = env.reset(seed=0, options={"surface": surface, "initial_speed": kmh / 3.6})
    actor.reset()
    while True:
        obs, reward, terminated, truncated, info = env.step(actor.act(obs, info))
        if terminated or truncated:
            return info["episode_metrics"]


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one scenario")
    args = ap.parse_args(argv)
    scenarios = [("dry_asphalt", 100.0)] if args.quick else [
        ("dry_asphalt", 100.0), ("wet_asphalt", 100.0), ("snow", 50.0), ("ice", 50.0)]

    env = gym.make("tire_env/ABS-v0")  # estimated observations, as the policy was trained
    policy = load_policy(env=env)
    print(f"{policy.name}: trained on {policy.metadata['env_id']}, "
          f"{policy.metadata['observation']} observations")
    actors = {"ppo": policy, "rule_based": make_controller("rule_based", env),
              "full_brake": make_controller("full_brake", env)}
    out = {}
    for surface, kmh in scenarios:
        m = {name: stop(env, a, surface, kmh) for name, a in actors.items()}
        out[(surface, kmh)] = m
        print(f"{surface:12s} {kmh:5.0f} km/h  " + "  ".join(
            f"{n} {r['efficiency']:.3f}" for n, r in m.items()))
        assert m["ppo"]["stopping_distance"] < m["full_brake"]["stopping_distance"]
    return out


if __name__ == "__main__":
    main()
