"""The native vector env: equivalence with N single envs, Gymnasium's vector conventions,
the batched estimators against their scalar twins, the SB3 adapter, bad input."""

from __future__ import annotations

import pickle
import sys

import gymnasium as gym
import numpy as np
import pytest
from filterpy_reference import SpeedFrictionKF
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

import tire_env  # noqa: F401  (registers the ids)
from estimators.batch import BatchPatchTracker, estimate_revolutions
from estimators.contact_patch import REASONS, ContactPatchTracker
from estimators.kalman import BatchKF, KalmanParams, SteadyStateKF
from tire_env.envs.vector import ABSVectorEnv, TractionVectorEnv, WheelVectorEnv
from tire_env.surfaces import Road

IDS = {"tire_env/ABS-v0": ABSVectorEnv, "tire_env/Traction-v0": TractionVectorEnv}

# scale of each info quantity: differences below 1e-9 of it are round-off
_SCALE = {"speed": 40.0, "wheel_speed": 100.0, "slip": 1.0, "normal_load": 4000.0,
          "friction_force": 4000.0, "mu": 1.0, "contact_length": 0.2, "distance": 100.0,
          "rolling_radius": 0.3, "mu_peak": 1.0, "slip_peak": 1.0, "wheel_accel": 1000.0,
          "torque": 3000.0, "nis": 1.0}


def make_vec(env_id: str, n: int, **kw: object) -> WheelVectorEnv:
    env = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kw)
    assert isinstance(env, WheelVectorEnv)
    return env


def _ulps(a: np.ndarray, b: np.ndarray) -> int:
    """Largest distance in float32 units in the last place (observations are float32)."""
    ia = np.asarray(a, np.float32).view(np.int32).astype(np.int64)
    ib = np.asarray(b, np.float32).view(np.int32).astype(np.int64)
    return int(np.max(np.abs(ia - ib))) if ia.size else 0


def _close(got: object, ref: object, key: str, where: str) -> None:
    if isinstance(ref, bool | np.bool_ | str | tuple) or isinstance(ref, int | np.integer):
        assert got == ref, f"{where} {key}: {got!r} != {ref!r}"
        return
    scale = _SCALE.get(key, max(abs(float(ref)), 1.0))
    assert abs(float(got) - float(ref)) <= 1e-9 * max(abs(float(ref)), 1e-3 * scale), (
        f"{where} {key}: {got!r} vs {ref!r}")


def run_side_by_side(env_id: str, n: int, steps: int, policy, seeds: list[int],
                     options_at_reset: list | None = None, **kw: object) -> int:
    """Step a vector env and n single envs with the same seeds and actions; compare every
    step (observations to float32 round-off, everything else to 1e-9). Returns the number
    of episodes that ended (autoresets checked along the way)."""
    venv = make_vec(env_id, n, **kw)
    singles = [gym.make(env_id, **kw) for _ in range(n)]
    ov, iv = venv.reset(seed=seeds)
    for i, (e, s) in enumerate(zip(singles, seeds, strict=True)):
        o, info = e.reset(seed=s)
        assert _ulps(ov[i], o) <= 1, (ov[i], o)
    rng = np.random.default_rng(1)
    pending = np.zeros(n, dtype=bool)
    ended = 0
    for t in range(steps):
        a = policy(rng, n)
        ov, rv, tv, trv, iv = venv.step(a)
        for i, e in enumerate(singles):
            where = f"step {t} env {i}"
            if pending[i]:
                o, info = e.reset()
                r, te, tr = 0.0, False, False
            else:
                o, r, te, tr, info = e.step(a[i])
            assert _ulps(ov[i], o) <= 1, (where, ov[i], o)
            assert abs(rv[i] - r) <= 1e-9 * max(abs(r), 1e-3), (where, rv[i], r)
            assert (tv[i], trv[i]) == (te, tr), where
            for group in ("true", "estimated"):
                for key, ref in info[group].items():
                    _close(iv[group][key][i], ref, key, f"{where} {group}")
                    assert iv[group][f"_{key}"][i]
            for key in ("distance", "time", "brake_torque", "drive_torque"):
                _close(iv[key][i], info[key], key, where)
            if "episode_metrics" in info:
                assert iv["_episode_metrics"][i], where
                for key, ref in info["episode_metrics"].items():
                    _close(iv["episode_metrics"][key][i], ref, key, f"{where} metrics")
            elif "episode_metrics" in iv:
                assert not iv["_episode_metrics"][i], where
            pending[i] = te or tr
            ended += te or tr
    return ended


