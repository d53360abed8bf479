"""Training you can watch: a short `tire-env train` run's TensorBoard event files hold
every episode's domain metrics and the held-out evaluation (read back with
tensorboard's EventAccumulator), the CSVs hold them too, and `tire-env plot` writes the
learning curves."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

import tire_env  # noqa: F401
from agents import cli

pytest.importorskip("stable_baselines3")
event_accumulator = pytest.importorskip(
    "tensorboard.backend.event_processing.event_accumulator")

EPISODE_METRICS = ("efficiency", "stopping_distance", "lock_time", "slip_rmse", "speed_rmse",
                   "mu_rmse", "load_error_pct")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("train") / "run"
    rc = cli.main(["train", "--algo", "ppo", "--env", "tire_env/ABS-v0", "--timesteps", "2048",
                   "--out", str(out), "--num-envs", "4", "--eval-freq", "1024",
                   "--eval-scenarios", "snow@50", "--hp", "n_steps=256", "--hp",
                   "batch_size=256", "--hp", "n_epochs=1", "--no-progress"])
    assert rc == 0
    return out


def test_tensorboard_holds_the_episode_metrics_and_the_evaluation(run_dir: Path) -> None:
    (tb,) = (run_dir / "tb").iterdir()
    acc = event_accumulator.EventAccumulator(str(tb))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    for name in EPISODE_METRICS:
        assert f"episode/{name}" in tags, sorted(tags)
    eff = [e.value for e in acc.Scalars("episode/efficiency")]
    assert eff and all(0.0 < v <= 1.0 for v in eff)
    assert all(e.value > 0.0 for e in acc.Scalars("episode/stopping_distance"))
    assert "eval/efficiency/snow@50" in tags and "eval/mean_efficiency" in tags
    assert "eval/stopping_distance/snow@50" in tags


def test_csvs_hold_every_episode_and_every_evaluation(run_dir: Path) -> None:
    with open(run_dir / "episodes.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert rows and {"num_timesteps", "wall_time", "efficiency", "stopping_distance",
                     "slip_rmse", "truncated"} <= set(rows[0])
    assert all(0.0 < float(r["efficiency"]) <= 1.0 for r in rows)
    steps = [int(r["num_timesteps"]) for r in rows]
    assert steps == sorted(steps) and steps[-1] <= 2048
    with open(run_dir / "eval.csv", newline="") as fh:
        evals = list(csv.DictReader(fh))
    # the periodic evaluation at 1024 steps and the final one at 2048
    assert [int(e["num_timesteps"]) for e in evals] == [1024, 2048]
    lines = [json.loads(x) for x in (run_dir / "eval.jsonl").read_text().splitlines()]
    assert [x["efficiency"]["snow@50"] for x in lines] == \
        [float(e["efficiency/snow@50"]) for e in evals]


def test_plot_writes_the_learning_curves(run_dir: Path, tmp_path: Path) -> None:
    assert cli.main(["plot", str(run_dir), "--no-references", "--format", "svg",
                     "--out", str(tmp_path / "lc")]) == 0
    assert (tmp_path / "lc.svg").read_text().lstrip().startswith("<?xml")
    assert cli.main(["plot", str(run_dir), "--dpi", "60"]) == 0
    assert (run_dir / "learning_curves.png").read_bytes()[:4] == b"\x89PNG"
    refs = json.loads((run_dir / "references.json").read_text())["efficiency"]
    assert set(refs) == {"rule_based", "oracle"}
    assert 0.5 < refs["oracle"]["snow@50"] <= 1.0


def test_learning_curves_draw_the_evaluations_and_the_references() -> None:
    from tire_env import _plotting

    evals = [{"num_timesteps": 100, "wall_time": 1.0, "mean_efficiency": 0.5,
              "efficiency": {"a": 0.4, "b": 0.6}},
             {"num_timesteps": 200, "wall_time": 2.5, "mean_efficiency": 0.7,
              "efficiency": {"a": 0.6, "b": 0.8}}]
    fig = _plotting.learning_curves(evals, title="t",
                                    references={"oracle": {"a": 0.9, "b": 0.95}})
    by_title = {ax.get_title(): ax for ax in fig.axes}
    mean_ax, ax_a = by_title["mean over the scenarios"], by_title["a"]
    assert list(mean_ax.get_lines()[0].get_ydata()) == [0.5, 0.7]
    ys = [list(ln.get_ydata()) for ln in ax_a.get_lines()]
    assert [0.4, 0.6] in ys and [0.9, 0.9] in ys  # the policy and the oracle's level
    assert [0.925, 0.925] in [list(ln.get_ydata()) for ln in mean_ax.get_lines()]


def test_format_eval_says_not_ended_instead_of_nan() -> None:
    from agents.rl import format_eval

    text = format_eval({"a": {"efficiency": 0.0, "stopping_distance": 900.0},
                        "b": {"efficiency": 0.95, "stopping_distance": 40.0}})
    assert "nan" not in text
    assert "| a | 0.000 | not ended |" in text and "| b | 0.950 | 40.0 |" in text
