"""The emulated trailer campaign, the headline figures, the shipped weights, the commands."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.cmd_trailer import build_parser, main
from estimators.load_net import load_shipped
from tire_env.calibration import (
    DEFAULT_SEED,
    MPH,
    CampaignSettings,
    TestCondition,
    retrain_load,
    run_campaign,
    run_study,
    simulate_run,
    tire_fingerprint,
)
from tire_env.calibration import test_matrix as matrix_of
from tire_env.params import get_vehicle

# 12 revolutions: on the MF-Swift patch only about a third of the 15 mph / 2 kN
# revolutions are found, and a test needs a quarter of them valid
TINY = CampaignSettings(revolutions=12, settle_revolutions=1)


def test_the_trailer_matrix_is_table_1():
    train = matrix_of("trailer", "train")
    assert {(c.load, round(c.speed / MPH)) for c in train} == {
        (f, s) for f in (2000.0, 3000.0, 4000.0) for s in (15, 25, 35)}
    gen = matrix_of("trailer", "generalization")
    assert len(gen) == 16
    assert not {(c.load, c.speed) for c in gen} & {(c.load, c.speed) for c in train}
    assert {c.load for c in gen} == {2000.0, 2500.0, 3000.0, 3500.0, 4000.0}
    car = matrix_of("passenger_car", "train")
    speeds = sorted({c.speed for c in car})
    assert speeds[0] <= 4.0 and speeds[-1] >= 30.0  # 4-30 m/s (tire_env.calibration)
    robot = matrix_of("robot", "train")
    assert max(c.speed for c in robot) == 2.0
    with pytest.raises(ValueError, match="kind"):
        matrix_of("trailer", "test")


def test_campaigns_are_deterministic_and_independently_seeded():
    conds = [TestCondition(3000.0, 25 * MPH), TestCondition(2000.0, 35 * MPH)]
    a = run_campaign("trailer", "train", settings=TINY, conditions=conds).revolutions()
    b = run_campaign("trailer", "train", settings=TINY, conditions=conds).revolutions()
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    other = run_campaign("trailer", "train", settings=TINY, conditions=conds, seed=1)
    assert not np.array_equal(a["length"], other.revolutions()["length"])
    val = run_campaign("trailer", "validation", settings=TINY, conditions=conds)
    for c, v in zip(conds, val.conditions, strict=True):
        assert v != c  # the paper: validation points are not exactly equal
        assert abs(v.load / c.load - 1.0) <= 0.03 and abs(v.speed / c.speed - 1.0) <= 0.03
    assert not np.array_equal(a["length"], val.revolutions()["length"])


def test_the_sensor_sees_the_load_the_physics_has():
    camp = run_campaign("trailer", "train", settings=TINY,
                        conditions=[TestCondition(3000.0, 25 * MPH)])
    rv = camp.revolutions()
    # the load fluctuates around the set load, and the contact length follows it
    assert 0.0 < np.std(rv["load"]) / 3000.0 < 0.05
    assert np.corrcoef(rv["load"], rv["true_length"])[0, 1] > 0.9


@pytest.fixture(scope="module")
def reduced_study():
    """The shipped study: trailer, 1 kHz, seed 2016, the default campaign."""
    return run_study("trailer", sample_rate_hz=1000.0, seed=DEFAULT_SEED)


def test_headline_figures_on_a_reduced_campaign(reduced_study):
    """The project's goals at 1 kHz on the "paper" sensor (issue goals: validation max
    <= 3 %, generalization max <= 5 %; the paper: < 4 % training, < 9 % validation)."""
    s = reduced_study.scores
    assert reduced_study.campaigns["train"].realism == "paper"
    assert s["train"]["max_error_pct"] <= 3.0
    assert s["validation"]["max_error_pct"] <= 3.0
    assert s["generalization"]["max_error_pct"] <= 5.0
    # per revolution (reported as p95; the paper gives no per-revolution figure)
    assert s["validation"]["revolution_p95_error_pct"] <= 8.0
    for sc in s.values():
        assert sc["valid_fraction"] > 0.88
        assert all(sc["test_in_range"])


def test_the_papers_algorithm_lands_in_the_papers_band(reduced_study):
    """The calibration of the "paper" sensor (tire_env.sensors.realism): the paper's own
    algorithm — peak picking at the sample, no refinement, 1 kHz, its network fitted to
    the per-revolution points (calibration.PAPER_TRAINING) — on the emulated Table 1
    campaign errs as the paper's did: training max about 2–4 %, validation max about
    5–9 % (fixed seed 2016; measured 3.9 % and 4.6 % with the in-patch vibration density
    0.07 m/s²/√Hz: these maxima over nine tests move by a few points with the density, not
    monotonically, 0.05-0.2 giving 1.0-8.5 % training and 2.8-9.6 % validation)."""
    su = reduced_study.scores_unrefined
    assert 2.0 <= su["train"]["max_error_pct"] <= 5.0, su["train"]["max_error_pct"]
    assert 4.5 <= su["validation"]["max_error_pct"] <= 9.0, su["validation"]["max_error_pct"]
    # and the error sources cost the project's estimator too: on the ideal sensor its
    # validation error is smaller
    ideal = run_study("trailer", sample_rate_hz=1000.0, seed=DEFAULT_SEED, realism="ideal",
                      kinds=("train", "validation"))
    assert ideal.scores["validation"]["max_error_pct"] < reduced_study.scores[
        "validation"]["max_error_pct"]


def test_the_project_beats_the_papers_algorithm_on_the_same_sensor(reduced_study):
    """Sub-sample timing, the revolutions' median and a smoother net against peak picking
    at the sample, the mean and the per-revolution fit of the paper."""
    s, su = reduced_study.scores, reduced_study.scores_unrefined
    assert su["validation"]["revolution_p95_error_pct"] > s["validation"][
        "revolution_p95_error_pct"]
    assert su["validation"]["max_error_pct"] > 2.0 * s["validation"]["max_error_pct"]
    assert su["generalization"]["max_error_pct"] > s["generalization"]["max_error_pct"]


def test_the_grade_tilts_gravity_but_not_the_length_parameter():
    """Uphill and downhill the sensor's gravity is tilted by ±β; the estimator's gravity
    model removes it, so without noise both directions give the same length (the
    campaign still averages them, as the paper does)."""
    quiet = CampaignSettings(revolutions=8, grade=0.05, load_fluctuation=0.0,
                             speed_fluctuation=0.0, speed_noise=0.0)
    lengths, circ = [], []
    for d in (1, -1):
        rec = simulate_run("trailer", TestCondition(3000.0, 25 * MPH), d, sample_rate_hz=1000.0,
                           rng=np.random.default_rng(0), settings=quiet, keep_samples=True,
                           realism="ideal")
        lengths.append(np.mean(rec.length))
        circ.append(rec.samples[0].circumferential)
    assert not np.array_equal(circ[0], circ[1])
    assert abs(lengths[0] / lengths[1] - 1.0) < 5e-4


def _reference_test_errors(net, camp) -> np.ndarray:
    """The headline errors recomputed here, not by calibration.score: per test, the median
    of each direction's valid lengths and the mean of its speeds, both directions averaged;
    the network at that point against the runs' mean load."""
    errs = []
    for i in range(len(camp.conditions)):
        runs = [r for r in camp.runs if r.test == i]
        assert len(runs) == 2
        if any(r.valid.sum() < 0.25 * len(r.valid) for r in runs):
            continue
        length = np.mean([np.median(r.length[r.valid]) for r in runs])
        speed = np.mean([np.mean(r.speed[r.valid]) for r in runs])
        load = np.mean([r.mean_load for r in runs])
        errs.append(100.0 * (net.predict_one(length, speed)[0] / load - 1.0))
    return np.array(errs)


