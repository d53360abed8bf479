"""The RLlib route's training env (agents/ray_env.py) against the SB3 native route's.

No Ray needed: the env is plain Gymnasium (``gym.make_vec`` with the module-prefixed id
RLlib's env runners use), so this runs in every environment CI builds.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from agents.rl import default_env_kwargs
from agents.sb3_vec import make_sb3_vec_env

N = 6
COEF = 0.05


def _pair(max_steps: int | None = None, **extra):
    kw = {**default_env_kwargs("tire_env/ABS-v0"), **extra}
    ours = gym.make_vec("agents.ray_env:tire_env_train/ABS-v0", num_envs=N,
                        vectorization_mode="vector_entry_point", action_scale="log",
                        action_rate_penalty=COEF, max_episode_steps=max_steps, **kw)
    sb3 = make_sb3_vec_env("tire_env/ABS-v0", N, seed=11, per_step_reward=True,
                           scenario_randomization=True, action_mode="log",
                           action_rate_penalty=COEF, monitor=False, max_episode_steps=max_steps,
                           **kw)
    return ours, sb3


def _roads(venv):
    return [(sc.road.label, tuple(sc.road.starts), sc.initial_speed, sc.normal_load)
            for sc in venv.scenarios]


def test_module_prefixed_id_registers_and_builds_the_vector_env():
    from agents.ray_env import RLLIB_ENV_IDS, ABSTrainVectorEnv

    env = gym.make_vec(RLLIB_ENV_IDS["tire_env/ABS-v0"], num_envs=2,
                       vectorization_mode="vector_entry_point")
    assert isinstance(env, ABSTrainVectorEnv)
    assert env.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    with pytest.raises(ValueError, match="vector envs only"):
        gym.make("tire_env_train/ABS-v0")
    with pytest.raises(ValueError, match="mu_jump_prob"):
        gym.make_vec(RLLIB_ENV_IDS["tire_env/ABS-v0"], num_envs=2,
                     vectorization_mode="vector_entry_point", mu_jump_prob=1.5)


def test_steps_like_the_sb3_native_route_env_for_env():
    """Same seeds, same actions: the same roads, observations and rewards (reward scale
    T*/Δt and the action-rate penalty included) as the SB3 native adapter."""
    ours, sb3 = _pair()
    obs_a, _ = ours.reset(seed=11)
    obs_b = sb3.reset()
    assert _roads(ours) == _roads(sb3.venv)
    np.testing.assert_allclose(obs_a, obs_b, rtol=0, atol=0)
    rng = np.random.default_rng(3)
    for _ in range(40):
        act = rng.uniform(-1.2, 1.2, size=(N, 1)).astype(np.float32)
        obs_a, rew_a, term, trunc, _ = ours.step(act)
        obs_b, rew_b, done, _ = sb3.step(act)
        assert not (term | trunc).any() and not done.any()
        np.testing.assert_array_equal(obs_a, obs_b)
        np.testing.assert_allclose(rew_a, rew_b, rtol=1e-6, atol=1e-7)
    assert np.abs(rew_a).max() > 0.0


def test_autoreset_draws_the_next_road_as_the_sb3_route_does():
    """Episodes cut after 5 steps: the next episode's road, speed and load are drawn from
    each env's own generators exactly as the SB3 adapter draws them (ours resets on the
    step after the end, Gymnasium's next-step autoreset; the SB3 adapter in the same
    step), with reward 0 and the first step of the new episode unpenalised."""
    ours, sb3 = _pair(max_steps=5)
    ours.reset(seed=11)
    sb3.reset()
    act = np.full((N, 1), 0.3, dtype=np.float32)
    for _ in range(4):
        ours.step(act)
        sb3.step(act)
    _, _, _, trunc, _ = ours.step(act)
    obs_b, _, done, _ = sb3.step(act)
    assert trunc.all() and done.all()
    first = _roads(ours)
    obs_a, rew, term, trunc, _ = ours.step(act)  # the autoreset step
    assert _roads(ours) == _roads(sb3.venv) != first
    np.testing.assert_array_equal(obs_a, obs_b)
    assert (rew == 0).all() and not (term | trunc).any()
    act2 = np.full((N, 1), -0.7, dtype=np.float32)  # a jump that would be penalised
    _, rew_a, _, _, _ = ours.step(act2)
    _, rew_b, _, _ = sb3.step(act2)
    np.testing.assert_allclose(rew_a, rew_b, rtol=1e-6, atol=1e-7)


def test_the_ray_commands_name_the_missing_extra(capsys, tmp_path):
    """Without Ray installed (the default environment) each Ray command fails with one
    line naming the [ray] extra, before any work."""
    import importlib.util

    from agents.cli import main

    if importlib.util.find_spec("ray") is not None:
        pytest.skip("ray is installed here")
    out = tmp_path / "run"
    assert main(["train", "--backend", "rllib", "--algo", "ppo", "--env", "tire_env/ABS-v0",
                 "--timesteps", "10", "--out", str(out)]) == 2
    assert "tire-env[ray]" in capsys.readouterr().err and not out.exists()
    for argv in (["compare", "--ray", "--controllers", "pid_slip"],
                 ["sweep", "--grid", "kp=1,2"]):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2
        assert "tire-env[ray]" in capsys.readouterr().err
