"""Hostile roads and careless input (issue 13): an airborne wheel, road-profile bounds,
and the input checks at the env and CLI boundaries, each a regression test."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import tire_env  # noqa: F401  (registers the ids)
from agents.classical import make_controller
from tire_env.physics.road_profile import Bump, RoadProfile, RoughRoad

ABS = "tire_env/ABS-v0"


def drive(env: gym.Env, controller: str = "pid_slip", seed: int = 0, max_steps: int = 5000):
    """Run one episode; returns (steps, airborne steps, last info, terminated)."""
    c = make_controller(controller, env)
    obs, info = env.reset(seed=seed)
    c.reset()
    air = 0
    for k in range(max_steps):
        obs, r, term, trunc, info = env.step(c.act(obs, info))
        assert np.all(np.isfinite(obs)) and math.isfinite(r)
        air += info["true"]["normal_load"] == 0.0
        if term or trunc:
            return k + 1, air, info, term
    raise AssertionError("episode did not end")


# ---- an airborne wheel is physics, not an error ---------------------------------------------
@pytest.mark.parametrize("profile", [
    RoadProfile(bumps=(Bump(position=5.0, height=0.08, length=0.5),)),
    RoadProfile(rough=(RoughRoad.iso8608("E", np.random.default_rng(0), length=200.0),)),
], ids=["bump_8cm_0.5m", "iso8608_E"])
def test_airborne_wheel_goes_on(profile: RoadProfile) -> None:
    env = gym.make(ABS, world="multibody", road_profile=profile, initial_speed=15.0)
    steps, air, info, term = drive(env)
    assert air > 0, "the wheel never left the ground: the test lost its subject"
    assert term  # the stop finished
    m = info["episode_metrics"]
    assert all(math.isfinite(v) for v in m.values())
    # the load and μ errors skip the airborne steps (true load 0: ratio undefined)
    assert 0.0 <= m["load_error_pct"] < 1e3 and 0.0 <= m["mu_rmse"] < 5.0


def test_airborne_wheel_has_no_force_and_no_valid_load() -> None:
    prof = RoadProfile(bumps=(Bump(position=5.0, height=0.08, length=0.5),))
    env = gym.make(ABS, world="multibody", road_profile=prof, initial_speed=15.0)
    c = make_controller("pid_slip", env)
    obs, info = env.reset(seed=0)
    c.reset()
    seen = 0
    for _ in range(400):
        obs, _, term, trunc, info = env.step(c.act(obs, info))
        if info["true"]["normal_load"] == 0.0:
            seen += 1
            assert info["true"]["friction_force"] == 0.0 and info["true"]["mu"] == 0.0
            assert not info["estimated"]["valid_load"]
            assert not info["estimated"]["valid"]
        if term or trunc:
            break
    assert seen > 0


def test_efficiency_is_undefined_on_a_road_profile() -> None:
    # d* is the flat road's bound: over bumps it is no bound (a 0.3 m bump once scored 3.9)
    prof = RoadProfile(bumps=(Bump(position=3.0, height=0.2, length=1.0),))
    env = gym.make(ABS, world="multibody", road_profile=prof, initial_speed=15.0)
    *_, info, _ = drive(env)
    assert info["episode_metrics"]["efficiency"] == -1.0  # −1: not computed
    assert info["episode_metrics"]["adhesion_utilization"] == -1.0
    flat = gym.make(ABS, world="multibody", initial_speed=15.0)
    *_, info, _ = drive(flat)
    assert 0.0 < info["episode_metrics"]["efficiency"] <= 1.0


# ---- road-profile bounds --------------------------------------------------------------------
@pytest.mark.parametrize(("make", "name"), [
    (lambda: Bump(height=0.3, length=0.3), "Bump.length"),
    (lambda: Bump(height=2.0, length=10.0), "Bump.height"),
    (lambda: RoughRoad("C", 0.0, 100.0, (0.1,), (1e300,), (0.0,)), "RoughRoad.amplitudes"),
    (lambda: RoughRoad("C", 0.0, 100.0, (2.0,), (0.2,), (0.0,)), "RoughRoad.amplitudes"),
])
def test_road_profile_bounds_name_the_parameter(make, name: str) -> None:
    with pytest.raises(ValueError, match=name.replace(".", r"\.")):
        make()


def test_bump_higher_than_the_wheel_is_refused_by_the_env() -> None:
    prof = RoadProfile(bumps=(Bump(position=5.0, height=0.4, length=2.0),))
    with pytest.raises(ValueError, match=r"road_profile\.bumps\[0\]\.height"):
        gym.make(ABS, world="multibody", road_profile=prof)


@pytest.mark.parametrize("iso_class", list("ABCDEFGH"))
def test_every_iso8608_class_is_accepted(iso_class: str) -> None:
    r = RoughRoad.iso8608(iso_class, np.random.default_rng(1))
    assert r.variance > 0


# ---- stops that never finished ----------------------------------------------------------------
def test_a_stop_that_never_ends_is_truncated_at_its_scaled_limit() -> None:
    from tire_env.envs.abs_env import stop_time_limit

    env = gym.make(ABS, surface="dry_asphalt", initial_speed=5.0, observation="true")
    assert env.spec.max_episode_steps is None  # no fixed 60 s cut of a real stop
    env.reset(seed=0)
    base = env.unwrapped
    limit = stop_time_limit(base.ideal_distance, 5.0)
    assert limit == pytest.approx(4.0 * base.ideal_distance / 5.0 + 5.0)
    steps = 0
    while True:
        _, _, term, trunc, info = env.step(np.array([-1.0], dtype=np.float32))  # no brake
        steps += 1
        if term or trunc:
            break
    assert trunc and not term
    assert steps == round(limit / base.control_dt)
    m = info["episode_metrics"]
    assert m["finished"] == 0.0
    assert m["stopping_distance"] == m["efficiency"] == m["stopping_time"] == -1.0


def test_vector_env_truncates_at_the_same_limit() -> None:
    kw = {"surface": "dry_asphalt", "initial_speed": 5.0, "observation": "true"}
    venv = gym.make_vec(ABS, num_envs=2, vectorization_mode="vector_entry_point", **kw)
    single = gym.make(ABS, **kw)
    venv.reset(seed=[0, 1])
    single.reset(seed=0)
    a = np.full((2, 1), -1.0, dtype=np.float32)
    a[1, 0] = 1.0  # env 1 brakes and stops; env 0 rolls on
    stopped = False
    while True:
        _, _, term, trunc, info = venv.step(a)
        _, _, sterm, strunc, sinfo = single.step(a[0])
        assert sterm == term[0] and strunc == trunc[0]
        stopped |= bool(term[1])
        if trunc[0]:
            break
    assert stopped
    for key in ("finished", "stopping_distance", "efficiency"):
        assert info["episode_metrics"][key][0] == sinfo["episode_metrics"][key], key


class Release:
    """Never brakes: the stop cannot finish."""

    def reset(self) -> None:
        pass

    def act(self, obs, info):
        return np.array([-1.0], dtype=np.float32)


def test_compare_and_the_rl_evaluation_score_a_truncated_stop_alike() -> None:
    from agents import rl
    from agents.evaluate import aggregate, format_table, run_episode

    env = gym.make(ABS, observation="true")
    opts = {"surface": "dry_asphalt", "initial_speed": 5.0}
    ep = run_episode(env, Release(), seed=3, options=opts)
    res = rl.run_scenarios(Release(), env, [rl.EvalScenario("x", opts)], seed=3)["x"]
    assert ep.row["finished"] is False and res["finished"] is False
    for key, row_key in (("stopping_distance", "stopping_distance_m"),
                         ("efficiency", "efficiency"), ("stopping_time", "stopping_time_s")):
        assert res[key] is None and ep.row[row_key] is None, key
    assert res["ideal_distance"] == pytest.approx(ep.row["ideal_distance_m"])
    assert rl.mean_efficiency({"x": res}) == 0.0  # ranks as the worst
    row = {"controller": "release", "surface": "dry_asphalt", "initial_speed": 18.0,
           "observation": "true", "episode": 0, **ep.row}
    (agg,) = aggregate([row, {**row, "episode": 1}])
    assert agg["finished"] == 0 and agg["episodes"] == 2 and agg["efficiency"] is None
    assert "| 0/2 | – |" in format_table([agg])


def test_a_long_ice_stop_is_not_cut_and_never_beats_the_bound() -> None:
    from agents.evaluate import compare

    rows, _ = compare(["pid_slip"], ["ice"], [180.0], observations=["true"])
    (r,) = rows
    assert r["finished"] is True
    assert 0.5 < r["efficiency"] <= 1.0  # was 1.067: the distance at a 60 s cut