def _braking(rng: np.random.Generator, n: int) -> np.ndarray:
    return rng.uniform(-1.0, 0.4, size=(n, 1)).astype(np.float32)


@pytest.mark.parametrize("observation", ["true", "estimated"])
def test_batch_of_8_equals_8_single_envs(observation: str) -> None:
    ended = run_side_by_side("tire_env/ABS-v0", 8, 220, _braking, list(range(40, 48)),
                             observation=observation, initial_speed=(4.0, 14.0))
    assert ended >= 4  # autoresets were exercised


def test_a_batch_of_one_equals_the_single_env() -> None:
    # one wheel: the sensor rows take their float path, given the road texture as an
    # array (1,) by the vector env (it raised there)
    run_side_by_side("tire_env/ABS-v0", 1, 120, _braking, [5], observation="estimated",
                     initial_speed=(6.0, 14.0))
    run_side_by_side("tire_env/Traction-v0", 1, 80,
                     lambda rng, n: rng.uniform(-1.0, 1.0, size=(n, 1)).astype(np.float32),
                     [6], observation="estimated", target_speed=3.0)


def test_equivalence_with_randomisation_and_a_mu_jump_road() -> None:
    run_side_by_side("tire_env/ABS-v0", 6, 150, _braking, [3, 1, 4, 1, 5, 9],
                     observation="both", randomize=True, initial_speed=(5.0, 20.0))
    road = Road.mu_jump("dry_asphalt", "ice", 6.0)
    run_side_by_side("tire_env/ABS-v0", 4, 120, _braking, [7, 8, 9, 10], road=road,
                     observation="true", initial_speed=(6.0, 12.0))


@pytest.mark.parametrize("noise", [0.0, 2.2250738585e-313])
def test_equivalence_with_noiseless_sensors(noise: float) -> None:
    # a subnormal noise scale makes the output-rate AR(1) noise's σ underflow to 0 (found
    # by the property tests: it used to divide by it)
    run_side_by_side("tire_env/ABS-v0", 3, 80, _braking, [2, 3, 4], observation="estimated",
                     noise=noise, initial_speed=(6.0, 12.0))


@pytest.mark.parametrize("rate", [500.0, 20000.0])
def test_equivalence_at_other_sensor_rates(rate: float) -> None:
    # 20 kHz gives 200 output samples a control step: the AR(1) noises take lfilter there
    run_side_by_side("tire_env/ABS-v0", 3, 80, _braking, [5, 6, 7], observation="estimated",
                     sensor_rate_hz=rate, initial_speed=(6.0, 14.0))


def test_equivalence_traction_and_discrete_actions() -> None:
    run_side_by_side("tire_env/Traction-v0", 5, 150,
                     lambda rng, n: rng.uniform(-1.0, 1.0, size=(n, 1)).astype(np.float32),
                     [11, 12, 13, 14, 15], observation="true", target_speed=3.0)
    run_side_by_side("tire_env/Traction-v0", 4, 160,
                     lambda rng, n: rng.uniform(-1.0, -0.2, size=(n, 1)).astype(np.float32),
                     [16, 17, 18, 19], observation="estimated", target_speed=4.0)
    run_side_by_side("tire_env/ABS-v0", 5, 150,
                     lambda rng, n: rng.integers(0, 3, size=n), [21, 22, 23, 24, 25],
                     observation="estimated", action_type="discrete",
                     initial_speed=(4.0, 10.0))


# --- Gymnasium's vector conventions --------------------------------------------------------


@pytest.mark.parametrize("env_id", sorted(IDS))
def test_spaces_are_batched_and_registration_points_here(env_id: str) -> None:
    n = 3
    env = make_vec(env_id, n)
    assert type(env) is IDS[env_id]
    single = gym.make(env_id)
    assert env.single_observation_space == single.observation_space
    assert env.single_action_space == single.action_space
    assert env.observation_space == batch_space(single.observation_space, n)
    assert env.action_space == batch_space(single.action_space, n)
    assert env.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert env.max_episode_steps == tire_env.REGISTERED_STEPS[env_id]
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    env.action_space.seed(0)
    for _ in range(5):
        obs, rew, term, trunc, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
        assert rew.shape == term.shape == trunc.shape == (n,)
        assert rew.dtype == np.float64 and term.dtype == trunc.dtype == np.bool_
    # every info key carries its mask, nested dicts too
    for key, val in info.items():
        if not key.startswith("_"):
            assert info[f"_{key}"].shape == (n,) and info[f"_{key}"].all(), key
            if isinstance(val, dict):
                for sub in val:
                    if not sub.startswith("_"):
                        assert val[sub].shape[0] == n and val[f"_{sub}"].all(), sub
            else:
                assert val.shape[0] == n, key


