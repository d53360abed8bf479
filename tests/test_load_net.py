"""The load network: torch training, numpy inference, the .npz and its metadata."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from estimators.load_net import (
    DATA_DIR,
    FORMAT_VERSION,
    LoadNetwork,
    load_shipped,
    shipped_path,
    train_load_network,
)
from tire_env.calibration import tire_fingerprint
from tire_env.params import VEHICLES, get_vehicle

PRESETS = sorted(VEHICLES)


def _synthetic(n=400, seed=0, pressure=False):
    """Loads from a brush-tire-like law Fz = k(v)·L²/(8R) with noise on L."""
    rng = np.random.default_rng(seed)
    load = rng.uniform(2000.0, 4000.0, n)
    speed = rng.uniform(6.0, 16.0, n)
    p = rng.uniform(2.0e5, 2.8e5, n)
    k = 220e3 * (1.0 + 0.003 * speed) * ((p / 2.4e5) ** 0.8 if pressure else 1.0)
    length = np.sqrt(8.0 * 0.33 * load / k) * (1.0 + 0.002 * rng.standard_normal(n))
    return length, speed, load, p


@pytest.fixture(scope="module")
def trained():
    length, speed, load, _ = _synthetic()
    net, report = train_load_network(length, speed, load, seed=3, restarts=2,
                                     metadata={"tire_name": "trailer", "sample_rate_hz": 1000.0,
                                               "tire_fingerprint": {"radius": 0.33}})
    return net, report, (length, speed, load)


def test_the_paper_architecture_fits_the_load_law(trained):
    net, report, (length, speed, load) = trained
    assert net.n_inputs == 2 and net.hidden == 10
    pred, ok = net.predict(length, speed)
    assert ok.all()
    assert np.max(np.abs(pred - load) / load) < 0.02
    assert report["holdout_rms_n"] < 15.0


def test_numpy_inference_equals_the_torch_forward(trained):
    torch = pytest.importorskip("torch")
    net, _, (length, speed, _) = trained
    model = net.to_torch()
    x = np.stack([length, speed], axis=1)
    with torch.no_grad():
        ref = model(torch.tensor(x, dtype=torch.float64)).numpy()
    got, _ = net.predict(length, speed)
    assert np.max(np.abs(got - ref) / np.abs(ref)) < 1e-6
    one, _ = net.predict_one(float(length[7]), float(speed[7]))
    assert one == pytest.approx(float(ref[7]), rel=1e-6)


def test_training_is_deterministic():
    length, speed, load, _ = _synthetic(200)
    a, _ = train_load_network(length, speed, load, seed=5, restarts=1, max_iterations=60)
    b, _ = train_load_network(length, speed, load, seed=5, restarts=1, max_iterations=60)
    c, _ = train_load_network(length, speed, load, seed=6, restarts=1, max_iterations=60)
    for name, arr in a.arrays().items():
        assert np.array_equal(arr, b.arrays()[name]), name
    assert not np.array_equal(a.w1, c.w1)


def test_save_load_round_trip_is_exact_and_byte_deterministic(trained, tmp_path):
    net, _, (length, speed, _) = trained
    p1 = net.save(tmp_path / "a.npz")
    p2 = net.save(tmp_path / "b.npz")
    assert p1.read_bytes() == p2.read_bytes()
    back = LoadNetwork.load(p1, tire_name="trailer", sample_rate_hz=1000.0)
    assert np.array_equal(back.predict(length, speed)[0], net.predict(length, speed)[0])
    assert back.metadata["format_version"] == FORMAT_VERSION
    assert back.metadata["tire_name"] == "trailer"


def test_weights_for_another_tire_or_rate_are_refused(trained, tmp_path):
    net, _, _ = trained
    path = net.save(tmp_path / "w.npz")
    with pytest.raises(ValueError, match="trained for tire 'trailer', not 'robot'"):
        LoadNetwork.load(path, tire_name="robot")
    with pytest.raises(ValueError, match="sample_rate_hz=1000, not 2000"):
        LoadNetwork.load(path, sample_rate_hz=2000.0)
    with pytest.raises(ValueError, match="radius"):
        LoadNetwork.load(path, tire_fingerprint={"radius": 0.31})
    LoadNetwork.load(path, tire_name="trailer", sample_rate_hz=1000.0,
                     tire_fingerprint={"radius": 0.33})


def test_corrupt_truncated_or_foreign_files_are_a_value_error(trained, tmp_path):
    net, _, _ = trained
    good = net.save(tmp_path / "good.npz").read_bytes()
    cases = {"truncated.npz": good[: len(good) // 2], "noise.npz": bytes(range(256)) * 8,
             "empty.npz": b""}
    for name, data in cases.items():
        p = tmp_path / name
        p.write_bytes(data)
        with pytest.raises(ValueError, match="corrupt"):
            LoadNetwork.load(p)
    other = tmp_path / "other.npz"
    np.savez(other, weights=np.zeros(3))
    with pytest.raises(ValueError, match="missing entries"):
        LoadNetwork.load(other)
    with pytest.raises(ValueError, match="does not exist"):
        LoadNetwork.load(tmp_path / "nothing.npz")
    # another format version
    arrays = net.arrays()
    meta = dict(net.metadata, format_version=FORMAT_VERSION + 1)
    v2 = tmp_path / "v2.npz"
    np.savez(v2, **arrays, metadata=np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8))
    with pytest.raises(ValueError, match="format version"):
        LoadNetwork.load(v2)


def test_queries_outside_the_trained_range_are_flagged(trained):
    net, _, _ = trained
    lo, hi = net.input_low, net.input_high
    mid = 0.5 * (lo + hi)
    load, ok = net.predict([mid[0], hi[0] * 1.3, mid[0]], [mid[1], mid[1], 0.0])
    assert ok.tolist() == [True, False, False]
    assert np.all(np.isfinite(load))
    # answered at the nearest point of the range
    edge, _ = net.predict(net._hi[0], mid[1])
    assert load[1] == pytest.approx(float(edge))
    one, inside = net.predict_one(float(hi[0] * 1.3), float(mid[1]))
    assert not inside and one == pytest.approx(float(edge))


def test_non_finite_queries_name_the_input(trained):
    net, _, _ = trained
    with pytest.raises(ValueError, match="length"):
        net.predict([0.18, math.nan], [10.0, 10.0])
    with pytest.raises(ValueError, match="speed"):
        net.predict(0.18, math.inf)
    with pytest.raises(ValueError, match="finite"):
        net.predict_one(math.nan, 10.0)
    with pytest.raises(ValueError, match="pressure"):
        net.predict(0.18, 10.0, pressure=2.4e5)


def test_inflation_pressure_as_a_third_input():
    length, speed, load, p = _synthetic(400, pressure=True)
    net, _ = train_load_network(length, speed, load, pressure=p, seed=1, restarts=1)
    assert net.n_inputs == 3
    pred, ok = net.predict(length, speed, p)
    assert np.max(np.abs(pred - load) / load) < 0.03
    with pytest.raises(ValueError, match="pressure is required"):
        net.predict(length, speed)


def test_bad_training_data_names_the_input():
    length, speed, load, _ = _synthetic(50)
    with pytest.raises(ValueError, match="speed"):
        train_load_network(length, speed[:-1], load)
    bad = length.copy()
    bad[3] = math.nan
    with pytest.raises(ValueError, match="length"):
        train_load_network(bad, speed, load)
    with pytest.raises(ValueError, match="holdout"):
        train_load_network(length, speed, load, holdout=0.7)


@pytest.mark.parametrize("name", PRESETS)
def test_shipped_weights_load_for_every_preset(name):
    path = shipped_path(name, 1000.0)
    assert path.is_file() and path.parent == DATA_DIR
    assert path.stat().st_size < 50_000
    tire = get_vehicle(name).tire
    net = load_shipped(name, 1000.0, tire_fingerprint=tire_fingerprint(tire))
    assert net.n_inputs == 2 and net.hidden == 10
    assert net.metadata["sample_rate_hz"] == 1000.0
    assert net.metadata["tire_name"] == name
    figures = net.metadata["figures_pct"]
    assert {"train_max", "validation_max", "generalization_max"} <= set(figures)
    # a query in the middle of the trained range gives a load near the preset's
    mid = 0.5 * (net.input_low + net.input_high)
    load, ok = net.predict_one(float(mid[0]), float(mid[1]))
    assert ok
    assert 0.6 * get_vehicle(name).normal_load < load < 1.4 * get_vehicle(name).normal_load


def test_shipped_weights_refuse_another_rate_or_tire():
    with pytest.raises(ValueError, match="no shipped load network"):
        load_shipped("trailer", 4000.0, family=False)  # that rate exactly: none ships
    with pytest.raises(ValueError, match="no shipped load network"):
        load_shipped("bus", 1000.0)  # no member for an unknown tire
    # the family lookup takes the nearest member in log-rate that ships
    assert load_shipped("trailer", 4000.0).sample_rate_hz == 5000.0
    other = tire_fingerprint(get_vehicle("passenger_car").tire)
    with pytest.raises(ValueError, match="do not match the tire in use"):
        load_shipped("trailer", 1000.0, tire_fingerprint=other)