def test_shipped_trailer_weights_meet_the_goals_recomputed():
    net = load_shipped("trailer", 1000.0,
                       tire_fingerprint=tire_fingerprint(get_vehicle("trailer").tire))
    assert net.metadata["campaign_seed"] == DEFAULT_SEED
    assert net.metadata["sensor_realism"] == "paper"
    figures = net.metadata["figures_pct"]
    for kind, goal in (("train", 3.0), ("validation", 3.0), ("generalization", 5.0)):
        camp = run_campaign("trailer", kind, seed=DEFAULT_SEED)
        errs = _reference_test_errors(net, camp)
        assert len(errs) == len(camp.conditions)
        assert np.max(np.abs(errs)) <= goal, kind
        # the figures stored with the weights are these
        assert np.max(np.abs(errs)) == pytest.approx(figures[f"{kind}_max"], rel=1e-6)


def test_retraining_is_deterministic(tmp_path):
    _, _, p1 = retrain_load("trailer", settings=TINY, out=tmp_path / "a.npz")
    _, _, p2 = retrain_load("trailer", settings=TINY, out=tmp_path / "b.npz")
    assert p1.read_bytes() == p2.read_bytes()


# --- the commands ------------------------------------------------------------------------


@pytest.mark.parametrize("argv,flag", [
    (["reproduce", "trailer", "--sample-rate", "100"], "--sample-rate"),
    (["reproduce", "trailer", "--sample-rate", "fast"], "--sample-rate"),
    (["reproduce", "trailer", "--seed", "-1"], "--seed"),
    (["reproduce", "trailer", "--revolutions", "0"], "--revolutions"),
    (["retrain-load", "--vehicle", "bus"], "--vehicle"),
    (["retrain-load", "--sample-rate", "30000"], "--sample-rate"),
    (["retrain-load", "--out", "weights.txt"], "--out"),
    (["estimate-load", "no/such/file.csv"], "CSV"),
])
def test_bad_flags_exit_2_with_one_line_naming_them(argv, flag, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert flag in err[-1] and "Traceback" not in "\n".join(err)


def test_register_adds_the_commands_to_a_given_parser():
    parser = build_parser()
    args = parser.parse_args(["reproduce", "trailer", "--sample-rate", "2000", "--seed", "4"])
    assert args.sample_rate == 2000.0 and args.seed == 4 and callable(args.func)
    args = parser.parse_args(["retrain-load", "--vehicle", "robot"])
    assert args.vehicle == "robot" and callable(args.func)


def test_reproduce_trailer_writes_the_json(tmp_path, capsys):
    out = tmp_path / "report.json"
    assert main(["reproduce", "trailer", "--revolutions", "12", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    for key in ("train_max_error_pct", "train_mean_error_pct", "validation_max_error_pct",
                "validation_mean_error_pct", "generalization_max_error_pct", "sample_rate_hz",
                "no_refinement_validation_max_error_pct"):
        assert isinstance(report[key], float), key
    assert report["sample_rate_hz"] == 1000.0
    assert report["sensor_realism"] == "paper"
    assert report["tpms"] is False and report["radial_axis"] is False
    assert "validation" in capsys.readouterr().out
    args = build_parser().parse_args(["reproduce", "trailer", "--tpms", "--radial-axis"])
    assert args.tpms and args.radial_axis


def test_ten_kilohertz_validation_is_within_two_percent():
    """The goal at 10 kHz is 1.5 %; with the length and the speed alone the project's
    estimator reaches 1.84 % on the "paper" sensor (measured, seed 2016). What is left is
    mostly the pressure's drift from run to run, which the two inputs cannot tell from a
    load change: without it (pressure_std, temperature_std and warmup_rate 0) the same
    study gives 1.03 %, without the in-patch vibration 2.20 %."""
    study = run_study("trailer", sample_rate_hz=10000.0, unrefined=False,
                      kinds=("train", "validation"))
    assert study.scores["validation"]["max_error_pct"] <= 2.0


def test_the_tpms_input_meets_the_ten_kilohertz_goal():
    """With the TPMS pressure as its third input (trained on the matrix at 0.9/1.0/1.1 ×
    the nominal pressure), the network meets the 10 kHz goal: validation max <= 1.5 %
    (measured 1.25 % at seed 2016), generalization max <= 5 % (2.26 %)."""
    study = run_study("trailer", sample_rate_hz=10000.0, unrefined=False, tpms=True)
    assert study.network.n_inputs == 3
    assert study.network.metadata["tpms"]["resolution_pa"] == 2500.0
    s = study.scores
    assert s["validation"]["max_error_pct"] <= 1.5, s["validation"]["max_error_pct"]
    assert s["generalization"]["max_error_pct"] <= 5.0, s["generalization"]["max_error_pct"]
    for sc in s.values():  # the pressures it is asked about lie inside its training range
        assert sc["revolution_in_range_fraction"] > 0.95


def test_the_tpms_reads_the_runs_pressure_with_its_offset_and_resolution():
    """Each run's reading is its set pressure drifted by the gas temperature (realism), plus
    the tire's sensor offset (the same in every run and campaign of a seed), in 2.5 kPa
    counts; on the ideal sensor it is the nominal pressure plus the offset."""
    from tire_env.sensors.tpms import RESOLUTION, draw_offset, read_pressure

    conds = [TestCondition(f, 25 * MPH) for f in (2000.0, 3000.0, 4000.0)]
    ideal = run_campaign("trailer", "train", settings=TINY, conditions=conds, realism="ideal")
    paper = run_campaign("trailer", "train", settings=TINY, conditions=conds)
    other = run_campaign("trailer", "validation", settings=TINY, conditions=conds)
    nominal = ideal.tire.inflation_pressure
    readings = [r.tpms for c in (ideal, paper, other) for r in c.runs]
    assert all(x % RESOLUTION == 0.0 for x in readings)
    # the ideal sensor's runs all read the nominal pressure through the same offset
    assert len({r.tpms for r in ideal.runs}) == 1
    offset = ideal.runs[0].tpms - nominal
    assert abs(offset) <= 10e3 + RESOLUTION  # within the accuracy
    # the "paper" sensor's set pressure and gas temperature differ from run to run
    # (realism: 1 % and 2 K, together ~1.3 % of 2.4 bar): the readings follow them
    drifted = [r.tpms for r in paper.runs + other.runs]
    assert len(set(drifted)) > 1
    assert all(abs(x - nominal - offset) <= 0.06 * nominal for x in drifted)
    rv = paper.revolutions()
    assert np.array_equal(np.unique(rv["tpms"]), np.unique([r.tpms for r in paper.runs]))
    pts = paper.test_points()
    assert pts["pressure"][0] == np.mean([r.tpms for r in paper.runs if r.test == 0])
    # the sensor model itself
    assert read_pressure(231_249.0) == 230_000.0 and read_pressure(231_250.0) == 232_500.0
    assert read_pressure(230_000.0, offset=1300.0) == 232_500.0
    offsets = [draw_offset(np.random.default_rng(i)) for i in range(2000)]
    assert np.std(offsets) == pytest.approx(10e3 / 3.0, rel=0.05)
    with pytest.raises(ValueError, match="resolution"):
        read_pressure(2e5, resolution=0.0)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["trailer", "passenger_car", "robot"])
def test_shipped_weights_regenerate_byte_for_byte(name, tmp_path, request):
    if "slow" not in (request.config.getoption("markexpr") or ""):
        pytest.skip("slow (40 s for the three presets): run with -m slow")
    from estimators.load_net import shipped_path

    _, _, path = retrain_load(name, out=tmp_path / "w.npz")
    assert path.read_bytes() == shipped_path(name, 1000.0).read_bytes()


def test_the_axis_tilt_is_read_from_the_radial_axis():
    """axis_tilt recovers sin τ of a tilted circumferential axis from a run's two axes (the
    installation's tilt set, 1°), and is 0 for an untilted one within the noise."""
    import math

    from estimators.contact_patch import axis_tilt

    for tilt in (math.radians(1.0), math.radians(-0.5), 0.0):
        rec = simulate_run("trailer", TestCondition(2000.0, 15 * MPH), 1, sample_rate_hz=1000.0,
                           rng=np.random.default_rng(5), keep_samples=True,
                           installation=(tilt, 0.3))
        smp = rec.samples[0]
        got = axis_tilt(smp.circumferential, smp.radial, smp.encoder_angle)
        assert got == pytest.approx(math.sin(tilt), abs=0.1 * math.radians(1.0)), tilt
    assert axis_tilt(np.zeros(4), np.zeros(4), np.zeros(4)) == 0.0  # too few samples


def test_the_radial_axis_removes_a_tilted_sensors_failure():
    """Seed 2019 installs the sensor 1.01° tilted: with the circumferential axis alone,
    fewer than three in four validation revolutions pass and the 2 kN tests err by ~48 %
    (1 kHz); with the radial axis read as well, every revolution passes and the
    validation max is within the 1 kHz goal (3 %)."""
    study = run_study("trailer", sample_rate_hz=1000.0, seed=2019, unrefined=False,
                      kinds=("train", "validation"), radial_axis=True)
    s = study.scores["validation"]
    assert s["valid_fraction"] > 0.95
    assert s["max_error_pct"] <= 3.0, s["max_error_pct"]
