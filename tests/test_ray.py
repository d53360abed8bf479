"""The Ray routes (the [ray] extra): RLlib training, checkpoints, export of the policy.

Run where ray is importable (CI's second environment, ``make test-ray``); skipped
elsewhere. Everything runs on one local Ray instance with 2 CPUs, started once.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

ray = pytest.importorskip("ray")

from agents.cli import main  # noqa: E402

TRAIN = ["train", "--backend", "rllib", "--algo", "ppo", "--env", "tire_env/ABS-v0",
         "--env-runners", "2", "--num-envs", "64", "--eval-scenarios", "dry_asphalt@100",
         "--eval-freq", "0", "--checkpoint-freq", "0", "--no-progress"]
"""2 env runners × 64 envs; rollouts of 16 steps: 2048 env steps per iteration."""


@pytest.fixture(scope="module")
def local_ray():
    from agents.ray_train import init_ray

    started = init_ray(num_cpus=2)
    yield
    if started:
        ray.shutdown()


@pytest.fixture(scope="module")
def run_dir(local_ray, tmp_path_factory):
    """A run of 2 iterations, then resumed for a third."""
    out = tmp_path_factory.mktemp("rllib") / "run"
    assert main([*TRAIN, "--timesteps", "4096", "--out", str(out)]) == 0
    return out


def _checkpoints(out: Path) -> list[dict]:
    return sorted((json.loads(p.read_text()) for p in (out / "checkpoints").glob("rllib_*.json")),
                  key=lambda s: s["num_timesteps"])


def test_two_iterations_write_a_checkpoint_and_the_eval_log(run_dir):
    cks = _checkpoints(run_dir)
    assert [c["num_timesteps"] for c in cks] == [4096]
    assert (run_dir / "checkpoints" / cks[0]["checkpoint"] / "rllib_checkpoint.json").is_file()
    assert cks[0]["env_runners"] == 2 and cks[0]["num_envs"] == 64
    lines = [json.loads(x) for x in (run_dir / "eval.jsonl").read_text().splitlines()]
    assert [ln["num_timesteps"] for ln in lines] == [4096]
    assert set(lines[0]["efficiency"]) == {"dry_asphalt@100"}
    assert 0.0 < lines[0]["mean_efficiency"] <= 1.0
    meta = json.loads((run_dir / "model.json").read_text())
    assert meta["num_timesteps"] == 4096 and meta["vectorization"]["backend"] == "rllib"


def test_resume_needs_trust_pickle_then_continues(run_dir, capsys):
    assert main([*TRAIN, "--timesteps", "6144", "--out", str(run_dir), "--resume"]) == 2
    assert "--trust-pickle" in capsys.readouterr().err
    assert main([*TRAIN, "--timesteps", "6144", "--out", str(run_dir), "--resume",
                 "--trust-pickle"]) == 0
    assert [c["num_timesteps"] for c in _checkpoints(run_dir)] == [4096, 6144]
    lines = [json.loads(x) for x in (run_dir / "eval.jsonl").read_text().splitlines()]
    assert [ln["num_timesteps"] for ln in lines] == [4096, 6144]
    assert lines[1]["wall_time"] > lines[0]["wall_time"]  # the clock carries over
    assert json.loads((run_dir / "model.json").read_text())["num_timesteps"] == 6144


def test_resume_refuses_other_settings(run_dir, capsys):
    rc = main([*TRAIN[:8], "1", *TRAIN[9:], "--timesteps", "8192", "--out", str(run_dir),
               "--resume", "--trust-pickle"])
    assert rc == 2
    assert "env_runners=2" in capsys.readouterr().err


def test_more_env_runners_than_cpus_is_refused(local_ray, tmp_path, capsys):
    rc = main([*TRAIN[:8], "3", *TRAIN[9:], "--timesteps", "10", "--out",
               str(tmp_path / "run")])
    assert rc == 2
    assert "env_runners=3 needs 3 CPUs" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_exported_policy_is_the_rllib_module(run_dir):
    """The policy file acts as RLlib's module does with explore=False: the Gaussian's mean,
    clipped to the action space (read back through the safe loader)."""
    import torch
    from ray.rllib.core.rl_module.rl_module import RLModule

    from agents.rl import _actor, load_policy

    ck = _checkpoints(run_dir)[-1]
    module = RLModule.from_checkpoint(
        run_dir / "checkpoints" / ck["checkpoint"] / "learner_group" / "learner"
        / "rl_module" / "default_policy")
    policy = load_policy(run_dir / "model.zip")
    x = np.random.default_rng(0).uniform(-1, 1, size=(64, len(policy.fields))).astype(
        np.float32)
    with torch.no_grad():
        out = module.forward_inference({"obs": torch.as_tensor(x)})
    dist = module.get_inference_action_dist_cls().from_logits(out["action_dist_inputs"])
    want = np.clip(dist.to_deterministic().sample().numpy(), -1.0, 1.0)
    got = np.stack([_actor(policy.model)(row) for row in x])
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)
    assert np.ptp(got) > 0  # a real network, not a constant


def test_exported_policy_runs_in_compare(run_dir, tmp_path):
    rows = tmp_path / "rows.json"
    assert main(["compare", "--controllers", "ppo", "--policy", str(run_dir / "model.zip"),
                 "--surfaces", "dry_asphalt", "--speeds", "100", "--json", str(rows)]) == 0
    (row,) = json.loads(rows.read_text())
    assert row["controller"] == "ppo" and row["episodes"] == 1
    assert row["stopping_distance_m"] is None or row["stopping_distance_m"] > 0


GRID = {"controllers": ["pid_slip", "oracle", "ppo"],
        "surfaces": ["dry_asphalt", "wet_asphalt"], "speeds_kmh": [50.0],
        "observations": ["estimated", "true"], "episodes": 2, "seed": 3}


def test_compare_ray_equals_the_serial_rows_exactly(local_ray, tmp_path):
    """Every row, in order, bit for bit: the raw episode rows of the Python API (one unit
    per task, so the 4 units run in different worker processes), and the JSON that
    ``compare --ray`` writes against the serial rows' JSON."""
    from agents.evaluate import aggregate, compare, write_json
    from agents.ray_compare import compare_ray

    serial, _ = compare(**GRID)
    remote, _ = compare_ray(**GRID, chunk=1)
    assert len(serial) == 2 * 2 * 3 * 2
    assert remote == serial
    a, b = tmp_path / "serial.json", tmp_path / "ray.json"
    write_json(aggregate(serial), a)
    assert main(["compare", "--ray", "--controllers", *GRID["controllers"], "--surfaces",
                 *GRID["surfaces"], "--speeds", "50", "--observations", "estimated", "true",
                 "--episodes", "2", "--seed", "3", "--json", str(b)]) == 0
    assert b.read_text() == a.read_text()


