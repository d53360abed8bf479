"""The env keywords: defaults, validation and the per-episode scenario draw.

Every option is a ``gym.make`` keyword; anything unknown or out of range raises
:class:`ValueError` naming the keyword and the valid values.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from tire_env._validation import check_choice, check_real
from tire_env.params import VehicleParams, get_vehicle
from tire_env.surfaces import SURFACES, Road, Surface, as_road, get_surface

OBSERVATIONS = ("estimated", "true", "both")
ACTION_TYPES = ("continuous", "discrete")
ACTION_SCALES = ("linear", "log")
"""How a continuous action a ∈ [−1, 1] sets the command level: "linear" (level = (a + 1)/2)
or "log" (level = LOG_FLOOR^((1 − a)/2), :func:`log_scale`)."""
LOG_FLOOR = 0.01
"""Command level of the action −1 on the log scale (1 % of the actuator's τ_max)."""


def log_scale(a: Any, floor: float = LOG_FLOOR) -> np.ndarray:
    """Log-scale actions → linear-scale actions (float32 values, as float64 (N,)).

    The command level is ``floor^((1 − a)/2)``: a = 1 is full scale, a = −1 is ``floor``,
    and equal steps of a are equal *ratios* of torque. The brake torque a road can take
    spans ~25× from ice to dry asphalt; on a log scale the same policy resolution serves
    every surface, and a relative torque change has the same effect on the slip dynamics
    everywhere (they scale with μ·Fz·R). The result is the linear action 2·level − 1
    rounded to float32 (what an action passed through a float32 action space holds), so
    the env's own "log" option and a float32 linear action of the same value are
    bit-identical. The power is libm's, one value at a time: numpy's SIMD ``power``
    differs from it by an ulp on some inputs, which would make a batch drift from the
    single env.
    """
    x = np.clip(np.asarray(a, dtype=np.float64).reshape(-1), -1.0, 1.0)
    level = [floor ** (0.5 * (1.0 - v)) for v in x.tolist()]
    return (2.0 * np.array(level, dtype=np.float64) - 1.0).astype(np.float32).astype(
        np.float64)
WORLDS = ("quasi_static", "multibody")

# Domain randomisation draws from these (uniform over surfaces; load ×U(0.85, 1.15)).
RANDOM_SURFACES = ("dry_asphalt", "wet_asphalt", "dry_concrete", "cobblestone_wet", "snow",
                   "ice")
LOAD_RANGE = (0.85, 1.15)
LOAD_MODELS = ("payload", "downforce")
"""What a changed normal load represents (the ``load_model`` keyword): ``"payload"``
(default) — a mass carried, so load and mass change together (Fz = m g for the single
wheel, the half car's sprung mass in the multibody world); ``"downforce"`` — a vertical
force without mass (aerodynamic downforce, a pulled-down test rig), load only."""


def check_speed_spec(name: str, value: Any, low: float, high: float) -> tuple[float, float]:
    """A speed [m/s] or a (low, high) range → (low, high)."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()  # a 0-d array is a number
    if isinstance(value, tuple | list | np.ndarray):
        if len(value) != 2:
            raise ValueError(f"{name} must be a number or a (low, high) pair, got {value!r}")
        a = check_real(f"{name}[0]", value[0], low, high)
        b = check_real(f"{name}[1]", value[1], low, high)
        if b < a:
            raise ValueError(f"{name}=({a!r}, {b!r}) must have low <= high")
        return a, b
    v = check_real(name, value, low, high)
    return v, v


def check_rate(name: str, value: Any, low: float, high: float) -> float:
    """A rate in Hz within [low, high]."""
    return check_real(name, value, low, high)


def whole_ratio(name_a: str, a: float, name_b: str, b: float) -> int:
    """``a/b`` as an integer ≥ 1, else ValueError naming both."""
    n = a / b
    k = int(round(n))
    if k < 1 or abs(n - k) > 1e-9 * max(1.0, n):
        raise ValueError(
            f"{name_a}={a:g} must be a whole multiple of {name_b}={b:g} (ratio {n:g})")
    return k


@dataclass(frozen=True)
class Scenario:
    """One episode's conditions."""

    road: Road
    initial_speed: float
    normal_load: float
    mass: float = 0.0
    """the wheel's share of the vehicle mass [kg] (0: the vehicle's own, m)"""

    @property
    def label(self) -> str:
        return self.road.label


def resolve_road(surface: Any, road: Any, default: str) -> Road | None:
    """The ``surface``/``road`` keywords → a Road (None when neither is given)."""
    if surface is not None and road is not None:
        raise ValueError("give either surface= or road=, not both")
    if road is not None:
        from tire_env.param_files import is_param_file, load_road

        if is_param_file(road):
            return load_road(road)
        if not isinstance(road, Road):
            raise ValueError(f"road must be a tire_env.surfaces.Road, got {type(road).__name__}; "
                             "use surface= for a surface name")
        return road
    if surface is not None:
        if isinstance(surface, os.PathLike):
            surface = os.fspath(surface)
        if not isinstance(surface, str | Surface):
            raise ValueError(f"surface must be a name {sorted(SURFACES)} or a Surface, got "
                             f"{type(surface).__name__}")
        return as_road(get_surface(surface))
    return as_road(default)


def scenario_mass(vehicle: VehicleParams, normal_load: float, load_model: str) -> float:
    """The wheel's mass [kg] at a normal load under a load model (:data:`LOAD_MODELS`):
    m·Fz/Fz0 for a payload, m for downforce."""
    if load_model == "payload":
        return vehicle.mass * normal_load / vehicle.normal_load
    return vehicle.mass


def draw_scenario(rng: np.random.Generator, *, road: Road, speed_range: tuple[float, float],
                  vehicle: VehicleParams, randomize: bool, load_model: str = "payload"
                  ) -> Scenario:
    """Draw the speed (uniform in its range) and, with ``randomize``, the surface and load
    (a payload or downforce, ``load_model``)."""
    low, high = speed_range
    speed = float(rng.uniform(low, high)) if high > low else low
    fz = vehicle.normal_load
    if randomize:
        name = RANDOM_SURFACES[int(rng.integers(len(RANDOM_SURFACES)))]
        road = as_road(name)
        fz *= float(rng.uniform(*LOAD_RANGE))
    return Scenario(road=road, initial_speed=speed, normal_load=fz,
                    mass=scenario_mass(vehicle, fz, load_model))


def scenario_from_options(options: dict[str, Any], base: Scenario, vehicle: VehicleParams,
                          speed_limits: tuple[float, float], rng: np.random.Generator,
                          load_model: str = "payload") -> Scenario:
    """Apply ``reset(options=...)`` overrides (surface/road, initial_speed, normal_load)."""
    allowed = {"surface", "road", "initial_speed", "normal_load"}
    unknown = set(options) - allowed
    if unknown:
        raise ValueError(f"reset options {sorted(unknown)} are not valid; allowed "
                         f"{sorted(allowed)}")
    road = base.road
    if "surface" in options or "road" in options:
        road = resolve_road(options.get("surface"), options.get("road"), "dry_asphalt")
    speed = base.initial_speed
    if "initial_speed" in options:
        lo, hi = check_speed_spec("initial_speed", options["initial_speed"], *speed_limits)
        speed = float(rng.uniform(lo, hi)) if hi > lo else lo
    fz, mass = base.normal_load, base.mass
    if "normal_load" in options:
        fz = check_real("normal_load", options["normal_load"], 0.0, 10 * vehicle.normal_load,
                        low_open=True)
        mass = scenario_mass(vehicle, fz, load_model)
    return Scenario(road=road, initial_speed=speed, normal_load=fz, mass=mass)


def check_choice_kw(name: str, value: Any, choices: tuple[str, ...]) -> str:
    return check_choice(name, value, choices)


def check_vehicle_kw(vehicle: Any) -> VehicleParams:
    if not isinstance(vehicle, str | os.PathLike | VehicleParams):
        raise ValueError(f"vehicle must be a preset name, a .toml/.json file or a "
                         f"VehicleParams, got "
                         f"{type(vehicle).__name__}")
    return get_vehicle(vehicle)


def finite_or_error(name: str, x: float) -> float:
    if not math.isfinite(x):
        raise ValueError(f"{name} is not finite: {x!r}")
    return x
