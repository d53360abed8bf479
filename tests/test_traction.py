"""The traction task: the ideal launch T*, the spin metrics, the TCS baseline.

T* is checked against an independent integration of the friction and motor limits (its
own peak search on the μ–slip curve, the motor's torque curve from MotorParams, a
time-domain ODE solver) and against a closed form on ice; the property test runs every
controller and random action sequences on uniform and μ-jump roads and asserts that no
launch beats T*.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import tire_env  # noqa: F401  (registers the ids)
from agents.classical import TCS, make_controller
from tire_env.metrics import ideal_launch, ideal_launch_time, launch_limit
from tire_env.params import get_vehicle
from tire_env.physics.tire import effective_radius, mu_slip_curve
from tire_env.surfaces import SURFACES, Road

CAR = get_vehicle("passenger_car")
UNIFORM = ("snow", "ice", "wet_asphalt", "cobblestone_wet", "dry_asphalt", "dry_concrete",
           "cobblestone_dry")


def _peak_mu(surface: Any, v: float, fz: float) -> float:
    """Driving peak of the steady-state curve at speed v, by its own dense slip search."""
    k = np.concatenate([np.linspace(0.0, 0.3, 3001), np.linspace(0.3, 1.0, 701)[1:]])
    return float(np.max(mu_slip_curve(surface, k, normal_load=fz, speed=v, tire=CAR.tire)))


def _limit(surface: Any, v: float, fz: float) -> float:
    """The best steady operating point at speed v: over a dense slip search, the lesser of
    the road's force μ(κ)·Fz and what the motor's curve (MotorParams.torque_limit at the
    wheel speed (1 + κ)·v/R) leaves after rolling resistance and the wheel's spin-up."""
    m, j = CAR.mass, CAR.wheel.inertia
    f_r = CAR.tire.rolling_resistance
    drag = 0.5 * CAR.air_density * CAR.drag_area / CAR.wheels * v * v
    r = float(effective_radius(fz, v, CAR.tire))
    best = -np.inf
    k = np.concatenate([np.linspace(0.0, 0.3, 1501), np.linspace(0.3, 1.0, 351)[1:]])
    mu = mu_slip_curve(surface, k, normal_load=fz, speed=v, tire=CAR.tire)
    for kappa, mu_k in zip(k, mu, strict=True):
        omega = (1.0 + kappa) * v / r
        tau = CAR.motor.torque_limit(omega) if omega > 0 else CAR.motor.max_torque
        a_road = (mu_k * fz - drag) / m
        a_motor = (tau / r - f_r * fz - drag) / (m + (1.0 + kappa) * j / r**2)
        best = max(best, min(a_road, a_motor))
    return best


def _reference_launch(road: Road, v0: float, v_target: float, fz: float) -> tuple[float, float]:
    """(T, D) of the body accelerating at :func:`_limit` of the surface under it,
    integrated in time with an adaptive Runge-Kutta solver."""

    def rhs(t: float, y: np.ndarray) -> list[float]:
        return [_limit(road.surface_at(y[1]), max(y[0], 0.0), fz), y[0]]

    def reached(t: float, y: np.ndarray) -> float:
        return y[0] - v_target

    reached.terminal = True  # type: ignore[attr-defined]
    sol = solve_ivp(rhs, (0.0, 200.0), [v0, 0.0], events=reached, rtol=1e-6, atol=1e-6,
                    max_step=0.25)
    return float(sol.t_events[0][0]), float(sol.y_events[0][0][1])


@pytest.mark.parametrize("surface", ["snow", "wet_asphalt", "dry_asphalt", "cobblestone_dry"])
def test_ideal_launch_equals_an_independent_integration(surface: str) -> None:
    fz = CAR.normal_load
    t_ref, d_ref = _reference_launch(Road.uniform(surface), 0.0, 15.0, fz)
    t_star, d_star = ideal_launch(0.0, 15.0, surface, CAR)
    assert t_star == pytest.approx(t_ref, rel=2e-3)
    assert d_star == pytest.approx(d_ref, rel=2e-3)
    # a rolling start is the tail of the launch from rest
    t_ref5, _ = _reference_launch(Road.uniform(surface), 5.0, 15.0, fz)
    assert ideal_launch_time(5.0, 15.0, surface, CAR) == pytest.approx(t_ref5, rel=2e-3)


@pytest.mark.parametrize("a,b", [("snow", "wet_asphalt"), ("wet_asphalt", "snow")])
def test_ideal_launch_across_a_mu_jump(a: str, b: str) -> None:
    road = Road.mu_jump(a, b, 8.0)
    t_ref, d_ref = _reference_launch(road, 0.0, 15.0, CAR.normal_load)
    t_star, d_star = ideal_launch(0.0, 15.0, road, CAR)
    assert t_star == pytest.approx(t_ref, rel=3e-3)
    assert d_star == pytest.approx(d_ref, rel=3e-3)


