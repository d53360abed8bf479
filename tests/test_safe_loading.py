"""Policy and checkpoint files are data: loading one never runs code from it.

The attack (issue 13): stable-baselines3 zips carry a JSON part ``data`` in which objects
are pickled into ``":serialized:"`` strings, and ``PPO.load`` unpickles every one. These
tests craft such files (a pickle whose ``__reduce__`` calls ``exec`` and writes a marker
file), check that plain ``PPO.load`` does run the payload (so the payload is real), and that
``load_policy``, ``train --resume`` and the CLI refuse or ignore it without running it.
"""

from __future__ import annotations

import base64
import json
import pickle
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents import cli, rl  # noqa: E402

ABS = "tire_env/ABS-v0"
QUICK = {"n_steps": 64, "batch_size": 64, "n_epochs": 1}


class Payload:
    """Unpickling this runs ``exec``: it writes the marker file."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (exec, (f"open({self.marker!r}, 'w').write('pwned')",))


def evil_entry(marker: Path) -> dict[str, str]:
    return {":type:": "<class 'x'>",
            ":serialized:": base64.b64encode(pickle.dumps(Payload(marker))).decode()}


def rewrite_zip(src: Path, dst: Path, *, data=None, members: dict[str, bytes] | None = None,
                drop: tuple[str, ...] = ()) -> None:
    """Copy the zip ``src`` to ``dst`` with its ``data`` JSON edited by ``data(d)`` and
    members replaced or added."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            if info.filename in drop or info.filename in (members or {}):
                continue
            blob = zin.read(info.filename)
            if info.filename == "data" and data is not None:
                d = json.loads(blob)
                data(d)
                blob = json.dumps(d).encode()
            zout.writestr(info.filename, blob)
        for name, blob in (members or {}).items():
            zout.writestr(name, blob)


def plant(dst_dir: Path, marker: Path, **edit) -> Path:
    """The shipped policy with an edit, its JSON's checksum rewritten to match (as an
    attacker would)."""
    dst_dir.mkdir(parents=True, exist_ok=True)
    p = dst_dir / "evil.zip"
    rewrite_zip(rl.DEFAULT_POLICY, p, **edit)
    meta = json.loads(rl.DEFAULT_POLICY.with_suffix(".json").read_text())
    meta["sha256"] = rl._sha256(p)
    p.with_suffix(".json").write_text(json.dumps(meta))
    return p


def add_key(key: str, marker: Path):
    return lambda d: d.__setitem__(key, evil_entry(marker))


def test_the_payload_is_real_plain_ppo_load_runs_it(tmp_path: Path) -> None:
    from stable_baselines3 import PPO

    marker = tmp_path / "marker"
    p = plant(tmp_path, marker, data=add_key("zz", marker))
    PPO.load(p, device="cpu")
    assert marker.read_text() == "pwned"


def test_an_unknown_pickled_key_is_refused_and_never_run(tmp_path: Path) -> None:
    marker = tmp_path / "marker"
    p = plant(tmp_path, marker, data=add_key("zz", marker))
    with pytest.raises(ValueError, match=r"evil\.zip.*pickled object 'zz'.*refused"):
        rl.load_policy(p)
    assert not marker.exists()


def test_a_pickle_where_plain_json_belongs_is_refused(tmp_path: Path) -> None:
    marker = tmp_path / "marker"
    p = plant(tmp_path, marker,
              data=lambda d: d["policy_kwargs"].__setitem__("net_arch", evil_entry(marker)))
    with pytest.raises(ValueError, match="policy_kwargs.*pickled object"):
        rl.load_policy(p)
    assert not marker.exists()


@pytest.mark.parametrize("key", ["observation_space", "policy_class", "_last_obs",
                                 "clip_range", "lr_schedule"])
def test_a_payload_in_a_key_sb3_pickles_is_never_decoded(tmp_path: Path, key: str) -> None:
    marker = tmp_path / "marker"
    p = plant(tmp_path, marker, data=add_key(key, marker))
    policy = rl.load_policy(p)  # the spaces etc. are rebuilt from the metadata
    assert not marker.exists()
    ref = rl.load_policy()
    x = np.linspace(-0.5, 0.5, 9, dtype=np.float32)
    np.testing.assert_array_equal(policy.model.predict(x, deterministic=True)[0],
                                  ref.model.predict(x, deterministic=True)[0])


