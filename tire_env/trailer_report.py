"""The paper's trailer study as a report: :func:`reproduce_trailer` runs the studies of
:mod:`tire_env.calibration` end to end (and the sample-rate sweep), with the figures
(:func:`make_plots`), the text (:func:`format_report`) and the JSON (:func:`write_json`).
All are importable from :mod:`tire_env.calibration` too."""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tire_env.calibration import (
    DEFAULT_SEED,
    MPH,
    SWEEP_RATES,
    CampaignSettings,
    Study,
    _public,
    run_study,
)
from tire_env.sensors.realism import DEFAULT as DEFAULT_REALISM
from tire_env.sensors.realism import SensorRealism, get_realism

# --- the reproduction report -------------------------------------------------------------


def reproduce_trailer(*, sample_rate_hz: float = 1000.0, seed: int = DEFAULT_SEED,
                      plots_dir: str | Path | None = None, sweep_rates: Sequence[float] = SWEEP_RATES,
                      settings: CampaignSettings | None = None,
                      realism: str | SensorRealism | None = DEFAULT_REALISM, fmt: str = "png",
                      dpi: int | None = None, tpms: bool = False,
                      radial_axis: bool = False) -> dict[str, Any]:
    """The paper's trailer study end to end; returns the JSON-ready report.

    With ``tpms``, the project's network reads the TPMS pressure as its third input
    (:mod:`tire_env.sensors.tpms`; the paper's algorithm, the "no refinement" figures,
    still has two inputs). With ``radial_axis``, the estimator reads the triaxial
    sensor's radial axis too and removes the axis tilt's share of it
    (:func:`estimators.contact_patch.axis_tilt`).

    With ``plots_dir``, also the Fig. 11-style error histograms, a Fig. 6-style
    revolution, the length parameter against the load, and the error-versus-sample-rate
    study (a reduced campaign at each rate of ``sweep_rates``).
    """
    t0 = time.perf_counter()
    real = get_realism(realism)
    study = run_study("trailer", sample_rate_hz=sample_rate_hz, seed=seed, settings=settings,
                      keep_samples=plots_dir is not None, realism=real, tpms=tpms,
                      radial_axis=radial_axis)
    s, su = study.scores, study.scores_unrefined
    report: dict[str, Any] = {
        "vehicle": "trailer",
        "sensor_realism": real.name,
        "tpms": bool(tpms),
        "radial_axis": bool(radial_axis),
        "sample_rate_hz": float(sample_rate_hz),
        "seed": int(seed),
        "train_max_error_pct": s["train"]["max_error_pct"],
        "train_mean_error_pct": s["train"]["mean_error_pct"],
        "validation_max_error_pct": s["validation"]["max_error_pct"],
        "validation_mean_error_pct": s["validation"]["mean_error_pct"],
        "generalization_max_error_pct": s["generalization"]["max_error_pct"],
        "generalization_mean_error_pct": s["generalization"]["mean_error_pct"],
        "validation_revolution_p95_error_pct": s["validation"]["revolution_p95_error_pct"],
        "train_revolution_p95_error_pct": s["train"]["revolution_p95_error_pct"],
        "generalization_revolution_p95_error_pct":
            s["generalization"]["revolution_p95_error_pct"],
        "no_refinement_train_max_error_pct": su["train"]["max_error_pct"],
        "no_refinement_validation_max_error_pct": su["validation"]["max_error_pct"],
        "no_refinement_validation_mean_error_pct": su["validation"]["mean_error_pct"],
        "no_refinement_generalization_max_error_pct": su["generalization"]["max_error_pct"],
        "no_refinement_validation_revolution_p95_error_pct":
            su["validation"]["revolution_p95_error_pct"],
        "paper_train_max_error_pct": 4.0,
        "paper_validation_max_error_pct": 9.0,
        "details": {k: _public(v) for k, v in s.items()},
        "details_no_refinement": {k: _public(v) for k, v in su.items()},
        "conditions": {k: [[c.load, c.speed] for c in camp.conditions]
                       for k, camp in study.campaigns.items()},
        "valid_fraction": {k: v["valid_fraction"] for k, v in s.items()},
        "campaign_seconds": {k: c.elapsed_s for k, c in study.campaigns.items()},
    }
    if plots_dir is not None:
        out = Path(plots_dir)
        out.mkdir(parents=True, exist_ok=True)
        sweep = sample_rate_sweep(rates=sweep_rates, seed=seed, realism=real, tpms=tpms)
        report["sample_rate_sweep"] = sweep
        report["plots"] = [str(p) for p in make_plots(study, sweep, out, fmt=fmt, dpi=dpi)]
    report["wall_time_s"] = time.perf_counter() - t0
    return report


