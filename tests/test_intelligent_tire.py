"""The in-tire accelerometer emulator, the encoder and the sample clock."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tire_env.params import GRAVITY, get_vehicle
from tire_env.physics.tire import contact_half_length, effective_radius
from tire_env.sensors import (
    AccelerometerSpec,
    Encoder,
    IntelligentTire,
    SampleClock,
    default_accelerometer,
    liner_acceleration,
    patch_half_angle,
)
from tire_env.sensors.intelligent_tire import EDGE_FRACTION

TRAILER = get_vehicle("trailer")
TIRE = TRAILER.tire
EDGE = EDGE_FRACTION * TIRE.liner_radius


def _core(psi, omega, a, *, alpha=0.0, grade=0.0, gravity=GRAVITY, hub_x=0.0):
    return liner_acceleration(psi, omega, alpha, a, TIRE.liner_radius, tire_radius=TIRE.radius,
                              edge_length=EDGE, grade=grade, hub_accel_x=hub_x, gravity=gravity)


def _zones(a):
    theta = float(patch_half_angle(a, TIRE.radius))
    eps = min(0.5 * EDGE / TIRE.liner_radius, 0.5 * theta)
    return theta, eps


@pytest.mark.parametrize("speed", [2.0, 6.7, 15.6, 30.0])
@pytest.mark.parametrize("load", [2000.0, 4000.0])
def test_radial_is_centripetal_outside_and_small_inside_the_patch(speed, load):
    a = float(contact_half_length(load, speed, TIRE))
    omega = speed / float(effective_radius(load, speed, TIRE))
    theta, eps = _zones(a)
    psi = np.linspace(-math.pi, math.pi, 20001, endpoint=False)
    grade = 0.02
    rad, _ = _core(psi, omega, a, grade=grade)
    w2r = omega**2 * TIRE.liner_radius
    out = np.abs(psi) > theta + eps
    # gravity removed: g·cos(ψ − β) on the circle, g·cos β on the flat
    assert np.max(np.abs(rad[out] - GRAVITY * np.cos(psi[out] - grade) - w2r)) <= 0.02 * w2r
    inside = np.abs(psi) < theta - eps
    assert inside.sum() > 10
    assert np.max(np.abs(rad[inside] - GRAVITY * math.cos(grade))) < 0.10 * w2r


@pytest.mark.parametrize("speed", [4.0, 15.6])
def test_circumferential_peaks_have_opposite_signs_at_entry_and_exit(speed):
    a = float(contact_half_length(3000.0, speed, TIRE))
    omega = speed / float(effective_radius(3000.0, speed, TIRE))
    theta, eps = _zones(a)
    psi = np.linspace(-0.8, 0.8, 16001)
    _, circ = _core(psi, omega, a, gravity=0.0)
    i_entry, i_exit = int(np.argmin(circ)), int(np.argmax(circ))
    assert circ[i_entry] < 0.0 < circ[i_exit]
    assert circ[i_exit] == pytest.approx(-circ[i_entry], rel=1e-9)
    # the lobes sit on the edges ψ = ∓θ (the point slows entering, speeds up leaving)
    assert psi[i_entry] == pytest.approx(-theta, abs=2e-4)
    assert psi[i_exit] == pytest.approx(theta, abs=2e-4)
    assert np.all(np.abs(circ[np.abs(np.abs(psi) - theta) > eps]) < 1e-9 * omega**2)


def test_kinematics_are_one_consistent_contour():
    """ds/dψ (circumferential), s·b (radial) and the orientation that projects gravity
    belong to one motion: the orientation's rate equals the bending rate, the speed
    returns to its value and the tangent turns exactly once per revolution."""
    a = 0.09
    psi = np.linspace(-math.pi, math.pi, 400001)
    dpsi = psi[1] - psi[0]
    omega = 1.0
    rad, circ = _core(psi, omega, a, gravity=0.0)
    s = TIRE.liner_radius + np.concatenate(([0.0], np.cumsum(0.5 * (circ[1:] + circ[:-1]))
                                            )) * dpsi
    assert s[-1] == pytest.approx(TIRE.liner_radius, rel=1e-9)
    theta = float(patch_half_angle(a, TIRE.radius))
    assert np.min(s) == pytest.approx(TIRE.liner_radius * math.sin(theta) / theta, rel=1e-6)
    b = rad / s
    assert np.sum(0.5 * (b[1:] + b[:-1])) * dpsi == pytest.approx(2.0 * math.pi, rel=1e-6)
    # gravity alone (ω = 0): the sensor axes' turn B(ψ) from (radial, circumferential)
    g_rad, g_circ = _core(psi, 0.0, a)
    turn = np.unwrap(np.arctan2(g_circ, g_rad))
    rate = np.gradient(turn, dpsi)
    assert np.max(np.abs(rate - b)[5:-5]) < 1e-3


def test_angular_acceleration_and_hub_acceleration_enter_the_circumferential_axis():
    a = 0.08
    psi = np.array([2.0, -2.5])  # on the circle
    _, c0 = _core(psi, 20.0, a, gravity=0.0)
    _, c1 = _core(psi, 20.0, a, alpha=-50.0, gravity=0.0)
    assert np.allclose(c1 - c0, -50.0 * TIRE.liner_radius)
    _, ch = _core(psi, 20.0, a, gravity=0.0, hub_x=3.0)
    # hub acceleration projected on the tangent T = (−cos ψ, sin ψ) of the circle
    assert np.allclose(ch - c0, -3.0 * np.cos(psi))


def test_core_broadcasts_over_a_batch_of_wheels():
    psi = np.linspace(-1.0, 1.0, 50)
    omegas = np.array([10.0, 30.0, 50.0])[:, None]
    lengths = np.array([0.07, 0.09, 0.11])[:, None]
    rad, circ = _core(psi[None, :], omegas, lengths)
    assert rad.shape == circ.shape == (3, 50)
    for k in range(3):
        r1, c1 = _core(psi, float(omegas[k, 0]), float(lengths[k, 0]))
        assert np.allclose(rad[k], r1, rtol=1e-12, atol=1e-9)
        assert np.allclose(circ[k], c1, rtol=1e-12, atol=1e-9)


# --- the emulator ------------------------------------------------------------------------


def _states(speed=15.0, load=3000.0, duration=1.0, dt=1e-3, decel=0.0):
    t = np.arange(0.0, duration + 0.5 * dt, dt)
    v = np.maximum(speed - decel * t, 0.0)
    fz = np.full_like(t, load)
    a = contact_half_length(fz, v, TIRE)
    w = v / effective_radius(fz, v, TIRE)
    ang = np.concatenate(([0.0], np.cumsum(0.5 * dt * (w[1:] + w[:-1]))))
    return t, ang, w, a, fz


def _quiet(fs=1000.0, **kw):
    return AccelerometerSpec(sample_rate_hz=fs, noise_density=0.0, adc_bits=0,
                             range_g=1e4, **kw)


def test_emulator_radial_outside_patch_and_true_length():
    t, ang, w, a, fz = _states(speed=15.0)
    sensor = IntelligentTire(TRAILER, _quiet(fs=5000.0, bandwidth_hz=1e5), rng=0)
    smp = sensor.step(t, ang, w, a, normal_load=fz)
    assert np.all(np.diff(smp.t) > 0.0)
    assert np.allclose(np.diff(smp.t), 1.0 / 5000.0)
    psi = np.remainder(smp.true_angle + math.pi, 2 * math.pi) - math.pi
    theta, eps = _zones(float(a[0]))
    far = np.abs(psi) > theta + eps + 0.05
    w2r = smp.true_omega**2 * TIRE.liner_radius
    grav = GRAVITY * np.cos(psi)
    assert np.max(np.abs(smp.radial[far] - grav[far] - w2r[far]) / w2r[far]) < 0.02
    assert np.allclose(smp.true_contact_length, 2.0 * a[0])
    assert np.allclose(smp.true_normal_load, 3000.0)
    assert np.max(np.abs(smp.lateral)) == 0.0


def test_noise_saturation_and_quantization():
    t, ang, w, a, _ = _states(speed=15.0)
    spec = AccelerometerSpec(sample_rate_hz=1000.0, range_g=20.0)
    smp = IntelligentTire(TRAILER, spec, rng=3).step(t, ang, w, a)
    fs = spec.full_scale
    assert np.max(smp.radial) == pytest.approx(fs - spec.lsb)  # ω²R ≈ 73 g clips at 20 g
    assert np.min(smp.circumferential) >= -fs
    for x in (smp.radial, smp.circumferential, smp.lateral):
        q = x / spec.lsb
        assert np.allclose(q, np.round(q), atol=1e-6)
    # lateral is noise only: its RMS is the spec's
    assert np.std(smp.lateral) == pytest.approx(spec.noise_rms, rel=0.1)
    assert spec.noise_rms == pytest.approx(spec.noise_density * math.sqrt(math.pi / 2 * 400.0))


def test_dropouts_are_nan_samples():
    t, ang, w, a, _ = _states(duration=2.0)
    spec = AccelerometerSpec(dropout_probability=0.05)
    smp = IntelligentTire(TRAILER, spec, rng=1).step(t, ang, w, a)
    lost = np.isnan(smp.circumferential)
    assert 0.02 < lost.mean() < 0.09
    assert np.array_equal(lost, np.isnan(smp.radial))
    assert np.all(np.isfinite(smp.encoder_angle))


@pytest.mark.parametrize("fs", [1000.0, 1333.0, 250.0])
def test_intervals_give_the_same_samples_as_one_call(fs):
    """The env calls the sensor once per 10 ms control step: cutting a run into such
    intervals changes nothing (same clock, noise stream, filter state)."""
    t, ang, w, a, _ = _states(speed=20.0, duration=1.0, decel=8.0)
    spec = AccelerometerSpec(sample_rate_hz=fs, dropout_probability=0.01)
    one = IntelligentTire(TRAILER, spec, rng=7).step(t, ang, w, a)
    sensor = IntelligentTire(TRAILER, spec, rng=7)
    parts = [sensor.step(t[k:k + 11], ang[k:k + 11], w[k:k + 11], a[k:k + 11])
             for k in range(0, len(t) - 1, 10)]
    tt = np.concatenate([p.t for p in parts])
    assert np.array_equal(tt, one.t)
    for name in ("radial", "circumferential", "encoder_angle", "encoder_omega"):
        x = np.concatenate([getattr(p, name) for p in parts])
        y = getattr(one, name)
        assert np.array_equal(np.isnan(x), np.isnan(y))
        ok = ~np.isnan(x)
        # at most one ADC step apart (rounding of the two filter forms)
        assert np.max(np.abs(x[ok] - y[ok])) <= spec.lsb * 1.0001


def test_batch_of_wheels_equals_single_wheels():
    runs = [_states(speed=v, load=f, duration=0.3) for v, f in ((10.0, 2000.0), (20.0, 4000.0))]
    t = runs[0][0]
    spec = _quiet()
    batch = IntelligentTire(TRAILER, spec, rng=0)
    ang = np.stack([r[1] for r in runs])
    w = np.stack([r[2] for r in runs])
    a = np.stack([r[3] for r in runs])
    got = [batch.step(t[k:k + 11], ang[:, k:k + 11], w[:, k:k + 11], a[:, k:k + 11])
           for k in range(0, len(t) - 1, 10)]
    for i, r in enumerate(runs):
        single = IntelligentTire(TRAILER, spec, rng=0).step(t, r[1], r[2], r[3])
        circ = np.concatenate([g.circumferential[i] for g in got])
        assert np.allclose(circ, single.circumferential, atol=1e-7)


def test_same_seed_same_samples_other_seed_other_noise():
    t, ang, w, a, _ = _states(duration=0.5)
    s1 = IntelligentTire(TRAILER, rng=11).step(t, ang, w, a)
    s2 = IntelligentTire(TRAILER, rng=11).step(t, ang, w, a)
    s3 = IntelligentTire(TRAILER, rng=np.random.default_rng(12)).step(t, ang, w, a)
    assert np.array_equal(s1.circumferential, s2.circumferential)
    assert not np.array_equal(s1.circumferential, s3.circumferential)


def test_sample_clock_never_repeats_or_skips():
    clock = SampleClock(1000.0, offset=0.0003)
    taken = np.concatenate([clock.take(k * 0.0007, (k + 1) * 0.0007) for k in range(3000)])
    assert np.array_equal(taken, np.arange(taken[0], taken[-1] + 1))
    assert clock.times(taken[:2]) == pytest.approx([0.0003, 0.0013])


def test_encoder_counts_angle_and_speed():
    enc = Encoder(1024, sample_rate_hz=1000.0)
    t = np.arange(0, 1.0, 1e-3)
    true = 0.3 + 37.0 * t
    r = enc.read(t, true, true_omega=np.full_like(t, 37.0))
    res = 2 * math.pi / 1024
    assert np.all(np.abs(r.angle - true) < res)
    assert np.all(r.angle <= true)
    assert np.allclose(r.omega, 37.0, rtol=1e-3)
    stopped = Encoder(1024, sample_rate_hz=1000.0).read(t, np.full_like(t, 1.0),
                                                        true_omega=np.zeros_like(t))
    assert np.all(stopped.omega == 0.0)


def test_encoder_and_emulator_read_the_wheel_speed():
    t, ang, w, a, _ = _states(speed=20.0, decel=6.0, duration=1.0)
    smp = IntelligentTire(TRAILER, rng=0).step(t, ang, w, a)
    assert np.allclose(smp.encoder_omega, smp.true_omega, rtol=5e-3, atol=0.05)


def test_sample_rate_outside_the_supported_range_is_refused():
    with pytest.raises(ValueError, match="sample_rate_hz"):
        AccelerometerSpec(sample_rate_hz=100.0)
    with pytest.raises(ValueError, match="sample_rate_hz"):
        default_accelerometer("trailer", sample_rate_hz=50000.0)
    assert AccelerometerSpec(sample_rate_hz=20000.0).internal_steps == 1
    assert AccelerometerSpec(sample_rate_hz=250.0).internal_steps == 32
    with pytest.raises(ValueError, match="adc_bits"):
        AccelerometerSpec(adc_bits=2)
    with pytest.raises(ValueError, match="encoder.sample_rate_hz"):
        IntelligentTire(TRAILER, AccelerometerSpec(sample_rate_hz=2000.0),
                        encoder=Encoder(sample_rate_hz=1000.0))


def test_bad_states_name_the_input():
    t, ang, w, a, _ = _states(duration=0.05)
    sensor = IntelligentTire(TRAILER, rng=0)
    bad = ang.copy()
    bad[3] = np.nan
    with pytest.raises(ValueError, match="angle"):
        sensor.step(t, bad, w, a)
    with pytest.raises(ValueError, match="half_length"):
        sensor.step(t, ang, w, -a)
    with pytest.raises(ValueError, match="shape"):
        sensor.step(t, ang[:-1], w, a)
    with pytest.raises(ValueError, match="t must"):
        sensor.step(t[::-1], ang, w, a)
    for value in (np.nan, np.inf):  # a time that is not finite, however it enters
        bad_t = t.copy()
        bad_t[4] = value
        with pytest.raises(ValueError, match="t must be finite"):
            sensor.step(bad_t, ang, w, a)
    bad = a.copy()
    bad[2] = np.nan
    with pytest.raises(ValueError, match="^half_length must be finite"):
        sensor.step(t, ang, w, bad)
    with pytest.raises(ValueError, match="angle, omega must be finite"):
        sensor.step(t, np.full_like(ang, np.inf), np.full_like(w, np.nan), a)
    with pytest.raises(TypeError, match="rng"):
        IntelligentTire(TRAILER, rng="seed")


def test_small_tires_get_a_small_range_sensor():
    robot = default_accelerometer("robot")
    car = default_accelerometer("passenger_car")
    assert robot.range_g < car.range_g
    assert robot.noise_density < car.noise_density


def test_encoder_speed_stays_within_the_true_speeds_through_a_lock():
    # The edge times are interpolated between the samples that bracket each crossing.
    # Latching them from the speed at the sample (as before) put an edge of a wheel that
    # was stopping far back in time and read 6.8 rad/s where the wheel turned at < 1.1
    # (found by the robot experiment's lock-up, NIS 7·10⁴).
    enc = Encoder(16384, sample_rate_hz=1000.0, omega_window=1e-3)
    t = np.arange(0, 0.03, 1e-3)
    w = np.maximum(3.2 - 330.0 * np.maximum(t - 0.01, 0.0), 0.0)  # locks at t ≈ 0.0197
    ang = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * 1e-3)])
    r = enc.read(t, ang, true_omega=w)
    w_max = np.maximum(w, np.concatenate([[w[0]], w[:-1]]))  # fastest in each interval
    assert np.all(r.omega <= w_max * 1.01 + 1e-9), np.c_[r.omega, w_max]
    assert np.all(r.omega >= 0.0)
    assert np.all(r.omega[t > 0.021] == 0.0)
    # the same samples read in chunks give the same speeds (history carried)
    enc2 = Encoder(16384, sample_rate_hz=1000.0, omega_window=1e-3)
    parts = [enc2.read(t[k:k + 7], ang[k:k + 7], true_omega=w[k:k + 7]).omega
             for k in range(0, len(t), 7)]
    assert np.array_equal(np.concatenate(parts), r.omega)


@pytest.mark.parametrize(("cpr", "window", "timer"), [(16384, 1e-3, 1e-6), (1024, 3e-3, 0.0),
                                                   (64, 1e-2, 1e-6)])
def test_encoder_kernel_equals_its_numpy_reference(cpr, window, timer):
    """The M/T speed (tire_env/core/encoder.py, compiled) against the numpy form it
    replaced (tests/numpy_reference.py), bit for bit: one wheel (1-D reads) and a batch of
    three (2-D, the vector env's), history carried over 60 reads, locks, reversals and a
    NaN angle included."""
    from numpy_reference import mt_speed as reference

    from tire_env.sensors.encoder import back_fill, mt_speed

    rng = np.random.default_rng(cpr)
    one = Encoder(cpr, sample_rate_hz=1000.0, omega_window=window, timer_resolution=timer)
    res, w = one.resolution, one.window
    t0, ang0, om0 = 0.0, np.array([0.3, 1.0, -2.0]), np.array([40.0, -5.0, 0.0])
    state = None
    ref_state = None
    for step in range(60):
        t = t0 + np.arange(1, 11) * 1e-3
        om = om0[:, None] + np.cumsum(rng.normal(0.0, 4.0, (3, 10)), axis=1)
        if step % 7 == 3:
            om[0] = 0.0  # a locked wheel
        ang = ang0[:, None] + np.cumsum(om, axis=1) * 1e-3
        if step == 45:
            ang[1, 4] = np.nan
        if state is None:
            hc, he, la, lt = back_fill(t[:1], ang[:, :1], om[:, :1], w, 1000.0, res)
            state = (la, lt, hc, he)
            ref_state = state
        c = np.floor(ang * (1.0 / res))
        with np.errstate(invalid="ignore"):
            got = mt_speed(t, ang, c, state[1], state[0], state[2], state[3], res, timer)
            want = reference(t, ang, c, ref_state[1], ref_state[0], ref_state[2],
                             ref_state[3], res, timer)
            single = one.read(t, ang[0], true_omega=om[0])
        for x, y in zip(got, want, strict=True):
            assert np.array_equal(x, y, equal_nan=True), step
        assert np.array_equal(single.omega, got[0][0]), step  # the encoder's 1-D read
        state = (ang[:, -1:], t[-1:], got[1], got[2])
        ref_state = (ang[:, -1:], t[-1:], want[1], want[2])
        if step == 45:
            ang[1, 4] = 0.5 * (ang[1, 3] + ang[1, 5])
        t0, ang0, om0 = t[-1], ang[:, -1], om[:, -1]


@pytest.mark.parametrize("eccentricity", [0.0, 0.003])
def test_one_wheel_encoder_reads_equal_the_batch_reads(eccentricity):
    """An encoder read one wheel at a time (1-D: the compiled read_row, after the first
    read) gives the counts, angles and speeds of the same encoder read as a batch of one
    (2-D: numpy's eccentricity and floor, then the M/T kernel), bit for bit, over 80
    reads with a lock, a reversal and an off-centre code wheel."""
    rng = np.random.default_rng(4)
    one, two = (Encoder(2048, sample_rate_hz=1000.0, omega_window=3e-3) for _ in range(2))
    for e in (one, two):
        e.set_eccentricity(eccentricity, 0.7)
    t0, a0, w0 = 0.0, 0.4, 30.0
    for step in range(80):
        t = t0 + np.arange(1, 11) * 1e-3
        om = w0 + np.cumsum(rng.normal(0.0, 3.0, 10))
        if 30 <= step < 36:
            om[:] = 0.0  # locked
        if step >= 60:
            om = -np.abs(om)  # reversing
        ang = a0 + np.cumsum(om) * 1e-3
        r1 = one.read(t, ang, true_omega=om)
        r2 = two.read(t, ang[None, :], true_omega=om[None, :])
        for x, y in zip(r1, r2, strict=True):
            assert x.dtype == y.dtype and np.array_equal(x, y[0]), step
        t0, a0, w0 = t[-1], ang[-1], om[-1]


@pytest.mark.parametrize("vehicle", ["passenger_car", "trailer", "robot"])
def test_contour_kernel_equals_its_numpy_reference(vehicle):
    """The liner's specific force (tire_env/core/liner.py, compiled) against the
    broadcasting numpy form it replaced (tests/numpy_reference.py) to round-off, both
    axes: every angle of several turns (both signs, beyond ±π), patches from none to
    beyond the largest half-angle, speeds, accelerations, hub force and grade drawn at
    random, dense samples across the edge zones; and the public function on a batch."""
    from numpy_reference import liner as reference

    tire = get_vehicle(vehicle).tire
    edge = EDGE_FRACTION * tire.liner_radius
    rng = np.random.default_rng(7)
    n = 20000
    a_nom = float(contact_half_length(get_vehicle(vehicle).normal_load, 10.0, tire))
    hl = np.concatenate([rng.uniform(0.0, 3.0 * a_nom, n - 4), [0.0, -1e-3, 2.0 * tire.radius,
                                                                 1e-9]])
    theta = np.arcsin(np.clip(hl / tire.radius, 0.0, math.sin(1.2)))
    near = rng.uniform(-1.3, 1.3, n) * (theta + 0.5 * edge / tire.liner_radius)
    ang = np.where(rng.random(n) < 0.5, near + 2.0 * np.pi * rng.integers(-3, 4, n),
                   rng.uniform(-12.0, 12.0, n))
    om, al = rng.uniform(-150.0, 150.0, n), rng.normal(0.0, 500.0, n)
    grade = rng.uniform(-0.2, 0.2, n)
    fx = rng.normal(0.0, 5.0, n) + GRAVITY * np.sin(grade)
    fz = rng.normal(0.0, 2.0, n) + GRAVITY * np.cos(grade)
    want = reference(ang, om, al, hl, tire.liner_radius, tire.radius, edge, fx, fz)
    got = liner_acceleration(ang, om, al, hl, tire.liner_radius, tire_radius=tire.radius,
                             edge_length=edge, grade=grade, hub_accel_x=fx - GRAVITY * np.sin(grade),
                             hub_accel_z=fz - GRAVITY * np.cos(grade))
    scale = np.abs(om * om * tire.liner_radius) + np.abs(al * tire.liner_radius) + 20.0
    for g, w in zip(got, want, strict=True):
        assert np.all(np.isfinite(g))
        assert np.max(np.abs(g - w) / scale) < 1e-12
    # a batch of wheels (N, samples) with per-wheel patches, and circumferential only
    rad, circ = liner_acceleration(ang[:400].reshape(4, 100), om[:4, None], al[:4, None],
                                   hl[:4, None], tire.liner_radius, tire_radius=tire.radius,
                                   edge_length=edge, radial=True)
    none, circ2 = liner_acceleration(ang[:400].reshape(4, 100), om[:4, None], al[:4, None],
                                     hl[:4, None], tire.liner_radius, tire_radius=tire.radius,
                                     edge_length=edge, radial=False)
    want = reference(ang[:400].reshape(4, 100), om[:4, None], al[:4, None], hl[:4, None],
                     tire.liner_radius, tire.radius, edge, 0.0, GRAVITY)
    assert none is None and np.array_equal(circ, circ2)
    assert rad.shape == circ.shape == (4, 100)
    assert np.allclose(rad, want[0], rtol=0.0, atol=1e-9)
    assert np.allclose(circ, want[1], rtol=0.0, atol=1e-9)


def test_output_noise_has_the_statistics_of_the_oversampled_noise():
    """noise_draw="output" (an AR(1) process at the output rate) has the variance and the
    lag-1 and lag-2 correlation of noise_draw="grid" (white noise on the internal grid
    through the lag, read every m-th sample) and of that simulated the long way."""
    from scipy.signal import lfilter

    spec = AccelerometerSpec(sample_rate_hz=1000.0, adc_bits=0)
    sensor = IntelligentTire(TRAILER, spec, rng=5, noise_draw="output")
    m, a, sigma = sensor._m, sensor._a, sensor._sigma_int
    n_steps, k = 400, 50  # 20 000 output samples in intervals of 50
    t = np.linspace(0.0, n_steps * k / 1000.0, n_steps * k // 10 + 1)
    zero = np.zeros_like(t)
    lat = sensor.step(t, zero, zero, np.full_like(t, 0.05)).lateral
    grid = IntelligentTire(TRAILER, spec, rng=5).step(t, zero, zero,
                                                      np.full_like(t, 0.05)).lateral
    rng = np.random.default_rng(6)
    x = sigma * rng.standard_normal(lat.size * m)
    long_way = lfilter([1.0 - a], [1.0, -a], x, zi=[a * x[0]])[0][::m]
    stationary = (1.0 - a) / (1.0 + a) * sigma**2  # var of the lag's output
    for e in (lat[50:], grid[50:], long_way[50:]):
        assert np.var(e) == pytest.approx(stationary, rel=0.04)
        for lag in (1, 2):
            r = np.corrcoef(e[:-lag], e[lag:])[0, 1]
            assert r == pytest.approx(a ** (m * lag), abs=0.03)
    assert sensor._ar.rho == pytest.approx(a**m)
    # the first output holds the start value's full σ, as the oversampled lag's does
    assert sensor._ar.first(0) == pytest.approx(sigma)


def test_output_noise_draws_the_same_however_the_run_is_cut():
    t, ang, w, a, _ = _states(speed=15.0, duration=0.3)
    spec = AccelerometerSpec(sample_rate_hz=1000.0)
    whole = IntelligentTire(TRAILER, spec, rng=9, noise_draw="output").step(t, ang, w, a)
    cut = IntelligentTire(TRAILER, spec, rng=9, noise_draw="output")
    parts = [cut.step(t[i:i + 11], ang[i:i + 11], w[i:i + 11], a[i:i + 11])
             for i in range(0, len(t) - 1, 10)]
    for field in ("radial", "circumferential", "lateral"):
        joined = np.concatenate([getattr(p, field) for p in parts])
        assert np.allclose(joined, getattr(whole, field), rtol=0.0, atol=1e-9)
    with pytest.raises(ValueError, match="noise_draw"):
        IntelligentTire(TRAILER, spec, noise_draw="fast")


@pytest.mark.parametrize("dropout, realism, tilt, fs, adc", [
    (0.0, None, 0.0, 1000.0, 16), (0.05, None, 0.0, 1000.0, 16),
    (0.0, "paper", None, 1000.0, 16), (0.0, "paper", 0.02, 1000.0, 16),
    (0.0, "paper", None, 500.0, 16), (0.0, "paper", None, 20000.0, 16),
    (0.0, "paper", None, 1000.0, 0)])
def test_circumferential_axis_alone_has_the_numbers_of_all_three(dropout, realism, tilt, fs,
                                                                adc):
    """axes="circumferential" (the envs' sensor) skips radial and lateral; its
    circumferential samples and encoder readings are those of axes="all" to the last bit,
    in the single-wheel control-step path (10 physics steps a call: without dropouts the
    compiled kernel of core.accelerometer, against the numpy path of axes="all"), in the
    general path (a whole run in one call) and over a batch of wheels; with the error
    sources too (a drawn and a large installed tilt), at 500 Hz and 20 kHz (200 output
    samples a call: the numpy AR(1)s take lfilter there, the kernel its recursion) and
    without the ADC (saturation only: the filter's round-off shows, so to 1e-9 there)."""
    t, ang, w, a, fz = _states(speed=20.0, duration=0.6, decel=25.0)
    hub = np.gradient(20.0 - 25.0 * t)
    spec = AccelerometerSpec(sample_rate_hz=fs, dropout_probability=dropout, adc_bits=adc)

    def pair():
        return [IntelligentTire(TRAILER, spec, rng=4, noise_draw="output", axes=axes,
                                realism=realism,
                                installation=None if tilt is None else (tilt, 0.3))
                for axes in ("all", "circumferential")]

    def same(full, circ):
        assert circ.radial is None and circ.lateral is None
        assert full.radial.shape == full.circumferential.shape
        for field in ("t", "circumferential", "encoder_angle", "encoder_omega",
                      "true_contact_length", "true_normal_load"):
            if adc or field != "circumferential":
                assert getattr(full, field).tobytes() == getattr(circ, field).tobytes(), field
            else:
                np.testing.assert_allclose(circ.circumferential, full.circumferential,
                                           rtol=1e-9, atol=1e-9)

    full, circ = pair()
    for i in range(0, len(t) - 1, 10):
        s = slice(i, i + 11)
        same(full.step(t[s], ang[s], w[s], a[s], hub_accel_x=hub[s], normal_load=fz[s]),
             circ.step(t[s], ang[s], w[s], a[s], hub_accel_x=hub[s], normal_load=fz[s]))
    full, circ = pair()
    same(full.step(t, ang, w, a, hub_accel_x=hub, normal_load=fz),
         circ.step(t, ang, w, a, hub_accel_x=hub, normal_load=fz))
    full, circ = pair()
    batch = [np.stack([x, x]) for x in (ang, w, a)]
    same(full.step(t, *batch, normal_load=np.stack([fz, fz])),
         circ.step(t, *batch, normal_load=np.stack([fz, fz])))
    with pytest.raises(ValueError, match="noise_draw='output'"):
        IntelligentTire(TRAILER, spec, axes="circumferential")
    with pytest.raises(ValueError, match="axes"):
        IntelligentTire(TRAILER, spec, noise_draw="output", axes="radial")


def test_env_sensing_emulates_all_axes_on_request():
    """The env's sensing keeps the circumferential axis only; all_axes=True gives the
    radial and lateral samples too, with the same estimates."""
    import gymnasium as gym

    import tire_env  # noqa: F401
    from tire_env.envs.sensing import Sensing

    envs = [gym.make("tire_env/ABS-v0").unwrapped for _ in range(2)]
    s = envs[1].sensing
    envs[1].sensing = Sensing(s.vehicle, physics_dt=s.dt, sensor_rate_hz=s.rate,
                              samples_per_step=s.k, noise=s.noise, gnss=s.use_gnss,
                              estimate=True, all_axes=True, realism=s.realism)
    for env in envs:
        env.reset(seed=2)
    for _ in range(60):
        out = [env.step(np.array([-0.8], dtype=np.float32)) for env in envs]  # light
        assert out[0][0].tobytes() == out[1][0].tobytes()
        assert out[0][4]["estimated"] == out[1][4]["estimated"]
    smp = [env.sensing.last_samples for env in envs]
    assert smp[0].radial is None and smp[0].lateral is None
    assert smp[1].radial.shape == smp[1].lateral.shape == smp[1].circumferential.shape
    assert np.median(smp[1].radial) > 50 * GRAVITY  # ω²R_l: the wheel rolls at ≈ 100 km/h
    assert smp[0].circumferential.tobytes() == smp[1].circumferential.tobytes()
