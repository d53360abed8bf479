"""The experiments behind every published table (registered with :mod:`agents.results`).

Each function ``run(quick)`` returns nested dicts of numbers; each table function renders
Markdown from the published data of every experiment (``d["NAME"]``). How to add one:
``docs/architecture.md``, "Adding a published result".
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from agents.results import ROOT, Data, Experiment, register

# --- helpers --------------------------------------------------------------------------------


def md_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A Markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def f(x: Any, digits: int = 3) -> str:
    """A number with ``digits`` decimals; "–" for a missing one."""
    return "–" if x is None else f"{x:.{digits}f}"


def _script(name: str) -> Any:
    """A module of ``scripts/`` (they are not a package)."""
    path = ROOT / "scripts" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"_tire_env_scripts_{name}", path)
    if spec is None or spec.loader is None:
        raise FileNotFoundError(f"{path} (the results command needs a checkout)")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# --- surface catalogue ------------------------------------------------------------------------


def run_curves(quick: bool) -> Data:
    from tire_env.curves import calibration_table

    return {"surfaces": {f"{r['surface']}@{r['speed']:g}": {
        k: v for k, v in r.items() if k != "surface"} for r in calibration_table()}}


def table_curves(d: Mapping[str, Data]) -> str:
    rows = []
    for key, r in d["curves"]["surfaces"].items():
        rows.append([key.split("@")[0], f(r["speed"], 0),
                     f"{r['peak_mu']:.3f} ({f(r['ref_peak_mu'])})",
                     f"{r['peak_slip']:.3f} ({f(r['ref_peak_slip'])})",
                     f"{r['lock_mu']:.3f} ({f(r['ref_lock_mu'])})", f(r["rms_pct_of_peak"], 2)])
    return md_table(["surface", "v [m/s]", "peak μ (ref)", "peak slip (ref)",
                     "locked μ (ref)", "RMS % of peak"], rows)


register(Experiment(
    name="curves", title="Surface catalogue: brush tire against Burckhardt's curves",
    run=run_curves, tables={"table": table_curves}, command="tire-env curves",
    description="Steady-state μ–slip of each surface for the passenger car at its static "
                "load and 10, 20 and 30 m/s, braking side (slips are brake slips −κ), "
                "against the speed-extended Burckhardt curve it is fitted to "
                "(`scripts/fit_surfaces.py`). Goals at 20 m/s: peak within 3 %, peak slip "
                "within ±0.03, locked μ within 5 %; at 10 and 30 m/s locked μ within 8 % "
                "(docs/physics.md, \"Tire and surfaces\", for the shortfalls).",
    tolerances=[("*rms_pct_of_peak", 0.02), ("*", 0.002)]))


# --- the trailer: contact patch and load network ------------------------------------------------

TRAILER_KEYS = {
    "training": ("train_max_error_pct", "train_mean_error_pct",
                 "train_revolution_p95_error_pct", "no_refinement_train_max_error_pct"),
    "validation": ("validation_max_error_pct", "validation_mean_error_pct",
                   "validation_revolution_p95_error_pct",
                   "no_refinement_validation_max_error_pct"),
    "generalization": ("generalization_max_error_pct", "generalization_mean_error_pct",
                       "generalization_revolution_p95_error_pct",
                       "no_refinement_generalization_max_error_pct"),
}
TRAILER_FIGURES = ("max_error_pct", "mean_error_pct", "revolution_p95_error_pct",
                   "no_refinement_max_error_pct")


def _trailer_rows(rep: dict[str, Any]) -> Data:
    return {kind: dict(zip(TRAILER_FIGURES, (rep[k] for k in keys), strict=True))
            for kind, keys in TRAILER_KEYS.items()}


def run_trailer(quick: bool) -> Data:
    from tire_env.calibration import reproduce_trailer

    rep = reproduce_trailer(sample_rate_hz=1000.0)
    return {"sample_rate_hz": 1000.0, "seed": rep["seed"], "sets": _trailer_rows(rep),
            "valid_fraction": rep["valid_fraction"],
            "paper": {"train_max_error_pct": rep["paper_train_max_error_pct"],
                      "validation_max_error_pct": rep["paper_validation_max_error_pct"]}}


def table_trailer(d: Mapping[str, Data]) -> str:
    t = d["trailer"]["sets"]
    label = {"training": "training", "validation": "validation",
             "generalization": "generalization (2500/3500 N, 20/30 mph)"}
    rows = [[label[k], f(r["max_error_pct"], 2), f(r["mean_error_pct"], 2),
             f(r["revolution_p95_error_pct"], 2), f(r["no_refinement_max_error_pct"], 2)]
            for k, r in t.items()]
    p = d["trailer"]["paper"]
    return (md_table(["data set", "max %", "mean %", "per-revolution p95 %",
                      "max % without sub-sample refinement"], rows)
            + f"\nThe paper: < {p['train_max_error_pct']:g} % training, "
              f"< {p['validation_max_error_pct']:g} % validation.\n")


register(Experiment(
    name="trailer", title="Intelligent tire: contact patch and normal load (the paper's trailer)",
    run=run_trailer, tables={"table": table_trailer},
    command="tire-env reproduce trailer",
    description="The paper's Table 1 test matrix, both directions on a graded road with the "
                "air-spring fluctuation, 1 kHz accelerometer; the load network is trained on "
                "the training campaign and scored on an independent validation campaign and "
                "on unseen conditions. Errors in % of the load (per-test means of the "
                "per-revolution estimates, as in the paper's Fig. 11).",
    tolerances=[("*_pct", 0.02), ("*valid_fraction*", 0.005), ("*", 1e-9)]))


SWEEP_RATES = (250.0, 500.0, 1000.0, 2000.0, 10000.0)


def run_trailer_sweep(quick: bool) -> Data:
    from tire_env.calibration import reproduce_trailer

    out: Data = {}
    for fs in SWEEP_RATES[:1] if quick else SWEEP_RATES:
        rep = reproduce_trailer(sample_rate_hz=fs)
        out[f"{fs:g}"] = {"validation_max_error_pct": rep["validation_max_error_pct"],
                          "validation_revolution_p95_error_pct":
                              rep["validation_revolution_p95_error_pct"],
                          "generalization_max_error_pct": rep["generalization_max_error_pct"],
                          "no_refinement_validation_max_error_pct":
                              rep["no_refinement_validation_max_error_pct"],
                          "validation_valid_fraction": rep["valid_fraction"]["validation"]}
    return {"rates": out}


def table_trailer_sweep(d: Mapping[str, Data]) -> str:
    rows = [[f"{float(fs):g}", f(r["validation_max_error_pct"], 2),
             f(r["validation_revolution_p95_error_pct"], 2),
             f(r["generalization_max_error_pct"], 2),
             f(r["no_refinement_validation_max_error_pct"], 2),
             f(r["validation_valid_fraction"], 3)]
            for fs, r in d["trailer_sweep"]["rates"].items()]
    return md_table(["sample rate [Hz]", "validation max %", "validation per-revolution p95 %",
                     "generalization max %", "validation max % without refinement",
                     "valid revolutions (validation)"], rows)


register(Experiment(
    name="trailer_sweep", title="Intelligent tire: load error against the sample rate",
    run=run_trailer_sweep, tables={"table": table_trailer_sweep},
    command="tire-env reproduce trailer --sample-rate HZ",
    description="The whole trailer study (network trained and scored at that rate) at each "
                "accelerometer sample rate.",
    tolerances=[("*_pct", 0.02), ("*valid_fraction", 0.005)]))


INPUT_RATES = (1000.0, 10000.0)
INPUT_SEEDS = (2016, 2017, 2018, 2019)
INPUT_VARIANTS = {"length_speed": (False, False), "with_tpms": (True, False),
                  "radial_axis": (False, True), "radial_axis_tpms": (True, True)}
"""(tpms, radial_axis) of each variant of the estimator: the paper's inputs; the TPMS
pressure as the network's third input; the radial axis read to remove the axis tilt;
both."""


def run_trailer_inputs(quick: bool) -> Data:
    """The trailer study with each variant of the estimator, at 1 and 10 kHz, four seeds."""
    from tire_env.calibration import reproduce_trailer

    out: Data = {}
    for fs in INPUT_RATES[1:] if quick else INPUT_RATES:
        for seed in INPUT_SEEDS[:1] if quick else INPUT_SEEDS:
            row = {}
            for name, (tpms, radial) in INPUT_VARIANTS.items():
                rep = reproduce_trailer(sample_rate_hz=fs, seed=seed, tpms=tpms,
                                        radial_axis=radial)
                row[name] = {k: rep[k] for k in ("validation_max_error_pct",
                                                 "generalization_max_error_pct",
                                                 "validation_revolution_p95_error_pct")}
            out[f"{fs:g}@{seed}"] = {"sample_rate_hz": fs, "seed": seed, **row}
    if quick:
        return {"runs": out}
    return {"runs": out, "ablations": _sensor_ablations()}


def table_trailer_inputs(d: Mapping[str, Data]) -> str:
    names = list(INPUT_VARIANTS)
    rows = [[f"{r['sample_rate_hz']:g}", str(r["seed"])]
            + [f(r[n]["validation_max_error_pct"], 2) for n in names]
            + [f(r[n]["generalization_max_error_pct"], 2) for n in names]
            for r in d["trailer_inputs"]["runs"].values()]
    labels = ("L, V", "L, V, TPMS", "L, V; radial", "L, V, TPMS; radial")
    return md_table(["sample rate [Hz]", "seed"]
                    + [f"validation max % ({x})" for x in labels]
                    + [f"generalization max % ({x})" for x in labels], rows)


SENSOR_ABLATIONS = {
    "the \"paper\" sensor": (10000.0, 2016, {}),
    "without the pressure drift": (10000.0, 2016, {"pressure_std": 0.0, "temperature_std": 0.0,
                                                    "warmup_rate": 0.0}),
    "without the in-patch vibration": (10000.0, 2016, {"vibration_density": 0.0}),
    "without the axis tilt": (10000.0, 2016, {"tilt_std": 0.0}),
    "the \"paper\" sensor, seed 2019": (1000.0, 2019, {}),
    "without the axis tilt, seed 2019": (1000.0, 2019, {"tilt_std": 0.0}),
}
"""What the two-input network's error is made of: the study with one error source of the
"paper" sensor switched off (sample rate, seed, fields of SensorRealism set)."""


def _sensor_ablations() -> Data:
    from tire_env.calibration import reproduce_trailer
    from tire_env.sensors.realism import PRESETS

    out: Data = {}
    for label, (fs, seed, off) in SENSOR_ABLATIONS.items():
        rep = reproduce_trailer(sample_rate_hz=fs, seed=seed,
                                realism=PRESETS["paper"].replace(**off))
        out[label] = {"sample_rate_hz": fs, "seed": seed,
                      "validation_max_error_pct": rep["validation_max_error_pct"],
                      "generalization_max_error_pct": rep["generalization_max_error_pct"],
                      "validation_valid_fraction": rep["valid_fraction"]["validation"]}
    return out


def table_trailer_ablations(d: Mapping[str, Data]) -> str:
    rows = [[k, f"{r['sample_rate_hz']:g}", str(r["seed"]), f(r["validation_max_error_pct"], 2),
             f(r["generalization_max_error_pct"], 2), f(r["validation_valid_fraction"], 3)]
            for k, r in d["trailer_inputs"]["ablations"].items()]
    return md_table(["sensor (network on L, V)", "sample rate [Hz]", "seed",
                     "validation max %", "generalization max %",
                     "valid revolutions (validation)"], rows)


register(Experiment(
    name="trailer_inputs",
    title="Intelligent tire: the load network's inputs and the sensor's axes",
    run=run_trailer_inputs, tables={"table": table_trailer_inputs,
                                    "ablations": table_trailer_ablations},
    command="tire-env reproduce trailer --sample-rate HZ --seed N [--tpms] [--radial-axis]",
    description="The whole trailer study at 1 and 10 kHz and four seeds (each seed another "
                "installed sensor: its axis tilt, mounting angle and TPMS offset), with the "
                "network on the length parameter and the speed (the paper's inputs), with "
                "the TPMS pressure as a third input (trained on the matrix at 0.9/1.0/1.1 × "
                "the nominal pressure), with the estimator also reading the radial axis to "
                "remove the axis tilt's share of it, and with both.",
    tolerances=[("*_pct", 0.02)]))


# --- the robot: Kalman filter speed and friction ------------------------------------------------

ROBOT_SURFACES = ("wet_asphalt", "dry_asphalt", "snow")


def run_robot(quick: bool) -> Data:
    from tire_env.robot_experiment import reproduce

    out = {}
    for s in ROBOT_SURFACES[:1] if quick else ROBOT_SURFACES:
        figs = reproduce(s, 0)
        out[s] = {k: v for k, v in figs.items() if k not in ("surface", "seed", "plots")}
    return {"seed": 0, "surfaces": out}


def table_robot(d: Mapping[str, Data]) -> str:
    rows = []
    for s, r in d["robot"]["surfaces"].items():
        rows.append([s.replace("_", " "), f(r["speed_rmse_pct"], 2),
                     f(r["friction_force_rmse_pct"], 2),
                     f"{f(r['mu_saturation_estimated'])} vs {f(r['mu_saturation_true'])} "
                     f"({f(r['mu_saturation_error_pct'], 2)} %)",
                     f(r["normal_load_error_pct"], 2),
                     f"{f(r['nis_mean'], 2)} ({r['nis_samples']:.0f} steps)"])
    return md_table(["surface", "speed RMSE (% of max)", "friction-force RMSE (% of peak)",
                     "saturated μ̂ vs true curve", "load error %", "mean NIS"], rows)


register(Experiment(
    name="robot", title="Kalman filter: the paper's robot braking experiment (Figs. 12–14)",
    run=run_robot, tables={"table": table_robot},
    command="tire-env reproduce robot --surface NAME",
    description="The robot preset spun to 95 ± 5 rpm, held 2 s, then braked on a ramp to a "
                "stop (seed 0). Speed and friction-force RMSE over the moving samples; the "
                "saturated μ̂ is the median of the estimate past the true curve's peak slip, "
                "against the steady-state curve at the same slip, load and speed; the load "
                "error is the load network's mean |F̂z/Fz − 1|. For two measurements the 95 % "
                "band of a run's mean NIS over ~220 steps is about [1.74, 2.27].",
    tolerances=[("*_pct", 0.01), ("*mu_*", 0.001), ("*nis_mean", 0.02),
                ("*nis_samples", 0.0), ("*rpm", 1e-6), ("*", 1e-3)]))


# --- controllers ---------------------------------------------------------------------------------

CONTROLLERS = ("full_brake", "rule_based", "pid_slip", "adaptive_slip", "oracle")
COMPARE_QUICK = (("dry_asphalt", "dry_asphalt->ice"), (100.0,))
ROW_FIELDS = ("efficiency", "stopping_distance_m", "ideal_distance_m", "adhesion_utilization",
              "max_lock_duration_s", "slip_rmse", "speed_rmse_mps", "mu_rmse")


JOBS = 1
"""Worker processes of the suite experiments (``tire-env report --jobs N``): scenarios are
seeded one by one, so splitting the surfaces over processes gives the same numbers."""


def _compare_rows(controllers: Sequence[str], surfaces: Sequence[str], speeds: Sequence[float],
                  observations: Sequence[str], fields: Sequence[str] = ROW_FIELDS,
                  **kwargs: Any) -> Data:
    if JOBS > 1 and len(surfaces) > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(min(JOBS, len(surfaces)),
                                 mp_context=mp.get_context("spawn")) as pool:
            parts = [pool.submit(_compare_rows_one, controllers, [s], speeds, observations,
                                 fields, kwargs) for s in surfaces]
            rows = [p.result() for p in parts]
        by_obs: dict[str, Data] = {}
        for part in rows:  # back into the order one process would give: by observation first
            for k, v in part.items():
                by_obs.setdefault(k.rsplit("|", 1)[1], {})[k] = v
        return {k: v for o in observations for k, v in by_obs.get(o, {}).items()}
    return _compare_rows_one(controllers, surfaces, speeds, observations, fields, kwargs)


def _compare_rows_one(controllers: Sequence[str], surfaces: Sequence[str],
                      speeds: Sequence[float], observations: Sequence[str],
                      fields: Sequence[str], kwargs: dict[str, Any]) -> Data:
    from agents.evaluate import compare

    rows, _ = compare(list(controllers), list(surfaces), list(speeds), list(observations),
                      episodes=1, seed=0, **kwargs)

    def speed(r: dict[str, Any]) -> float:  # the row's initial speed [km/h]
        return r["initial_speed_kmh"] if "initial_speed_kmh" in r else r["initial_speed"]

    return {f"{r['controller']}|{r['surface']}|{speed(r):g}|{r['observation']}":
            {k: r.get(k) for k in fields} for r in rows}


def run_compare(quick: bool) -> Data:
    from agents.evaluate import DEFAULT_SPEEDS_KMH, DEFAULT_SURFACES

    surfaces, speeds = COMPARE_QUICK if quick else (DEFAULT_SURFACES, DEFAULT_SPEEDS_KMH)
    return {"seed": 0, "rows": _compare_rows(CONTROLLERS, surfaces, speeds, ["estimated"])}


def _row(d: Mapping[str, Data], name: str, c: str, s: str, v: float, o: str = "estimated"
         ) -> dict[str, Any] | None:
    return d[name]["rows"].get(f"{c}|{s}|{v:g}|{o}")


def _surfaces_in(rows: Mapping[str, Any]) -> list[str]:
    seen: dict[str, None] = {}
    for k in rows:
        seen.setdefault(k.split("|")[1], None)
    return list(seen)


def table_compare(d: Mapping[str, Data]) -> str:
    out = []
    for s in _surfaces_in(d["compare"]["rows"]):
        cells = [s]
        for c in CONTROLLERS:
            hi, lo = _row(d, "compare", c, s, 100.0), _row(d, "compare", c, s, 50.0)
            cell = f"{f(hi and hi['efficiency'])} / {f(lo and lo['efficiency'])}"
            if c == "rule_based":
                cell += (f" (ε {f(hi and hi['adhesion_utilization'], 2)} / "
                         f"{f(lo and lo['adhesion_utilization'], 2)})")
            cells.append(cell)
        out.append(cells)
    return md_table(["surface, 100 / 50 km/h", *CONTROLLERS], out)


def table_compare_locks(d: Mapping[str, Data]) -> str:
    out = []
    for s in _surfaces_in(d["compare"]["rows"]):
        cells = [s]
        for c in CONTROLLERS:
            hi, lo = _row(d, "compare", c, s, 100.0), _row(d, "compare", c, s, 50.0)
            cells.append(f"{f(hi and hi['stopping_distance_m'], 1)} / "
                         f"{f(lo and lo['stopping_distance_m'], 1)}")
        hi, lo = _row(d, "compare", "oracle", s, 100.0), _row(d, "compare", "oracle", s, 50.0)
        cells.append(f"{f(hi and hi['ideal_distance_m'], 1)} / {f(lo and lo['ideal_distance_m'], 1)}")
        out.append(cells)
    return md_table(["stopping distance [m], 100 / 50 km/h", *CONTROLLERS, "d*"], out)


register(Experiment(
    name="compare", title="ABS controllers on the scenario suite",
    run=run_compare, tables={"efficiency": table_compare, "distance": table_compare_locks},
    command="tire-env compare --controllers full_brake rule_based pid_slip adaptive_slip oracle",
    description="The passenger car with estimated observations, one stop per scenario "
                "(seed 0). Efficiency = d*/d, d* the physical bound of this wheel; ε = "
                "adhesion utilisation (ECE R13-H style). The μ-jumps are at 20 m, or at 40 % "
                "of the first surface's ideal stop when that is shorter.",
    tolerances=[("*efficiency", 0.002), ("*adhesion_utilization", 0.005),
                ("*distance_m", 0.05), ("*_s", 0.005), ("*rmse*", 0.002), ("*", 1e-9)],
    figures=lambda d, root: [_compare_figure(d, root)]))


def _compare_figure(d: Mapping[str, Data], root: Path) -> Path:
    """The headline picture: efficiency of each controller per scenario from 100 km/h."""
    import numpy as np

    from tire_env._plotting import pyplot

    plt = pyplot()
    surfaces = _surfaces_in(d["compare"]["rows"])
    names = list(CONTROLLERS) + (["ppo"] if "ppo" in d else [])
    fig, ax = plt.subplots(figsize=(7.5, 3.0))
    w = 0.8 / len(names)
    x = np.arange(len(surfaces))
    for i, c in enumerate(names):
        src = "ppo" if c == "ppo" else "compare"
        vals = [(_row(d, src, c, s, 100.0) or {}).get("efficiency") or 0.0 for s in surfaces]
        ax.bar(x + (i - (len(names) - 1) / 2) * w, vals, w, label=c)
    ax.set_xticks(x, [s.replace("_asphalt", "").replace("cobblestone_", "cobble ")
                      for s in surfaces], fontsize=8)
    ax.set_ylim(0.5, 1.0)
    ax.set_ylabel("efficiency d*/d")
    ax.set_title("ABS stops from 100 km/h, estimated observations (tire-env report)",
                 fontsize=9)
    ax.legend(fontsize=7, ncol=3, loc="lower right")
    ax.grid(axis="y", alpha=0.3)
    out = root / "docs" / "assets" / "compare.png"
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=80, bbox_inches="tight")
    plt.close(fig)
    return out


# --- the shipped PPO policy ------------------------------------------------------------------------


def run_ppo(quick: bool) -> Data:
    from agents.evaluate import DEFAULT_SPEEDS_KMH, DEFAULT_SURFACES
    from agents.rl import DEFAULT_POLICY

    if quick:
        rows = _compare_rows(["ppo"], ["dry_asphalt"], [100.0], ["estimated"])
    else:
        rows = _compare_rows(["ppo"], DEFAULT_SURFACES, DEFAULT_SPEEDS_KMH,
                             ["estimated", "true"])
    return {"policy": DEFAULT_POLICY.name, "seed": 0, "rows": rows}


def table_ppo(d: Mapping[str, Data]) -> str:
    out = []
    for s in _surfaces_in(d["ppo"]["rows"]):
        for v in (100.0, 50.0):
            est, tru = _row(d, "ppo", "ppo", s, v), _row(d, "ppo", "ppo", s, v, "true")
            rb, orc = _row(d, "compare", "rule_based", s, v), _row(d, "compare", "oracle", s, v)
            if est is None:
                continue
            diff = None if tru is None else est["efficiency"] - tru["efficiency"]
            out.append([s, f"{v:g}", f(est["efficiency"]), f(tru and tru["efficiency"]),
                        "–" if diff is None else f"{diff:+.3f}",
                        f(rb and rb["efficiency"]), f(orc and orc["efficiency"]),
                        f"{est['stopping_distance_m']:.1f} / "
                        f"{f(rb and rb['stopping_distance_m'], 1)}"])
    return md_table(["surface", "v0 km/h", "ppo est.", "ppo true", "est. − true",
                     "rule_based (est.)", "oracle (est.)", "d ppo / rule_based [m]"], out)


register(Experiment(
    name="ppo", title="The shipped PPO policy on the default suite",
    run=run_ppo, tables={"table": table_ppo}, requires=("compare",),
    command="tire-env compare --controllers ppo rule_based oracle --observations estimated true",
    description="`agents/data/ppo_abs_estimated.zip`, trained on estimated observations; "
                "its action is the slip target of a PI slip loop (the slip action mode, "
                "docs/controllers-and-rl.md). \"ppo true\" is the same policy and loop fed "
                "the true states in place of the estimates (a perfect estimator). rule_based "
                "and oracle from the controller table above.",
    tolerances=[("*efficiency", 0.002), ("*adhesion_utilization", 0.005),
                ("*distance_m", 0.05), ("*_s", 0.005), ("*rmse*", 0.002), ("*", 1e-9)]))


# --- headline rows for the README ------------------------------------------------------------------

HEADLINE = ("dry_asphalt", "wet_asphalt", "snow", "dry_asphalt->ice")


def table_headline(d: Mapping[str, Data]) -> str:
    names = list(CONTROLLERS) + (["ppo"] if "ppo" in d else [])
    out = []
    for s in HEADLINE:
        cells = [s]
        for c in names:
            r = _row(d, "ppo" if c == "ppo" else "compare", c, s, 100.0)
            cells.append(f(r and r["efficiency"]))
        out.append(cells)
    return md_table(["efficiency from 100 km/h", *names], out)


def table_estimators_headline(d: Mapping[str, Data]) -> str:
    t = d["trailer"]["sets"]["validation"]
    rows = [["normal load from the contact patch (trailer, validation)",
             f"max {t['max_error_pct']:.2f} %, mean {t['mean_error_pct']:.2f} %",
             "`tire-env reproduce trailer`"]]
    for s, r in d["robot"]["surfaces"].items():
        rows.append([f"saturated μ̂, robot on {s.replace('_', ' ')}",
                     f"{r['mu_saturation_estimated']:.3f} vs {r['mu_saturation_true']:.3f} "
                     f"({r['mu_saturation_error_pct']:.2f} %)",
                     f"`tire-env reproduce robot --surface {s}`"])
    return md_table(["estimate", "error", "command"], rows)


register(Experiment(
    name="headline", title="Headline figures", run=None,
    tables={"controllers": table_headline, "estimators": table_estimators_headline},
    requires=("compare", "ppo", "trailer", "robot"), checked=False, page=None,
    description="The README's rows, from the experiments above."))


# --- the multibody world ------------------------------------------------------------------------------


def run_multibody(quick: bool) -> Data:
    mod = _script("multibody_estimates")
    surfaces = mod.SURFACES[:1] if quick else mod.SURFACES
    speeds = mod.SPEEDS_KMH[:1] if quick else mod.SPEEDS_KMH
    stops = {f"{w}|{s}|{v:g}": mod.stop_figures(w, s, v)
             for w in ("quasi_static", "multibody") for s in surfaces for v in speeds}
    loads = {}
    for kind in ("bump",) if quick else ("bump", "rough"):
        r = mod.load_tracking(kind)
        loads[kind] = {k: v for k, v in r.items() if k not in ("kind", "per_revolution")}
    return {"stops": stops, "loads": loads}


def table_multibody(d: Mapping[str, Data]) -> str:
    stops = d["multibody"]["stops"]
    out = []
    groups: dict[tuple[str, str], dict[str, Any]] = {}
    for key, r in stops.items():
        w, s, v = key.split("|")
        groups.setdefault((w, s), {})[v] = r
    for (w, s), by_v in groups.items():
        hi, lo = by_v.get("100"), by_v.get("50")

        def pair(k: str, digits: int = 3, hi: Any = hi, lo: Any = lo) -> str:
            return f"{f(hi and hi[k], digits)} / {f(lo and lo[k], digits)}"

        out.append([w.replace("_", "-"), s, pair("speed_error_max"),
                    pair("speed_error_max_pct_v0", 2),
                    f"{pair('mu_error_rms')}; {pair('mu_error_max')}",
                    pair("load_error_rms", 0)])
    return md_table(["world", "surface", "max speed error [m/s], 100 / 50 km/h", "% of v0",
                     "μ error RMS; max", "load error RMS [N]"], out)


def table_multibody_loads(d: Mapping[str, Data]) -> str:
    label = {"bump": "cosine bump 3 cm × 2 m", "rough": "ISO 8608 class B, 150 m"}
    out = []
    for kind, r in d["multibody"]["loads"].items():
        out.append([label.get(kind, kind), f"{r['revolutions']:.0f}",
                    f"{r['true_excursion_pct']:.1f}",
                    f"{r['rms_error']:.0f} ({r['rms_error_pct']:.1f} %)",
                    f"{r['max_error']:.0f} ({r['max_error_pct']:.1f} %)",
                    f"{r['rms_error_vs_patch_instant']:.0f} / "
                    f"{r['max_error_vs_patch_instant']:.0f}"])
    return md_table(["road (50 km/h, coasting)", "revolutions", "true load excursion %",
                     "RMS error vs revolution mean [N]", "max error [N]",
                     "RMS / max vs the load at the patch [N]"], out)


register(Experiment(
    name="multibody", title="Estimators on the multibody half car",
    run=run_multibody, tables={"stops": table_multibody, "loads": table_multibody_loads},
    command="python scripts/multibody_estimates.py",
    description="Oracle ABS stops (true slip at the true peak, so both worlds brake alike), "
                "`observation=\"both\"`, seed 0, default sensor noise: the largest |v̂ − v| and, "
                "while v > 1 m/s, the RMS and largest |μ̂ − μ| and the RMS load error. Then the "
                "half car coasting over a bump and a rough road: the load network's estimate "
                "per revolution against the true load averaged over that revolution and at the "
                "middle of the revolution window (when the sensor is in the patch).",
    tolerances=[("*speed_error_max", 0.002), ("*_pct*", 0.05), ("*mu_error*", 0.002),
                ("*load_error_rms", 2.0), ("*rms_error*", 2.0), ("*max_error*", 5.0),
                ("*static_load", 0.5), ("*true_revolution_mean_range*", 2.0),
                ("*steps", 0.0), ("*revolutions", 0.0), ("*", 1e-6)]))


# --- benchmarks (timings: published, never checked) ------------------------------------------------


def run_bench(quick: bool) -> Data:
    import os

    from agents import bench

    load_before = os.getloadavg()[0]
    out = bench.run(quick=quick, ppo=True)
    meta = out.pop("meta")
    meta.pop("ppo_hyperparams", None)
    meta["load_average"] = [load_before, os.getloadavg()[0]]  # 1-min, before and after
    return {"figures": out, "meta": meta}


BENCH_ROWS: tuple[tuple[str, str, Callable[[float], str]], ...] = (
    ("cartpole_single_steps_per_s", "CartPole-v1, single env (reference)", lambda x: f"{x / 1e3:.1f} k/s"),
    ("cartpole_vector_1024_steps_per_s", "CartPole-v1, Gymnasium vector N = 1024 (reference)",
     lambda x: f"{x / 1e3:.0f} k/s"),
    ("single_estimated_steps_per_s", "ABS-v0, estimated observations", lambda x: f"{x / 1e3:.2f} k/s"),
    ("single_true_steps_per_s", "ABS-v0, true observations", lambda x: f"{x / 1e3:.1f} k/s"),
    ("vector_64_estimated_steps_per_s", "native vector env N = 64, estimated",
     lambda x: f"{x / 1e3:.1f} k/s"),
    ("vector_1024_estimated_steps_per_s", "native vector env N = 1024, estimated",
     lambda x: f"{x / 1e3:.1f} k/s"),
    ("vector_4096_estimated_steps_per_s", "native vector env N = 4096, estimated",
     lambda x: f"{x / 1e3:.1f} k/s"),
    ("vector_4096_true_steps_per_s", "native vector env N = 4096, true",
     lambda x: f"{x / 1e3:.0f} k/s"),
    ("physics_ceiling_4096_steps_per_s", "physics-only ceiling, N = 4096",
     lambda x: f"{x / 1e6:.2f} M/s"),
    ("vector_4096_estimated_vs_physics_ceiling", "N = 4096 estimated / ceiling",
     lambda x: f"{x:.3f}"),
    ("sensor_kernel_us_per_wheel_step", "in-tire sensor kernel, per wheel-step (one thread)",
     lambda x: f"{x:.2f} µs"),
    ("sensor_normals_per_wheel_step", "standard normals per wheel-step", lambda x: f"{x:.0f}"),
    ("sensor_ns_per_normal", "one standard normal (numpy generator)", lambda x: f"{x:.1f} ns"),
    ("sensor_ceiling_steps_per_s", "sensor-only ceiling (kernel + normals, all threads)",
     lambda x: f"{x / 1e3:.0f} k/s"),
    ("ppo_single_steps_per_s", "PPO training, single env", lambda x: f"{x / 1e3:.2f} k/s"),
    ("ppo_vector_64_steps_per_s", "PPO training, native N = 64", lambda x: f"{x / 1e3:.1f} k/s"),
    ("ppo_vector_256_steps_per_s", "PPO training, native N = 256", lambda x: f"{x / 1e3:.1f} k/s"),
    ("peak_memory_mb_4096", "peak memory, N = 4096 estimated", lambda x: f"{x:.0f} MB"),
    ("first_step_cold_s", "import + first step, cold (empty numba cache: compiles)",
     lambda x: f"{x:.1f} s"),
    ("first_step_warm_s", "import + first step, warm (cached kernels)", lambda x: f"{x:.1f} s"),
)


def table_bench(d: Mapping[str, Data]) -> str:
    from agents.bench import GOALS

    fig = d["bench"]["figures"]
    goals = {k: (op, g) for k, op, g in GOALS}
    out = []
    for key, label, fmt in BENCH_ROWS:
        if key not in fig or fig[key] is None:
            continue
        goal = ""
        if key in goals:
            op, g = goals[key]
            met = fig[key] >= g if op == ">=" else fig[key] <= g
            goal = f"{op} {g:g} — {'met' if met else '**short**'}"
        ratio = fig.get(key.replace("_steps_per_s", "_vs_cartpole"))
        rel = f"{ratio:.3f}" if ratio is not None and key.endswith("_steps_per_s") else ""
        out.append([label, fmt(fig[key]), rel, goal])
    m = d["bench"]["meta"]
    load = m.get("load_average") or [None, None]
    cpus = m.get("cpus") or 1
    busy = (f", load average {load[0]:.1f} before and {load[1]:.1f} after"
            if None not in load else "")
    text = (md_table(["figure", "measured", "× CartPole of the same run", "goal"], out)
            + f"\n(Python {m.get('python')}, {m.get('machine')}, {cpus} CPUs"
              f"{busy}; {m.get('wall_time_s', 0):.0f} s.)\n")
    if None not in load and min(load) > 1.5 * cpus:
        text += ("\n**This run shared the machine with other jobs** (load average above "
                 "the CPU count): every absolute figure is far below what an idle machine "
                 "gives; the ratios to CartPole, measured in the same minutes, are what "
                 "carries over.\n")
    return text


register(Experiment(
    name="bench", title="Benchmarks", run=run_bench, tables={"figures": table_bench},
    checked=False, page=None, command="tire-env bench --json bench.json",
    tolerances=[("*", None)]))


# --- traction launches ------------------------------------------------------------------------

TRACTION_QUICK = (("snow", "wet_asphalt"), (0.0,), ("tcs", "oracle"))
TRACTION_FIELDS = ("efficiency", "launch_time_s", "ideal_time_s", "beyond_peak_time_s",
                   "max_beyond_peak_s", "contact_energy_kj")


def run_traction(quick: bool) -> Data:
    from agents.evaluate import get_suite
    from agents.rl import default_policy

    suite = get_suite("traction")
    names = list(suite.controllers) + (["ppo"] if default_policy(suite.env_id).is_file()
                                       else [])
    surfaces, speeds, run = TRACTION_QUICK if quick else (suite.surfaces, suite.speeds_kmh,
                                                          names)
    rows = _compare_rows(run, surfaces, speeds, ["estimated"], TRACTION_FIELDS,
                         task="traction")
    return {"seed": 0, "controllers": list(names), "rows": rows}  # the table's columns


def table_traction(d: Mapping[str, Data]) -> str:
    data = d["traction"]
    names = data["controllers"]
    keys: dict[tuple[str, str], None] = {}
    for k in data["rows"]:
        _, s, v, _ = k.split("|")
        keys.setdefault((s, v), None)
    out = []
    for s, v in keys:
        cells = [f"{s} from {v} km/h"]
        for c in names:
            r = data["rows"].get(f"{c}|{s}|{v}|estimated")
            cells.append("–" if r is None else
                         f"{f(r['efficiency'])} ({f(r['beyond_peak_time_s'], 2)} s)")
        out.append(cells)
    return md_table(["launch to 15 m/s", *names], out)


register(Experiment(
    name="traction", title="Traction controllers on the launch suite",
    run=run_traction, tables={"efficiency": table_traction},
    command="tire-env compare --task traction",
    description="The passenger car launching to 15 m/s with estimated observations, one "
                "launch per scenario (seed 0). Efficiency = T*/T, T* the ideal launch of "
                "this wheel and its motor (docs/traction.md); in brackets the time beyond "
                "the peak slip. full_brake is full throttle, rule_based the TCS; a launch "
                "cut by the 60 s limit has efficiency 0.",
    tolerances=[("*efficiency", 0.002), ("*_s", 0.02), ("*_kj", 0.5), ("*", 1e-9)]))


# --- the soak (a reliability run: published, never checked) -----------------------------------

SOAK_STEPS = 1_000_000
SOAK_WORKERS = 2


def run_soak(quick: bool) -> Data:
    """``scripts/soak.py`` in a subprocess (its workers are spawned processes, which need
    the script as their main module), 10⁶ steps on two workers (quick: 2·10⁴)."""
    import json
    import os
    import subprocess
    import sys
    import tempfile

    steps = 20_000 if quick else SOAK_STEPS
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "soak.json"
        cmd = [sys.executable, str(ROOT / "scripts" / "soak.py"), "--steps", str(steps),
               "--workers", str(SOAK_WORKERS), "--report", str(steps // SOAK_WORKERS // 5),
               "--json", str(out)]
        subprocess.run(cmd, cwd=ROOT, check=False)  # exit code 1: violations, published
        if not out.is_file():
            raise RuntimeError(f"{' '.join(cmd)} wrote no summary (see its output above)")
        s = json.loads(out.read_text())
    keep = ("steps", "episodes", "workers", "wall_seconds", "wall_seconds_per_1e5_steps",
            "seconds_per_1e5_steps_per_worker", "steps_by_kind", "vector_env",
            "violation_count", "violation_counts", "rss_mb", "rss_growth_mb", "peak_rss_mb")
    data = {k: s[k] for k in keep}
    data["violations"] = [{k: v[k] for k in ("broken", "replay", "scenario")}
                          for v in s["violations"][:20]]
    data["load_average"] = [load_before, os.getloadavg()[0]]
    data["cpus"] = os.cpu_count()
    return data


def table_soak(d: Mapping[str, Data]) -> str:
    s = d["soak"]
    kinds = s["steps_by_kind"]
    total = max(sum(kinds.values()), 1)
    share = " / ".join(f"{100 * kinds[k] / total:.0f} %" for k in
                       ("single_quasi_static", "single_multibody", "vector"))
    rss = "; ".join(", ".join(f"{x:.0f}" for x in w) for w in s["rss_mb"])
    growth = ", ".join(f"{g:+.1f}" for g in s["rss_growth_mb"])
    load = s.get("load_average") or [None, None]
    rows = [
        ["control steps", f"{s['steps']:,}".replace(",", " ")],
        ["episodes", s["episodes"]],
        ["worker processes", f"{s['workers']} (on {s.get('cpus', '?')} CPUs"
         + (f", load average {load[0]:.1f} before, {load[1]:.1f} after)"
            if None not in load else ")")],
        ["wall time", f"{s['wall_seconds']:.0f} s ({s['wall_seconds_per_1e5_steps']:.0f} s "
         f"per 10⁵ steps; {s['seconds_per_1e5_steps_per_worker']:.0f} s per 10⁵ in one "
         "process)"],
        ["steps: quasi-static / multibody / native vector env", share],
        ["**invariant violations**", f"**{s['violation_count']}**"
         + (f" {s['violation_counts']}" if s["violation_count"] else "")],
        ["RSS per worker at each checkpoint [MB]", rss],
        ["RSS growth, first to last checkpoint [MB]", growth],
        ["peak RSS per worker [MB]", ", ".join(f"{x:.0f}" for x in s["peak_rss_mb"])],
    ]
    text = md_table(["soak", "measured"], rows)
    for v in s["violations"][:10]:
        text += f"\n- `{v['broken']}` — `{v['replay']}` ({v['scenario']})"
    return text + ("\n" if s["violations"] else "")


register(Experiment(
    name="soak", title="Soak", run=run_soak, tables={"table": table_soak},
    command="python scripts/soak.py --steps 1000000 --workers 2 --json soak.json",
    checked=False, page=None, tolerances=[("*", None)],
    description="Randomised episodes over both worlds, every preset, controller and "
                "random drivers, faults, GNSS and road profiles, every invariant checked "
                "at every step (docs/reliability.md, Soak)."))


# --- the in-tire load estimate in the envs -----------------------------------------------------

SENSING_SEEDS = 4


def run_sensing(quick: bool) -> Data:
    mod = _script("sensing_figures")
    rates = (1000.0,) if quick else mod.RATES
    seeds = range(1 if quick else SENSING_SEEDS)
    out: Data = {"sensor_realism": "paper", "rates": {}, "abs_stop": {}}
    for rate in rates:
        runs = [mod.steady_run(rate, s) for s in seeds]
        errs = [100.0 * r["error"] for r in runs]
        # per seed only: the quick run's numbers must be a subset of the full run's
        out["rates"][f"{rate:g}"] = {
            "network_rate_hz": mod.family_rate(rate),
            "errors_pct": {f"seed{s}": e for s, e in zip(seeds, errs, strict=True)},
            "from_the_tire": {f"seed{s}": int(r["valid"]) for s, r in
                              zip(seeds, runs, strict=True)}}
    for s in seeds:
        out["abs_stop"][f"seed{s}"] = mod.abs_stop(s)
    return out


def table_sensing_rates(d: Mapping[str, Data]) -> str:
    rows = []
    for rate, r in d["sensing"]["rates"].items():
        errs = list(r["errors_pct"].values())
        n, tire = len(errs), sum(r["from_the_tire"].values())
        src = ("tire" if tire == n else "prior (flagged not valid)" if tire == 0 else
               f"tire in {tire} of {n}")
        rows.append([rate, f"{r['network_rate_hz']:g}", src,
                     f(max(abs(e) for e in errs), 2), " ".join(f"{e:+.2f}" for e in errs)])
    return md_table(["sample rate [Hz]", "network [Hz]", "load from", "largest error, magnitude %",
                     "error % per seed"], rows)


def table_sensing_abs(d: Mapping[str, Data]) -> str:
    rows = []
    for seed, r in d["sensing"]["abs_stop"].items():
        rows.append([seed.removeprefix("seed"), f"{r['first_revolution_step']} of {r['steps']}",
                     f"{100 * r['coverage_after_first']:.0f} %", f(r["median_error_pct"], 2),
                     f(r["p90_error_pct"], 2), f(r["largest_speed_change"], 2)])
    return md_table(["seed", "first revolution (control step)",
                     "steps with a tire load after it", "median error %", "p90 error %",
                     "largest speed change of a revolution used"], rows)


register(Experiment(
    name="sensing", title="Intelligent tire: the load estimate in the envs",
    run=run_sensing, tables={"rates": table_sensing_rates, "abs_stop": table_sensing_abs},
    command="python scripts/sensing_figures.py --json sensing.json",
    description="The `\"paper\"` sensor. Sample rates: the passenger car rolling freely at "
                "50 km/h for 1.5 s (control at 50 Hz for 250 Hz, else 100 Hz), the load "
                "estimate at the end against the true load, with the shipped family's "
                "network nearest in log-rate. ABS stops: pid_slip from 50 km/h on dry "
                "asphalt, estimated observations; the load error over the control steps "
                "after the first revolution.",
    tolerances=[("*_pct*", 0.01), ("*coverage*", 1e-6), ("*speed_change", 1e-4),
                ("*", 0.0)]))


# --- sensor faults: detection and the estimates around them -----------------------------------

FAULT_LABELS = {
    "none": "none (baseline)",
    "dropout_tire": "dropout, tire_accel",
    "dropout_chassis": "dropout, chassis_accel (all samples)",
    "dropout_chassis_30pct": "dropout, chassis_accel (30 % of samples)",
    "dropout_encoder": "dropout, encoder",
    "dropout_torque": "dropout, torque",
    "saturation_tire": "saturation, tire_accel",
    "saturation_chassis": "saturation, chassis_accel",
    "encoder_stuck": "encoder_stuck",
    "missing_counts": "missing_counts",
    "bias_step_+1": "bias_step +1 m/s²",
    "bias_step_-0.5": "bias_step −0.5 m/s²",
    "bias_step_+3": "bias_step +3 m/s²",
    "delay_encoder": "delay, encoder 10 samples",
    "delay_chassis": "delay, chassis_accel 20 samples",
    "delay_all": "delay, all 5 samples",
}
"""Row labels of the fault table, by the case names of ``scripts/fault_figures.py``."""

_QUICK_FAULTS = ("none", "dropout_encoder", "bias_step_+1")


def _finite(x: float) -> float | None:
    return None if x != x else float(x)  # NaN (not measured) as JSON null


def run_faults(quick: bool) -> Data:
    mod = _script("fault_figures")
    seeds = (7,) if quick else (7, 8, 9)
    names = _QUICK_FAULTS if quick else tuple(mod.CASES)
    out: Data = {"sensor_realism": "paper", "cases": {}}
    for name in names:
        spec, expected = mod.CASES[name]
        runs = {}
        for run in mod.RUNS:
            for s in seeds:
                r = mod.one_stop(spec, expected, run, s)
                runs[f"{run[0]}|{run[1]}|seed{s}"] = {
                    "latency_ms": _finite(1000.0 * r["latency_s"]),
                    "speed_after_pct": _finite(r["speed_after_pct"]),
                    "mu_after": _finite(r["mu_after"]),
                    "mu_during": _finite(r["mu_during"]) if spec else None}  # no fault: none
        out["cases"][name] = {"flag": expected, "runs": runs}
    return out


def table_faults(d: Mapping[str, Data]) -> str:
    rows = []
    for name, c in d["faults"]["cases"].items():
        runs = list(c["runs"].values())

        def worst(key: str, runs: list = runs) -> float | None:
            vals = [r[key] for r in runs if r[key] is not None]
            return max(vals) if vals else None

        lat = [r["latency_ms"] for r in runs]
        if c["flag"] is None:
            flag, latency = "– (not timed)", "–"
        else:
            found = [x for x in lat if x is not None]
            flag = f"`{c['flag']}`" + ("" if len(found) == len(lat) else
                                        f" (in {len(found)} of {len(lat)} runs)")
            latency = f"{max(found):.0f} ms" if found else "not detected"
        rows.append([FAULT_LABELS.get(name, name), flag, latency,
                     f(worst("speed_after_pct"), 1) + " %", f(worst("mu_after")),
                     f(worst("mu_during"), 2)])
    return md_table(["fault (`kind`, parameters)", "flagged as", "latency (worst)",
                     "speed error after (worst)", "μ error after (worst)",
                     "μ error during (worst)"], rows)


register(Experiment(
    name="faults", title="Sensor faults: detection and the estimates around them",
    run=run_faults, tables={"table": table_faults},
    command="python scripts/fault_figures.py --json faults.json",
    description="The passenger car from 25 m/s on the `\"paper\"` sensor: a pid_slip stop "
                "on dry asphalt with the fault at 0.4–1.0 s and a rule_based stop on snow "
                "with it at 1.0–2.0 s, seeds 7–9 (the cases of `tests/test_reliability.py`). "
                "The latency runs from the fault's start to the first step whose "
                "`info[\"estimated\"][\"faults\"]` names the flag; the speed (relative) and "
                "μ (absolute) errors are the largest from 0.5 s after the fault cleared until "
                "3 m/s, and the largest μ error while it is on. Each column is the worst of "
                "the six runs.",
    tolerances=[("*latency_ms", 1e-6), ("*_pct", 0.01), ("*mu_*", 1e-3), ("*", 0.0)]))
