"""The sensor rows (tire_env.envs.sensor_rows, the compiled sensor step
tire_env.core.sensing) against the sensor objects of tire_env.sensors: the single env senses
through the rows, the three-axis env (all_axes=True) through the objects, and both must
give the same numbers bit for bit."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import tire_env  # noqa: F401
from tire_env.core import sensing as ks
from tire_env.envs.sensing import Sensing
from tire_env.sensors.encoder import back_fill


def _objects(env: gym.Env) -> None:
    """Give ``env`` (unwrapped) a sensing on the sensor objects (all_axes=True)."""
    s = env.sensing
    env.sensing = Sensing(s.vehicle, physics_dt=s.dt, sensor_rate_hz=s.rate,
                          samples_per_step=s.k, noise=s.noise, gnss=s.use_gnss,
                          estimate=True, all_axes=True, realism=s.realism,
                          faults=s.injector.spec if s.injector is not None else (),
                          world=env.world_kind, nominal_load=env._front_static)
    assert env.sensing._rows is None


def _episodes(kw: dict, action: float, seeds: tuple[int, ...], steps: int) -> int:
    envs = [gym.make("tire_env/ABS-v0", **kw).unwrapped for _ in range(2)]
    assert envs[0].sensing._rows is not None
    _objects(envs[1])
    ends = 0
    for seed in seeds:
        out = [env.reset(seed=seed) for env in envs]
        for k in range(steps):
            a = np.array([action if k % 7 else -0.5], dtype=np.float32)
            out = [env.step(a) for env in envs]
            assert out[0][0].tobytes() == out[1][0].tobytes(), (seed, k)
            assert out[0][4]["estimated"] == out[1][4]["estimated"], (seed, k)
            assert out[0][1] == out[1][1]
            if out[0][2] or out[0][3]:
                assert out[0][4]["episode_metrics"] == out[1][4]["episode_metrics"]
                ends += 1
                break
    t0, t1 = (env.sensing.last_samples for env in envs)
    for name in ("t", "circumferential", "encoder_angle", "encoder_omega",
                 "true_contact_length", "true_angle", "true_omega", "true_normal_load"):
        assert getattr(t0, name).tobytes() == getattr(t1, name).tobytes(), name
    return ends


@pytest.mark.parametrize("kw", [{"initial_speed": 12.0},
                                {"initial_speed": 10.0, "gnss": True, "faults": "random",
                                 "randomize": True, "noise": 2.0}])
def test_single_wheel_rows_equal_the_sensor_objects(kw: dict) -> None:
    assert _episodes(kw, 0.9, (4, 5), 1500) == 2


def test_half_car_rows_equal_the_sensor_objects_to_a_stop_within_a_step() -> None:
    # the multibody ABS stop ends the episode at the physics step where the car stops: that
    # last control step is cut short, a sample pattern of its own (Schedule.partial)
    assert _episodes({"world": "multibody", "initial_speed": 6.0}, 0.9, (1, 3), 400) == 2


def test_steps_too_long_for_the_rows_keep_the_sensor_objects() -> None:
    env = gym.make("tire_env/ABS-v0", control_rate_hz=5.0, sensor_rate_hz=2000.0,
                   initial_speed=10.0).unwrapped
    assert env.sensing._rows is None  # 400 output samples a step: over the rows' patterns
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.3], dtype=np.float32))
    assert np.isfinite(info["estimated"]["speed"])


@pytest.mark.parametrize("om0", [31.7, -12.5, 0.0, 3e-10])
def test_the_encoder_back_fill_equals_its_numpy_form(om0: float) -> None:
    res, rate, w = 2 * np.pi / 16384, 1000.0, 7
    a0, t0 = 1.2345, 0.0123
    hc, he = np.empty(w), np.empty(w)
    pa, pt = ks.back_fill_row(t0, a0, om0, rate, res, hc, he)
    ref = back_fill(np.array([t0]), np.array([a0]), np.array([om0]), w, rate, res)
    assert hc.tobytes() == ref[0].tobytes() and he.tobytes() == ref[1].tobytes()
    assert (pa, pt) == (float(ref[2][-1]), float(ref[3][0]))
