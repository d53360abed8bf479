"""Estimated observations at every sample rate, for a user's tire, and while braking."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import tire_env  # noqa: F401
from agents.classical import make_controller
from agents.cmd_trailer import main
from estimators.load_net import SHIPPED_RATES, cache_dir, cached_path, family_rate
from tire_env.calibration import CampaignSettings, retrain_load, tire_fingerprint
from tire_env.params import get_vehicle

TINY = CampaignSettings(revolutions=6, settle_revolutions=1)


def _steady_load(rate: float, seed: int) -> tuple[float, int, bool]:
    """Relative load error after 1.5 s of free rolling at 50 km/h, revolutions used,
    whether the load came from the tire."""
    control = 50.0 if rate == 250.0 else 100.0  # the sensor rate is a multiple of it
    env = gym.make("tire_env/ABS-v0", initial_speed=50 / 3.6, sensor_rate_hz=rate,
                   control_rate_hz=control)
    obs, info = env.reset(seed=seed)
    for _ in range(int(1.5 * control)):
        obs, _, term, trunc, info = env.step(np.array([-1.0], dtype=np.float32))  # no brake
        assert not (term or trunc)
    est = info["estimated"]
    return (est["normal_load"] / info["true"]["normal_load"] - 1.0, est["revolutions"],
            est["valid_load"])


# The goal is 5 % (10 % at 250 Hz). On the MF-Swift footprint (2a ≈ 0.11 m for the car) a
# patch crossing at 50 km/h lasts 4.3 samples at 500 Hz: one revolution's load scatters by
# ~10 % there, and the estimator averages 16 revolutions (pipeline.load_window_for; seeds
# 0-2 after 1.5 s: −3.6, −2.2, −1.2 %; with the median of 3: −3.3, +3.0, −6.0 %).
TOLERANCE = {500.0: 0.05, 2000.0: 0.05, 5000.0: 0.05, 20000.0: 0.05}


@pytest.mark.parametrize("rate", sorted(TOLERANCE))
def test_estimated_load_at_every_rate(rate):
    """The shipped family covers 250 Hz–20 kHz: gym.make works at each rate and the load
    of a steady 50 km/h run comes from the tire, on the "paper" sensor."""
    for seed in (0, 1, 2):
        err, revs, valid = _steady_load(rate, seed)
        assert revs >= 1 and valid, (rate, seed)
        assert abs(err) <= TOLERANCE[rate], (rate, seed, err)


def test_at_250_hz_a_50_kmh_patch_is_too_short_and_says_so():
    """At 250 Hz the car's patch crossing at 50 km/h lasts 2.2 samples: the 250 Hz
    network was trained where its estimator gives lengths (up to 13 m/s), so the
    estimator keeps the prior and flags it instead of reporting an extrapolated load."""
    for seed in (0, 1):
        err, revs, valid = _steady_load(250.0, seed)
        assert revs >= 1 and not valid, seed
        assert err == pytest.approx(0.0, abs=1e-12)  # the prior: the nominal load


def test_the_family_member_is_the_nearest_in_log_rate():
    assert family_rate(250.0) == 250.0
    assert family_rate(700.0) == 500.0 and family_rate(710.0) == 1000.0
    assert family_rate(2000.0) == 1000.0 and family_rate(2300.0) == 5000.0
    assert family_rate(20000.0) == 5000.0
    assert set(SHIPPED_RATES) >= {250.0, 1000.0}
    assert family_rate(3000.0, (250.0, 1000.0)) == 1000.0  # a member that does not ship


def test_abs_stop_from_50_kmh_has_a_tire_load_on_most_steps():
    """pid_slip on dry asphalt, estimated observations: after the first revolution every
    control step carries a load from the tire (braked revolutions timed with the speed of
    their patch crossing, flagged by their speed change), median error <= 5 %."""
    env = gym.make("tire_env/ABS-v0", initial_speed=50 / 3.6, surface="dry_asphalt")
    ctrl = make_controller("pid_slip", env)
    after, errs, changes = 0, [], []
    for seed in (0, 1, 2):
        obs, info = env.reset(seed=seed)
        ctrl.reset()
        first = None
        steps = 0
        while True:
            obs, _, term, trunc, info = env.step(ctrl.act(obs, info))
            steps += 1
            est = info["estimated"]
            if est["revolutions"] >= 1:
                first = steps if first is None else first
                errs.append(abs(est["normal_load"] / info["true"]["normal_load"] - 1.0))
                changes.append(est["load_speed_change"])
            if term or trunc:
                break
        assert first is not None and first < 0.4 * steps, seed
        after += steps - first + 1
    assert len(errs) >= 0.9 * after  # every step after the first revolution
    assert np.median(errs) <= 0.05
    # the braked revolutions are used, and flagged as such
    assert max(changes) > 0.1


def test_retrain_load_for_a_users_tire_goes_to_the_cache_and_the_env_uses_it(
        tmp_path, monkeypatch):
    monkeypatch.setenv("TIRE_ENV_CACHE", str(tmp_path / "cache"))
    base = get_vehicle("trailer")
    veh = dataclasses.replace(base, tire=dataclasses.replace(base.tire, radius=0.35))
    with pytest.raises(ValueError, match="tire-env retrain-load --vehicle trailer --tire "
                                         "radius=0.35 --sample-rate 1000"):
        gym.make("tire_env/ABS-v0", vehicle=veh)
    net, _, path = retrain_load(veh, settings=TINY)
    assert path == cached_path("trailer", tire_fingerprint(veh.tire), 1000.0)
    assert path.is_file() and cache_dir() in path.parents
    import estimators

    assert not path.is_relative_to(estimators.__path__[0])  # never into the package
    env = gym.make("tire_env/ABS-v0", vehicle=veh, initial_speed=12.0)
    found = env.unwrapped.sensing.load_net
    assert found.metadata["tire_fingerprint"]["radius"] == 0.35
    assert found.arrays()["w1"].tobytes() == net.arrays()["w1"].tobytes()
    # the preset's own tire still takes the shipped network
    shipped = gym.make("tire_env/ABS-v0", vehicle="trailer").unwrapped.sensing.load_net
    assert shipped.metadata["tire_fingerprint"]["radius"] == base.tire.radius


def test_retrain_load_flags_for_a_users_tire(tmp_path, capsys):
    for argv, flag in ((["--tire", "radius"], "--tire"), (["--tire", "diameter=1"], "--tire"),
                       (["--tire", "radius=-1"], "--tire"),
                       (["--vehicle-file", str(tmp_path / "none.json")], "--vehicle-file")):
        with pytest.raises(SystemExit) as exc:
            main(["retrain-load", *argv])
        assert exc.value.code == 2
        assert flag in capsys.readouterr().err.strip().splitlines()[-1]
    bad = tmp_path / "v.json"
    bad.write_text('{"vehicle": "bus"}')
    with pytest.raises(SystemExit):
        main(["retrain-load", "--vehicle-file", str(bad)])
    assert "--vehicle-file" in capsys.readouterr().err


def test_a_renamed_vehicle_on_a_presets_tire_takes_that_tires_network():
    base = get_vehicle("passenger_car")
    mine = dataclasses.replace(base, name="loaded_car", total_mass=1800.0)
    net = gym.make("tire_env/ABS-v0", vehicle=mine).unwrapped.sensing.load_net
    shipped = gym.make("tire_env/ABS-v0", vehicle=base).unwrapped.sensing.load_net
    assert net.arrays()["w1"].tobytes() == shipped.arrays()["w1"].tobytes()
    # a tire of its own still needs its own network
    other = dataclasses.replace(mine, tire=dataclasses.replace(base.tire, radius=0.33))
    with pytest.raises(ValueError, match="retrain-load"):
        gym.make("tire_env/ABS-v0", vehicle=other)


def _pid_stops(load_model: str, seeds: range) -> list[dict[str, float]]:
    """pid_slip stops on randomised scenarios (surface, μ-jumps, a load ±15 %)."""
    env = gym.make("tire_env/ABS-v0", observation="both", randomize=True,
                   initial_speed=(11.1, 33.3), load_model=load_model)
    out = []
    for seed in seeds:
        c = make_controller("pid_slip", env)
        obs, info = env.reset(seed=seed)
        c.reset()
        while True:
            obs, _, term, trunc, info = env.step(c.act(obs, info))
            if term or trunc:
                break
        out.append({**info["episode_metrics"], "finished": float(term),
                    "mass": float(env.unwrapped.scenario.mass or 0.0)})
    return out


def test_a_drawn_downforce_keeps_the_estimates() -> None:
    # The training envs draw the load as downforce (agents.rl.default_env_kwargs): the
    # filter's nominal mass stays right and the estimates hold (measured 0.02–0.08 m/s).
    for m in _pid_stops("downforce", range(4)):
        assert m["finished"] and m["speed_rmse"] < 0.15, m


@pytest.mark.xfail(strict=True, reason="the Kalman filter takes the nominal mass: a payload "
                   "it is not told of drifts v (docs/intelligent-tire.md, 'A payload the "
                   "filter is not told of')")
def test_a_drawn_payload_keeps_the_estimates() -> None:
    # Measured (seeds 0-3, ±15 % payloads): speed RMSE 1.47, 0.39, 0.61, 0.46 m/s and the
    # first two stops never finish. Passes once the filter weighs the corner (m̂ = F̂z/g
    # from the tire, or the payload given to it).
    for m in _pid_stops("payload", range(4)):
        assert m["finished"] and m["speed_rmse"] < 0.15, m
