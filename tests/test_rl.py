"""RL training and policy files: checkpoints and resume after a kill, reproducibility,
metadata checks, damaged files, and the ``train`` command's flag errors."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import tire_env
from agents import cmd_train, rl

ROOT = Path(__file__).resolve().parents[1]
ABS = "tire_env/ABS-v0"
TRUE = {"observation": "true"}
QUICK = {"n_steps": 128, "batch_size": 64, "n_epochs": 2}
ONE_SCENARIO = ["dry_asphalt@50"]


def tiny_train(out: Path, seed: int = 0, timesteps: int = 256, algo: str = "ppo", **kw):
    """A few hundred steps on true observations, evaluated on one scenario."""
    args = dict(seed=seed, env_kwargs=TRUE, eval_freq=0, checkpoint_freq=128,
                progress_bar=False, tensorboard=False, hyperparams=QUICK,
                eval_scenarios=ONE_SCENARIO, verbose=0)
    args.update(kw)
    return rl.train(algo, ABS, timesteps, out, **args)


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> rl.TrainResult:
    return tiny_train(tmp_path_factory.mktemp("ppo"))


def shipped_policy() -> Path:
    """The shipped ABS policy: it must be there (a missing or broken file fails, never skips)."""
    assert rl.DEFAULT_POLICY.is_file(), f"the shipped policy {rl.DEFAULT_POLICY} is missing"
    assert rl.DEFAULT_POLICY.with_suffix(".json").is_file(), "its metadata file is missing"
    return rl.DEFAULT_POLICY


def script(name: str) -> Any:
    """``scripts/NAME.py`` imported as a module."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def params(path: Path) -> dict[str, np.ndarray]:
    policy = rl.load_policy(path)
    return {k: v.detach().numpy().copy() for k, v in policy.model.policy.state_dict().items()}


# ---- training output --------------------------------------------------------------------------
def test_train_writes_policy_checkpoints_and_metadata(trained: rl.TrainResult) -> None:
    out = trained.model_path.parent
    assert trained.num_timesteps == 256 and trained.resumed_from is None
    assert 0.0 < trained.mean_efficiency <= 1.0
    assert set(trained.eval) == set(ONE_SCENARIO)
    meta = json.loads((out / "model.json").read_text())
    assert meta["format"] == rl.FORMAT and meta["format_version"] == rl.FORMAT_VERSION
    assert meta["env_id"] == ABS and meta["tire_env_version"] == tire_env.__version__
    assert meta["observation"] == "true" and meta["action_type"] == "continuous"
    assert meta["num_timesteps"] == 256
    assert [c.steps for c in rl.list_checkpoints(out)] == [128, 256]
    assert not list(out.rglob("*.tmp")), "temporary files left behind"
    assert trained.model_path.stat().st_size < 1_000_000


def test_same_seed_same_parameters(tmp_path: Path, trained: rl.TrainResult) -> None:
    again = tiny_train(tmp_path / "a")
    other = tiny_train(tmp_path / "b", seed=1)
    p0, p1, p2 = params(trained.model_path), params(again.model_path), params(other.model_path)
    for k in p0:
        np.testing.assert_array_equal(p0[k], p1[k], err_msg=k)
    assert any(not np.array_equal(p0[k], p2[k]) for k in p0)
    assert again.eval == trained.eval


# ---- the policy as a controller ---------------------------------------------------------------
def test_policy_acts_like_a_controller(trained: rl.TrainResult) -> None:
    env = gym.make(ABS, **TRUE)
    policy = rl.load_policy(trained.model_path, env=env)
    res = rl.run_scenarios(policy, env, rl.select_scenarios(ABS, ONE_SCENARIO))
    assert res == trained.eval  # deterministic, and the same as the training evaluation
    obs, info = env.reset(seed=0)
    policy.reset()
    a = policy.act(obs, info)
    assert a.dtype == np.float32 and a.shape == (1,) and -1.0 <= a[0] <= 1.0