def test_reset_seeds_are_reproducible() -> None:
    env = make_vec("tire_env/ABS-v0", 4, randomize=True, initial_speed=(5.0, 30.0))
    o1, _ = env.reset(seed=[5, 6, 7, 8])
    steps1 = [env.step(np.full((4, 1), -0.5, np.float32))[0] for _ in range(10)]
    o2, _ = env.reset(seed=5)  # an int seeds env i with seed + i
    steps2 = [env.step(np.full((4, 1), -0.5, np.float32))[0] for _ in range(10)]
    np.testing.assert_array_equal(o1, o2)
    for a, b in zip(steps1, steps2, strict=True):
        np.testing.assert_array_equal(a, b)
    assert env.np_random_seeds == (5, 6, 7, 8)
    o3, _ = env.reset(seed=[9, 6, None, 8])
    assert not np.array_equal(o3[0], o1[0])
    np.testing.assert_array_equal(o3[1], o1[1])
    assert len({tuple(r) for r in o1}) == 4  # different seeds, different scenarios


def _short(**kw: object) -> WheelVectorEnv:
    return make_vec("tire_env/ABS-v0", 4, observation="true", initial_speed=(2.0, 6.0), **kw)


def _until_done(env: WheelVectorEnv) -> tuple:
    for _ in range(500):
        out = env.step(np.ones((env.num_envs, 1), np.float32))
        if (out[2] | out[3]).any():
            return out
    raise AssertionError("no episode ended")


def test_next_step_autoreset() -> None:
    env = _short()
    env.reset(seed=0)
    obs, rew, term, trunc, info = _until_done(env)
    done = term | trunc
    assert info["_episode_metrics"][term].all() and not info["_episode_metrics"][~term].any()
    obs2, rew2, term2, trunc2, info2 = env.step(np.ones((4, 1), np.float32))
    assert (rew2[done] == 0.0).all() and not (term2[done] | trunc2[done]).any()
    assert (info2["time"][done] == 0.0).all() and (info2["distance"][done] == 0.0).all()
    assert (info2["time"][~done] > 0.0).all()


def test_same_step_autoreset_and_final_info() -> None:
    env = _short(autoreset_mode="SameStep")
    assert env.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    env.reset(seed=0)
    obs, rew, term, trunc, info = _until_done(env)
    done = term | trunc
    assert (info["_final_obs"] == done).all() and (info["_final_info"] == done).all()
    i = int(np.flatnonzero(done)[0])
    assert info["final_obs"][i].shape == obs[i].shape
    assert info["final_info"]["distance"][i] > 0.0
    assert info["time"][i] == 0.0 and info["distance"][i] == 0.0  # already reset
    assert info["final_info"]["_episode_metrics"][i] == term[i]


def test_disabled_autoreset_and_reset_mask() -> None:
    env = _short(autoreset_mode="Disabled")
    env.reset(seed=0)
    obs, rew, term, trunc, info = _until_done(env)
    done = term | trunc
    with pytest.raises(RuntimeError, match="reset_mask"):
        env.step(np.ones((4, 1), np.float32))
    before = env.state.x.copy()
    obs2, info2 = env.reset(options={"reset_mask": done})
    assert (info2["_distance"] == done).all()
    assert (env.state.x[done] == 0.0).all() and (env.state.x[~done] == before[~done]).all()
    env.step(np.ones((4, 1), np.float32))


def test_gymnasium_vector_wrappers_work() -> None:
    from gymnasium.wrappers.vector import NormalizeObservation, RecordEpisodeStatistics

    env = NormalizeObservation(RecordEpisodeStatistics(_short()))
    env.reset(seed=0)
    episodes = 0
    for _ in range(300):
        _, _, _, _, info = env.step(np.ones((4, 1), np.float32))
        episodes += int(info["_episode"].sum()) if "episode" in info else 0
    assert episodes >= 4


