"""The tire-env command line: version, help with defaults and outputs, one spelling per
option, errors naming the sub-command's option, params, estimate-load's sample."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from agents import cli
from tire_env import param_files as pf
from tire_env.params import VEHICLES
from tire_env.surfaces import SURFACES

ROOT = Path(__file__).resolve().parents[1]


def _help(argv: list[str], capsys) -> str:
    with pytest.raises(SystemExit) as exc:
        cli.main([*argv, "--help"])
    assert exc.value.code == 0
    return " ".join(capsys.readouterr().out.split())


def test_version(capsys) -> None:
    import tire_env

    with pytest.raises(SystemExit) as exc:
        cli.main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"tire-env {tire_env.__version__}"


COMMANDS = [["curves"], ["compare"], ["demo"], ["reproduce", "robot"], ["reproduce", "trailer"],
            ["train"], ["plot"], ["params"], ["bench"], ["retrain-load"], ["estimate-load"]]


@pytest.mark.parametrize("argv", COMMANDS, ids=" ".join)
def test_every_help_says_what_it_writes_and_shows_defaults(argv: list[str], capsys) -> None:
    text = _help(argv, capsys)
    assert "writ" in text.lower() or "print" in text.lower()
    if argv not in (["plot"], ["params"], ["estimate-load"], ["bench"]):  # all flags optional
        assert "(default:" in text


def test_demo_help_is_its_own(capsys) -> None:
    demo, compare = _help(["demo"], capsys), _help(["compare"], capsys)
    assert demo != compare
    assert "demo_output/" in demo and "(default: demo_output/compare.json)" in demo
    assert "usage: tire-env compare" in compare and "usage: tire-env demo" in demo


def test_figure_commands_take_format_and_dpi(capsys) -> None:
    for argv in (["curves"], ["compare"], ["demo"], ["reproduce", "robot"],
                 ["reproduce", "trailer"], ["plot"]):
        text = _help(argv, capsys)
        assert "--format {png,svg,pdf}" in text and "--dpi N" in text, argv


def test_one_spelling_per_option(capsys) -> None:
    train = _help(["train"], capsys)
    assert "--num-envs" in train and "--n-envs" not in train
    assert "--observations" in train and "--observation " not in train
    assert "--observations" in _help(["compare"], capsys)


@pytest.mark.parametrize(("argv", "prog", "needle"), [
    (["compare", "--surfaces", "mars"], "tire-env compare", "argument --surfaces: surface 'mars'"),
    (["demo", "--speeds", "300"], "tire-env demo", "argument --speeds"),
    (["compare", "--episodes", "0"], "tire-env compare", "argument --episodes"),
    (["compare", "--format", "gif"], "tire-env compare", "argument --format"),
    (["compare", "--dpi", "2"], "tire-env compare", "argument --dpi"),
    (["compare", "--controllers", "magic"], "tire-env compare", "argument --controllers"),
    (["reproduce", "robot", "--surface", "mud"], "tire-env reproduce robot", "mud"),
    (["params", "--vehicle", "lorry"], "tire-env params", "lorry"),
    (["plot", "/nonexistent/run"], "tire-env plot", "RUN_DIR"),
])
def test_a_bad_value_names_the_subcommand_and_option(argv, prog, needle, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"{prog}: error:") and needle in err[0], err[0]


def test_a_bad_vehicle_file_names_the_flag_and_key(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "car.toml"
    bad.write_text("[tire]\nradius = 0.3\nwidht = 0.2\n")
    with pytest.raises(SystemExit):
        cli.main(["compare", "--vehicle", str(bad)])
    err = capsys.readouterr().err
    assert "argument --vehicle" in err and "'tire.widht'" in err and "did you mean 'width'" in err


def test_train_deprecated_spellings_still_parse() -> None:
    from agents._argtypes import Parser
    from agents.cmd_train import add_arguments

    p = Parser(prog="t")
    add_arguments(p)
    base = ["--algo", "ppo", "--env", "tire_env/ABS-v0", "--timesteps", "1", "--out", "x"]
    assert p.parse_args(base + ["--observation", "true"]).observation == "true"
    assert p.parse_args(base + ["--observations", "both"]).observation == "both"
    assert p.parse_args(base).observation == "estimated"
    assert p.parse_args(base + ["--n-envs", "3"]).n_envs == 3


def test_params_dump_and_check(tmp_path: Path, capsys) -> None:
    out = tmp_path / "my_car.toml"
    assert cli.main(["params", "--vehicle", "passenger_car", "--dump", str(out)]) == 0
    assert pf.load_vehicle(out) == VEHICLES["passenger_car"]
    assert cli.main(["params", "--vehicle", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "[tire]" in printed and "total_mass = 1500.0" in printed
    assert cli.main(["params", "--surface", "ice", "--dump", str(tmp_path / "ice.json")]) == 0
    # the catalogue's fitted ice (scripts/fit_surfaces.py), field by field and round trip
    dumped = json.loads((tmp_path / "ice.json").read_text())
    assert dumped["mu_static"] == SURFACES["ice"].mu_static
    assert dumped["stribeck_speed"] == SURFACES["ice"].stribeck_speed
    assert pf.load_surface(tmp_path / "ice.json") == SURFACES["ice"]
    assert cli.main(["params", "--tire", "robot", "--dump", str(tmp_path / "t.toml")]) == 0
    assert pf.load_tire(tmp_path / "t.toml") == VEHICLES["robot"].tire


def test_compare_rows_units_nulls_observes_and_spread(tmp_path: Path) -> None:
    js, cs = tmp_path / "c.json", tmp_path / "c.csv"
    rc = cli.main(["compare", "--controllers", "pid_slip", "oracle", "--surfaces", "snow",
                   "--speeds", "50", "--observations", "estimated", "true", "--episodes", "2",
                   "--json", str(js), "--csv", str(cs)])
    assert rc == 0
    rows = json.loads(js.read_text())
    for r in rows:
        assert "initial_speed_kmh" in r and "initial_speed" not in r
        assert r["initial_speed_kmh"] == 50.0
        assert r["episodes"] == 2 and r["finished"] == 2
        assert r["stopping_distance_m_std"] is not None and r["efficiency_std"] >= 0.0
        if r["observation"] == "true":
            assert r["speed_rmse_mps"] is None and r["mu_rmse"] is None
            assert r["load_error_pct"] is None
        else:
            assert r["speed_rmse_mps"] > 0.0
        assert all(v != -1.0 for v in r.values())
        if r["controller"] == "oracle":
            assert "true state" in r["observes"]
        else:
            assert r["observes"] == r["observation"]
    text = cs.read_text()
    assert "initial_speed_kmh" in text.splitlines()[0]
    assert ",," in text  # not-applicable cells are empty


def test_estimate_load_sample_ships_and_the_load_column_is_explained(capsys) -> None:
    sample = ROOT / "estimators" / "data" / "sample_trailer_1000hz.csv"
    assert "made by: python scripts/make_sample_csv.py" in sample.read_text()[:400]
    assert cli.main(["estimate-load", str(sample)]) == 0
    out = capsys.readouterr().out
    assert "no load network given" in out and "--vehicle" in out
    assert cli.main(["estimate-load", str(sample), "--vehicle", "trailer"]) == 0
    out = capsys.readouterr().out
    loads = [float(line.split()[4]) for line in out.splitlines()
             if line.strip().endswith(" ok")]
    assert loads and all(2700.0 < f < 3300.0 for f in loads)  # the run's set load: 3000 N


def test_bench_report_shows_references_not_goals() -> None:
    from agents.bench import _ratios, format_report

    out = {"cartpole_single_steps_per_s": 5e4, "single_estimated_steps_per_s": 1e4,
           "cartpole_vector_1024_steps_per_s": 4e6, "vector_4096_estimated_steps_per_s": 1e6,
           "peak_memory_mb_4096": 100.0, "meta": {}}
    _ratios(out)
    text = format_report(out)
    assert "met" not in text.replace("CartPole", "")
    assert "goal" not in text.lower()
    assert "0.200" in text and "× CartPole" in text and "references:" in text


def test_bench_sensor_cost_figures() -> None:
    """The sensor's per-wheel cost: the kernel's time, the normals a wheel-step draws (the
    default paper sensor: the output noise, chassis and torque noise at the 10 output
    samples, the jitter at the 80 internal ones and the vibration at the outputs), one
    normal's time, and the ceiling they give on the env's threads."""
    from agents.bench import _ratios, format_report, measure

    out = measure("sensor_cost", quick=True)
    assert out["sensor_normals_per_wheel_step"] == 3 * 10 + 80 + 10
    assert 0.0 < out["sensor_kernel_us_per_wheel_step"] < 1e3
    assert 0.0 < out["sensor_ns_per_normal"] < 1e3
    from tire_env.envs._vector_parts import _check_num_threads

    per_step = (out["sensor_kernel_us_per_wheel_step"]
                + out["sensor_normals_per_wheel_step"] * out["sensor_ns_per_normal"] / 1e3)
    assert out["sensor_ceiling"] == pytest.approx(_check_num_threads(None) * 1e6 / per_step)
    figures = {"cartpole_vector_1024_steps_per_s": 4e6,
               "sensor_ceiling_steps_per_s": out.pop("sensor_ceiling"), **out}
    _ratios(figures)
    assert figures["sensor_ceiling_vs_cartpole"] == pytest.approx(
        figures["sensor_ceiling_steps_per_s"] / 4e6)
    assert "kernel_us_per_wheel_step" in format_report(figures)
