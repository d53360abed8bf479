"""The Gymnasium environments: API checks, determinism, physics through the env, bad input."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import tire_env
from tire_env.physics.wheel import simulate
from tire_env.surfaces import Road

IDS = ["tire_env/ABS-v0", "tire_env/Traction-v0"]


def run(env: gym.Env, action, seed: int = 0, options=None, max_steps: int = 10_000):
    obs, info = env.reset(seed=seed, options=options)
    total, infos, n = 0.0, [info], 0
    while n < max_steps:
        a = action(obs, info) if callable(action) else action
        obs, r, term, trunc, info = env.step(a)
        total += r
        infos.append(info)
        n += 1
        if term or trunc:
            break
    return total, infos


def test_registration_is_idempotent() -> None:
    tire_env.register_envs()
    tire_env.register_envs()
    gym.register_envs(tire_env)
    for env_id in IDS:
        assert env_id in gym.registry
        assert gym.spec(env_id).max_episode_steps == tire_env.REGISTERED_STEPS[env_id]


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("action_type", ["continuous", "discrete"])
@pytest.mark.parametrize("observation", ["estimated", "true", "both"])
def test_check_env_passes_without_warnings(env_id: str, action_type: str, observation: str
                                           ) -> None:
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id, action_type=action_type, observation=observation,
                   render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=False)
        sb3_check_env(env.unwrapped, warn=True)
    env.close()


def test_render_gives_an_image() -> None:
    env = gym.make("tire_env/ABS-v0", render_mode="rgb_array")
    env.reset(seed=1)
    for _ in range(5):
        env.step(np.array([0.3], dtype=np.float32))
    img = env.render()
    assert img.shape == (480, 800, 3) and img.dtype == np.uint8
    assert img.std() > 10  # something is drawn
    env.close()


def test_multibody_render_shows_the_dive() -> None:
    from tire_env.envs.rendering import EXAGGERATION, chassis_geometry

    env = gym.make("tire_env/ABS-v0", world="multibody", render_mode="rgb_array")
    env.reset(seed=1)
    still = env.render()
    pitch0, travel0 = chassis_geometry(env.unwrapped)
    for _ in range(40):  # a hard stop: the nose dives, the front spring compresses
        env.step(np.array([0.4], dtype=np.float32))
    pitch, travel = chassis_geometry(env.unwrapped)
    ch = env.unwrapped.world.chassis
    assert pitch == pytest.approx(EXAGGERATION * ch.pitch) and pitch > pitch0 + 0.05
    assert travel == pytest.approx(ch.suspension_front) and travel > travel0 + 0.01
    diving = env.render()
    assert diving.shape == still.shape == (480, 800, 3)
    assert np.abs(diving[:300, :400].astype(int) - still[:300, :400]).sum() > 0
    env.close()
    assert chassis_geometry(gym.make("tire_env/ABS-v0").unwrapped) == (0.0, 0.0)


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_episode(env_id: str) -> None:
    rng = np.random.default_rng(5)
    actions = rng.uniform(-1, 1, size=(400, 1)).astype(np.float32)
    a, b = gym.make(env_id), gym.make(env_id)
    oa, ia = a.reset(seed=42)
    ob, ib = b.reset(seed=42)
    np.testing.assert_array_equal(oa, ob)
    for act in actions:
        ra, rb = a.step(act), b.step(act)
        np.testing.assert_array_equal(ra[0], rb[0])
        assert ra[1:4] == rb[1:4]
        assert ra[4]["true"] == rb[4]["true"] and ra[4]["estimated"] == rb[4]["estimated"]
        if ra[2] or ra[3]:
            break


def test_pickled_env_continues_identically() -> None:
    env = gym.make("tire_env/ABS-v0", randomize=True)
    env.reset(seed=3)
    for _ in range(20):
        env.step(np.array([0.2], dtype=np.float32))
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(50):
        r1 = env.step(np.array([0.5], dtype=np.float32))
        r2 = clone.step(np.array([0.5], dtype=np.float32))
        np.testing.assert_array_equal(r1[0], r2[0])
        assert r1[1] == r2[1] and r1[4]["estimated"] == r2[4]["estimated"]


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec(mode: str) -> None:
    envs = gym.make_vec("tire_env/ABS-v0", num_envs=2, vectorization_mode=mode)
    singles = [gym.make("tire_env/ABS-v0") for _ in range(2)]
    obs, _ = envs.reset(seed=[1, 2])
    assert obs.shape == (2, envs.single_observation_space.shape[0])
    np.testing.assert_array_equal(obs, [e.reset(seed=s)[0] for e, s in zip(singles, (1, 2), strict=True)])
    for k in range(5):
        act = np.array([[0.5], [-0.2 + 0.1 * k]], dtype=np.float32)
        obs, r, term, trunc, _ = envs.step(act)
        ref = [e.step(a) for e, a in zip(singles, act, strict=True)]
        # each sub-env is the single env with its seed, step for step
        np.testing.assert_array_equal(obs, [x[0] for x in ref])
        np.testing.assert_array_equal(r, [x[1] for x in ref])
    envs.close()


def test_full_brake_matches_the_locked_wheel_of_the_physics() -> None:
    # The env steps the same physics as simulate(): at every control step its speed and
    # distance are simulate()'s at that physics step (measured: equal to the bit); the
    # env then ends at v <= stop_speed, simulate() at rest: the rest of the slide is at
    # most v_end times the time it takes (measured 0.1 mm on dry asphalt).
    for surface, v0 in (("dry_asphalt", 100 / 3.6), ("wet_asphalt", 50 / 3.6)):
        env = gym.make("tire_env/ABS-v0", observation="true", surface=surface,
                       initial_speed=v0)
        _, infos = run(env, np.array([1.0], dtype=np.float32))
        tau = env.unwrapped.vehicle.brake.max_torque
        rest = simulate("passenger_car", surface, v0, tau)
        # the same physics stepped past rest (the env's last control step may end after it)
        k = np.rint(np.array([i["time"] for i in infos]) / env.unwrapped.dt).astype(int)
        ref = simulate("passenger_car", surface, v0, tau, stop_at_rest=False,
                       t_max=(k[-1] + 1) * env.unwrapped.dt)
        assert k[-1] < len(ref["t"])
        np.testing.assert_allclose([i["distance"] for i in infos], ref["distance"][k],
                                   rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose([i["true"]["speed"] for i in infos], ref["speed"][k],
                                   rtol=1e-12, atol=1e-12)
        d_env = infos[-1]["episode_metrics"]["stopping_distance"]
        v_end, t_end = infos[-1]["true"]["speed"], infos[-1]["time"]
        assert 0.0 <= rest["distance"][-1] - d_env <= v_end * max(rest["t"][-1] - t_end,
                                                                 0.0) + 1e-12


def test_returns_order_as_stopping_distances() -> None:
    env = gym.make("tire_env/ABS-v0", observation="true")
    results = []
    for a in (1.0, -0.6, 0.05):  # full brake, mild constant, well-chosen constant
        ret, infos = run(env, np.array([a], dtype=np.float32))
        results.append((infos[-1]["episode_metrics"]["stopping_distance"], ret))
    full, mild, good = results
    assert good[0] < full[0] and good[0] < mild[0]
    by_distance = sorted(results)
    by_return = sorted(results, key=lambda r: -r[1])
    assert by_distance == by_return


def test_mu_jump_is_seen_in_info_and_followed_by_the_estimate() -> None:
    road = Road.mu_jump("dry_asphalt", "ice", 20.0)
    env = gym.make("tire_env/ABS-v0", road=road)
    _, infos = run(env, np.array([-0.7], dtype=np.float32), max_steps=400)
    x = np.array([i["distance"] for i in infos])
    t = np.array([i["time"] for i in infos])
    mu_true = np.array([i["true"]["mu"] for i in infos])
    mu_est = np.array([i["estimated"]["mu"] for i in infos])
    j = int(np.argmax(x >= 20.0))
    assert 0 < j and t[-1] > t[j] + 2.0
    assert abs(mu_true[j - 2]) > 0.3 and abs(mu_true[j + 2]) < 0.06
    # relative to the μ of ice (0.05), from 0.3 s after the jump: every 0.5 s window's
    # mean estimate within 15 % of the true mean (measured ≤ 9 %), and 95 % of the
    # samples within 35 % (measured 34 % on the "paper" sensor: the noise, and the load
    # held from the last revolutions before the wheel slid on ice, 8 % low); μ̂ = 0 is
    # 100 % off
    after = t >= t[j] + 0.3
    rel = np.abs(mu_est[after] - mu_true[after]) / np.abs(mu_true[after])
    assert np.percentile(rel, 95) < 0.35, np.percentile(rel, 95)
    for w0 in np.arange(t[j] + 0.3, t[-1] - 0.5, 0.5):
        w = (t >= w0) & (t < w0 + 0.5)
        assert np.mean(mu_est[w]) == pytest.approx(np.mean(mu_true[w]), rel=0.15), w0


@pytest.mark.parametrize("surface", ["dry_asphalt", "ice"])
def test_the_friction_estimate_follows_the_true_mu_through_a_stop(surface: str) -> None:
    # A slip-controlled stop from 20 m/s (pid_slip on the estimates): after the first
    # 0.3 s, the mean of μ̂ = F̂x/F̂z within 3 % of the mean true μ (measured 0.7-1.3 %
    # over four surfaces and two seeds: the load network reads ~1 % low).
    from agents.classical import make_controller

    env = gym.make("tire_env/ABS-v0", surface=surface, initial_speed=20.0)
    ctrl = make_controller("pid_slip", env)
    _, infos = run(env, ctrl.act, max_steps=300)
    after = [i for i in infos[1:] if i["time"] > 0.3]
    assert len(after) > 100
    mu_true = np.mean([i["true"]["mu"] for i in after])
    assert abs(mu_true) > 0.8 * abs(infos[-1]["true"]["mu_peak"])  # braking near the peak
    assert np.mean([i["estimated"]["mu"] for i in after]) == pytest.approx(mu_true, rel=0.03)


def test_nan_action_raises_and_out_of_range_is_clipped() -> None:
    env = gym.make("tire_env/ABS-v0", observation="true")
    env.reset(seed=0)
    for bad in (np.array([np.nan], dtype=np.float32), np.array([np.inf], dtype=np.float32)):
        with pytest.raises(ValueError, match="action"):
            env.step(bad)
    a = gym.make("tire_env/ABS-v0", observation="true")
    b = gym.make("tire_env/ABS-v0", observation="true")
    a.reset(seed=0)
    b.reset(seed=0)
    np.testing.assert_array_equal(a.step(np.array([7.0], dtype=np.float32))[0],
                                  b.step(np.array([1.0], dtype=np.float32))[0])
    d = gym.make("tire_env/ABS-v0", observation="true", action_type="discrete")
    d.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        d.step(3)


BAD_KWARGS = [
    ({"vehicle": "truck"}, "vehicle"),
    ({"vehicle": 3}, "vehicle"),
    ({"surface": "tarmac"}, "surface"),
    ({"surface": 1.0}, "surface"),
    ({"road": "dry_asphalt"}, "road"),
    ({"surface": "snow", "road": Road.uniform("ice")}, "surface"),
    ({"initial_speed": -5.0}, "initial_speed"),
    ({"initial_speed": float("nan")}, "initial_speed"),
    ({"initial_speed": (30.0, 10.0)}, "initial_speed"),
    ({"initial_speed": (1.0, 2.0, 3.0)}, "initial_speed"),
    ({"initial_speed": 500.0}, "initial_speed"),
    ({"observation": "privileged"}, "observation"),
    ({"action_type": "binary"}, "action_type"),
    ({"noise": -1.0}, "noise"),
    ({"randomize": "yes"}, "randomize"),
    ({"sensor_rate_hz": 50.0}, "sensor_rate_hz"),
    ({"sensor_rate_hz": 1050.0}, "sensor_rate_hz"),
    ({"control_rate_hz": 0.0}, "control_rate_hz"),
    ({"control_rate_hz": 300.0}, "physics_rate_hz"),
    ({"physics_rate_hz": 10.0}, "physics_rate_hz"),
    ({"world": "mujoco"}, "world"),
    ({"render_mode": "ascii"}, "render_mode"),
    ({"reward_fn": 5}, "reward_fn"),
    ({"lock_penalty": -1.0}, "lock_penalty"),
    ({"gnss": 1}, "gnss"),
    ({"load_network": 3.0}, "load_network"),
    ({"colour": "red"}, "colour"),
]


@pytest.mark.parametrize("kwargs, name", BAD_KWARGS)
def test_bad_keyword_is_a_clear_value_error(kwargs: dict, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        gym.make("tire_env/ABS-v0", **kwargs)


def test_bad_reset_options() -> None:
    env = gym.make("tire_env/ABS-v0", observation="true")
    with pytest.raises(ValueError, match="weather"):
        env.reset(options={"weather": "rain"})
    with pytest.raises(ValueError, match="initial_speed"):
        env.reset(options={"initial_speed": -1.0})
    obs, info = env.reset(options={"surface": "snow", "initial_speed": 10.0})
    assert info["true"]["surface"] == "snow" and info["true"]["speed"] == pytest.approx(10.0)


def test_traction_launch_reaches_target() -> None:
    env = gym.make("tire_env/Traction-v0", observation="true")
    _, infos = run(env, np.array([-0.65], dtype=np.float32))  # ≈ the peak torque on snow
    m = infos[-1]["episode_metrics"]
    assert infos[-1]["true"]["speed"] >= 15.0
    assert 0.85 < m["efficiency"] <= 1.0 and m["spin_time"] == 0.0
    _, infos = run(env, np.array([0.0], dtype=np.float32))  # too much torque: it spins
    assert infos[-1]["episode_metrics"]["spin_time"] > 10.0


def test_randomize_draws_surfaces_loads_and_speeds() -> None:
    env = gym.make("tire_env/ABS-v0", observation="true", randomize=True,
                   initial_speed=(10.0, 30.0))
    seen = set()
    for seed in range(12):
        _, info = env.reset(seed=seed)
        seen.add((info["true"]["surface"], round(info["true"]["normal_load"]),
                  round(info["true"]["speed"], 3)))
    assert len({s[0] for s in seen}) >= 3 and len({s[1] for s in seen}) >= 6
    assert all(10.0 <= s[2] <= 30.0 for s in seen)


def test_custom_reward_fn() -> None:
    env = gym.make("tire_env/ABS-v0", observation="true",
                   reward_fn=lambda info: -info["true"]["speed"])
    env.reset(seed=0)
    _, r, *_ = env.step(np.array([0.0], dtype=np.float32))
    assert r < -20


def test_multibody_world_through_the_env() -> None:
    from tire_env.physics.road_profile import Bump, RoadProfile

    bump = Bump(position=10.0, height=0.03, length=0.5)
    profile = RoadProfile(bumps=(bump,))
    env = gym.make("tire_env/ABS-v0", world="multibody", road_profile=profile,
                   render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=False)
    _, infos = run(env, np.array([0.05], dtype=np.float32))
    flat = gym.make("tire_env/ABS-v0", world="multibody")
    _, flat_infos = run(flat, np.array([0.05], dtype=np.float32))
    n = min(len(infos), len(flat_infos))
    x = np.array([i["distance"] for i in infos[:n]])
    loads = np.array([i["true"]["normal_load"] for i in infos[:n]])
    flat_loads = np.array([i["true"]["normal_load"] for i in flat_infos[:n]])
    static = flat_loads[0]
    # the same stop on a flat road until the wheel reaches the bump, ...
    before = x < bump.position - 0.3
    np.testing.assert_array_equal(loads[before], flat_loads[before])
    # ... a load swing of the order of the static load over it (a 3 cm bump at ~25 m/s:
    # the linear quarter car gives +2x static, tests/test_references.py), ...
    window = (x >= bump.position) & (x <= bump.end + 1.0)
    assert np.abs(loads[window] - flat_loads[window]).max() > 0.5 * static
    # ... and the braking's load transfer in both (the front load rises by m·a·h/L)
    assert flat_loads[before].max() > 1.05 * static
    assert infos[-1]["episode_metrics"]["stopping_distance"] > 0
    with pytest.raises(ValueError, match="road_profile"):
        gym.make("tire_env/ABS-v0", road_profile=profile)
    with pytest.raises(ValueError, match="road_profile"):
        gym.make("tire_env/ABS-v0", world="multibody", road_profile="bumpy")
