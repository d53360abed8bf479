"""A surface of your own, its μ–slip curve, and a μ-jump road onto it.

    python examples/custom_surface.py [--quick]

A ``Surface`` holds the brush tire's friction parameters: static μ_s, kinetic μ_k at
zero sliding speed, μ_∞ at high sliding speed and the Stribeck speed of the decay
between them (docs/physics.md). Any surface can be passed as ``surface=`` or placed on a
``Road`` by distance.
"""

import argparse

import gymnasium as gym
import numpy as np

import tire_env  # noqa: F401
from agents.classical import make_controller
from tire_env.params import get_vehicle
from tire_env.physics.tire import mu_slip_curve
from tire_env.surfaces import Road, Surface

GRAVEL = Surface(name="loose_gravel", mu_static=0.62, mu_kinetic=0.60, mu_sliding=0.45,
                 stribeck_speed=8.0)


def stop(road, kmh: float) -> dict:
    env = gym.make("tire_env/ABS-v0", road=road, initial_speed=kmh / 3.6)
    ctrl = make_controller("pid_slip", env)
    obs, info = env.reset(seed=0)
    ctrl.reset()
    while True:
        obs, reward, terminated, truncated, info = env.step(ctrl.act(obs, info))
        if terminated or truncated:
            return info["episode_metrics"]


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="50 km/h instead of 80")
    args = ap.parse_args(argv)
    kmh = 50.0 if args.quick else 80.0

    car = get_vehicle("passenger_car")
    slip = -np.linspace(0.0, 1.0, 201)
    mu = -mu_slip_curve(GRAVEL, slip, normal_load=car.normal_load, speed=20.0, tire=car.tire)
    i = int(np.argmax(mu))
    print(f"{GRAVEL.name}: peak μ {mu[i]:.3f} at brake slip {-slip[i]:.3f}, locked {mu[-1]:.3f}")

    dry = stop(Road.uniform("dry_asphalt"), kmh)
    jump = stop(Road.mu_jump("dry_asphalt", GRAVEL, at=5.0), kmh)
    gravel = stop(Road.uniform(GRAVEL), kmh)
    for name, m in (("dry asphalt", dry), ("dry -> gravel at 5 m", jump), ("gravel", gravel)):
        print(f"{name:22s} stop {m['stopping_distance']:6.1f} m  efficiency {m['efficiency']:.3f}")
    assert 0.5 < mu[i] < 0.7 and mu[-1] < mu[i]  # the curve peaks and falls
    assert dry["stopping_distance"] < jump["stopping_distance"] < gravel["stopping_distance"]
    return {"dry": dry, "jump": jump, "gravel": gravel}


if __name__ == "__main__":
    main()
