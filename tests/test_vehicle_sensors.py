"""Vehicle sensors: noise statistics, bias, saturation, GNSS rate and latency."""

from __future__ import annotations

import numpy as np
import pytest

from tire_env.sensors.vehicle import (
    ChassisAccelerometer,
    ChassisAccelerometerParams,
    GnssParams,
    GnssSpeed,
    TorqueSensor,
    TorqueSensorParams,
)


def test_accelerometer_noise_and_bias() -> None:
    acc = ChassisAccelerometer(ChassisAccelerometerParams(noise_std=0.1, bias_std=0.2,
                                                          resolution=0.0),
                               rng=np.random.default_rng(1))
    acc.reset()
    z = acc.measure(np.full(200_000, -5.0))
    assert np.std(z) == pytest.approx(0.1, rel=0.02)
    assert np.mean(z) == pytest.approx(-5.0 + acc.bias, abs=1e-3)
    assert acc.bias != 0.0


def test_accelerometer_saturates_and_quantises() -> None:
    acc = ChassisAccelerometer(ChassisAccelerometerParams(noise_std=0.0, range=20.0,
                                                          resolution=0.5),
                               rng=np.random.default_rng(0))
    np.testing.assert_array_equal(acc.measure(np.array([-30.0, 1.26, 25.0])), [-20.0, 1.5, 20.0])


def test_zero_noise_scale_gives_the_truth() -> None:
    tau = TorqueSensor(rng=np.random.default_rng(0), scale=0.0)
    x = np.linspace(-500, 500, 11)
    np.testing.assert_array_equal(tau.measure(x), x)


def test_current_based_torque_sensor() -> None:
    p = TorqueSensorParams.from_current_sensor(0.05, 0.6, 20.0)
    assert p.noise_std == pytest.approx(0.03) and p.range == pytest.approx(12.0)
    z = TorqueSensor(p, rng=np.random.default_rng(2)).measure(np.full(100_000, 3.0))
    assert np.std(z) == pytest.approx(0.03, rel=0.03)


def test_gnss_rate_and_latency() -> None:
    g = GnssSpeed(GnssParams(rate_hz=10.0, noise_std=0.0, latency=0.1),
                  rng=np.random.default_rng(0))
    dt = 1e-3
    fixes = []
    for k in range(100):  # 1 s in control steps of 10 ms, v = 30 - 5 t
        t = (k * 10 + np.arange(1, 11)) * dt
        z = g.measure(t, 30.0 - 5.0 * t)
        for tj, zj in zip(t, z, strict=True):
            if np.isfinite(zj):
                fixes.append((tj, zj))
    times = np.array([f[0] for f in fixes])
    assert len(fixes) == 10  # fixes at 0.0 … 0.9 s, delivered 0.1 s late
    np.testing.assert_allclose(np.diff(times), 0.1, atol=1.5e-3)
    for tj, zj in fixes:
        assert zj == pytest.approx(30.0 - 5.0 * (tj - 0.1), abs=5.0 * 1.5e-3)


def test_gnss_outage_gives_no_fix() -> None:
    g = GnssSpeed(rng=np.random.default_rng(0))
    g.outage = True
    t = np.arange(1, 1001) * 1e-3
    assert np.all(np.isnan(g.measure(t, np.full(1000, 10.0))))


@pytest.mark.parametrize("make, field", [
    (lambda: ChassisAccelerometerParams(noise_std=-1.0), "noise_std"),
    (lambda: ChassisAccelerometerParams(range=0.0), "range"),
    (lambda: TorqueSensorParams(noise_std=float("nan")), "noise_std"),
    (lambda: GnssParams(rate_hz=0.0), "rate_hz"),
    (lambda: GnssParams(latency=-0.1), "latency"),
    (lambda: TorqueSensor(rng=np.random.default_rng(0), scale=-1.0), "noise scale"),
])
def test_bad_sensor_parameters(make, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        make()


def test_noise_blocks_give_the_generators_numbers_however_cut_and_pickled():
    # Drawn ahead in blocks, the normals are those of one call per take, in order;
    # a pickled copy continues with the same numbers; the sensors' normal(0, σ) equals
    # 0 + σ·z from the block (bias and noise from one stream, in draw order).
    import pickle

    from tire_env.sensors.noise import NormalBlocks

    blocks, ref = NormalBlocks(np.random.default_rng(3), block=50), np.random.default_rng(3)
    counts = np.random.default_rng(0).integers(0, 120, size=200)
    for i, c in enumerate(counts.tolist()):
        assert np.array_equal(blocks.take(c), ref.standard_normal(c))
        if i == 100:
            blocks = pickle.loads(pickle.dumps(blocks))
    params = ChassisAccelerometerParams(bias_std=0.2)
    acc = ChassisAccelerometer(params, rng=np.random.default_rng(9), scale=1.5)
    acc.reset()
    ref = np.random.default_rng(9)
    assert acc.bias == float(ref.normal(0.0, params.bias_std * 1.5))
    ax = np.linspace(-9.0, 3.0, 10)
    for _ in range(3):
        z = np.rint(np.clip(ax + acc.bias + ref.normal(0.0, acc.noise_std, 10), -params.range,
                            params.range) / params.resolution) * params.resolution
        assert np.array_equal(acc.measure(ax), z)


@pytest.mark.parametrize("resolution", [0.0, 0.001, 0.5])
def test_the_reading_kernels_equal_the_numpy_reference_bit_for_bit(resolution: float) -> None:
    """tire_env.core.readings (one wheel's samples or N rows) against the numpy form it
    replaced (tests/numpy_reference.py): bias and injected bias, noise, saturation (a NaN
    passes), quantisation with its ties to even, a sensor without noise."""
    import numpy_reference as ref

    from tire_env.sensors.vehicle import read_acceleration, read_torque

    rng = np.random.default_rng(11)
    a = rng.normal(0.0, 60.0, (7, 13))
    a[0, :4] = [0.25, -0.75, 1.25, np.nan]  # ties of the 0.5 grid, a NaN
    a[1, 0] = -0.0
    bias, extra = rng.normal(0.0, 0.3, 7), rng.normal(0.0, 0.1, 7)
    z = rng.standard_normal((7, 13))
    acc_p = ChassisAccelerometerParams(noise_std=0.05, range=100.0, resolution=resolution)
    tq_p = TorqueSensorParams(relative_error=0.02, range=120.0, resolution=resolution)
    for std in (0.0, 0.05):
        want = ref.read_acceleration(a + bias[:, None] + extra[:, None], z, std, acc_p)
        np.testing.assert_array_equal(read_acceleration(a, bias, extra, z if std else None,
                                                        std, acc_p), want)
        np.testing.assert_array_equal(read_torque(a, z if std else None, std, tq_p),
                                      ref.read_torque(a, z, std, tq_p))
    # the sensors' faces: one wheel's samples in one row, any shape back
    acc = ChassisAccelerometer(acc_p, rng=np.random.default_rng(3))
    acc.reset()
    acc.extra_bias = 0.4
    got = acc.measure(a[2:4])
    zz = np.random.default_rng(3).standard_normal(26).reshape(2, 13)
    np.testing.assert_array_equal(got, ref.read_acceleration(a[2:4] + acc.bias + 0.4, zz,
                                                             0.05, acc_p))