def test_ideal_launch_on_ice_is_the_friction_limit_in_closed_form() -> None:
    # ice's μ is 0.05 at every slip and speed and the car has no aero: a = μ·Fz/m
    assert ideal_launch_time(0.0, 15.0, "ice", CAR) == pytest.approx(
        15.0 * CAR.mass / (0.05 * CAR.normal_load), rel=1e-6)


def test_motor_limit_binds_on_dry_asphalt_and_the_power_curve_at_speed() -> None:
    fz = CAR.normal_load
    r = float(effective_radius(fz, 1.0, CAR.tire))
    # μ_peak·Fz/m ≈ 12.5 m/s^2 on dry asphalt; the motor's 1200 N m leave less, and at a
    # crawl the slip the force needs costs only the wheel's extra spin-up
    a = launch_limit("dry_asphalt", CAR, 1.0, fz)
    a_rolling = (CAR.motor.max_torque / r - CAR.tire.rolling_resistance * fz) \
        / (CAR.mass + CAR.wheel.inertia / r**2)
    assert 0.99 * a_rolling < a < a_rolling
    # at 20 m/s the power binds, at the slip the force needs: below P/v
    a20 = launch_limit("dry_asphalt", CAR, 20.0, fz)
    assert a20 < (CAR.motor.max_power / 20.0 - CAR.tire.rolling_resistance * fz) / CAR.mass
    assert a20 == pytest.approx(_limit("dry_asphalt", 20.0, fz), rel=1e-3)
    # snow: the road binds
    assert launch_limit("snow", CAR, 5.0, fz) == pytest.approx(
        _peak_mu("snow", 5.0, fz) * fz / CAR.mass, rel=2e-3)
    # dry cobblestone peaks at κ ≈ 0.65 at 20 m/s (a higher μ than dry asphalt's there):
    # the best operating point trades slip for power and gets less than on asphalt
    assert _peak_mu("cobblestone_dry", 20.0, fz) > 0.75
    assert launch_limit("cobblestone_dry", CAR, 20.0, fz) < 0.95 * a20


def test_ideal_launch_rejects_what_cannot_be_reached() -> None:
    with pytest.raises(ValueError, match="target_speed"):
        ideal_launch(10.0, 5.0, "snow", CAR)
    weak = get_vehicle("passenger_car")
    import dataclasses

    weak = dataclasses.replace(weak, motor=dataclasses.replace(weak.motor, max_power=300.0))
    with pytest.raises(ValueError, match="cannot accelerate"):
        ideal_launch(0.0, 40.0, "dry_asphalt", weak)


# ---- through the env ------------------------------------------------------------------------

def _run(env: gym.Env, act: Any, options: dict[str, Any], seed: int = 0) -> dict[str, float]:
    obs, info = env.reset(seed=seed, options=options)
    if hasattr(act, "reset"):
        act.reset()
    while True:
        obs, _, term, trunc, info = env.step(act(obs, info) if callable(act)
                                             else act.act(obs, info))
        if term or trunc:
            assert term, "the launch was truncated"
            return info["episode_metrics"]