def test_pickled_env_continues_identically() -> None:
    env = make_vec("tire_env/ABS-v0", 3, initial_speed=(5.0, 20.0))
    env.reset(seed=3)
    a = np.full((3, 1), -0.6, np.float32)
    for _ in range(5):
        env.step(a)
    twin = pickle.loads(pickle.dumps(env))
    for _ in range(20):
        o1 = env.step(a)[0]
        o2 = twin.step(a)[0]
        np.testing.assert_array_equal(o1, o2)



@pytest.mark.parametrize("road", [Road.mu_jump("dry_asphalt", "snow", 4.0), None])
def test_slices_and_threads_give_the_same_numbers(monkeypatch, road) -> None:
    """A large batch is sensed in slices of _SENSE_ROWS wheels and stepped by num_threads
    threads on ranges of at least SHARD_ROWS wheels; slices of 3 out of 8 wheels, over
    three threads with ranges of 2, give every observation and info bit for bit as one
    slice on one thread does (paper sensor; a μ-jump road, which steps the physics
    substep by substep, and a uniform one)."""
    from tire_env.envs import _vector_parts, vector_sensors

    a = np.linspace(-0.9, 0.9, 8, dtype=np.float32).reshape(8, 1)
    runs = []
    for rows, threads, shard in ((vector_sensors._SENSE_ROWS, 1, 1024), (3, 3, 2)):
        monkeypatch.setattr(vector_sensors, "_SENSE_ROWS", rows)
        monkeypatch.setattr(_vector_parts, "SHARD_ROWS", shard)
        env = make_vec("tire_env/ABS-v0", 8, initial_speed=(8.0, 25.0), num_threads=threads)
        assert len(env._threads.ranges(8)) == (1 if threads == 1 else 3)
        obs, _ = env.reset(seed=11, options=None if road is None else {"road": road})
        out = [obs]
        for _ in range(40):
            o, r, _te, _tr, info = env.step(a)
            out += [o, r[:, None], info["estimated"]["normal_load"][:, None],
                    info["true"]["speed"][:, None]]
        env.close()
        runs.append(np.concatenate(out, axis=1))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_thread_ranges_cover_the_batch_in_order() -> None:
    """Each thread gets a contiguous range of at least SHARD_ROWS wheels, in order, the
    ranges covering the batch once; a batch too small for two gets one."""
    from tire_env.envs._vector_parts import SHARD_ROWS, _Threads

    for threads, n in ((2, 1000), (3, 10_000), (8, 3 * SHARD_ROWS), (2, SHARD_ROWS * 2 - 1),
                       (1, 10_000), (4, 1)):
        ranges = _Threads(threads).ranges(n)
        assert len(ranges) == max(1, min(threads, n // SHARD_ROWS))
        assert ranges[0][0] == 0 and ranges[-1][1] == n
        assert all(a[1] == b[0] for a, b in zip(ranges, ranges[1:], strict=False))
        if len(ranges) > 1:
            assert min(hi - lo for lo, hi in ranges) >= SHARD_ROWS


@pytest.mark.skipif(sys.platform == "win32", reason="fork")
def test_threads_work_in_a_forked_child(monkeypatch) -> None:
    """A process forked after the env's threads started (they are not in the child) makes
    its own and steps on: the child's next step is the parent's."""
    import multiprocessing

    from tire_env.envs import _vector_parts, vector_sensors

    monkeypatch.setattr(vector_sensors, "_SENSE_ROWS", 3)
    monkeypatch.setattr(_vector_parts, "SHARD_ROWS", 2)
    env = make_vec("tire_env/ABS-v0", 8, num_threads=2)
    env.reset(seed=5)
    a = np.full((8, 1), 0.4, dtype=np.float32)
    env.step(a)
    assert env._threads._pool is not None
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()

    def child() -> None:
        queue.put(env.step(a)[0])

    proc = ctx.Process(target=child)
    proc.start()
    try:
        got = queue.get(timeout=120)
        proc.join(timeout=60)
    finally:
        if proc.is_alive():  # (a child stuck on the parent's threads)
            proc.kill()
    assert proc.exitcode == 0
    np.testing.assert_array_equal(got, env.step(a)[0])
    env.close()


def test_noise_drawn_ahead_stays_within_its_budget() -> None:
    """Every noise stream of the batch (the paper sensor's error sources included, which
    draw the most per step) shares the budget, and memory_bytes counts them all."""
    from tire_env.envs import sensor_rows

    env = make_vec("tire_env/ABS-v0", 2048)
    assert not env.sensors.real.ideal
    streams = [env.sensors.tire_noise, env.sensors.accel_noise, env.sensors.torque_noise,
               env.sensors.real_stream]
    noise = sum(s.nbytes for s in streams)
    assert noise <= sensor_rows._NOISE_BYTES
    # the share: steps ∝ 1/√(draws per step), so the stream that draws most per step holds
    # the most numbers but the fewest steps
    n_int, n_out = env.sensors.sched.max_samples()
    steps = [s.buf.shape[1] / c for s, c in zip(
        streams, [n_out] * 3 + [n_int + n_out], strict=True)]
    assert all(env.sensors.real_stream.nbytes > s.nbytes for s in streams[:3])
    assert steps[3] < steps[0] == steps[1] == steps[2]
    assert steps[0] / steps[3] == pytest.approx(((n_int + n_out) / n_out) ** 0.5, rel=0.15)
    assert env.memory_bytes() == noise + env.pipeline.tracker.nbytes

# --- bad input --------------------------------------------------------------------------------


@pytest.mark.parametrize("num_envs", [0, -1, 2.5, True])
def test_bad_num_envs(num_envs: object) -> None:
    with pytest.raises(ValueError, match="num_envs"):
        ABSVectorEnv(num_envs)  # type: ignore[arg-type]


@pytest.mark.parametrize("num_threads", [0, -2, 1.5, True, "2"])
def test_bad_num_threads(num_threads: object) -> None:
    with pytest.raises(ValueError, match="num_threads"):
        ABSVectorEnv(2, num_threads=num_threads)  # type: ignore[arg-type]


@pytest.mark.parametrize(("kw", "name"), [
    ({"world": "multibody"}, "world"), ({"gnss": True}, "gnss"),
    ({"render_mode": "rgb_array"}, "render_mode"), ({"faults": "x"}, "faults"),
    ({"observation": "nonsense"}, "observation"), ({"autoreset_mode": "later"}, "autoreset"),
    ({"max_episode_steps": 0}, "max_episode_steps"),
])
def test_bad_keywords(kw: dict, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        ABSVectorEnv(2, **kw)


def test_bad_actions_and_seeds() -> None:
    env = ABSVectorEnv(3)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((3, 1), np.float32))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((2, 1), np.float32))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([[0.0], [np.nan], [0.0]], np.float32))
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=[1, 2])
    disc = ABSVectorEnv(2, action_type="discrete")
    disc.reset(seed=0)
    with pytest.raises(ValueError, match="0 \\(dump\\)"):
        disc.step(np.array([0, 3]))
    with pytest.raises(ValueError, match="reset_mask"):
        env.reset(options={"reset_mask": np.ones(2, dtype=bool)})


