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


def test_airborne_wheel_has_no_force() -> None:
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
            assert np.all(np.isfinite(obs))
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
    assert info["episode_metrics"]["efficiency"] > 0.0  # defined on the flat road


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
    row = {"controller": "release", "surface": "dry_asphalt", "initial_speed_kmh": 18.0,
           "observation": "true", "observes": "true", "episode": 0, **ep.row}
    (agg,) = aggregate([row, {**row, "episode": 1}])
    assert agg["finished"] == 0 and agg["episodes"] == 2 and agg["efficiency"] is None
    assert "0/2" in format_table([agg])


def test_a_long_ice_stop_is_not_cut_and_never_beats_the_bound() -> None:
    from agents.evaluate import compare

    rows, _ = compare(["pid_slip"], ["ice"], [180.0], observations=["true"])
    (r,) = rows
    assert r["finished"] is True
    assert 0.5 < r["efficiency"] <= 1.0  # was 1.067: the distance at a 60 s cut


# ---- the env boundary -----------------------------------------------------------------------
@pytest.mark.parametrize("action", ["0.5", True, 1 + 1j, None, "abc", b"1", [None]])
def test_bad_continuous_action_names_action(action) -> None:
    env = gym.make(ABS, observation="true")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(action)


@pytest.mark.parametrize("actions", [np.array([["0.5"], ["0.1"]]), np.array([[1 + 1j], [0]]),
                                     [[None], [0.0]], np.array([[True], [False]])])
def test_bad_vector_actions_name_actions(actions) -> None:
    venv = gym.make_vec(ABS, num_envs=2, vectorization_mode="vector_entry_point",
                        observation="true")
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="actions"):
        venv.step(actions)


def test_stepping_after_the_end_is_a_clear_error() -> None:
    env = gym.make(ABS, surface="dry_asphalt", initial_speed=3.0, observation="true")
    env.reset(seed=0)
    while True:
        *_, term, trunc, _ = env.step(np.array([1.0], dtype=np.float32))
        if term or trunc:
            break
    with pytest.raises(RuntimeError, match="episode has ended.*reset"):
        env.step(np.array([1.0], dtype=np.float32))
    env.reset(seed=1)
    env.step(np.array([1.0], dtype=np.float32))  # a reset starts a new episode
    # the vector env resets an ended env itself (autoreset), as Gymnasium's vector API does
    venv = gym.make_vec(ABS, num_envs=1, vectorization_mode="vector_entry_point",
                        surface="dry_asphalt", initial_speed=3.0, observation="true")
    venv.reset(seed=0)
    ends = 0
    for _ in range(300):
        _, r, term, trunc, _ = venv.step(np.ones((1, 1), dtype=np.float32))
        ends += int(term[0] or trunc[0])
    assert ends >= 2


@pytest.mark.parametrize(("seed", "match"), [([1.5, 2.7], r"seed\[0\]=1.5"),
                                              (["1", "2"], r"seed\[0\]='1'"),
                                              ([math.nan, 1], r"seed\[0\]=nan"),
                                              ([True, 1], r"seed\[0\]=True")])
def test_vector_seeds_are_checked_like_the_single_env(seed, match: str) -> None:
    venv = gym.make_vec(ABS, num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match=match):
        venv.reset(seed=seed)
    with pytest.raises(gym.error.Error, match="Seed"):  # the single env refuses floats too
        gym.make(ABS).reset(seed=1.5)


def test_vector_reset_envs_and_num_envs_are_checked() -> None:
    from tire_env.envs.vector import MAX_NUM_ENVS

    venv = gym.make_vec(ABS, num_envs=4, vectorization_mode="vector_entry_point",
                        autoreset_mode=gym.vector.AutoresetMode.DISABLED)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"indices \[5\] are out of range"):
        venv.unwrapped.reset_envs([5])
    with pytest.raises(ValueError, match="indices must be env indices"):
        venv.unwrapped.reset_envs([0.5])
    venv.unwrapped.reset_envs([3])
    venv.unwrapped.reset_envs(np.array([True, False, False, True]))
    with pytest.raises(ValueError, match="num_envs"):
        gym.make_vec(ABS, num_envs=2**40, vectorization_mode="vector_entry_point")
    assert MAX_NUM_ENVS >= 4096


def test_zero_dimensional_speed_is_a_number() -> None:
    env = gym.make(ABS, initial_speed=np.array(20.0))
    assert env.unwrapped.speed_range == (20.0, 20.0)
    env.reset(seed=0, options={"initial_speed": np.array(15.0)})
    assert env.unwrapped.scenario.initial_speed == 15.0


