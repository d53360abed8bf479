"""The traction task: the ideal launch T*, the spin metrics, the TCS baseline.

T* is checked against an independent integration of the friction and motor limits (its
own peak search on the μ–slip curve, the motor's torque curve from MotorParams, a
time-domain ODE solver) and against a closed form on ice; the property test runs every
controller and random action sequences on uniform and μ-jump roads and asserts that no
launch beats T*.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import tire_env  # noqa: F401  (registers the ids)
from agents.classical import TCS, make_controller
from tire_env.envs.sensing import STANDSTILL_HOLD
from tire_env.metrics import ideal_launch, ideal_launch_time, launch_limit
from tire_env.params import get_vehicle
from tire_env.physics.tire import contact_half_length, effective_radius, mu_slip_curve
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


@pytest.mark.parametrize("payload", [1.0, 1.2])
def test_ideal_launch_on_ice_is_the_friction_limit_in_closed_form(payload: float) -> None:
    # Ice's fit has μ_s = μ_k0 and μ_∞ = 0: the brush curve rises to λ·μ_k(κ·v) where the
    # whole patch slides, κ_s = 1/(θ − 1), θ = C_κ/(3 λ μ_s Fz), and falls beyond it, with
    # λ = 1 + p_Dx2·dfz the load sensitivity and μ_k(v_s) = μ_k0·e^(−v_s/v_St). The motor
    # does not bind and the car has no aero, so a(v) = λ μ_k0 e^(−c v)·Fz/m, c = κ_s/v_St,
    # and T* = m/(λ μ_k0 Fz)·(e^(c·15) − 1)/c (κ_s taken at the mid speed, 7.5 m/s). A
    # payload (mass and load × 1.2) loses friction through λ alone.
    ice, p = SURFACES["ice"], CAR.tire
    assert ice.mu_static == ice.mu_kinetic and ice.mu_sliding == 0.0
    fz, m = payload * CAR.normal_load, payload * CAR.mass
    lam = 1.0 + p.friction_load_sensitivity * (fz - p.nominal_load) / p.nominal_load
    a = contact_half_length(fz, 7.5, p)
    theta = 2.0 * p.tread_stiffness * a * a * np.exp(
        p.stiffness_load_exponent * (fz - p.nominal_load) / p.nominal_load) / (
        3.0 * lam * ice.mu_static * fz)
    c = 1.0 / (theta - 1.0) / ice.stribeck_speed
    closed = m / (lam * ice.mu_kinetic * fz) * (np.exp(c * 15.0) - 1.0) / c
    assert ideal_launch_time(0.0, 15.0, "ice", CAR, fz, mass=m) == pytest.approx(
        closed, rel=5e-5)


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
    # dry cobblestone's lower static μ saturates the brush curve at a smaller force: the
    # power-limited force needs more slip there than on dry asphalt, so the wheel turns
    # faster for it, P/ω gives less, and the corner accelerates less (by the independent
    # search too)
    a_cob = launch_limit("cobblestone_dry", CAR, 20.0, fz)
    assert a_cob == pytest.approx(_limit("cobblestone_dry", 20.0, fz), rel=1e-3)
    assert a_cob < a20


def test_ideal_launch_rejects_what_cannot_be_reached() -> None:
    with pytest.raises(ValueError, match="target_speed"):
        ideal_launch(10.0, 5.0, "snow", CAR)
    weak = get_vehicle("passenger_car")
    import dataclasses

    weak = dataclasses.replace(weak, motor=dataclasses.replace(weak.motor, max_power=300.0))
    with pytest.raises(ValueError, match="cannot accelerate"):
        ideal_launch(0.0, 40.0, "dry_asphalt", weak)


def test_a_hill_the_tire_cannot_climb_is_refused_with_its_grade() -> None:
    # Found by scripts/soak.py: a hill start on ice up a 5 % grade (the multibody half car)
    # cannot be made, and its T* table had 0·inf = NaN at rest beside the clear refusal.
    import warnings

    from tire_env.physics.road_profile import RoadProfile

    env = gym.make("tire_env/Traction-v0", world="multibody", surface="ice",
                   road_profile=RoadProfile(grade=5.0), observation="true")
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        with pytest.raises(ValueError, match=r"on ice up a 5 % grade .*and the grade"):
            env.reset(seed=0)
    env = gym.make("tire_env/Traction-v0", world="multibody", surface="snow",
                   road_profile=RoadProfile(grade=5.0), observation="true")
    env.reset(seed=0)  # snow at 5 % can: the suite's hill start
    assert 30.0 < env.unwrapped.ideal_time < 40.0


# ---- through the env ------------------------------------------------------------------------

def _run(env: gym.Env, act: Any, options: dict[str, Any], seed: int = 0,
         truncated_ok: bool = False) -> dict[str, float]:
    """The launch's episode metrics; with ``truncated_ok`` a launch cut by the time limit
    gives the metrics of its part so far (``truncated`` 1.0), else it fails the test."""
    obs, info = env.reset(seed=seed, options=options)
    if hasattr(act, "reset"):
        act.reset()
    while True:
        obs, _, term, trunc, info = env.step(act(obs, info) if callable(act)
                                             else act.act(obs, info))
        if term or trunc:
            if term:
                return {**info["episode_metrics"], "truncated": 0.0}
            assert truncated_ok, "the launch was truncated"
            # the TimeLimit wrapper cut it: the env's own account of the launch so far
            return {**env.unwrapped._episode_metrics(), "truncated": 1.0}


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
            # (a launch the time limit cuts has not beaten T* either: its efficiency is
            # that of the launch so far, T*/T_limit)
            m = _run(env, make_controller(name, env), {**options, "initial_speed": v0},
                     truncated_ok=True)
            effs[(name, v0)] = m["efficiency"]
    for seed in range(4):
        m = _run(env, RandomActions(seed), {**options, "initial_speed": 0.0}, seed=seed,
                 truncated_ok=True)
        effs[("random", seed)] = m["efficiency"]
    assert max(effs.values()) <= 1.0, effs


@pytest.mark.parametrize("surface", UNIFORM)
def test_the_oracle_launches_within_3_percent_of_the_ideal(surface: str) -> None:
    # The goal of the traction task's reference: efficiency ≥ 0.97 from rest to 15 m/s
    # (the compare suite's launch) on every uniform surface, estimated observations
    # beside its privileged truth. Measured: wet asphalt 0.974 (0.960 when it fed
    # forward 93 % of the peak-holding torque, as under braking), wet cobblestone 0.983.
    env = gym.make("tire_env/Traction-v0", observation="estimated")
    m = _run(env, make_controller("oracle", env), {"surface": surface, "initial_speed": 0.0})
    assert m["efficiency"] >= 0.97, m


def test_spinning_is_visible_in_the_metrics() -> None:
    # Snow's friction falls with the sliding speed toward μ_∞ (the speed-extended fit,
    # docs/physics.md, "Surfaces"): full torque spins the wheel up to tens of m/s of
    # sliding, so it launches at about μ_∞/μ_peak of the ideal rate and wastes energy
    # in the contact the whole launch; the oracle holds the peak.
    env = gym.make("tire_env/Traction-v0", observation="true", target_speed=5.0)
    spin = _run(env, make_controller("full_brake", env), {"surface": "snow"})
    grip = _run(env, make_controller("oracle", env), {"surface": "snow"})
    snow = SURFACES["snow"]
    ratio = snow.mu_sliding / _peak_mu("snow", 2.5, CAR.normal_load)
    assert spin["efficiency"] < 1.2 * ratio < 0.5 * grip["efficiency"], (spin, grip)
    assert spin["beyond_peak_time"] >= 0.95 * spin["launch_time"]
    assert spin["beyond_peak_distance"] >= 0.95 * spin["distance"]
    assert spin["max_beyond_peak_duration"] == pytest.approx(spin["beyond_peak_time"])
    assert grip["beyond_peak_time"] <= 0.1
    # the spinning wheel slides faster than the target speed nearly the whole launch, at
    # μ ≥ μ_∞
    assert spin["contact_energy"] > 50 * grip["contact_energy"]
    assert spin["contact_energy"] > snow.mu_sliding * CAR.normal_load * 5.0 \
        * spin["launch_time"]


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
    # full torque on ice spins the wheel until its sliding friction is near zero (ice's
    # fit decays to μ_∞ = 0): it may not reach the target in the env's time limit
    full = _run(env, make_controller("full_brake", env), {"surface": surface},
                truncated_ok=True)
    assert tcs["max_beyond_peak_duration"] <= 0.2, tcs
    if full["beyond_peak_time"] > 0.2 and _falls_after_peak(surface):
        assert tcs["launch_time"] < full["launch_time"], (tcs, full)


def test_surfaces_where_mu_falls_after_its_peak() -> None:
    # the same as their speed-extended Burckhardt references say at 5 m/s: ice too, whose
    # flat static curve falls with the sliding speed (e^(−c4·s·v))
    falling = {s for s in SURFACES if _falls_after_peak(s)}
    ref = {s for s, surf in SURFACES.items()
           if surf.reference.mu(1.0, 5.0) < 0.95 * surf.reference.peak(5.0)[1]}
    assert falling == ref
    assert {"snow", "wet_asphalt", "cobblestone_wet", "dry_asphalt", "ice"} <= falling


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


def test_a_truncated_launch_carries_its_episode_metrics() -> None:
    """Full throttle on ice spins (μ falls with the sliding speed) and never reaches the
    target: the env truncates the launch at its own time limit, and the last info holds
    the episode metrics (in the vector env too)."""
    from tire_env.envs.traction_env import LAUNCH_TIME_LIMIT

    env = gym.make("tire_env/Traction-v0", surface="ice", observation="true")
    assert env.spec.max_episode_steps is None  # the task's own limit, not a wrapper's
    env.reset(seed=0)
    steps, info, trunc, term = 0, {}, False, False
    while not (term or trunc):
        _, _, term, trunc, info = env.step(np.array([1.0], dtype=np.float32))
        steps += 1
        if not (term or trunc):
            assert "episode_metrics" not in info
    assert trunc and not term
    assert steps == round(LAUNCH_TIME_LIMIT * 100)  # 100 Hz control steps
    m = info["episode_metrics"]
    assert m["beyond_peak_time"] > 0.9 * LAUNCH_TIME_LIMIT  # spinning all along
    venv = gym.make_vec("tire_env/Traction-v0", num_envs=2,
                        vectorization_mode="vector_entry_point",
                        surface="ice", observation="true")
    venv.reset(seed=0)
    for k in range(steps):
        _, _, term_v, trunc_v, info_v = venv.step(np.ones((2, 1), dtype=np.float32))
        assert not term_v.any() and trunc_v.all() == (k == steps - 1)
    assert "episode_metrics" in info_v


def _hill_start(surface: str, grade: float, controller: str, seed: int = 0,
                initial_speed: float = 0.0) -> tuple[float, dict[str, Any], float]:
    """A launch of the multibody half car up ``grade`` % from ``initial_speed`` [m/s],
    estimated observations: (largest |v̂ − v| [m/s], episode metrics, the filter's a_x
    offset)."""
    from tire_env.physics.road_profile import RoadProfile

    env = gym.make("tire_env/Traction-v0", world="multibody", surface=surface,
                   road_profile=RoadProfile(grade=grade), observation="estimated")
    ctrl = make_controller(controller, env)
    obs, info = env.reset(seed=seed, options={"initial_speed": initial_speed})
    ctrl.reset()
    offset = env.unwrapped.sensing.pipeline.accel_offset
    worst = 0.0
    while True:
        obs, _, term, trunc, info = env.step(ctrl.act(obs, info))
        worst = max(worst, abs(info["estimated"]["speed"] - info["true"]["speed"]))
        if term or trunc:
            return worst, info["episode_metrics"], offset


def test_a_hill_start_reads_the_grade_at_rest_and_the_speed_estimate_holds() -> None:
    """Up a 5 % grade the chassis accelerometer reads g·sin(grade) = 0.49 m/s² that is
    no acceleration: integrated, the speed estimate once ran to 30 m/s with the car at
    5 m/s and the TCS never finished. The filter now takes the reading at rest before the
    launch as its offset (Sensing._standstill): the estimate stays within 5 % of the
    target speed and the TCS launches."""
    worst, m, offset = _hill_start("snow", 5.0, "rule_based")
    g_sin = 9.81 * math.sin(math.atan(0.05))
    assert offset == pytest.approx(g_sin, abs=0.01)  # the grade, to the noise's mean
    assert worst <= 0.05 * 15.0, worst
    assert m["efficiency"] is not None and m["efficiency"] > 0.6, m


def test_a_rolling_hill_start_reads_the_grade_while_cruising() -> None:
    """From 20 km/h up 5 % on snow there is no standstill: the offset is read while the
    car cruises before the episode (true acceleration zero). Without it the speed
    estimate ran 29.6 m/s off and no estimating controller finished."""
    worst, m, offset = _hill_start("snow", 5.0, "rule_based", initial_speed=20 / 3.6)
    g_sin = 9.81 * math.sin(math.atan(0.05))
    assert offset == pytest.approx(g_sin, abs=0.01)
    assert worst <= 0.05 * 15.0, worst
    assert m["efficiency"] is not None and m["efficiency"] > 0.6, m


def test_the_standstill_offset_is_noise_alone_on_a_flat_road_at_rest_and_rolling() -> None:
    env = gym.make("tire_env/Traction-v0", world="multibody", surface="dry_asphalt",
                   observation="estimated")
    for options in (None, {"initial_speed": 5.0}):  # at rest, and cruising at 18 km/h
        env.reset(seed=3, options=options)
        sens = env.unwrapped.sensing
        sigma = sens.accel_params.noise_std * sens.noise
        n = round(STANDSTILL_HOLD * env.unwrapped.sensing.rate)
        offset = env.unwrapped.sensing.pipeline.accel_offset
        assert 0.0 < abs(offset) < 5 * sigma / math.sqrt(n), (options, offset)
    qs = gym.make("tire_env/Traction-v0", surface="dry_asphalt", observation="estimated")
    qs.reset(seed=3)  # the single-wheel world's a_x has no gravity in it
    assert qs.unwrapped.sensing.pipeline.accel_offset == 0.0