# --- the batched estimators against their scalar twins ------------------------------------


def test_batched_revolutions_equal_the_scalar_estimates() -> None:
    from patch_windows import recorded_windows

    cases = recorded_windows(("passenger_car", "robot"), duration=8.0, turns=12)
    assert len(cases) > 80
    reasons = {c[2].reason for c in cases}
    assert "" in reasons and len(reasons) >= 3  # valid and several kinds of invalid
    groups: dict = {}
    for c in cases:
        groups.setdefault((c[1]["full_scale"],), []).append(c)
    for (fsc,), cs in groups.items():
        width = max(len(c[0][0]) for c in cs)
        arrs = [np.full((len(cs), width), np.nan) for _ in range(4)]
        n = np.array([len(c[0][0]) for c in cs])
        for r, c in enumerate(cs):
            for k in range(4):
                arrs[k][r, :n[r]] = c[0][k]
        res = estimate_revolutions(*arrs, n, sample_rate_hz=1000.0,
                                   revolution=[c[1]["revolution"] for c in cs], full_scale=fsc)
        for r, c in enumerate(cs):
            ref = c[2]
            assert REASONS[res.reason_code[r]] == ref.reason
            for f in ("t_entry", "t_exit", "length", "length_unrefined", "speed",
                      "entry_height", "exit_height", "gravity_step", "lobe_width"):
                assert getattr(res, f)[r] == pytest.approx(getattr(ref, f), rel=1e-9,
                                                           abs=1e-12), f
            assert res.noise_rms[r] == pytest.approx(ref.noise_rms, rel=1e-8, abs=1e-12)


