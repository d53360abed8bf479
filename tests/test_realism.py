"""The error sources of the in-tire sensor (tire_env.sensors.realism): each has the size
its docstring states and vanishes when switched off."""

from __future__ import annotations

import math

import numpy as np
import pytest

from estimators.contact_patch import PatchConfig, estimate_contact_patch
from tire_env.params import GRAVITY, get_vehicle
from tire_env.physics.tire import contact_half_length, effective_radius
from tire_env.sensors.intelligent_tire import IntelligentTire, default_accelerometer
from tire_env.sensors.realism import (
    P_ATM,
    PRESETS,
    T_REF,
    TEXTURE,
    SensorRealism,
    get_realism,
    pressure_ratio,
    vibration_rms,
)

CAR = get_vehicle("passenger_car")
IDEAL = PRESETS["ideal"]


def _run(realism: SensorRealism, *, speed: float = 15.0, load: float = 4000.0,
         seconds: float = 1.5, rate: float = 1000.0, noise: bool = False, seed: int = 1,
         axes: str = "all", texture: float = 1.0, dt: float = 1e-3):
    """A steady run of the car tire; returns (samples, half-length, sensor)."""
    tire = CAR.tire
    spec = default_accelerometer(CAR, sample_rate_hz=rate)
    if not noise:
        spec = spec.replace(noise_density=0.0, adc_bits=0)
    a = float(contact_half_length(load, speed, tire))
    omega = speed / float(effective_radius(load, speed, tire))
    t = np.arange(0.0, seconds + dt / 2, dt)
    sensor = IntelligentTire(CAR, spec, rng=seed, realism=realism, axes=axes,
                             noise_draw="output" if axes != "all" else "grid")
    sensor.texture = texture
    smp = sensor.step(t, omega * t, np.full_like(t, omega), np.full_like(t, a))
    return smp, a, sensor


def _length(smp, rate: float = 1000.0, refinement: str = "centroid") -> float:
    est = estimate_contact_patch(smp.t, smp.circumferential, smp.encoder_angle,
                                 smp.true_omega * CAR.rolling_radius, sample_rate_hz=rate,
                                 config=PatchConfig(refinement=refinement))
    assert est.valid.sum() >= 3
    return float(np.mean(est.length[est.valid]))


def test_presets_and_the_ideal_switch():
    assert get_realism(None).ideal and get_realism("ideal").ideal
    assert not get_realism("paper").ideal
    for field in ("bending_length", "vibration_density", "pressure_std", "tilt_std",
                  "jitter_std", "eccentricity"):
        assert getattr(PRESETS["paper"], field) > 0.0, field
    with pytest.raises(ValueError, match="sensor_realism"):
        get_realism("realistic")
    with pytest.raises(ValueError, match="bending_length"):
        SensorRealism(bending_length=-0.1)


def test_the_ideal_preset_is_todays_sensor_bit_for_bit():
    a, _, _ = _run(None, noise=True)
    b, _, _ = _run(IDEAL, noise=True)
    np.testing.assert_array_equal(a.circumferential, b.circumferential)
    np.testing.assert_array_equal(a.radial, b.radial)


def test_peaks_lead_and_lag_the_edges_by_the_bending_length():
    """The peak-to-peak length grows by 2·l_b (l_b = 1.5 % of R at p_ref), an absolute
    amount: its share of the length falls with the load."""
    real = IDEAL.replace(bending_length=0.015, pressure_shift=False)
    lb = 0.015 * CAR.tire.radius * (CAR.tire.reference_pressure
                                    / CAR.tire.inflation_pressure) ** 0.25
    for load in (2500.0, 5000.0):
        ideal, a, _ = _run(IDEAL, load=load)
        bent, _, _ = _run(real, load=load)
        grown = _length(bent) - _length(ideal)
        assert grown == pytest.approx(2.0 * lb, rel=0.1), load
    off, _, _ = _run(IDEAL.replace(bending_length=0.0))
    assert _length(off) == _length(_run(IDEAL)[0])