@pytest.mark.parametrize(("make", "name"), [
    (lambda: __import__("tire_env.params", fromlist=["x"]).get_vehicle(
        "passenger_car").replace(static_load=1e9), "static_load"),
    (lambda: __import__("tire_env.params", fromlist=["x"]).WheelParams(inertia=1e-300),
     "inertia"),
    (lambda: __import__("tire_env.params", fromlist=["x"]).get_vehicle(
        "passenger_car").replace(static_load=9e4), "static_load"),  # deflection 0.36 m
])
def test_implausible_parameters_are_refused(make, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        make()


def test_reward_fn_must_return_a_number() -> None:
    env = gym.make(ABS, observation="true", reward_fn=lambda info: "1")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="reward_fn must return a real number"):
        env.step(np.array([0.0], dtype=np.float32))
    ok = gym.make(ABS, observation="true", reward_fn=lambda info: np.float32(0.5))
    ok.reset(seed=0)
    assert ok.step(np.array([0.0], dtype=np.float32))[1] == 0.5


def test_gnss_outage_without_gnss_is_refused() -> None:
    with pytest.raises(ValueError, match="gnss_outage.*gnss=True"):
        gym.make(ABS, faults=[{"kind": "gnss_outage", "start": 0.5, "duration": 1.0}])
    gym.make(ABS, gnss=True, faults=[{"kind": "gnss_outage", "start": 0.5, "duration": 1.0}])


def test_traction_launch_from_above_its_target_is_refused() -> None:
    env = gym.make("tire_env/Traction-v0", observation="true")
    with pytest.raises(ValueError, match="initial_speed=39.*target_speed"):
        env.reset(seed=0, options={"initial_speed": 39})
    venv = gym.make_vec("tire_env/Traction-v0", num_envs=2,
                        vectorization_mode="vector_entry_point", observation="true")
    with pytest.raises(ValueError, match="target_speed"):
        venv.reset(seed=0, options={"initial_speed": 39})


def test_sensor_csv_with_a_bom_and_a_huge_field(tmp_path) -> None:
    from estimators.csv_io import read_samples_csv

    p = tmp_path / "bom.csv"
    p.write_bytes("t,circumferential,encoder_angle,speed\n0,1,0,1\n0.001,1,0.01,1\n"
                  .encode("utf-8-sig"))
    assert list(read_samples_csv(p)["t"]) == [0.0, 0.001]
    p.write_text("t,circumferential,encoder_angle,speed\n0," + "1" * 200_000 + ",0,1\n")
    with pytest.raises(ValueError, match="data row 1"):
        read_samples_csv(p)


def test_bad_hyper_parameter_is_a_clear_error(tmp_path, capsys) -> None:
    from agents import cli

    code = cli.main(["train", "--algo", "ppo", "--env", ABS, "--timesteps", "64", "--out",
                     str(tmp_path / "r"), "--observation", "true", "--hp", "n_steps=-5",
                     "--no-progress", "--no-tensorboard"])
    err = capsys.readouterr().err
    assert code == 2 and "n_steps=-5" in err and "Traceback" not in err


# ---- output paths are checked before any work ---------------------------------------------
def _cli(argv, capsys):
    from agents import cli

    try:
        code = cli.main(argv)
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return code, err.strip().splitlines()[-1] if err.strip() else ""


def test_bad_output_paths_fail_before_any_work(tmp_path, capsys, monkeypatch) -> None:
    import agents.evaluate as ev

    def no_work(*a, **k):
        raise AssertionError("the run started before its output paths were checked")

    monkeypatch.setattr(ev, "compare", no_work)
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    base = ["compare", "--controllers", "pid_slip", "--surfaces", "dry_asphalt", "--speeds",
            "50"]
    for extra, want in ((["--json", str(tmp_path)], "--json"),
                        (["--csv", str(tmp_path)], "--csv"),
                        (["--plots", str(a_file)], "--plots"),
                        (["--json", str(a_file / "x.json")], "--json")):
        code, line = _cli(base + extra, capsys)
        assert code == 2 and want in line, (extra, line)
    code, line = _cli(["train", "--algo", "ppo", "--env", ABS, "--timesteps", "64", "--out",
                       str(a_file)], capsys)
    assert code == 2 and "--out" in line
    from agents import rl

    with pytest.raises(ValueError, match="out_dir"):
        rl.train("ppo", ABS, 64, a_file, progress_bar=False, verbose=0)


def test_soak_json_path_is_checked_before_the_run(tmp_path) -> None:
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    done = subprocess.run([sys.executable, str(root / "scripts" / "soak.py"), "--steps",
                           "100000000", "--json", str(tmp_path)], capture_output=True,
                          text=True, timeout=120, cwd=root)
    assert done.returncode == 2 and "--json" in done.stderr and "directory" in done.stderr
