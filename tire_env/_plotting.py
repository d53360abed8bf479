"""Every figure tire-env writes, in one style (the only module that draws with matplotlib).

* :func:`scenario_figure` — one stop scenario of ``tire-env compare``: a row per controller
  with speed, slip and μ against time (estimates dashed over the truth), the peak slip κ*
  and the μ-jump position as lines, and the operating points over the μ–slip reference
  curve labelled with the speed and load it is for; axes fitted to the surface.
* :func:`summary_figure` — the headline figure: stopping distance (with the ideal d*
  marked) and efficiency d*/d per controller and scenario, as grouped bars.
* :func:`estimate_figure` — an estimated and a true trace with their residual below
  (the robot experiment's Figs. 12-13).
* :func:`learning_curves` — held-out efficiency (mean and per scenario) against env steps
  and wall time, with reference controllers as horizontal lines (``tire-env plot``).
* :func:`save` — writes a figure as PNG, SVG or PDF at a DPI (``--format``, ``--dpi``).

matplotlib is imported lazily, on the Agg backend, with a clear message naming the
``[render]`` extra when it is missing.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

FORMATS = ("png", "svg", "pdf")
"""Figure file formats (``--format``)."""
DEFAULT_DPI = 150
"""Raster resolution of PNG figures (``--dpi``)."""

CONTROLLER_ORDER = ("full_brake", "rule_based", "pid_slip", "adaptive_slip", "oracle",
                    "ppo", "tcs", "full_throttle")
"""Controllers in this order get the fixed colours C0, C1, ... (the same in every figure)."""

STYLE = {
    "figure.dpi": 100, "savefig.bbox": "tight", "axes.grid": True, "grid.alpha": 0.3,
    "axes.titlesize": 10, "axes.labelsize": 9, "xtick.labelsize": 8, "ytick.labelsize": 8,
    "legend.fontsize": 8, "legend.framealpha": 0.85, "lines.linewidth": 1.4,
    "axes.spines.top": False, "axes.spines.right": False, "svg.fonttype": "none",
    "pdf.fonttype": 42,
}
"""rcParams of every tire-env figure."""


def pyplot() -> Any:
    """matplotlib.pyplot on the non-interactive Agg backend, with :data:`STYLE` applied."""
    try:
        import matplotlib
    except ImportError as err:  # pragma: no cover - depends on the install
        raise ImportError(
            "plots need matplotlib: pip install 'tire-env[render]'") from err
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update(STYLE)
    return plt


def check_format(fmt: str) -> str:
    """A figure format from :data:`FORMATS` (case-insensitive)."""
    if not isinstance(fmt, str) or fmt.lower() not in FORMATS:
        raise ValueError(f"format {fmt!r} is not valid; choose one of {list(FORMATS)}")
    return fmt.lower()


def check_dpi(dpi: Any) -> int:
    if isinstance(dpi, bool) or not isinstance(dpi, int) or not 20 <= dpi <= 1200:
        raise ValueError(f"dpi {dpi!r} is not valid; allowed an integer in [20, 1200]")
    return dpi


def figure_path(path: str | Path, fmt: str | None = None) -> Path:
    """``path`` with the format's ending: ``fmt`` if given, else the path's own ending if
    it is one of :data:`FORMATS`, else ``.png``."""
    p = Path(path)
    suffix = p.suffix.lower().lstrip(".")
    if fmt is None:
        return p if suffix in FORMATS else p.with_name(p.name + ".png")
    fmt = check_format(fmt)
    return p.with_suffix(f".{fmt}") if suffix in FORMATS else p.with_name(f"{p.name}.{fmt}")


def save(fig: Any, path: str | Path, fmt: str | None = None, dpi: int = DEFAULT_DPI) -> Path:
    """Write ``fig`` (see :func:`figure_path` for the ending), close it, return the path."""
    out = figure_path(path, fmt)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=check_dpi(dpi), format=out.suffix.lstrip("."))
    import matplotlib.pyplot as plt

    plt.close(fig)
    return out


def controller_colours(names: Iterable[str]) -> dict[str, str]:
    """A fixed colour per controller (:data:`CONTROLLER_ORDER`), others after them."""
    out: dict[str, str] = {}
    extra = len(CONTROLLER_ORDER)
    for n in names:
        if n in CONTROLLER_ORDER:
            out[n] = f"C{CONTROLLER_ORDER.index(n) % 10}"
        else:
            out[n] = f"C{extra % 10}"
            extra += 1
    return out


# ---- compare: one scenario ---------------------------------------------------------------
def _crossing_time(t: np.ndarray, x: np.ndarray, at: float) -> float | None:
    """The time the travelled distance first reaches ``at`` (None if never)."""
    idx = np.flatnonzero(x >= at)
    return float(t[idx[0]]) if idx.size else None


def scenario_figure(by_controller: Mapping[str, Mapping[str, np.ndarray]], *, title: str,
                    references: Sequence[Mapping[str, Any]], jump_at: float | None = None,
                    braking: bool = True) -> Any:
    """One scenario, a row per controller.

    Args:
        by_controller: per controller the traces ``t``, ``v``, ``v_est``, ``w``,
            ``w_est`` (R·ω), ``slip``, ``slip_est``, ``mu``, ``mu_est`` and ``x``.
        title: the figure title.
        references: the μ–slip curves to draw, each ``{"label", "slip", "mu", "k_peak"}``
            (``slip`` and ``mu`` as magnitudes, ``k_peak`` = |κ*|).
        jump_at: the μ-jump position [m] (a vertical line where each controller passes it).
        braking: axis labels for brake slip (ABS) or drive slip (traction).

    Returns:
        The matplotlib figure (columns: speeds, slip, μ, μ–slip).
    """
    plt = pyplot()
    names = list(by_controller)
    colours = controller_colours(names)
    n = len(names)
    fig, axes = plt.subplots(n, 4, figsize=(15, 2.6 * n + 0.6), squeeze=False,
                             gridspec_kw={"width_ratios": [1, 1, 1, 1.1]})
    k_peaks = [abs(float(r["k_peak"])) for r in references]
    mu_top = 1.15 * max([float(np.max(r["mu"])) for r in references] + [0.05])
    slip_word = "brake slip |κ|" if braking else "drive slip κ"
    for row, name in enumerate(names):
        tr = by_controller[name]
        col = colours[name]
        t = np.asarray(tr["t"])
        slip, slip_est = np.abs(tr["slip"]), np.abs(tr["slip_est"])
        mu, mu_est = np.abs(tr["mu"]), np.abs(tr["mu_est"])
        # the slip axis: the surface's κ* scale, widened to what this controller did
        reach = float(np.percentile(slip, 99)) if slip.size else 0.0
        k_top = min(1.05, max(3.0 * max(k_peaks + [0.01]), 1.1 * reach))
        ax_v, ax_k, ax_m, ax_c = axes[row]
        ax_v.plot(t, tr["v"], color=col, lw=2.2, label="v true")
        ax_v.plot(t, tr["v_est"], "--", color="k", lw=0.9, label="v̂ estimated")
        ax_v.plot(t, tr["w"], ":", color=col, lw=1.0, label="R·ω")
        ax_v.set(ylabel=f"{name}\nspeed [m/s]", ylim=(0, None))
        ax_k.plot(t, slip, color=col, lw=2.2, label="|κ| true")
        ax_k.plot(t, slip_est, "--", color="k", lw=0.9, label="|κ̂| estimated")
        ax_k.set(ylabel=slip_word, ylim=(0, k_top))
        ax_m.plot(t, mu, color=col, lw=2.2, label="|μ| true")
        ax_m.plot(t, mu_est, "--", color="k", lw=0.9, label="|μ̂| estimated")
        ax_m.set(ylabel="|μ| [-]", ylim=(0, mu_top))
        for i, ref in enumerate(references):
            kp = abs(float(ref["k_peak"]))
            ls = "-." if i else (0, (4, 2))
            ax_k.axhline(kp, color="0.35", ls=ls, lw=0.9, label=f"κ* {ref['label']}")
            ax_c.plot(ref["slip"], ref["mu"], color="0.15" if i == 0 else "0.55",
                      lw=1.2, label=f"μ(κ) {ref['label']}")
            ax_c.axvline(kp, color="0.35", ls=ls, lw=0.9)
        ax_c.plot(slip, mu, ".", ms=2.5, color=col, label="true (κ, μ)")
        ax_c.plot(slip_est, mu_est, "x", ms=2.5, color="k", alpha=0.5,
                  label="estimated (κ̂, μ̂)")
        ax_c.set(xlabel=slip_word, ylabel="|μ| [-]", xlim=(0, k_top), ylim=(0, mu_top))
        if jump_at is not None and "x" in tr:
            tj = _crossing_time(t, np.asarray(tr["x"]), jump_at)
            if tj is not None:
                for ax in (ax_v, ax_k, ax_m):
                    ax.axvline(tj, color="tab:red", lw=0.9, ls=":",
                               label=f"μ-jump at {jump_at:.1f} m")
        for ax in (ax_v, ax_k, ax_m):
            ax.set_xlim(0, float(t[-1]) if t.size else 1.0)
        if row == n - 1:
            for ax in (ax_v, ax_k, ax_m):
                ax.set_xlabel("t [s]")
        if row == 0:
            for ax in (ax_v, ax_k, ax_m, ax_c):
                ax.legend(loc="best", fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


# ---- compare: the headline bars ------------------------------------------------------------
TRACTION_BARS = {"value_key": "launch_time_s", "ideal_key": "ideal_time_s",
                 "value_label": "launch time T [s]", "ideal_label": "ideal T*",
                 "efficiency_label": "efficiency T*/T [-]"}
"""The :func:`summary_figure` keywords of the traction launches."""


def summary_figure(rows: Sequence[Mapping[str, Any]], *, title: str,
                   value_key: str = "stopping_distance_m", ideal_key: str = "ideal_distance_m",
                   value_label: str = "stopping distance d [m]", ideal_label: str = "ideal d*",
                   efficiency_label: str = "efficiency d*/d [-]") -> Any:
    """Stopping distance (with d* per scenario marked) and efficiency d*/d per controller
    and scenario as grouped bars; error bars from ``*_std`` when more than one episode.
    (:data:`TRACTION_BARS`: launch time with T* marked.)

    ``rows`` are :func:`agents.evaluate.aggregate` rows of one observation mode.
    """
    plt = pyplot()
    scenarios: list[tuple[str, float]] = []
    controllers: list[str] = []
    for r in rows:
        key = (r["surface"], float(r["initial_speed_kmh"]))
        if key not in scenarios:
            scenarios.append(key)
        if r["controller"] not in controllers:
            controllers.append(r["controller"])
    colours = controller_colours(controllers)
    by = {(r["controller"], r["surface"], float(r["initial_speed_kmh"])): r for r in rows}
    fig, (ax_d, ax_e) = plt.subplots(2, 1, figsize=(max(7.0, 1.3 * len(scenarios) + 3), 7),
                                     sharex=True)
    width = 0.8 / max(len(controllers), 1)
    x = np.arange(len(scenarios))
    for j, c in enumerate(controllers):
        off = x - 0.4 + (j + 0.5) * width
        d, e, d_sd, e_sd = [], [], [], []
        for s, v in scenarios:
            r = by.get((c, s, v), {})
            d.append(_num(r.get(value_key)))
            e.append(_num(r.get("efficiency")))
            d_sd.append(_num(r.get(f"{value_key}_std"), 0.0))
            e_sd.append(_num(r.get("efficiency_std"), 0.0))
        ax_d.bar(off, d, width, color=colours[c], label=c,
                 yerr=d_sd if any(d_sd) else None, capsize=2)
        bars = ax_e.bar(off, e, width, color=colours[c], label=c,
                        yerr=e_sd if any(e_sd) else None, capsize=2)
        ax_e.bar_label(bars, labels=["" if not np.isfinite(v) else f"{v:.2f}" for v in e],
                       fontsize=6, padding=1)
    for i, (s, v) in enumerate(scenarios):
        ideal = [_num(by[(c, s, v)].get(ideal_key)) for c in controllers
                 if (c, s, v) in by]
        ideal = [d for d in ideal if np.isfinite(d)]
        if ideal:
            ax_d.hlines(float(np.mean(ideal)), i - 0.45, i + 0.45, colors="k", lw=2.0,
                        label=ideal_label if i == 0 else None)
    ax_e.axhline(1.0, color="k", lw=1.0, ls="--", label="efficiency 1")
    ax_d.set_ylabel(value_label)
    ax_e.set_ylabel(efficiency_label)
    ax_e.set_ylim(0, 1.1)
    ax_e.set_xticks(x, [f"{s}\n{v:.0f} km/h" for s, v in scenarios], rotation=30,
                    ha="right", fontsize=8)
    ax_d.legend(ncol=min(len(controllers) + 1, 4), loc="upper left")
    ax_d.set_title(title)
    fig.tight_layout()
    return fig


def _num(value: Any, missing: float = float("nan")) -> float:
    return missing if value is None else float(value)


# ---- robot: estimate, truth and residual ------------------------------------------------------
def estimate_figure(t: np.ndarray, true: np.ndarray, est: np.ndarray, *, title: str,
                    ylabel: str, true_label: str, est_label: str) -> Any:
    """An estimated trace (dashed) over the true one, and the residual estimate − true in
    a panel below (the two traces overlap at this scale)."""
    plt = pyplot()
    fig, (ax, ax_r) = plt.subplots(2, 1, figsize=(7, 5), sharex=True,
                                   gridspec_kw={"height_ratios": [2.2, 1]})
    ax.plot(t, true, color="C0", label=true_label)
    ax.plot(t, est, "--", color="C3", label=est_label)
    ax.set(ylabel=ylabel, title=title)
    ax.legend()
    res = np.asarray(est) - np.asarray(true)
    rms = float(np.sqrt(np.mean(res**2))) if res.size else float("nan")
    ax_r.plot(t, res, color="C3", lw=1.0)
    ax_r.axhline(0.0, color="k", lw=0.8)
    ax_r.set(xlabel="t [s]", ylabel="estimate − true")
    ax_r.set_title(f"residual (RMS {rms:.3g})", fontsize=9)
    fig.tight_layout()
    return fig


# ---- training: learning curves -----------------------------------------------------------------
def learning_curves(evals: Sequence[Mapping[str, Any]], *, title: str,
                    references: Mapping[str, Mapping[str, float]] | None = None) -> Any:
    """Held-out efficiency against env steps (bottom axis) and wall time (top axis): a
    panel for the mean over the scenarios and one per scenario, each with the levels of
    the reference controllers as labelled horizontal lines.

    Args:
        evals: the ``eval.jsonl`` lines of a run (``num_timesteps``, ``wall_time``,
            ``mean_efficiency``, ``efficiency`` by scenario label).
        title: the figure title.
        references: per reference controller (e.g. ``rule_based``, ``oracle``) its
            efficiency by scenario label.
    """
    plt = pyplot()
    labels: list[str] = []
    for e in evals:
        for k in e.get("efficiency", {}):
            if k not in labels:
                labels.append(k)
    panels = ["mean", *labels]
    ncols = min(4, len(panels))
    nrows = -(-len(panels) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.0 * ncols, 3.0 * nrows + 0.8),
                             squeeze=False, sharex=True, sharey=True)
    steps = np.array([e["num_timesteps"] for e in evals], dtype=float)
    wall = np.array([e.get("wall_time", np.nan) for e in evals], dtype=float)
    styles = {"oracle": (0, (1, 1)), "rule_based": (0, (5, 2))}
    ref_colours = {name: f"C{i + 1}" for i, name in enumerate(references or {})}
    timed = steps.size > 1 and np.all(np.isfinite(wall)) and np.all(np.diff(wall) > 0) \
        and np.all(np.diff(steps) > 0)
    for i, panel in enumerate(panels):
        ax = axes[i // ncols][i % ncols]
        if panel == "mean":
            eff = np.array([e.get("mean_efficiency", np.nan) for e in evals], dtype=float)
        else:
            eff = np.array([e.get("efficiency", {}).get(panel, np.nan) for e in evals],
                           dtype=float)
        ax.plot(steps, eff, "o-", ms=3, color="C0", label="policy")
        for name, ref in (references or {}).items():
            vals = list(ref.values()) if panel == "mean" else [ref[panel]] if panel in ref \
                else []
            if vals:
                ax.axhline(float(np.mean(vals)), color=ref_colours[name], lw=1.1,
                           ls=styles.get(name, "--"), label=name)
        ax.set_title(panel if panel != "mean" else "mean over the scenarios", fontsize=9)
        ax.set_ylim(0, 1.05)
        if timed:
            top = ax.secondary_xaxis("top", functions=(
                lambda x: np.interp(x, steps, wall), lambda w: np.interp(w, wall, steps)))
            top.tick_params(labelsize=7)
            if i < ncols:
                top.set_xlabel("wall time [s]", fontsize=8)
        if i % ncols == 0:
            ax.set_ylabel("held-out efficiency [-]")
        if i // ncols == nrows - 1 or i + ncols >= len(panels):
            ax.set_xlabel("env steps")
    for j in range(len(panels), nrows * ncols):
        axes[j // ncols][j % ncols].set_visible(False)
    axes[0][0].legend(loc="lower right", fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def curves_figure(curves: Sequence[Mapping[str, Any]], *, title: str) -> Any:
    """μ–slip curves (solid) over their references (dashed): ``{"label", "slip", "mu",
    "ref_mu"}`` each (``ref_mu`` may be None)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 5))
    for c in curves:
        (line,) = ax.plot(c["slip"], c["mu"], label=c["label"])
        if c.get("ref_mu") is not None:
            ax.plot(c["slip"], c["ref_mu"], "--", color=line.get_color(), lw=1)
    ax.set(xlabel="brake slip −κ [-]", ylabel="|μ| = |Fx|/Fz [-]", title=title, xlim=(0, 1),
           ylim=(0, None))
    ax.legend()
    return fig
