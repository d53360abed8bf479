"""The figures: each command writes its files in every format, the compare figure draws
the estimates, the headline bars mark d*, the robot figures have a residual panel."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from agents import cli  # noqa: E402
from agents.evaluate import aggregate, compare, plot_scenarios, reference_curves  # noqa: E402
from tire_env import _plotting  # noqa: E402

FORMATS = ("png", "svg", "pdf")
MAGIC = {"png": b"\x89PNG", "pdf": b"%PDF", "svg": b"<?xml"}


def _is_format(path: Path, fmt: str) -> bool:
    return path.suffix == f".{fmt}" and path.read_bytes()[:5].startswith(MAGIC[fmt])


@pytest.fixture(scope="module")
def jump_run() -> tuple[list[dict], dict]:
    return compare(["pid_slip", "full_brake"], ["dry_asphalt->ice"], (50.0,), ("estimated",),
                   keep_traces=True)


def test_scenario_figure_draws_the_estimates_kstar_and_the_jump(jump_run) -> None:
    _, traces = jump_run
    by_c = {c: tr for (c, *_), tr in traces.items()}
    refs = reference_curves("dry_asphalt->ice", 50.0)
    fig = _plotting.scenario_figure(by_c, title="t", references=refs, jump_at=3.0)
    for row, name in enumerate(by_c):
        tr = by_c[name]
        ax_v, ax_k, ax_m, ax_c = fig.axes[4 * row: 4 * row + 4]
        ydata = [np.asarray(ln.get_ydata(), dtype=float) for ln in ax_k.get_lines()]
        # the estimated slip is drawn (dashed), beside the true slip
        est = [ln for ln in ax_k.get_lines() if ln.get_label() == "|κ̂| estimated"]
        assert est and est[0].get_linestyle() == "--"
        assert np.array_equal(np.asarray(est[0].get_ydata()), np.abs(tr["slip_est"]))
        assert any(np.array_equal(y, np.abs(tr["slip"])) for y in ydata)
        for ax, key in ((ax_v, "v_est"), (ax_m, "mu_est")):
            got = [np.asarray(ln.get_ydata(), dtype=float) for ln in ax.get_lines()]
            want = np.abs(tr[key]) if key == "mu_est" else tr[key]
            assert any(y.shape == want.shape and np.array_equal(y, want) for y in got)
        # κ* of both surfaces as horizontal lines at their values
        flat = {round(float(y[0]), 9) for y in ydata if y.size == 2 and y[0] == y[1]}
        for ref in refs:
            assert round(ref["k_peak"], 9) in flat
        # the μ-jump: a vertical line at the time the controller passes 3 m
        t_jump = float(tr["t"][np.flatnonzero(tr["x"] >= 3.0)[0]])
        xs = [np.asarray(ln.get_xdata(), dtype=float) for ln in ax_k.get_lines()]
        assert any(x.size == 2 and x[0] == x[1] == t_jump for x in xs)
        # the reference curve is labelled with its speed and load
        assert any("25 km/h" in ln.get_label() and "Fz" in ln.get_label()
                   for ln in ax_c.get_lines())
    # ice's κ* (~0.013): the slip axis fits the surface, not [0, 1], for the slip
    # controller; full_brake locks the wheel and gets the whole range
    k_top_pid = fig.axes[1].get_ylim()[1]
    k_top_lock = fig.axes[5].get_ylim()[1]
    assert k_top_pid < 0.7 and k_top_lock > 0.99


def test_summary_figure_marks_d_star_per_scenario(jump_run) -> None:
    rows, _ = jump_run
    agg = aggregate(rows)
    fig = _plotting.summary_figure(agg, title="t")
    ax_d, ax_e = fig.axes
    d_star = agg[0]["ideal_distance_m"]
    segs = [c for c in ax_d.collections if c.get_label() == "ideal d*"]
    assert segs and np.isclose(segs[0].get_segments()[0][0][1], d_star)
    heights = sorted(round(p.get_height(), 6) for p in ax_d.patches)
    assert heights == sorted(round(r["stopping_distance_m"], 6) for r in agg)
    effs = sorted(round(p.get_height(), 6) for p in ax_e.patches)
    assert effs == sorted(round(r["efficiency"], 6) for r in agg)


@pytest.mark.parametrize("fmt", FORMATS)
def test_compare_writes_every_figure_in_each_format(tmp_path: Path, fmt: str) -> None:
    rc = cli.main(["compare", "--controllers", "pid_slip", "--surfaces", "snow", "--speeds",
                   "50", "--plots", str(tmp_path), "--format", fmt, "--dpi", "60"])
    assert rc == 0
    assert _is_format(tmp_path / f"summary_estimated.{fmt}", fmt)
    assert _is_format(tmp_path / f"snow_50kmh_estimated.{fmt}", fmt)


def test_plot_scenarios_names_files_by_scenario(jump_run, tmp_path: Path) -> None:
    paths = plot_scenarios(jump_run[1], tmp_path, fmt="svg", dpi=50)
    assert [p.name for p in paths] == ["dry_asphalt_to_ice_50kmh_estimated.svg"]


@pytest.mark.parametrize("fmt", FORMATS)
def test_curves_plot_in_each_format(tmp_path: Path, fmt: str) -> None:
    assert cli.main(["curves", "--plot", str(tmp_path / "curves"), "--format", fmt]) == 0
    assert _is_format(tmp_path / f"curves.{fmt}", fmt)
    # without --format the ending of the path decides
    assert cli.main(["curves", "--plot", str(tmp_path / f"c2.{fmt}")]) == 0
    assert _is_format(tmp_path / f"c2.{fmt}", fmt)


def test_robot_figures_have_a_residual_panel_and_titles(tmp_path: Path) -> None:
    rc = cli.main(["reproduce", "robot", "--plots", str(tmp_path), "--format", "svg",
                   "--json", str(tmp_path / "r.json")])
    assert rc == 0
    names = sorted(p.name for p in tmp_path.glob("*.svg"))
    assert names == ["fig12_wheel_speed.svg", "fig13_speed.svg", "fig14_mu_slip.svg"]
    t = np.linspace(0, 1, 50)
    fig = _plotting.estimate_figure(t, t, t + 0.01, title="Fig. 13", ylabel="v",
                                    true_label="v", est_label="v̂")
    top, residual = fig.axes
    assert top.get_title() == "Fig. 13"
    assert np.allclose(residual.get_lines()[0].get_ydata(), 0.01)
    assert "RMS 0.01" in residual.get_title()
    assert json.loads((tmp_path / "r.json").read_text())


def test_save_checks_format_and_dpi(tmp_path: Path) -> None:
    plt = _plotting.pyplot()
    with pytest.raises(ValueError, match="format 'gif'"):
        _plotting.save(plt.figure(), tmp_path / "x", "gif")
    with pytest.raises(ValueError, match="dpi"):
        _plotting.save(plt.figure(), tmp_path / "x", "png", dpi=5)
    assert _plotting.figure_path("a/b.pdf") == Path("a/b.pdf")
    assert _plotting.figure_path("a/b.pdf", "svg") == Path("a/b.svg")
    assert _plotting.figure_path("a/b", None) == Path("a/b.png")
    assert _plotting.figure_path("run.v2", "pdf") == Path("run.v2.pdf")


def test_controller_colours_are_fixed() -> None:
    a = _plotting.controller_colours(["oracle", "pid_slip"])
    b = _plotting.controller_colours(["pid_slip", "full_brake", "oracle"])
    assert a["oracle"] == b["oracle"] and a["pid_slip"] == b["pid_slip"]
    assert len(set(b.values())) == 3