def test_sweep_reports_the_best_pid_slip_parameters_per_surface(local_ray, tmp_path):
    """4 Tune trials; every trial's figures are what the serial evaluation gives for its
    parameters, and the reported best per surface is their argmax."""
    from agents.ray_sweep import evaluate_params

    out = tmp_path / "sweep.json"
    assert main(["sweep", "--controller", "pid_slip", "--grid", "target=-0.06,-0.12",
                 "--grid", "kp=2,6", "--surfaces", "dry_asphalt", "wet_asphalt", "--speeds", "50",
                 "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    assert [t["params"] for t in res["trials"]] == [
        {"target": a, "kp": b} for a in (-0.06, -0.12) for b in (2.0, 6.0)]
    for t in res["trials"]:
        assert t["efficiency"] == evaluate_params("pid_slip", t["params"],
                                                  ["dry_asphalt", "wet_asphalt"], [50.0])
    for s in ("dry_asphalt", "wet_asphalt"):
        top = max(res["trials"], key=lambda t, s=s: t["efficiency"][s])
        assert res["best_per_surface"][s] == {"params": top["params"],
                                              "efficiency": top["efficiency"][s]}
    effs = {t["efficiency"]["dry_asphalt"] for t in res["trials"]}
    assert len(effs) > 1  # the parameters matter: a sweep that ignored them would tie


def test_sweep_rejects_an_unknown_parameter(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["sweep", "--grid", "gain=1,2"])
    assert exc.value.code == 2
    assert "pid_slip has no parameter 'gain'" in capsys.readouterr().err