def test_trackers_equal_the_reference_tracker() -> None:
    """The compiled tracker, as N wheels (BatchPatchTracker) and as one
    (ContactPatchTracker), against the plain reference tracker, report for report and
    field for field: wheels at different speeds, a stuck (locked) stretch that outgrows
    the buffer, dropouts of the angle and of the signal, an angle glitch of several turns,
    speed noise."""
    from tracker_reference import ReferenceTracker

    n, fs = 5, 1000.0
    batch = BatchPatchTracker(n, fs, patch_angle=0.3, max_revolution_time=0.5)
    single = [ContactPatchTracker(fs, patch_angle=0.3, max_revolution_time=0.5)
              for _ in range(n)]
    ref = [ReferenceTracker(fs, patch_angle=0.3, max_revolution_time=0.5) for _ in range(n)]
    rng = np.random.default_rng(2)
    angle = np.zeros(n)
    omega = np.array([20.0, 45.0, 90.0, 5.0, 60.0])
    got: list[list] = [[] for _ in range(n)]
    one: list[list] = [[] for _ in range(n)]
    want: list[list] = [[] for _ in range(n)]
    for step in range(300):
        t = (step * 10 + np.arange(1, 11))[None, :] / fs * np.ones((n, 1))
        w = omega.copy()
        if 100 <= step < 170:
            w[1] = 0.0  # wheel 1 locks: its window outgrows the 0.5 s buffer
        inc = np.cumsum(np.repeat(w[:, None], 10, axis=1) / fs, axis=1)
        phi = angle[:, None] + inc
        angle = phi[:, -1]
        psi = np.mod(phi - 0.3 + np.pi, 2 * np.pi) - np.pi  # from the patch centre
        lobes = np.exp(-((psi - 0.17) / 0.05) ** 2) - np.exp(-((psi + 0.17) / 0.05) ** 2)
        x = (9.81 * np.sin(phi) + (0.5 * w[:, None] ** 2 + 20.0) * lobes
             + rng.normal(0.0, 0.5, (n, 10)))
        v = 0.3 * np.repeat(w[:, None], 10, axis=1) + rng.normal(0.0, 0.05, (n, 10))
        enc = np.floor(phi * 1e4) / 1e4
        if 40 <= step < 60:  # wheel 4: angle dropouts, then a glitch of three turns
            enc[4, rng.random(10) < 0.4] = np.nan
        if step == 61:
            enc[4, 5] += 3 * 2 * np.pi
        if step % 37 == 3:  # signal and speed dropouts
            x[rng.integers(n), rng.integers(10)] = np.nan
            v[rng.integers(n), rng.integers(10)] = np.nan
        if step == 250:
            enc[2, :] = np.nan  # a whole chunk without an angle
        out = batch.push(np.arange(n), t, x, enc, v)
        revs = out.revolutions
        for j, e in enumerate(out.env.tolist()):
            got[e].append(revs.take(j))
        for i in range(n):
            one[i].extend(single[i].push(t[i], x[i], enc[i], v[i]))
            want[i].extend(ref[i].push(t[i], x[i], enc[i], v[i]))
    fields = [f for f in want[0][0]._fields if f not in ("valid", "reason")]
    for i in range(n):
        assert len(got[i]) == len(one[i]) == len(want[i]) > 0, i
        for g, o, w in zip(got[i], one[i], want[i], strict=True):
            assert o == w  # the one-wheel tracker: the reference's very numbers
            assert REASONS[int(g.reason_code)] == w.reason and bool(g.valid) == w.valid
            for f in fields:
                assert float(getattr(g, f)) == getattr(w, f), (i, f)
    assert any(w.reason == REASONS[5] for w in want[1])  # the locked wheel's buffer overflowed
    assert sum(not w.valid for w in want[4]) >= 2  # the dropouts and the glitch cost windows
    assert sum(w.valid for i in range(n) for w in want[i]) >= 60  # (75)


