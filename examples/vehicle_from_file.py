"""A vehicle of your own from a parameter file: dump a preset, edit it, stop with it.

    python examples/vehicle_from_file.py [--quick]

``tire-env params --vehicle passenger_car --dump my_car.toml`` writes the preset as a
commented TOML file to start from (the same as :func:`tire_env.param_files.dump`); any
field can be edited and the file passed back as ``vehicle="my_car.toml"`` to
``gym.make`` or ``--vehicle my_car.toml`` to the CLI. Here the car carries 300 kg more
and has a drag area; its tire is the preset's, so the shipped load network still fits
(a changed tire needs ``tire-env retrain-load --vehicle-file my_car.toml`` first).
"""

import argparse
import re
from pathlib import Path

import gymnasium as gym

import tire_env  # noqa: F401
from agents import cli
from agents.classical import make_controller


def stop(vehicle: str, kmh: float) -> dict:
    env = gym.make("tire_env/ABS-v0", vehicle=vehicle, surface="dry_asphalt",
                   initial_speed=kmh / 3.6)
    ctrl = make_controller("pid_slip", env)
    obs, info = env.reset(seed=0)
    ctrl.reset()
    while True:
        obs, reward, terminated, truncated, info = env.step(ctrl.act(obs, info))
        if terminated or truncated:
            return info["episode_metrics"]


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="50 km/h instead of 100")
    ap.add_argument("--file", default="my_car.toml", help="the file to write and use")
    args = ap.parse_args(argv)
    kmh = 50.0 if args.quick else 100.0

    path = Path(args.file)
    assert cli.main(["params", "--vehicle", "passenger_car", "--dump", str(path)]) == 0
    text = path.read_text()
    text = re.sub(r"(?m)^name = .*$", 'name = "loaded_car"', text, count=1)
    text = re.sub(r"(?m)^total_mass = [0-9.]+", "total_mass = 1800.0", text, count=1)
    text = re.sub(r"(?m)^drag_area = [0-9.]+", "drag_area = 0.7", text, count=1)
    path.write_text(text)

    base, mine = stop("passenger_car", kmh), stop(str(path), kmh)
    for name, m in (("passenger_car", base), ("loaded_car (file)", mine)):
        print(f"{name:18s} stop from {kmh:g} km/h: {m['stopping_distance']:.2f} m "
              f"(d* {m['ideal_distance']:.2f} m, efficiency {m['efficiency']:.3f})")
    # the file's vehicle is the one that ran: heavier on the same tire, a longer d*
    assert mine["ideal_distance"] != base["ideal_distance"]
    assert 0.5 < mine["efficiency"] <= 1.0
    return mine


if __name__ == "__main__":
    main()