def test_the_forward_shift_moves_both_peaks_by_the_rolling_resistance_lever():
    """With the shift on, the patch centre moves forward by f_r(V)·R: both peak times move
    earlier by that over the liner speed; the length stays."""
    base = IDEAL.replace(bending_length=0.015, pressure_shift=False)
    v = 25.0
    s0, _, _ = _run(base, speed=v, rate=20000.0)
    s1, _, _ = _run(base.replace(pressure_shift=True), speed=v, rate=20000.0)
    e0 = estimate_contact_patch(s0.t, s0.circumferential, s0.encoder_angle, s0.true_omega
                                * CAR.rolling_radius, sample_rate_hz=20000.0)
    e1 = estimate_contact_patch(s1.t, s1.circumferential, s1.encoder_angle, s1.true_omega
                                * CAR.rolling_radius, sample_rate_hz=20000.0)
    ok = e0.valid & e1.valid
    shift = CAR.tire.rolling_resistance * CAR.tire.radius * (1.0 + (v / 33.0) ** 2)
    omega = float(s0.true_omega[0])
    dt_expected = shift / CAR.tire.liner_radius / omega
    dt = np.mean(e0.t_entry[ok] - e1.t_entry[ok])
    assert dt == pytest.approx(dt_expected, rel=0.1)
    assert np.mean(e1.length[ok]) == pytest.approx(np.mean(e0.length[ok]), rel=2e-3)


def test_pressure_follows_the_gas_temperature_and_sets_the_footprint():
    real = IDEAL.replace(temperature_std=1.0)
    patch_p = CAR.tire.inflation_pressure
    from tire_env.sensors.realism import Constants, patch_of, sensed_patch

    c = Constants(1.0, 10.0, 0.0, 0.0)  # 10 K warmer than the set pressure
    ratio = pressure_ratio(real, c, patch_of(CAR.tire), 0.0)
    expected = ((patch_p + P_ATM) * (1.0 + 10.0 / T_REF) - P_ATM) / patch_p
    assert ratio == pytest.approx(expected, rel=1e-12)
    assert ratio == pytest.approx(1.0 + 331325.0 * 10.0 / T_REF / patch_p, rel=1e-9)  # +6.2 %
    a_s, _ = sensed_patch(real, c, patch_of(CAR.tire), 0.1, 50.0, 0.0)
    assert a_s == pytest.approx(0.1 * ratio ** (-0.4), rel=1e-12)
    # the warm-up: 0.005 K/s for 600 s is 3 K more
    warm = IDEAL.replace(warmup_rate=0.005)
    r600 = pressure_ratio(warm, Constants(1.0, 0.0, 0.0, 0.0), patch_of(CAR.tire), 600.0)
    assert r600 - 1.0 == pytest.approx(331325.0 * 3.0 / T_REF / patch_p, rel=1e-9)
    # and through the signal: a sensor drawn 2 % over the set pressure measures the shorter
    # footprint of (1.02)^(-n/2)
    real = IDEAL.replace(pressure_std=0.02)
    ideal_len = _length(_run(IDEAL)[0])
    for seed in (1, 2, 3):
        smp, _, sensor = _run(real, seed=seed)
        factor = sensor.constants.pressure_factor ** (-0.5 * CAR.tire.pressure_exponent)
        assert _length(smp) / ideal_len == pytest.approx(factor, abs=1.5e-3)


def test_in_patch_vibration_has_the_stated_rms_grows_with_speed_and_texture():
    real = IDEAL.replace(vibration_density=0.5)
    for speed, texture in ((10.0, 1.0), (25.0, 1.0), (10.0, TEXTURE["cobblestone_dry"])):
        ideal, a, _ = _run(IDEAL, speed=speed, axes="circumferential", seconds=4.0)
        vib, _, sensor = _run(real, speed=speed, axes="circumferential", seconds=4.0,
                              texture=texture)
        diff = vib.circumferential - ideal.circumferential
        theta = math.asin(a / CAR.tire.radius)
        psi = np.remainder(vib.true_angle + math.pi, 2 * math.pi) - math.pi
        inside = np.abs(psi) < 0.9 * theta
        outside = np.abs(psi) > 1.2 * theta
        expected = vibration_rms(real, sensor.spec.bandwidth, vib.true_omega[0]
                                 * CAR.tire.radius, texture)
        assert np.sqrt(np.mean(diff[inside] ** 2)) == pytest.approx(expected, rel=0.15)
        assert np.all(diff[outside] == 0.0)
    assert vibration_rms(real, 400.0, 25.0, 1.0) == pytest.approx(
        2.5 ** 1.5 * vibration_rms(real, 400.0, 10.0, 1.0))
    assert TEXTURE["cobblestone_dry"] >= 3.0 * TEXTURE["dry_asphalt"]