def test_batched_kalman_filters_equal_filterpy() -> None:
    """BatchKF (per-env params, per-env missing samples) against filterpy, and the
    batched steady-state window against the single one."""
    n, k = 5, 400
    params = [KalmanParams(mass=375.0 + 10 * i, radius=0.3, inertia=1.2, dt=1e-3,
                           accel_noise_std=0.05 + 0.01 * i) for i in range(n)]
    rng = np.random.default_rng(0)
    omega0 = 80.0 + rng.uniform(-5, 5, n)
    ref = [SpeedFrictionKF(p, None, float(w)) for p, w in zip(params, omega0, strict=True)]
    bkf = BatchKF(params, None, omega0)
    for j in range(k):
        tau = rng.normal(-500.0, 50.0, n)
        acc = rng.normal(-5.0, 0.1, n)
        om = omega0 - 0.05 * j + rng.normal(0.0, 0.01, n)
        acc[rng.random(n) < 0.1] = np.nan
        gnss = np.where(rng.random(n) < 0.02, 24.0, np.nan)
        step = bkf.step(tau, acc, om, gnss)
        for i in range(n):
            r = ref[i].step(tau[i], acc[i], om[i], gnss[i])
            np.testing.assert_allclose(step.x[i], r.x, rtol=1e-9, atol=1e-9)
    kp = params[0]
    ss = SteadyStateKF(kp)
    x0 = np.tile([24.0, 80.0, -100.0, 0.0], (n, 1)) + rng.normal(0.0, 1.0, (n, 4))
    T, A, W = (rng.normal(m, s, (n, 10)) for m, s in ((-500, 50), (-5, 0.1), (80, 0.5)))
    res = ss.run_window(x0, T, A, W)
    for i in range(n):
        one = ss.run_window(x0[i], T[i], A[i], W[i])
        np.testing.assert_allclose(res.x[i], one.x, rtol=1e-12, atol=1e-9)


# --- the SB3 adapter ----------------------------------------------------------------------------


def test_sb3_adapter_trains_ppo_and_reports_episode_ends() -> None:
    from stable_baselines3 import PPO

    from agents.sb3_vec import make_sb3_vec_env

    venv = make_sb3_vec_env("tire_env/ABS-v0", 4, seed=0, per_step_reward=True,
                            scenario_randomization=True, mu_jump_prob=0.5, action_mode="log",
                            action_rate_penalty=0.05, observation="true",
                            initial_speed=(2.0, 8.0))
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=2, seed=0,
                device="cpu", verbose=0)
    model.learn(320)
    assert model.num_timesteps >= 256
    obs = venv.reset()
    assert obs.shape == (4, venv.observation_space.shape[0])
    ended = 0
    for _ in range(400):
        obs, rew, dones, infos = venv.step(np.ones((4, 1), np.float32))
        for i in np.flatnonzero(dones):
            assert infos[i]["terminal_observation"].shape == obs[i].shape
            assert "episode" in infos[i] and "TimeLimit.truncated" in infos[i]
            ended += 1
        if ended >= 4:
            break
    assert ended >= 4
    venv.close()


def _record_pipeline_inputs(kw_list: list[dict], steps: int) -> list[dict]:
    """The samples each single env's estimator pipeline was fed (after its fault
    injector), one episode per env."""
    from estimators import pipeline as pl

    runs: list[dict] = []
    orig = pl.EstimatorPipeline.update

    def spy(self, s):
        runs[-1]["steps"].append(tuple(None if a is None else np.array(a) for a in s))
        return orig(self, s)

    pl.EstimatorPipeline.update = spy
    try:
        for j, kw in enumerate(kw_list):
            kw = dict(kw)
            low, high = kw.pop("actions", (-1.0, 0.5))
            env = gym.make("tire_env/ABS-v0", **kw)
            runs.append({"steps": []})
            env.reset(seed=100 + j)
            p = env.unwrapped.sensing.pipeline
            runs[-1].update(config=p.config, net=p.load_net, omega0=float(p.x[1]))
            rng = np.random.default_rng(j)
            for _ in range(steps):
                out = env.step(rng.uniform(low, high, size=1).astype(np.float32))
                if out[2] or out[3]:
                    break
    finally:
        pl.EstimatorPipeline.update = orig
    return runs