def sample_rate_sweep(*, rates: Sequence[float] = SWEEP_RATES, seed: int = DEFAULT_SEED,
                      revolutions: int = 25,
                      realism: str | SensorRealism | None = DEFAULT_REALISM,
                      tpms: bool = False) -> dict[str, list[float]]:
    """Validation errors against the sample rate (trailer, reduced campaigns: training and
    validation only, ``revolutions`` per run; a network is trained at each rate)."""
    st = dataclasses.replace(CampaignSettings(), revolutions=revolutions)
    out: dict[str, list[float]] = {k: [] for k in (
        "sample_rate_hz", "validation_max_error_pct", "validation_revolution_p95_error_pct",
        "no_refinement_validation_max_error_pct",
        "no_refinement_validation_revolution_p95_error_pct", "length_std_pct")}
    for fs in rates:
        study = run_study("trailer", sample_rate_hz=float(fs), seed=seed, settings=st,
                          kinds=("train", "validation"), realism=realism, tpms=tpms)
        out["sample_rate_hz"].append(float(fs))
        out["validation_max_error_pct"].append(study.scores["validation"]["max_error_pct"])
        out["validation_revolution_p95_error_pct"].append(
            study.scores["validation"]["revolution_p95_error_pct"])
        out["no_refinement_validation_max_error_pct"].append(
            study.scores_unrefined["validation"]["max_error_pct"])
        out["no_refinement_validation_revolution_p95_error_pct"].append(
            study.scores_unrefined["validation"]["revolution_p95_error_pct"])
        rv = study.campaigns["validation"].revolutions()
        m = rv["valid"]
        rel = []
        for i in np.unique(rv["test"][m]):
            sel = m & (rv["test"] == i)
            rel.append(np.std(rv["length"][sel]) / np.mean(rv["length"][sel]))
        out["length_std_pct"].append(100.0 * float(np.mean(rel)) if rel else float("nan"))
    return out