def test_log_action_policy_drives_the_env_as_in_training(trained: rl.TrainResult) -> None:
    policy = rl.load_policy(trained.model_path)
    assert policy.action_mode == "log"
    wrapped = gym.make(ABS, **TRUE, action_scale="log")  # the env maps the action
    plain = gym.make(ABS, **TRUE)
    policy.bind(plain)
    o1, _ = wrapped.reset(seed=5)
    o2, info = plain.reset(seed=5)
    for _ in range(60):
        a, _ = policy.model.predict(o1, deterministic=True)
        o1, *_ = wrapped.step(a)
        o2, _, _, _, info = plain.step(policy.act(o2, info))
        np.testing.assert_array_equal(o1, o2)  # the same mapping, bit for bit
    assert o2[7] > -1.0  # it did brake
    levels = [(rl.log_action(a)[0] + 1) / 2 for a in (-1.0, 0.0, 1.0, 5.0)]
    np.testing.assert_allclose(levels, [rl.LOG_FLOOR, rl.LOG_FLOOR ** 0.5, 1.0, 1.0], rtol=1e-6)


def test_policy_binds_to_both_and_to_true_inputs(tmp_path: Path) -> None:
    res = tiny_train(tmp_path, env_kwargs={"observation": "estimated"}, timesteps=128)
    both = gym.make(ABS, observation="both")
    policy = rl.load_policy(res.model_path, env=both)
    obs, info = both.reset(seed=0)
    obs, _, _, _, info = both.step(np.array([0.2], dtype=np.float32))
    np.testing.assert_array_equal(policy.inputs(obs, info), obs[:9])
    policy.bind(both, true_inputs=True)
    x = policy.inputs(obs, info)
    fields = both.unwrapped.observation_fields
    for est, true in rl.TRUTH_FOR_ESTIMATE.items():
        assert x[policy.fields.index(est)] == obs[fields.index(true)], est
    tau = (info["drive_torque"] - info["brake_torque"]) / both.unwrapped.vehicle.brake.max_torque
    assert x[policy.fields.index("torque")] == pytest.approx(tau, rel=1e-6)
    assert x[policy.fields.index("valid")] == 1.0
    true_env = gym.make(ABS, observation="true")
    policy.bind(true_env, true_inputs=True)
    r = rl.run_scenarios(policy, true_env, rl.select_scenarios(ABS, ONE_SCENARIO))
    assert r["dry_asphalt@50"]["efficiency"] > 0
    with pytest.raises(ValueError, match="observation"):
        policy.bind(true_env)
    with pytest.raises(ValueError, match="true_inputs needs an env"):
        policy.bind(gym.make(ABS), true_inputs=True)


@pytest.mark.parametrize(("kwargs", "env_id", "name"), [
    ({"observation": "estimated"}, ABS, "observation"),
    ({"observation": "true", "action_type": "discrete"}, ABS, "action_type"),
    ({"observation": "true"}, "tire_env/Traction-v0", "env_id"),
])
def test_policy_env_mismatch_is_a_clear_error(trained: rl.TrainResult, kwargs, env_id,
                                              name) -> None:
    env = gym.make(env_id, **kwargs)
    with pytest.raises(ValueError, match=name):
        rl.load_policy(trained.model_path, env=env)


def copy_policy(src: Path, dst_dir: Path) -> Path:
    dst_dir.mkdir(parents=True, exist_ok=True)
    dst = dst_dir / "p.zip"
    dst.write_bytes(src.read_bytes())
    dst.with_suffix(".json").write_text(src.with_suffix(".json").read_text())
    return dst


@pytest.mark.parametrize(("key", "value", "match"), [
    ("tire_env_version", lambda _: "0.0.1", "tire_env_version"),
    ("format_version", lambda _: 99, "format version 99"),
    ("format", lambda _: "something-else", "not a tire-env policy"),
    ("observation_fields", lambda f: ["speed_est", *f[1:]], "observation_fields"),
    ("observation_fields", lambda f: f[:-1], "observation shape"),
    ("observation", lambda _: "estimated", "observation"),
    ("sha256", lambda _: "0" * 64, "checksum"),
])
def test_metadata_mismatch_is_a_clear_error(trained: rl.TrainResult, tmp_path: Path, key,
                                            value, match) -> None:
    p = copy_policy(trained.model_path, tmp_path)
    meta = json.loads(p.with_suffix(".json").read_text())
    meta[key] = value(meta[key])
    p.with_suffix(".json").write_text(json.dumps(meta))
    env = gym.make(ABS, **TRUE)
    with pytest.raises(ValueError, match=match):
        rl.load_policy(p, env=env)


