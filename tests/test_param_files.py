"""Parameter files: every preset round-trips through TOML and JSON, bad files give one
clear error naming the key, and the envs and the CLI take files where they take names."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import pytest

import tire_env  # noqa: F401
from tire_env import param_files as pf
from tire_env.params import VEHICLES, TireParams, VehicleParams, get_vehicle
from tire_env.surfaces import SURFACES, Road, Surface, get_surface


@pytest.mark.parametrize("suffix", [".toml", ".json"])
@pytest.mark.parametrize("name", sorted(VEHICLES))
def test_every_vehicle_preset_round_trips(tmp_path: Path, name: str, suffix: str) -> None:
    path = pf.dump(VEHICLES[name], tmp_path / f"car{suffix}")
    loaded = pf.load_vehicle(path)
    assert loaded == VEHICLES[name]
    assert loaded.name == name


@pytest.mark.parametrize("suffix", [".toml", ".json"])
@pytest.mark.parametrize("name", sorted(SURFACES))
def test_every_surface_round_trips(tmp_path: Path, name: str, suffix: str) -> None:
    path = pf.dump(SURFACES[name], tmp_path / f"s{suffix}")
    assert pf.load_surface(path) == SURFACES[name]


@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_tire_and_road_round_trip(tmp_path: Path, suffix: str) -> None:
    tire = VEHICLES["robot"].tire
    assert pf.load_tire(pf.dump(tire, tmp_path / f"t{suffix}")) == tire
    custom = SURFACES["ice"].replace(name="black_ice", mu_static=0.04, mu_kinetic=0.04,
                                     mu_sliding=0.03)
    road = Road([(0.0, "dry_asphalt"), (12.5, custom), (30.0, "snow")])
    loaded = pf.load_road(pf.dump(road, tmp_path / f"r{suffix}"))
    assert loaded.segments == road.segments


def test_base_preset_with_overrides(tmp_path: Path) -> None:
    f = tmp_path / "my_car.toml"
    f.write_text('base = "passenger_car"\ntotal_mass = 1800.0\n[tire]\nradius = 0.33\n')
    car = pf.load_vehicle(f)
    ref = VEHICLES["passenger_car"]
    assert car.total_mass == 1800.0 and car.tire.radius == 0.33
    assert car.tire.tread_stiffness == ref.tire.tread_stiffness  # rest of the preset's tire
    assert car.brake == ref.brake
    assert car.name == "passenger_car"  # the base's name unless the file gives one


def test_a_file_without_base_or_name_uses_defaults_and_the_file_stem(tmp_path: Path) -> None:
    f = tmp_path / "light.json"
    f.write_text(json.dumps({"total_mass": 900.0}))
    car = pf.load_vehicle(f)
    assert car.name == "light" and car.total_mass == 900.0
    assert car.tire == TireParams()


def test_a_table_may_name_another_file(tmp_path: Path) -> None:
    pf.dump(VEHICLES["trailer"].tire, tmp_path / "trailer_tire.toml")
    f = tmp_path / "car.toml"
    f.write_text('base = "passenger_car"\ntire = "trailer_tire.toml"\n')
    assert pf.load_vehicle(f).tire == VEHICLES["trailer"].tire


@pytest.mark.parametrize(("text", "needles"), [
    ("[tire]\nraduis = 0.3\n", ["'tire.raduis'", "did you mean 'radius'"]),
    ("total_mas = 1.0\n", ["'total_mass'", "did you mean"]),
    ("[tire]\nradius = -0.3\n", ["tire: TireParams.radius=-0.3 is out of range"]),
    ("[tire]\nradius = \"big\"\n", ["TireParams.radius", "real number"]),
    ("wheels = 3\n", ["VehicleParams.wheels"]),
    ("base = \"lorry\"\n", ["base", "'lorry'", "passenger_car"]),
    ("tire = 3\n", ["tire must be a table"]),
    ("total_mass = = 1\n", ["not valid TOML"]),
])
def test_bad_files_give_one_clear_error_naming_the_key(tmp_path: Path, text: str,
                                                       needles: list[str]) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ValueError) as exc:
        pf.load_vehicle(f)
    msg = str(exc.value)
    assert msg.startswith(str(f))
    assert "\n" not in msg
    for needle in needles:
        assert needle in msg, msg


def test_bad_road_and_surface_files(tmp_path: Path) -> None:
    f = tmp_path / "road.toml"
    f.write_text('[[segments]]\nstart = 0.0\nsurface = "tarmac"\n')
    with pytest.raises(ValueError, match=r"segments\[0\]\.surface='tarmac'"):
        pf.load_road(f)
    f.write_text('[[segments]]\nstart = 0.0\nsurfce = "ice"\n')
    with pytest.raises(ValueError, match="did you mean 'surface'"):
        pf.load_road(f)
    s = tmp_path / "s.toml"
    s.write_text('base = "ice"\nmu_kinetic = 0.5\n')
    with pytest.raises(ValueError, match="Surface.mu_kinetic=0.5 exceeds mu_static"):
        pf.load_surface(s)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        pf.load_vehicle(tmp_path / "missing.toml")


def test_generic_over_the_dataclass_fields() -> None:
    # every init field of every class is a key the loader accepts (a new field just works)
    for cls, obj in ((VehicleParams, VEHICLES["passenger_car"]), (Surface, SURFACES["snow"])):
        data = pf.to_dict(obj)
        assert pf.build(cls, data) == obj


def test_envs_and_lookups_take_files(tmp_path: Path) -> None:
    car = pf.dump(VEHICLES["passenger_car"].replace(total_mass=2000.0),
                  tmp_path / "heavy.toml")
    ice = pf.dump(SURFACES["ice"].replace(name="my_ice"), tmp_path / "my_ice.toml")
    road = pf.dump(Road.mu_jump("dry_asphalt", "snow", 10.0), tmp_path / "jump.json")
    assert get_vehicle(str(car)).total_mass == 2000.0
    assert get_surface(str(ice)).name == "my_ice"
    env = gym.make("tire_env/ABS-v0", vehicle=str(car), surface=str(ice))
    assert env.unwrapped.vehicle.total_mass == 2000.0
    env.reset(seed=0)
    assert env.unwrapped.world.surface.name == "my_ice"
    env = gym.make("tire_env/ABS-v0", vehicle=car, road=str(road))
    _, info = env.reset(seed=0)
    assert info["true"]["surface"] == "dry_asphalt"
    with pytest.raises(ValueError, match="did you mean"):
        bad = tmp_path / "bad.toml"
        bad.write_text("[brake]\nmax_torqe = 1.0\n")
        gym.make("tire_env/ABS-v0", vehicle=str(bad))
