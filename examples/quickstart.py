"""One ABS stop of a car on wet asphalt from 100 km/h, braked by a classical controller
that sees only the intelligent tire's estimates (the README's quickstart).

    python examples/quickstart.py [--quick] [--controller NAME]
"""

import argparse

import gymnasium as gym

import tire_env  # noqa: F401  (registers tire_env/ABS-v0 and tire_env/Traction-v0)
from agents.classical import make_controller


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="50 km/h instead of 100")
    ap.add_argument("--controller", default="adaptive_slip",
                    help="full_brake, rule_based, pid_slip, adaptive_slip or oracle")
    args = ap.parse_args(argv)
    kmh = 50.0 if args.quick else 100.0

    env = gym.make("tire_env/ABS-v0", surface="wet_asphalt", initial_speed=kmh / 3.6)
    ctrl = make_controller(args.controller, env)
    obs, info = env.reset(seed=0)
    ctrl.reset()
    while True:
        obs, reward, terminated, truncated, info = env.step(ctrl.act(obs, info))
        if terminated or truncated:
            break
    m = info["episode_metrics"]
    print(f"{args.controller} from {kmh:g} km/h on wet asphalt: stopped in "
          f"{m['stopping_distance']:.1f} m (ideal {m['ideal_distance']:.1f} m), "
          f"efficiency {m['efficiency']:.3f}")
    assert terminated, "the car did not stop within the time limit"
    assert m["stopping_distance"] >= m["ideal_distance"], "shorter than the physical bound"
    return m


if __name__ == "__main__":
    main()