def test_damaged_policy_files_are_clear_errors(trained: rl.TrainResult, tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="does not exist"):
        rl.load_policy(tmp_path / "missing.zip")
    p = copy_policy(trained.model_path, tmp_path / "trunc")
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])
    with pytest.raises(ValueError, match="corrupt or truncated"):
        rl.load_policy(p)
    # a damaged zip whose checksum was updated too: the zip itself is checked
    p = copy_policy(trained.model_path, tmp_path / "garbage")
    p.write_bytes(b"PK\x03\x04" + os.urandom(2000))
    meta = json.loads(p.with_suffix(".json").read_text())
    meta["sha256"] = rl._sha256(p)
    p.with_suffix(".json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="corrupt or truncated"):
        rl.load_policy(p)
    p = copy_policy(trained.model_path, tmp_path / "json")
    p.with_suffix(".json").write_text('{"format": "tire-env-pol')
    with pytest.raises(ValueError, match="not valid JSON"):
        rl.load_policy(p)
    p.with_suffix(".json").unlink()
    with pytest.raises(ValueError, match="no metadata file"):
        rl.load_policy(p)


# ---- checkpoints and resume -------------------------------------------------------------------
def test_incomplete_checkpoints_are_ignored(trained: rl.TrainResult, tmp_path: Path) -> None:
    out = tmp_path / "run"
    ckdir = out / "checkpoints"
    ckdir.mkdir(parents=True)
    src = trained.model_path.parent / "checkpoints"
    for name in ("ckpt_128.zip", "ckpt_128.json"):
        (ckdir / name).write_bytes((src / name).read_bytes())
    # a later checkpoint whose zip was cut short, one without its JSON, a temp file
    (ckdir / "ckpt_256.zip").write_bytes((src / "ckpt_256.zip").read_bytes()[:100])
    (ckdir / "ckpt_256.json").write_bytes((src / "ckpt_256.json").read_bytes())
    (ckdir / "ckpt_384.zip").write_bytes((src / "ckpt_256.zip").read_bytes())
    (ckdir / ".ckpt_512.zip.1.tmp").write_bytes(b"partial")
    assert rl.latest_checkpoint(out).steps == 128
    res = tiny_train(out, resume=True, timesteps=384)
    assert res.resumed_from == 128 and res.num_timesteps == 384
    assert not list(ckdir.glob("*.tmp"))


def test_resume_without_checkpoint_starts_afresh(tmp_path: Path) -> None:
    res = tiny_train(tmp_path, resume=True, timesteps=128)
    assert res.resumed_from is None and res.num_timesteps == 128


def test_resume_must_match_the_run(trained: rl.TrainResult) -> None:
    out = trained.model_path.parent
    with pytest.raises(ValueError, match="already holds checkpoints"):
        tiny_train(out)
    with pytest.raises(ValueError, match="seed"):
        tiny_train(out, seed=3, resume=True)


KILL_TOTAL = 8000  # long enough that the kill lands before the run ends, even when idle


# ---- the native batched route -------------------------------------------------------------
@pytest.mark.parametrize("observation", ["estimated", "true"])
def test_native_adapter_is_the_single_env_training_problem(observation: str) -> None:
    """4 envs in the native adapter and 4 single envs with the training wrappers
    (ScenarioRandomization, PerStepReward, LogAction, ActionRatePenalty), same seeds and
    actions: the same observations, rewards, episode ends and roads, step by step."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    kw = {**rl.default_env_kwargs(ABS), "observation": observation,
          "initial_speed": (3.0, 8.0)}  # short stops: many resets in 400 steps
    spec = rl.TrainEnv(ABS, kw, mu_jump_prob=0.4, surface_alpha=0.5, per_step_reward=True,
                       action_mode="log", action_rate_penalty=0.05)
    single = DummyVecEnv([spec] * 4)
    native = spec.native(4)
    single.seed(17)
    native.seed(17)
    o1, o2 = single.reset(), native.reset()
    np.testing.assert_array_equal(o1, o2)
    base = [e.unwrapped for e in single.envs]
    rng = np.random.default_rng(3)
    ends, worst, labels = 0, 0.0, set()
    for t in range(400):
        a = rng.uniform(-0.2, 1.3, size=(4, 1)).astype(np.float32)  # braking, clipped
        o1, r1, d1, i1 = single.step(a)
        o2, r2, d2, i2 = native.step(a)
        np.testing.assert_array_equal(d1, d2, err_msg=f"step {t}")
        worst = max(worst, float(np.max(np.abs(o1 - o2))), float(np.max(np.abs(r1 - r2))))
        np.testing.assert_allclose(o2, o1, rtol=1e-9, atol=0, err_msg=f"step {t}")
        np.testing.assert_allclose(r2, r1, rtol=1e-9, atol=0, err_msg=f"step {t}")
        for i in np.flatnonzero(d1):
            np.testing.assert_allclose(i2[i]["terminal_observation"],
                                       i1[i]["terminal_observation"], rtol=1e-9, atol=0)
            assert i2[i]["episode"]["l"] == i1[i]["episode"]["l"]
            ends += 1
        for i, env in enumerate(base):
            sc = native.venv.venv.scenarios[i]
            assert sc.road.label == env.scenario.road.label, (t, i)
            labels.add(sc.road.label)
    assert ends >= 8 and len(labels) >= 4
    assert any("->" in label for label in labels)  # μ-jump roads were drawn
    assert worst == 0.0  # bit-identical, not only within 1e-9
    single.close()
    native.close()


def test_num_envs_trains_through_the_native_env_and_resumes(tmp_path: Path, capsys) -> None:
    """`tire-env train --num-envs 4`: the native adapter, checkpoints, then --resume."""
    out = tmp_path / "native"
    argv = ["--algo", "ppo", "--env", ABS, "--observation", "true", "--num-envs", "4",
            "--checkpoint-freq", "256", "--eval-freq", "0", "--eval-scenarios",
            "dry_asphalt@50", "--no-progress", "--no-tensorboard", "--hp", "n_steps=64",
            "--hp", "batch_size=128", "--hp", "n_epochs=1", "--out", str(out)]
    assert cmd_train.main([*argv, "--timesteps", "512"]) == 0
    ck = rl.latest_checkpoint(out)
    assert ck.steps == 512 and ck.state["vec_env"] == "native" and ck.state["n_envs"] == 4
    meta = json.loads((out / "model.json").read_text())
    assert meta["vectorization"] == {"vec_env": "native", "n_envs": 4}
    assert meta["hyperparams"]["n_steps"] == 64
    capsys.readouterr()
    assert cmd_train.main([*argv, "--timesteps", "1024", "--resume"]) == 0
    assert "(512 steps)" in capsys.readouterr().out
    assert [c.steps for c in rl.list_checkpoints(out)][-1] == 1024
    assert rl.load_policy(out / "model.zip").metadata["num_timesteps"] == 1024
    assert cmd_train.main([*argv, "--timesteps", "8", "--n-envs", "2"]) == 2
    assert "--num-envs" in capsys.readouterr().err


def test_native_ppo_defaults_keep_the_rollout_and_minibatch_size() -> None:
    single = rl.default_hyperparams("ppo", 8)
    for n in (8, 64, 256):
        hp = rl.default_hyperparams("ppo", n, native=True)
        assert hp["batch_size"] == single["batch_size"]
        assert hp["n_steps"] * n >= single["n_steps"] * 8 and hp["n_steps"] >= 16
    assert rl.default_hyperparams("ppo", 64, native=True)["n_steps"] == 16
    assert rl.default_hyperparams("ppo", 8) == rl.default_hyperparams("ppo", 8, native=False)


def train_cmd(out: Path, *extra: str, total: int = 2000) -> list[str]:
    return [sys.executable, "-m", "agents.cmd_train", "--algo", "ppo", "--env", ABS,
            "--timesteps", str(total), "--checkpoint-freq", "500", "--observation", "true",
            "--eval-freq", "0", "--eval-scenarios", "dry_asphalt@50", "--no-progress",
            "--no-tensorboard", "--hp", "n_steps=250", "--hp", "batch_size=50",
            "--hp", "n_epochs=2", "--out", str(out), *extra]


def test_killed_training_resumes_from_last_checkpoint(tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = subprocess.Popen(train_cmd(out, total=KILL_TOTAL), cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 300  # a guard against a hang, not a timing check
        while rl.latest_checkpoint(out) is None:
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, "no checkpoint appeared"
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    killed_at = rl.latest_checkpoint(out).steps
    assert 500 <= killed_at < KILL_TOTAL
    assert not (out / "model.zip").exists()
    done = subprocess.run(train_cmd(out, "--resume", total=KILL_TOTAL), cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert f"({killed_at} steps)" in done.stdout  # resumed from the checkpoint it left
    meta = json.loads((out / "model.json").read_text())
    assert meta["num_timesteps"] == KILL_TOTAL
    steps = [c.steps for c in rl.list_checkpoints(out)]
    assert steps[-1] == KILL_TOTAL and all(s > killed_at for s in steps[1:])
    assert rl.load_policy(out / "model.zip").metadata["num_timesteps"] == KILL_TOTAL


def predict_matches_numpy(policy: rl.Policy, env: gym.Env) -> None:
    """Policy.act is model.predict (then the log mapping), bit for bit."""
    obs, info = env.reset(seed=1)
    for _ in range(30):
        a_np = policy.act(obs, info)
        raw, _ = policy.model.predict(obs, deterministic=True)
        if policy.discrete:
            assert a_np == int(raw)
        else:
            ref = rl.log_action(raw) if policy.action_mode == "log" else raw
            np.testing.assert_array_equal(a_np, ref)
        obs, _, term, trunc, info = env.step(a_np)


def test_numpy_actor_matches_predict(trained: rl.TrainResult) -> None:
    env = gym.make(ABS, **TRUE)
    predict_matches_numpy(rl.load_policy(trained.model_path, env=env), env)


@pytest.mark.parametrize("algo", ["sac", "td3", "dqn"])
def test_off_policy_algos_checkpoint_the_replay_buffer(tmp_path: Path, algo: str) -> None:
    hp = {"learning_starts": 50, "buffer_size": 1000, "batch_size": 32}
    if algo == "dqn":
        hp["target_update_interval"] = 50
    kw = dict(algo=algo, hyperparams=hp, checkpoint_freq=100, timesteps=200)
    res = tiny_train(tmp_path, **kw)
    ck = rl.latest_checkpoint(tmp_path)
    assert ck.steps == 200 and ck.replay is not None and ck.replay.is_file()
    with pytest.raises(ValueError, match="replay buffer.*pickle"):  # not without consent
        tiny_train(tmp_path, resume=True, **{**kw, "timesteps": 300})
    res2 = tiny_train(tmp_path, resume=True, trust_pickle=True, **{**kw, "timesteps": 300})
    assert res2.resumed_from == 200 and res2.num_timesteps == 300
    env = gym.make(ABS, **TRUE, action_type="discrete" if algo == "dqn" else "continuous")
    policy = rl.load_policy(res.model_path, env=env)
    obs, info = env.reset(seed=0)
    a = policy.act(obs, info)
    assert env.action_space.contains(a)
    predict_matches_numpy(policy, env)


def test_traction_env_trains(tmp_path: Path) -> None:
    res = rl.train("ppo", "tire_env/Traction-v0", 128, tmp_path, env_kwargs=TRUE, eval_freq=0,
                   checkpoint_freq=0, progress_bar=False, tensorboard=False,
                   hyperparams=QUICK, eval_scenarios=["snow@0"], verbose=0)
    assert res.num_timesteps == 128 and 0.0 < res.eval["snow@0"]["efficiency"] <= 1.0
    assert rl.load_policy(res.model_path).metadata["env_id"] == "tire_env/Traction-v0"


# ---- the command line -------------------------------------------------------------------------
@pytest.mark.parametrize(("argv", "name"), [
    (["--algo", "a2c", "--env", ABS, "--timesteps", "10", "--out", "x"], "--algo"),
    (["--algo", "ppo", "--env", "CartPole-v1", "--timesteps", "10", "--out", "x"], "--env"),
    (["--algo", "ppo", "--env", ABS, "--timesteps", "-5", "--out", "x"], "--timesteps"),
    (["--algo", "ppo", "--env", ABS, "--timesteps", "1e3", "--out", "x"], "--timesteps"),
    (["--algo", "ppo", "--env", ABS, "--timesteps", "10", "--out", "x", "--seed", "-1"],
     "--seed"),
    (["--algo", "ppo", "--env", ABS, "--timesteps", "10", "--out", "x", "--hp", "oops"],
     "--hp"),
])
def test_bad_flags_are_one_line_and_exit_2(argv, name, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        cmd_train.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and name in err[0] and "Traceback" not in err[0]


def test_bad_values_found_later_are_one_line_and_exit_2(tmp_path: Path, capsys) -> None:
    base = ["--algo", "ppo", "--env", ABS, "--timesteps", "10", "--out", str(tmp_path),
            "--observation", "true", "--no-progress", "--no-tensorboard"]
    for extra, name in ((["--hp", "n_stepz=3"], "n_stepz"),
                        (["--hp", "learning_rate=fast"], "learning_rate"),
                        (["--eval-scenarios", "mars@50"], "mars@50")):
        assert cmd_train.main(base + extra) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and name in err[0]


def test_tire_env_train_is_wired() -> None:
    from agents import cli

    parser = cli.build_parser()
    args = parser.parse_args(["train", "--algo", "ppo", "--env", ABS, "--timesteps", "5",
                              "--out", "x"])
    assert args.handler is cmd_train.run


# ---- the shipped policy -----------------------------------------------------------------------
def test_shipped_policy_loads_for_estimated_observations() -> None:
    shipped_policy()
    env = gym.make(ABS)
    policy = rl.load_policy(None, env=env)
    meta = policy.metadata
    assert meta["observation"] == "estimated" and meta["env_id"] == ABS
    assert rl.DEFAULT_POLICY.stat().st_size < 1_000_000
    with pytest.raises(ValueError, match="observation"):
        policy.check_env(gym.make(ABS, observation="true"))


def test_compare_feeds_the_estimated_policy_true_states(capsys) -> None:
    """`tire-env compare --controllers ppo --observations estimated true`: the true rows are
    the same policy with the true states in place of the estimates."""
    shipped_policy()
    from agents import cli
    from agents.evaluate import compare, parse_surface, run_episode

    rows, _ = compare(["ppo"], ["dry_asphalt"], [50.0], ["estimated", "true"])
    by_obs = {r["observation"]: r for r in rows}
    true_env = gym.make(ABS, observation="true")
    policy = rl.load_policy(None, env=true_env, true_inputs=True)
    ref = run_episode(true_env, policy, seed=0, options={
        "road": parse_surface("dry_asphalt", 50 / 3.6), "initial_speed": 50 / 3.6}).row
    assert by_obs["true"]["stopping_distance_m"] == ref["stopping_distance_m"]
    assert by_obs["true"]["efficiency"] > 0.85 and by_obs["estimated"]["efficiency"] > 0.85
    assert by_obs["true"]["stopping_distance_m"] != by_obs["estimated"]["stopping_distance_m"]
    rc = cli.main(["compare", "--controllers", "ppo", "--observations", "true",
                   "--surfaces", "dry_asphalt", "--speeds", "50"])
    assert rc == 0 and "| ppo | dry_asphalt | 50 | true* |" in capsys.readouterr().out


@pytest.mark.slow
def test_shipped_policy_figures() -> None:
    """The shipped policy reproduces the held-out figures recorded in its metadata and stops
    shorter than rule_based on every target scenario."""
    shipped_policy()
    from agents.classical import make_controller

    env = gym.make(ABS)
    policy = rl.load_policy(None, env=env)
    scenarios = rl.EVAL_SCENARIOS[ABS]
    res = rl.run_scenarios(policy, env, scenarios)
    rule = rl.run_scenarios(make_controller("rule_based", env), env, scenarios)
    recorded = policy.metadata["eval_results"]
    for label, m in res.items():
        assert m["efficiency"] == pytest.approx(recorded[label]["efficiency"], abs=0.005), label
        assert m["stopping_distance"] < rule[label]["stopping_distance"], label
    assert rl.mean_efficiency(res) >= 0.95


def test_policy_selection_scores_a_launch_that_never_ends_as_the_slowest() -> None:
    # scripts/select_policy.py on the traction suite: a launch that never ends has a null
    # launch time (the hill start on snow, before the filter read the grade at rest); it
    # is slower than any finished one, two unfinished ones tie, its efficiency counts 0.
    sel = script("select_policy")
    sel.TASK = "traction"

    def row(eff: float | None, t: float | None) -> dict:
        return {"efficiency": eff, "launch_time_s": t}

    rule = {("snow", 0.0): row(0.90, 9.0), ("wet_asphalt", 0.0): row(0.88, 2.2),
            ("snow@5%", 0.0): row(None, None), ("ice", 0.0): row(0.8, 38.0)}
    rows = {("snow", 0.0): row(0.97, 8.3), ("wet_asphalt", 0.0): row(0.93, 2.1),
            ("snow@5%", 0.0): row(None, None), ("ice", 0.0): row(None, None)}
    s = sel.score(rows, rule, sel.goal_table(None))
    assert s["met"] == ["snow@0"] and s["longer_than_rule_based"] == ["ice@0"], s
    assert s["min_margin"] == pytest.approx(0.93 - 0.95)
    assert s["mean_efficiency"] == pytest.approx((0.97 + 0.93) / 4)
    assert sel._fmt(None, "7.2f") == "      -" and sel._fmt(2.104, "7.2f") == "   2.10"


def test_policy_selection_holds_the_abs_goals_and_the_jumps_to_the_oracle() -> None:
    # scripts/select_policy.py on the ABS suite: 0.95 / 0.93 on the five surfaces, and on
    # a μ-jump the oracle's efficiency there less 0.02
    sel = script("select_policy")
    sel.TASK = "abs"
    oracle = {(j, v): {"efficiency": 0.90 + v / 1000} for j in sel.JUMPS for v in (50.0, 100.0)}
    goals = sel.goal_table(oracle)
    assert len(goals) == 14
    assert goals[("ice", 100.0)] == 0.95 and goals[("cobblestone_wet", 50.0)] == 0.93
    assert goals[("dry_asphalt->ice", 50.0)] == pytest.approx(0.95 - 0.02)
    assert goals[("ice->dry_asphalt", 100.0)] == pytest.approx(1.0 - 0.02)
    rows = {k: {"efficiency": g + 0.001, "stopping_distance_m": 1.0} for k, g in goals.items()}
    rule = {k: {"stopping_distance_m": 2.0} for k in goals}
    rows[("dry_asphalt->ice", 50.0)]["efficiency"] = 0.929  # 0.001 short of oracle − 0.02
    s = sel.score(rows, rule, goals)
    assert len(s["met"]) == 13 and "dry_asphalt->ice@50" not in s["met"]
    assert s["min_margin"] == pytest.approx(-0.001) and not s["longer_than_rule_based"]


def test_train_ppo_script_refuses_a_bad_entropy_bonus(capsys) -> None:
    mod = script("train_ppo")
    for bad in ("-0.1", "2"):
        with pytest.raises(SystemExit) as err:
            mod.main(["--ent-coef", bad, "--timesteps", "1"])
        assert err.value.code == 2
        assert "--ent-coef" in capsys.readouterr().err
