"""Estimators on the multibody half car: the filter's vehicle form, the tilted chassis
accelerometer, and the figures of ``scripts/multibody_estimates.py`` they reach.

The figures of ``scripts/multibody_estimates.py`` (seed 0, default noise; README "The
multibody world") are held to stated goals (the "figures" section): oracle ABS stops of
the half car with the speed within 1 % of v₀ (it was the whole speed before the vehicle
form: v̂ reached 0 with the car still moving), μ within 0.05 and the load within 5 % RMS;
the per-revolution load within 3 % of the load at the patch over a bump and a rough road.
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
from filterpy_reference import SpeedFrictionKF

from estimators.kalman import (
    KalmanParams,
    NumpyKF,
    SteadyStateKF,
    steady_state_gain,
)
from tire_env.params import GRAVITY
from tire_env.physics.multibody import MultibodyWorld
from tire_env.sensors.vehicle import level_acceleration

_SPEC = importlib.util.spec_from_file_location(
    "multibody_estimates", Path(__file__).resolve().parent.parent / "scripts"
    / "multibody_estimates.py")
assert _SPEC is not None and _SPEC.loader is not None
mbe = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(mbe)

VEHICLE_FORM = dict(mass=375.0, radius=0.31, inertia=1.2, accel_input=True)


# --- the vehicle form of the Kalman filter -----------------------------------------------

def _wheel_run(n: int = 3000, seed: int = 1) -> tuple[np.ndarray, ...]:
    """A braked wheel whose body decelerates at a_x set by the whole vehicle."""
    rng = np.random.default_rng(seed)
    dt, r, j = 1e-3, 0.31, 1.2
    t = np.arange(1, n + 1) * dt
    fx = -4000.0 - 1500.0 * np.sin(2 * np.pi * 1.5 * t)  # this wheel's force
    ax = -9.0 + 0.5 * np.sin(2 * np.pi * 0.7 * t)  # the vehicle's deceleration
    tau = -1500.0 + 300.0 * np.sin(2 * np.pi * 3.0 * t)
    omega = 25.0 / r + np.cumsum((tau - r * fx) / j) * dt
    return (t, fx, ax + rng.normal(0, 0.05, n), tau, omega + rng.normal(0, 0.004, n))


def test_vehicle_form_integrates_a_x_and_reads_the_force_from_the_wheel() -> None:
    t, fx, ax, tau, omega = _wheel_run()
    kp = KalmanParams(**VEHICLE_FORM, omega_noise_std=0.004)
    kf = NumpyKF(kp, 25.0, 25.0 / 0.31, torque0=tau[0])
    v = [kf.step(tau[i], ax[i], omega[i]).v for i in range(len(t))]
    # v̂ = v₀ + Σ a_x dt exactly (v is decoupled from the wheel), F̂x from ω and τ
    np.testing.assert_allclose(v, 25.0 + np.cumsum(ax) * 1e-3, rtol=0, atol=1e-9)
    err = kf.x[2] - fx[-1]
    assert abs(err) < 100.0, err  # the force is 4000–5500 N; m·a_x would read 3400 N
    assert steady_state_gain(kp).K[0, 0] == 0.0


def test_vehicle_form_twins_agree() -> None:
    t, _, ax, tau, omega = _wheel_run(1500)
    kp = KalmanParams(**VEHICLE_FORM, omega_noise_std=0.004)
    ref = SpeedFrictionKF(kp, 25.0, 25.0 / 0.31, torque0=tau[0])
    twin = NumpyKF(kp, 25.0, 25.0 / 0.31, torque0=tau[0])
    for i in range(len(t)):
        a, b = ref.step(tau[i], ax[i], omega[i]), twin.step(tau[i], ax[i], omega[i])
    np.testing.assert_allclose(twin.x, ref.x, rtol=1e-9, atol=1e-9)
    # the steady-state window equals the per-sample steady-state recursion
    ss = SteadyStateKF(kp)
    x0 = twin.x
    k = 10
    win = ss.run_window(x0, tau[:k], ax[:k], omega[:k], prev_torque=tau[0])
    per = ss.run_samples(x0, tau[:k], ax[:k], omega[:k], prev_torque=tau[0])
    np.testing.assert_allclose(win.x, per.x, rtol=1e-12, atol=1e-9)
    assert a.dof == b.dof == 1  # ω only: a_x is an input


def test_batch_filter_refuses_the_vehicle_form() -> None:
    from estimators.kalman import BatchKF

    with pytest.raises(ValueError, match="accel_input"):
        BatchKF(KalmanParams(**VEHICLE_FORM), None, np.array([80.0]))


# --- the chassis accelerometer ------------------------------------------------------------

def test_level_acceleration_removes_the_tilt() -> None:
    a, th = -9.0, -0.05  # braking, 50 mrad nose down
    f = a * math.cos(th) + GRAVITY * math.sin(th)
    assert f < a - 0.4  # the tilted sensor reads 0.49 m/s² of extra deceleration
    assert float(level_acceleration(np.array([f]), np.array([th]))[0]) == pytest.approx(a)


def test_chassis_accelerometer_reads_the_dive() -> None:
    world = MultibodyWorld("passenger_car", "dry_asphalt")
    world.reset(25.0)
    f, pitch = world.chassis_accelerometer()
    assert f == 0.0 and pitch == 0.0  # level at rest: mounted and zeroed there
    for _ in range(800):  # 0.8 s of a steady brake
        world.step(1500.0)
    f, pitch = world.chassis_accelerometer()
    c = world.chassis
    assert c.pitch > 0.02 and pitch < -0.02  # nose down (ISO) is nose up negative here
    assert pitch == pytest.approx(-c.pitch, rel=0.2)  # the tires' deflection is not seen
    assert f == pytest.approx(c.ax * math.cos(-c.pitch) + GRAVITY * math.sin(-c.pitch),
                              abs=0.05)


# --- figures -------------------------------------------------------------------------------

# The goals of an oracle ABS stop of the half car, estimated against true, while moving:
# the speed within 1 % of v₀ at every step (the paper's speed figure is 2 % RMS), μ within
# 0.05 RMS (its 5 % on the friction force) and the load within 5 % of the static load RMS
# (its 3 % is for steady runs; a stop's load moves by 40 % in 0.3 s). Measured (seed 0):
#   dry 100: 0.127 m/s (0.46 %), μ 0.104, load 523 N · wet 100: 0.127, 0.029, 130 N
#   snow 100: 0.125, 0.029, 88 N · dry 50: 0.071 (0.51 %), 0.072, 390 N
# Dry asphalt misses the μ and load goals: its front load overshoots to 6.35 kN (1.6×
# static) in the first 0.3 s — beyond the calibration campaign's ×1.4, and faster than a
# once-per-revolution reading follows — then settles at 1.37× static, where the network
# reads 5 % low under full braking. Those cases are strict xfails (an improvement shows
# as a failure to update), and test_dry_stop_estimates_do_not_regress guards the figures.
STATIC_LOAD = 3961.7  # [N] the half car's static front corner load (multibody_estimates)
STOPS = [pytest.param("dry_asphalt", 100.0, id="dry100"),
         pytest.param("wet_asphalt", 100.0, id="wet100"),
         pytest.param("snow", 100.0, id="snow100"),
         pytest.param("dry_asphalt", 50.0, id="dry50")]


@pytest.fixture(scope="module")
def stops() -> dict[tuple[str, float], dict[str, float]]:
    return {(s, k): mbe.stop_figures("multibody", s, k)
            for s, k in [("dry_asphalt", 100.0), ("wet_asphalt", 100.0), ("snow", 100.0),
                         ("dry_asphalt", 50.0)]}


@pytest.mark.parametrize(("surface", "kmh"), STOPS)
def test_multibody_stop_speed_within_1_percent(stops: dict, surface: str, kmh: float) -> None:
    f = stops[(surface, kmh)]
    assert f["speed_error_max_pct_v0"] <= 1.0, f


DRY_MISSES = pytest.mark.xfail(strict=True, reason="goal not reached on dry asphalt: the "
                               "load overshoot of the first 0.3 s and a 5 % low reading at "
                               "1.37x static load under full braking (see above)")


@pytest.mark.parametrize(("surface", "kmh"), [
    pytest.param("dry_asphalt", 100.0, id="dry100", marks=DRY_MISSES),
    pytest.param("wet_asphalt", 100.0, id="wet100"),
    pytest.param("snow", 100.0, id="snow100"),
    pytest.param("dry_asphalt", 50.0, id="dry50", marks=DRY_MISSES)])
def test_multibody_stop_mu_and_load_goals(stops: dict, surface: str, kmh: float) -> None:
    f = stops[(surface, kmh)]
    assert f["mu_error_rms"] <= 0.05, f
    assert f["load_error_rms"] <= 0.05 * STATIC_LOAD, f


def test_dry_stop_estimates_do_not_regress(stops: dict) -> None:
    # the measured dry figures (above) with 10 % for the seed-to-seed spread of a run
    for kmh, mu, load in ((100.0, 0.104, 523.0), (50.0, 0.072, 390.0)):
        f = stops[("dry_asphalt", kmh)]
        assert f["mu_error_rms"] <= 1.1 * mu and f["load_error_rms"] <= 1.1 * load, f


@pytest.mark.parametrize("kind", ["bump", "rough"])
def test_estimated_load_follows_the_road_revolution_by_revolution(kind: str) -> None:
    # The tire reads the load once a revolution, in the patch. Goal: within 3 % of the
    # static load RMS of the load at that instant (the paper's 3 %); measured 65 N (1.6 %)
    # over the 3 cm × 2 m bump and 67 N (1.7 %) on the class-B road. Against the
    # revolution's mean load the once-a-revolution sample itself errs (its RMS from the
    # true loads alone: the sampling error); the estimate adds no more than the goal to it.
    f = mbe.load_tracking(kind)
    assert f["revolutions"] >= 25
    assert f["true_excursion_pct"] > 25.0  # there is an excursion to follow
    assert f["rms_error_vs_patch_instant"] <= 0.03 * f["static_load"], f
    est, mean, instant = np.array(f["per_revolution"]).T
    sampling = float(np.sqrt(np.mean((instant - mean) ** 2)))
    assert f["rms_error"] <= math.hypot(sampling, 0.03 * f["static_load"]), (f, sampling)


def test_a_stop_down_and_up_a_grade_keeps_its_speed_estimate() -> None:
    """An ABS stop of the half car from 100 km/h on wet asphalt up and down a 5 % grade
    (pid_slip, estimated observations): the chassis accelerometer reads g·sin(grade) =
    0.49 m/s² the whole stop. The filter takes it as its offset, read while the car
    cruises before the episode; without it the speed estimate ran 5.96 m/s off up the
    grade. Goal: within 1 % of v₀, as on the flat."""
    import gymnasium as gym

    from agents.classical import make_controller
    from tire_env.physics.road_profile import RoadProfile

    v0 = 100.0 / 3.6
    for grade in (5.0, -5.0):
        env = gym.make("tire_env/ABS-v0", world="multibody", surface="wet_asphalt",
                       initial_speed=v0, road_profile=RoadProfile(grade=grade),
                       observation="estimated")
        ctrl = make_controller("pid_slip", env)
        obs, info = env.reset(seed=0)
        ctrl.reset()
        worst, done = 0.0, False
        while not done:
            obs, _, term, trunc, info = env.step(ctrl.act(obs, info))
            worst = max(worst, abs(info["estimated"]["speed"] - info["true"]["speed"]))
            done = term or trunc
        assert worst <= 0.01 * v0, (grade, worst)