def make_plots(study: Study, sweep: dict[str, list[float]] | None, out: Path, *,
               fmt: str = "png", dpi: int | None = None) -> list[Path]:
    """Write the report's figures into ``out`` (PNG, SVG or PDF); returns their paths."""
    from tire_env import _plotting

    plt = _plotting.pyplot()
    dpi = dpi or _plotting.DEFAULT_DPI

    paths: list[Path] = []
    # Fig. 11: error histograms, training and validation (per revolution, tests marked)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=False)
    for ax, kind in zip(axes, ("train", "validation"), strict=True):
        sc = study.scores[kind]
        ax.hist(sc["revolution_errors_pct"], bins=40, color="tab:blue", alpha=0.75,
                label="per revolution")
        for i, e in enumerate(sc["test_errors_pct"]):
            ax.axvline(e, color="tab:red", lw=1.0, label="per test (both directions)" if i == 0
                       else None)
        ax.set_title(f"{kind}: max {sc['max_error_pct']:.2f} % (tests), p95 "
                     f"{sc['revolution_p95_error_pct']:.2f} % (revolutions)", fontsize=9)
        ax.set_xlabel("load error [%]")
        ax.set_ylabel("count")
        ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(_plotting.save(fig, out / "fig11_error_histograms", fmt, dpi))
    # Fig. 6: radial and circumferential acceleration over one revolution
    val = study.campaigns["validation"]
    run = val.runs[len(val.runs) // 2]
    if run.samples is not None:
        smp, _v, est = run.samples
        k = int(np.flatnonzero(est.valid)[len(np.flatnonzero(est.valid)) // 2])
        sel = (smp.t >= est.t_start[k]) & (smp.t <= est.t_end[k])
        tt = (smp.t[sel] - est.t_start[k]) * 1e3
        fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
        axes[0].plot(tt, smp.radial[sel] / 9.81, ".-", ms=3, lw=0.8)
        axes[0].set_ylabel("radial [g]")
        axes[1].plot(tt, smp.circumferential[sel] / 9.81, ".-", ms=3, lw=0.8)
        for tp, lab in ((est.t_entry[k], "entry"), (est.t_exit[k], "exit")):
            axes[1].axvline((tp - est.t_start[k]) * 1e3, color="tab:red", lw=0.8)
            axes[1].annotate(lab, ((tp - est.t_start[k]) * 1e3, 0), fontsize=8)
        axes[1].set_ylabel("circumferential [g]")
        axes[1].set_xlabel("time in the revolution [ms]")
        axes[0].set_title(f"one revolution at {run.condition.label}, "
                          f"{val.sample_rate_hz:g} Hz; L = {est.length[k] * 1e3:.1f} mm",
                          fontsize=9)
        fig.tight_layout()
        paths.append(_plotting.save(fig, out / "fig6_revolution", fmt, dpi))
    # Fig. 9: length parameter against load, by speed, with the network
    camp = study.campaigns["train"]
    rv = camp.revolutions()
    m = rv["valid"]
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    grid_l = np.linspace(rv["length"][m].min(), rv["length"][m].max(), 100)
    speeds = sorted({c.speed for c in camp.conditions})
    tests_at = {v: [i for i, c in enumerate(camp.conditions) if c.speed == v] for v in speeds}
    for k, sp in enumerate(speeds):
        colour = f"C{k}"
        sel = m & np.isin(rv["test"], tests_at[sp])
        ax.plot(rv["load"][sel], 1e3 * rv["length"][sel], ".", ms=2, alpha=0.4, color=colour)
        pressure = None if study.network.n_inputs == 2 else \
            np.full_like(grid_l, camp.tire.inflation_pressure)  # the TPMS net at nominal
        pred, _ = study.network.predict(grid_l, np.full_like(grid_l, sp), pressure)
        ax.plot(pred, 1e3 * grid_l, "-", color=colour,
                label=f"{sp:.1f} m/s ({sp / MPH:.0f} mph): revolutions and network")
    ax.set_xlabel("normal load [N]")
    ax.set_ylabel("contact patch length parameter [mm]")
    ax.set_title(f"training campaign, {camp.sample_rate_hz:g} Hz", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(_plotting.save(fig, out / "fig9_length_vs_load", fmt, dpi))
    if sweep:
        fig, ax = plt.subplots(figsize=(6.5, 4.5))
        r = sweep["sample_rate_hz"]
        ax.loglog(r, sweep["validation_max_error_pct"], "o-", label="validation max (tests)")
        ax.loglog(r, sweep["validation_revolution_p95_error_pct"], "s-",
                  label="validation p95 (revolutions)")
        ax.loglog(r, sweep["no_refinement_validation_max_error_pct"], "o--",
                  label="max, no refinement")
        ax.loglog(r, sweep["no_refinement_validation_revolution_p95_error_pct"], "s--",
                  label="p95, no refinement")
        ax.set_xlabel("sample rate [Hz]")
        ax.set_ylabel("load error [%]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        paths.append(_plotting.save(fig, out / "error_vs_sample_rate", fmt, dpi))
    return paths


def format_report(report: dict[str, Any]) -> str:
    """The error table of :func:`reproduce_trailer` as text."""
    rows = [("training", "train"), ("validation", "validation"),
            ("generalization", "generalization")]
    lines = [f"trailer campaign at {report['sample_rate_hz']:g} Hz, seed {report['seed']}, "
             f"sensor {report.get('sensor_realism', DEFAULT_REALISM)!r}"
             f"{', network with the TPMS pressure input' if report.get('tpms') else ''}"
             f"{', tilt removed with the radial axis' if report.get('radial_axis') else ''}"
             f" (paper, 1 kHz: training < 4 %, validation < 9 %; 'no refinement' is the "
             f"paper's own algorithm)",
             f"{'data set':16s}{'tests':>6s}{'max %':>9s}{'mean %':>9s}{'p95 rev %':>11s}"
             f"{'max % (no refinement)':>23s}{'valid revs':>12s}"]
    for name, k in rows:
        d = report["details"][k]
        du = report["details_no_refinement"][k]
        lines.append(f"{name:16s}{d['tests']:6d}{d['max_error_pct']:9.2f}"
                     f"{d['mean_error_pct']:9.2f}{d['revolution_p95_error_pct']:11.2f}"
                     f"{du['max_error_pct']:23.2f}{100 * d['valid_fraction']:11.1f}%")
    if "sample_rate_sweep" in report:
        sw = report["sample_rate_sweep"]
        lines.append("sample rate sweep (validation, reduced campaigns):")
        lines.append(f"{'rate Hz':>10s}{'max %':>9s}{'p95 rev %':>11s}{'max % no ref':>14s}"
                     f"{'p95 no ref':>12s}")
        for i, fs in enumerate(sw["sample_rate_hz"]):
            lines.append(f"{fs:10g}{sw['validation_max_error_pct'][i]:9.2f}"
                         f"{sw['validation_revolution_p95_error_pct'][i]:11.2f}"
                         f"{sw['no_refinement_validation_max_error_pct'][i]:14.2f}"
                         f"{sw['no_refinement_validation_revolution_p95_error_pct'][i]:12.2f}")
    lines.append(f"wall time {report.get('wall_time_s', 0.0):.1f} s")
    return "\n".join(lines)


def write_json(report: dict[str, Any], path: str | Path) -> Path:
    """Write the report (NaN-free floats) as JSON."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(report, indent=2, sort_keys=True, default=float) + "\n")
    return p