def test_an_unknown_plain_key_or_member_is_refused(tmp_path: Path) -> None:
    p = plant(tmp_path / "a", tmp_path / "m", data=lambda d: d.__setitem__("surprise", 1))
    with pytest.raises(ValueError, match="unknown key 'surprise'"):
        rl.load_policy(p)
    p = plant(tmp_path / "b", tmp_path / "m", members={"extra.pkl": b"x"})
    with pytest.raises(ValueError, match="unknown member"):
        rl.load_policy(p)


def test_a_pickle_in_the_weights_is_refused_by_weights_only(tmp_path: Path) -> None:
    import torch

    marker = tmp_path / "marker"
    evil = tmp_path / "evil.pth"
    torch.save({"w": Payload(marker)}, evil)
    p = plant(tmp_path / "p", marker, members={"policy.pth": evil.read_bytes()})
    with pytest.raises(ValueError, match="policy.pth.*not a readable tensor file"):
        rl.load_policy(p)
    assert not marker.exists()


def test_compare_on_an_evil_policy_is_one_line_exit_2(tmp_path: Path, capsys) -> None:
    marker = tmp_path / "marker"
    p = plant(tmp_path, marker, data=add_key("zz", marker))
    with pytest.raises(SystemExit) as exc:
        cli.main(["compare", "--controllers", "ppo", "--policy", str(p), "--surfaces",
                  "dry_asphalt", "--speeds", "50"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "Traceback" not in "\n".join(err)
    assert "evil.zip" in err[-1] and "'zz'" in err[-1]
    assert not marker.exists()


def test_shipped_policy_loads_safely_and_as_plain_ppo_load_does() -> None:
    from stable_baselines3 import PPO

    safe = rl.load_policy()
    plain = PPO.load(rl.DEFAULT_POLICY, device="cpu")  # for users who trust the file
    for k, v in plain.policy.state_dict().items():
        np.testing.assert_array_equal(safe.model.policy.state_dict()[k].numpy(), v.numpy())
    x = np.random.default_rng(0).uniform(-1, 1, (20, 9)).astype(np.float32)
    np.testing.assert_array_equal(safe.model.predict(x, deterministic=True)[0],
                                  plain.predict(x, deterministic=True)[0])


def test_step_count_differing_from_the_metadata_is_refused(tmp_path: Path) -> None:
    p = plant(tmp_path, tmp_path / "m", data=lambda d: d.__setitem__("num_timesteps", 7))
    with pytest.raises(ValueError, match="7 steps but its metadata says"):
        rl.load_policy(p)


def test_deeply_nested_metadata_is_a_clear_error(tmp_path: Path) -> None:
    p = plant(tmp_path, tmp_path / "m")
    p.with_suffix(".json").write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ValueError, match="nests deeper"):
        rl.load_policy(p)
    p.with_suffix(".json").write_text(json.dumps({"a": [[[[[[[[[[[[[[[[[[[[[]]]]]]]]]]]]]]]]]]]]]}
                                                 ).replace("[]", "[" * 70 + "]" * 70))
    with pytest.raises(ValueError, match="nests deeper"):
        rl.load_policy(p)


# ---- checkpoints ------------------------------------------------------------------------------
def tiny(out: Path, algo: str = "ppo", timesteps: int = 128, **kw) -> rl.TrainResult:
    args = dict(seed=0, env_kwargs={"observation": "true"}, eval_freq=0, checkpoint_freq=64,
                progress_bar=False, tensorboard=False,
                hyperparams=QUICK if algo == "ppo" else {"learning_starts": 32,
                                                         "buffer_size": 1000},
                eval_scenarios=["dry_asphalt@50"], verbose=0)
    args.update(kw)
    return rl.train(algo, ABS, timesteps, out, **args)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ppo_run")
    tiny(out)
    return out


def copy_run(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst)
    return dst


def train_argv(out: Path, *extra: str) -> list[str]:
    return ["train", "--algo", "ppo", "--env", ABS, "--observation", "true", "--timesteps",
            "192", "--out", str(out), "--resume", "--no-progress", "--no-tensorboard",
            "--eval-freq", "0", "--checkpoint-freq", "64", "--eval-scenarios",
            "dry_asphalt@50", *[f"--hp={k}={v}" for k, v in QUICK.items()], *extra]


def latest_files(out: Path) -> tuple[Path, Path]:
    ck = rl.latest_checkpoint(out)
    assert ck is not None
    return ck.model, ck.model.with_suffix(".json")


def fix_size(zip_path: Path, json_path: Path) -> None:
    state = json.loads(json_path.read_text())
    state["files"][zip_path.name] = zip_path.stat().st_size
    json_path.write_text(json.dumps(state))


def run_cli(argv: list[str], capsys) -> tuple[int, str]:
    """Exit code and last stderr line of the ``tire-env`` command (a handler's return
    value or argparse's SystemExit)."""
    try:
        code = cli.main(argv)
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return code, err.strip().splitlines()[-1]


def test_resume_on_an_evil_checkpoint_never_runs_it(run_dir: Path, tmp_path: Path,
                                                    capsys) -> None:
    out = copy_run(run_dir, tmp_path / "run")
    marker = tmp_path / "marker"
    zp, jp = latest_files(out)
    evil = tmp_path / "e.zip"
    rewrite_zip(zp, evil, data=add_key("zz", marker))
    zp.write_bytes(evil.read_bytes())
    fix_size(zp, jp)
    code, line = run_cli(train_argv(out), capsys)
    assert code == 2 and zp.name in line and "'zz'" in line
    assert not marker.exists()


def test_resume_keeps_training_from_the_checkpoint_tensors(run_dir: Path, tmp_path: Path
                                                           ) -> None:
    out = copy_run(run_dir, tmp_path / "run")
    res = tiny(out, timesteps=192, resume=True)
    assert res.resumed_from == 128 and res.num_timesteps == 192


@pytest.mark.parametrize("damage", ["truncated_zip", "cut_policy_pth", "step_count"])
def test_damaged_checkpoint_is_one_line_naming_it_exit_2(run_dir: Path, tmp_path: Path,
                                                         damage: str, capsys) -> None:
    out = copy_run(run_dir, tmp_path / "run")
    zp, jp = latest_files(out)
    if damage == "truncated_zip":
        zp.write_bytes(zp.read_bytes()[: zp.stat().st_size // 2])
        fix_size(zp, jp)
        want = "corrupt or truncated"
    elif damage == "cut_policy_pth":
        with zipfile.ZipFile(zp) as z:
            pth = z.read("policy.pth")
        cut = tmp_path / "cut.zip"
        rewrite_zip(zp, cut, members={"policy.pth": pth[: len(pth) // 2]})
        zp.write_bytes(cut.read_bytes())
        fix_size(zp, jp)
        want = "'policy.pth' is not a readable tensor file"
    else:
        state = json.loads(jp.read_text())
        n = state["num_timesteps"]
        new_json = jp.with_name(f"ckpt_{n + 64}.json")
        state["num_timesteps"] = n + 64
        new_json.write_text(json.dumps(state))
        zp = jp.with_suffix(".zip")
        want = f"holds a model of {n} steps but its JSON says num_timesteps={n + 64}"
    code, line = run_cli(train_argv(out), capsys)
    assert code == 2
    assert zp.name in line and want in line, line


def test_replay_buffer_needs_trust_pickle(tmp_path: Path, capsys) -> None:
    out = tmp_path / "sac"
    tiny(out, algo="sac", timesteps=64)
    ck = rl.latest_checkpoint(out)
    assert ck is not None and ck.replay is not None
    with pytest.raises(ValueError, match="replay buffer.*pickle.*trust_pickle"):
        tiny(out, algo="sac", timesteps=96, resume=True)
    res = tiny(out, algo="sac", timesteps=96, resume=True, trust_pickle=True)
    assert res.resumed_from == 64 and res.num_timesteps == 96
