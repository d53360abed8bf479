"""Estimators on the multibody half car: the filter's vehicle form, the tilted chassis
accelerometer, and the figures of ``scripts/multibody_estimates.py`` they reach.

Figures guarded here (measured with ``scripts/multibody_estimates.py``, seed 0, default
noise; README "The multibody world"): oracle ABS stops of the half car, largest speed
error 0.13 m/s (0.5 % of v₀ from 100 km/h; it was the whole speed before the vehicle
form: v̂ reached 0 with the car still moving), μ error RMS 0.11 dry / 0.04 wet / 0.03
snow from 100 km/h. Per-revolution load against the true load at the patch: RMS 102 N
over the 3 cm × 2 m bump, 122 N on the class-B road (309 N and 277 N against the
revolution means: the tire samples the load once a revolution, in the patch).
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

# (surface, km/h): measured largest speed error [m/s], μ RMS, load RMS [N]
#   dry 100: 0.126, 0.114, 572 · wet 100: 0.129, 0.041, 193 · snow 100: 0.133, 0.029, 79
#   dry 50: 0.092, 0.124, 636; thresholds ≈1.5× (the quasi-static world: ≤0.035 m/s,
#   μ RMS ≤ 0.017, load RMS ≤ 56 N)
STOPS = [("dry_asphalt", 100.0, 0.2, 0.17, 850.0), ("wet_asphalt", 100.0, 0.2, 0.065, 300.0),
         # snow's load: 151 N measured on the shorter MF-Swift contact patch (was < 120)
         ("snow", 100.0, 0.2, 0.045, 165.0), ("dry_asphalt", 50.0, 0.15, 0.19, 950.0)]


@pytest.mark.parametrize(("surface", "kmh", "dv_max", "mu_rms", "fz_rms"), STOPS)
def test_multibody_stop_estimates(surface: str, kmh: float, dv_max: float, mu_rms: float,
                                  fz_rms: float) -> None:
    f = mbe.stop_figures("multibody", surface, kmh)
    assert f["speed_error_max"] < dv_max, f
    assert f["mu_error_rms"] < mu_rms, f
    assert f["load_error_rms"] < fz_rms, f


# measured (N): bump 102 vs the patch / 309 vs the revolution mean; rough 122 / 277
@pytest.mark.parametrize(("kind", "patch_rms", "mean_rms"), [("bump", 160.0, 450.0),
                                                              ("rough", 180.0, 420.0)])
def test_estimated_load_follows_the_road_revolution_by_revolution(
        kind: str, patch_rms: float, mean_rms: float) -> None:
    f = mbe.load_tracking(kind)
    assert f["revolutions"] >= 25
    assert f["true_excursion_pct"] > 25.0  # there is an excursion to follow
    assert f["rms_error_vs_patch_instant"] < patch_rms, f
    assert f["rms_error"] < mean_rms, f