def test_pipelines_equal_the_reference_pipeline_under_sensor_faults() -> None:
    """The one-wheel pipeline (the compiled kernel) against the plain reference pipeline
    (tests/pipeline_reference.py), estimate for estimate, through every kind of sensor
    fault the screening names; the batched pipeline, the same kernel over N rows, gives
    the one-wheel pipeline's very numbers."""
    from pipeline_reference import ReferencePipeline, assert_estimates_close

    from estimators.batch import BatchEstimatorPipeline
    from estimators.pipeline import EstimatorPipeline, StepSamples
    from tire_env.envs.faults import Fault

    base = {"initial_speed": (10.0, 25.0), "surface": "wet_asphalt"}
    kws = [
        dict(base, faults=[Fault("dropout", start=0.3, duration=0.4, sensor="encoder",
                                 probability=0.3)]),
        # lighter braking: a wheel the random brake locks on this road reads as stuck
        # whether the encoder is or not
        dict(base, faults=[Fault("encoder_stuck", start=0.5, duration=0.3)],
             actions=(-1.0, -0.2)),
        dict(base, faults=[Fault("bias_step", start=0.2, bias=2.0)]),
        dict(base, faults=[Fault("dropout", start=0.2, duration=0.5, sensor="torque")]),
        dict(base, faults=[Fault("saturation", start=1.0, sensor="tire_accel", limit=30.0)],
             actions=(-1.0, -0.9)),
        dict(base, faults=[Fault("dropout", start=0.3, duration=0.3, sensor="tire_accel",
                                 probability=0.2)]),
        dict(base, faults=[Fault("dropout", start=0.2, duration=1.0, sensor="chassis_accel",
                                 probability=0.5),
                           Fault("missing_counts", start=0.4, duration=0.5)]),
        dict(base),
    ]
    runs = _record_pipeline_inputs(kws, 200)
    cfg, net = runs[0]["config"], runs[0]["net"]
    n = len(runs)
    batch = BatchEstimatorPipeline(n, cfg, net)
    batch.reset(np.arange(n), [r["omega0"] for r in runs])
    refs, ones = [], []
    for r in runs:
        p = ReferencePipeline(cfg, net)
        p.reset(r["omega0"])
        refs.append(p)
        one = EstimatorPipeline(cfg, net)
        one.reset(r["omega0"])
        ones.append(one)
    seen: set[str] = set()
    for t in range(max(len(r["steps"]) for r in runs)):
        live = [i for i in range(n) if t < len(runs[i]["steps"])]
        by_k: dict[int, list[int]] = {}
        for i in live:
            by_k.setdefault(len(runs[i]["steps"][t][0]), []).append(i)
        for rows in by_k.values():
            cols = [np.stack([runs[i]["steps"][t][c] for i in rows]) for c in range(6)]
            batch.update(np.array(rows), *cols)
        est = batch.estimates()
        for i in live:
            ref = refs[i].update(StepSamples(*runs[i]["steps"][t]))
            one = ones[i].update(StepSamples(*runs[i]["steps"][t]))
            assert_estimates_close(one, ref, (t, i))
            seen.update(ref["faults"])
            for key, val in one.items():  # one kernel: the batch is the one-wheel pipeline
                assert getattr(est, key)[i] == val, (t, i, key)
    # the screening paths were exercised
    assert {"encoder_missing", "encoder_stuck", "encoder_glitch", "accel_inconsistent",
            "torque_missing", "accel_missing", "tire_accel_missing", "tire_accel_saturated",
            "load_stale"} <= seen, seen


@pytest.mark.parametrize("braking", [True, False])
def test_the_peak_lookup_equals_the_single_envs(braking: bool) -> None:
    """The vector env's peak μ and slip under each wheel (one compiled lookup for N) are
    metrics.peak_at's for the same surface, load and speed, to the bit: speeds on the
    grid's points, between them, below 0 and beyond its end; μ-jump roads."""
    from tire_env.envs._vector_parts import _Roads
    from tire_env.metrics import SPEED_GRID, peak_at
    from tire_env.params import get_vehicle
    from tire_env.surfaces import SURFACES

    car = get_vehicle("passenger_car")
    names = sorted(SURFACES)
    n = 240
    roads = _Roads(n, car.tire, braking)
    rng = np.random.default_rng(3)
    loads = 3000.0 + 10.0 * np.arange(n)
    built = []
    for i in range(n):
        a, b = names[i % len(names)], names[(i // len(names) + 1) % len(names)]
        road = Road.mu_jump(a, b, 5.0) if i % 2 else Road.uniform(a)
        roads.set(i, road, float(loads[i]))
        built.append(road)
    x = rng.uniform(0.0, 10.0, n)
    v = np.concatenate([rng.uniform(0.0, SPEED_GRID[-1], n - 80),
                        SPEED_GRID[rng.integers(0, len(SPEED_GRID), 40)],
                        rng.uniform(-2.0, 0.0, 20), SPEED_GRID[-1] + rng.uniform(0, 50, 20)])
    mu_pk, k_pk = roads.peak(roads.segment(x), v)
    for i in range(n):
        want = peak_at(built[i].surface_at(float(x[i])), car, float(v[i]), float(loads[i]),
                       braking=braking)
        assert (float(mu_pk[i]), float(k_pk[i])) == want, i