class RandomActions:
    """Piecewise-constant random drive commands (a new one every 1-20 control steps)."""

    def __init__(self, seed: int):
        self.rng = np.random.default_rng(seed)
        self.left = 0
        self.a = np.zeros(1, dtype=np.float32)

    def __call__(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        if self.left <= 0:
            self.a = self.rng.uniform(-1.0, 1.0, 1).astype(np.float32)
            self.left = int(self.rng.integers(1, 21))
        self.left -= 1
        return self.a


FAST = ("wet_asphalt", "dry_asphalt", "cobblestone_dry")
"""Short launches, and the surfaces where the motor binds (full throttle is within 0.3 %
of T* on dry cobblestone): these run by default, the rest with -m slow."""
TRACTION_ROADS = [pytest.param({"surface": s}, id=s,
                               marks=() if s in FAST else pytest.mark.slow) for s in UNIFORM] + [
    pytest.param({"road": Road.mu_jump("snow", "wet_asphalt", 5.0)}, id="snow->wet",
                 marks=pytest.mark.slow),
    pytest.param({"road": Road.mu_jump("wet_asphalt", "ice", 5.0)}, id="wet->ice",
                 marks=pytest.mark.slow),
]


@pytest.mark.parametrize("options", TRACTION_ROADS)
def test_no_launch_beats_the_ideal(options: dict[str, Any]) -> None:
    env = gym.make("tire_env/Traction-v0", observation="both", target_speed=8.0)
    effs = {}
    for name in ("full_brake", "tcs", "pid_slip", "adaptive_slip", "oracle"):
        for v0 in (0.0, 3.0):
            m = _run(env, make_controller(name, env), {**options, "initial_speed": v0})
            effs[(name, v0)] = m["efficiency"]
    for seed in range(4):
        m = _run(env, RandomActions(seed), {**options, "initial_speed": 0.0}, seed=seed)
        effs[("random", seed)] = m["efficiency"]
    assert max(effs.values()) <= 1.0, effs


def test_spinning_is_visible_in_the_metrics() -> None:
    env = gym.make("tire_env/Traction-v0", observation="true", target_speed=5.0)
    spin = _run(env, make_controller("full_brake", env), {"surface": "ice"})
    grip = _run(env, make_controller("oracle", env), {"surface": "ice"})
    # μ of ice is flat in slip: both launch at about the same rate, but full torque spins
    assert spin["efficiency"] == pytest.approx(grip["efficiency"], abs=0.05)
    assert spin["beyond_peak_time"] >= 0.95 * spin["launch_time"]
    assert spin["beyond_peak_distance"] >= 0.95 * spin["distance"]
    assert spin["max_beyond_peak_duration"] == pytest.approx(spin["beyond_peak_time"])
    assert grip["beyond_peak_time"] <= 0.1
    # the spinning wheel slides at ~ R·ω − v the whole launch, at μ = 0.05
    assert spin["contact_energy"] > 50 * grip["contact_energy"]
    assert spin["contact_energy"] > 0.05 * CAR.normal_load * 5.0 * spin["launch_time"]


# ---- the TCS baseline ------------------------------------------------------------------------

def test_rule_based_is_the_tcs_on_the_traction_task() -> None:
    env = gym.make("tire_env/Traction-v0")
    assert isinstance(make_controller("rule_based", env), TCS)
    with pytest.raises(ValueError, match="does not support"):
        make_controller("tcs", gym.make("tire_env/ABS-v0"))


def _falls_after_peak(surface: str) -> bool:
    k = np.linspace(0.0, 1.0, 1001)
    mu = mu_slip_curve(surface, k, normal_load=CAR.normal_load, speed=5.0, tire=CAR.tire)
    return float(mu[-1]) < 0.95 * float(mu.max())


@pytest.mark.parametrize("surface", [pytest.param(s, marks=() if s in FAST else
                                                   pytest.mark.slow) for s in UNIFORM])
def test_tcs_holds_the_peak_and_beats_full_torque(surface: str) -> None:
    env = gym.make("tire_env/Traction-v0", observation="estimated")
    tcs = _run(env, make_controller("tcs", env), {"surface": surface})
    full = _run(env, make_controller("full_brake", env), {"surface": surface})
    assert tcs["max_beyond_peak_duration"] <= 0.2, tcs
    if full["beyond_peak_time"] > 0.2 and _falls_after_peak(surface):
        assert tcs["launch_time"] < full["launch_time"], (tcs, full)


def test_surfaces_where_mu_falls_after_its_peak() -> None:
    falling = {s for s in SURFACES if _falls_after_peak(s)}
    assert {"snow", "wet_asphalt", "cobblestone_wet", "dry_asphalt"} <= falling
    assert "ice" not in falling


# ---- the comparison suite -------------------------------------------------------------------

def test_compare_task_traction_writes_the_table_and_json(tmp_path: Any, capsys: Any) -> None:
    import json

    from agents.cli import main

    out = tmp_path / "t.json"
    rc = main(["compare", "--task", "traction", "--controllers", "rule_based", "oracle",
               "--surfaces", "wet_asphalt->snow", "--speeds", "20", "--json", str(out),
               "--plots", str(tmp_path / "plots")])
    assert rc == 0
    text = capsys.readouterr().out
    assert "| T [s] | T* [s] | efficiency | beyond peak [s]" in text
    rows = json.loads(out.read_text())
    assert [r["controller"] for r in rows] == ["rule_based", "oracle"]
    road = Road.mu_jump("wet_asphalt", "snow",
                        min(20.0, 0.4 * ideal_launch(20 / 3.6, 15.0, "wet_asphalt", CAR)[1]))
    t_star = ideal_launch_time(20 / 3.6, 15.0, road, CAR)
    for r in rows:
        assert r["ideal_time_s"] == pytest.approx(t_star)
        assert r["efficiency"] == pytest.approx(t_star / r["launch_time_s"], rel=1e-9)
        assert r["contact_energy_kj"] > 0.0
    assert (tmp_path / "plots" / "traction_wet_asphalt_to_snow_20kmh_estimated.png").is_file()


def test_compare_task_traction_rejects_speeds_above_the_target(capsys: Any) -> None:
    from agents.cli import main

    with pytest.raises(SystemExit) as err:
        main(["compare", "--task", "traction", "--speeds", "60"])
    assert err.value.code == 2
    assert "speed 60.0 km/h is not valid for the traction task" in capsys.readouterr().err