def test_a_tilted_axis_reads_the_radial_acceleration():
    tilt = math.radians(2.0)
    real = IDEAL.replace(tilt_std=tilt)  # the drawn tilt is tilt_std·N(0, 1)
    ideal, _, _ = _run(IDEAL, speed=12.0)  # radial spikes below the range: no clipping
    sensor_smp, _, sensor = _run(real, speed=12.0)
    drawn = sensor.constants.tilt
    expected = math.cos(drawn) * ideal.circumferential + math.sin(drawn) * ideal.radial
    np.testing.assert_allclose(sensor_smp.circumferential, expected, rtol=0, atol=1e-9)
    # the crosstalk is sin(tilt)·ω²R: 2° at 20 m/s is ~45 m/s² off the patch
    off = math.sin(tilt) * (20.0 / CAR.rolling_radius) ** 2 * CAR.tire.liner_radius
    assert 40.0 < off < 50.0
    off_real, _, _ = _run(IDEAL.replace(tilt_std=0.0), speed=12.0)
    np.testing.assert_array_equal(off_real.circumferential, ideal.circumferential)


def test_sample_jitter_moves_the_signal_by_its_slope_times_the_jitter():
    sigma = 20e-6
    real = IDEAL.replace(jitter_std=sigma)
    ideal, _, _ = _run(IDEAL, speed=20.0, rate=2000.0, dt=5e-4)
    jit, _, _ = _run(real, speed=20.0, rate=2000.0, dt=5e-4)
    diff = jit.circumferential - ideal.circumferential
    slope = np.gradient(ideal.circumferential, ideal.t)
    # the filter averages the jitter of the m internal samples of each output sample
    m = default_accelerometer(CAR, sample_rate_hz=2000.0).internal_steps
    expected = np.sqrt(np.mean(slope ** 2)) * sigma
    got = np.sqrt(np.mean(diff ** 2))
    assert 0.3 * expected / math.sqrt(m) < got < 1.5 * expected
    assert np.max(np.abs(diff)) > 0.0


def test_encoder_eccentricity_is_a_once_per_revolution_angle_error():
    real = IDEAL.replace(eccentricity=1e-3)
    smp, _, sensor = _run(real, speed=10.0)
    phase = sensor.constants.encoder_phase
    err = smp.encoder_angle - smp.true_angle
    expected = 1e-3 * np.sin(smp.true_angle + phase)
    res = 2.0 * math.pi / sensor.encoder.counts_per_rev
    assert np.max(np.abs(err - expected)) <= res * 1.0001
    assert np.max(np.abs(err)) > 0.9e-3
    ideal, _, _ = _run(IDEAL, speed=10.0)
    assert np.max(np.abs(ideal.encoder_angle - ideal.true_angle)) <= res * 1.0001


def test_the_radial_axis_saturates_at_the_sensors_range():
    """±500 g for car tires: the radial edge spikes at 100 km/h exceed it and clip."""
    smp, _, sensor = _run(IDEAL, speed=100 / 3.6, noise=True, seconds=0.5)
    fs = sensor.spec.full_scale
    assert fs == pytest.approx(500.0 * GRAVITY)
    assert np.max(smp.radial) == pytest.approx(fs - sensor.spec.lsb)
    assert np.max(np.abs(smp.radial)) <= fs
    free = IntelligentTire(CAR, sensor.spec.replace(range_g=5000.0), rng=1)
    t = np.arange(0.0, 0.5, 1e-3)
    a = float(contact_half_length(4000.0, 100 / 3.6, CAR.tire))
    w = 100 / 3.6 / CAR.rolling_radius
    unclipped = free.step(t, w * t, np.full_like(t, w), np.full_like(t, a)).radial
    assert np.max(unclipped) > fs  # without the range the spikes would pass it
