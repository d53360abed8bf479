"""A policy file says how to rebuild its env: with the metadata's ``env_id`` and
``env_kwargs`` (and, for a slip-mode policy, its slip loop around the env), plain
``stable_baselines3.PPO.load(zip).predict(obs, deterministic=True)`` reproduces what
tire-env's own loader and ``compare`` report."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402

from agents import rl  # noqa: E402
from agents.evaluate import compare  # noqa: E402
from tire_env.surfaces import Road  # noqa: E402


def plain_sb3_stop(zip_path: Path, options: dict, seed: int, *, loop: bool = True,
                   **override) -> dict:
    """One stop the way a user without tire-env's loader runs a policy file (a slip-mode
    policy through its slip loop, ``agents.slip_action.SlipAction``, unless ``loop`` is
    False)."""
    meta = json.loads(zip_path.with_suffix(".json").read_text())
    env = gym.make(meta["env_id"], **{**meta["env_kwargs"], **override})
    if meta.get("action_mode") == "slip" and loop:
        from agents.slip_action import SlipAction

        env = SlipAction(env)
    model = PPO.load(zip_path, device="cpu")
    obs, info = env.reset(seed=seed, options=options)
    while True:
        action, _ = model.predict(obs, deterministic=True)
        obs, _, term, trunc, info = env.step(action)
        if term or trunc:
            break
    assert term, "the stop did not finish"
    return info["episode_metrics"]


def test_shipped_policy_reproduces_compare_with_plain_ppo_load() -> None:
    rows, _ = compare(["ppo"], ["dry_asphalt"], [50.0], seed=0)
    m = plain_sb3_stop(rl.DEFAULT_POLICY, {"road": Road.uniform("dry_asphalt"),
                                           "initial_speed": 50 / 3.6}, seed=0)
    assert m["stopping_distance"] == pytest.approx(rows[0]["stopping_distance_m"], abs=1e-6)
    assert m["efficiency"] == pytest.approx(rows[0]["efficiency"], abs=1e-6)


def test_shipped_metadata_names_the_action_mode_it_was_trained_on() -> None:
    meta = json.loads(rl.DEFAULT_POLICY.with_suffix(".json").read_text())
    assert meta["env_kwargs"]["randomize"] is False
    opts = {"road": Road.uniform("dry_asphalt"), "initial_speed": 50 / 3.6}
    good = plain_sb3_stop(rl.DEFAULT_POLICY, opts, seed=0)
    if meta["action_mode"] == "slip":
        # the action is a slip target: the env keeps its linear torque action, and read as
        # a torque the same outputs stop worse
        assert "action_scale" not in meta["env_kwargs"]
        bad = plain_sb3_stop(rl.DEFAULT_POLICY, opts, seed=0, loop=False)
    else:
        assert meta["action_mode"] == "log" and meta["env_kwargs"]["action_scale"] == "log"
        # in the env's default linear scale the same file stops worse
        bad = plain_sb3_stop(rl.DEFAULT_POLICY, opts, seed=0, action_scale="linear")
    assert bad["efficiency"] < good["efficiency"] - 0.05


def test_a_slip_mode_policy_reproduces_its_evaluation_with_plain_ppo_load(
        tmp_path: Path) -> None:
    res = rl.train("ppo", "tire_env/ABS-v0", 128, tmp_path, seed=0,
                   env_kwargs={"observation": "true"}, eval_freq=0, checkpoint_freq=0,
                   progress_bar=False, tensorboard=False, action_mode="slip",
                   hyperparams={"n_steps": 64, "batch_size": 64, "n_epochs": 1},
                   eval_scenarios=["wet_asphalt@50"], verbose=0)
    (sc,) = rl.select_scenarios("tire_env/ABS-v0", ["wet_asphalt@50"])
    m = plain_sb3_stop(res.model_path, sc.options, seed=10_000)
    want = res.eval["wet_asphalt@50"]
    assert m["stopping_distance"] == pytest.approx(want["stopping_distance"], abs=1e-6)
    assert m["efficiency"] == pytest.approx(want["efficiency"], abs=1e-6)


def test_every_trained_policy_carries_its_env(tmp_path: Path) -> None:
    res = rl.train("ppo", "tire_env/ABS-v0", 128, tmp_path, seed=0,
                   env_kwargs={"observation": "true"}, eval_freq=0, checkpoint_freq=0,
                   progress_bar=False, tensorboard=False,
                   hyperparams={"n_steps": 64, "batch_size": 64, "n_epochs": 1},
                   eval_scenarios=["snow@50"], verbose=0)
    meta = json.loads(res.model_path.with_suffix(".json").read_text())
    assert meta["env_kwargs"] == {"observation": "true", "action_type": "continuous",
                                  "randomize": False, "action_scale": "log",
                                  "load_model": "downforce"}
    assert meta["training"]["env_kwargs"]["randomize"] is True
    (sc,) = rl.select_scenarios("tire_env/ABS-v0", ["snow@50"])
    m = plain_sb3_stop(res.model_path, sc.options, seed=10_000)
    assert m["stopping_distance"] == pytest.approx(res.eval["snow@50"]["stopping_distance"],
                                                   abs=1e-6)
    assert m["efficiency"] == pytest.approx(res.eval["snow@50"]["efficiency"], abs=1e-6)


def test_log_action_scale_is_the_same_in_the_single_and_the_vector_env() -> None:
    import numpy as np

    kw = {"observation": "true", "action_scale": "log", "surface": "wet_asphalt",
          "initial_speed": 15.0}
    venv = gym.make_vec("tire_env/ABS-v0", num_envs=2, vectorization_mode="vector_entry_point",
                        **kw)
    envs = [gym.make("tire_env/ABS-v0", **kw) for _ in range(2)]
    vo, _ = venv.reset(seed=[3, 4])
    so = [e.reset(seed=s)[0] for e, s in zip(envs, (3, 4), strict=True)]
    linear = gym.make("tire_env/ABS-v0", **{**kw, "action_scale": "linear"})
    lo, _ = linear.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(40):
        a = rng.uniform(-1, 1, (2, 1)).astype(np.float32)
        vo, *_ = venv.step(a)
        so = [e.step(a[i])[0] for i, e in enumerate(envs)]
        np.testing.assert_array_equal(vo, np.stack(so))
        lo, *_ = linear.step(rl.log_action(a[0]))  # the mapping done outside, linear env
        np.testing.assert_array_equal(lo, so[0])
    assert so[0][7] != a[0, 0]  # last_action is the mapped (linear) action
    with pytest.raises(ValueError, match="action_scale"):
        gym.make("tire_env/ABS-v0", action_type="discrete", action_scale="log")
    with pytest.raises(ValueError, match="action_scale"):
        gym.make("tire_env/ABS-v0", action_scale="exp")
