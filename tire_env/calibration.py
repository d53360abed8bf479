"""The emulated trailer campaign that trains and scores the load network.

The paper's test matrix (Khaleghian et al. 2016, Table 1): 15/25/35 mph × 2000/3000/4000 N
on the quarter-car trailer, the load held by an air spring (with a small fluctuation,
Fig. 8), each test run in both directions on a slightly graded road and the two runs
averaged to cancel the grade. Here each run is emulated end to end:

* the towed wheel rolls freely, ω = V/R_e(Fz, V), at a speed with a slow cruise
  fluctuation, under the set load plus the air spring's fluctuation (both
  Ornstein–Uhlenbeck processes); the contact half-length and R_e are the tire model's
  (``physics.tire``), so the sensor sees the load the physics has;
* the in-tire accelerometer and the encoder (``sensors``) sample it, gravity tilted by
  the road grade (uphill one way, downhill the other), and a VBOX-like speed sensor
  gives V (20 Hz, 0.03 m/s noise, held between fixes). The estimator's gravity model
  removes the tilt, so noise-free the two directions give the same length to < 0.05 %;
  the averaging is kept, as the paper's protocol, and halves the run-to-run noise;
* ``estimators.contact_patch`` turns the samples into one length parameter per
  revolution — located and segmented from the data alone, no ground truth used.

A *training* campaign trains the network (per-revolution points: length parameter and
speed → the force-hub load over that passage); an independently seeded *validation*
campaign, whose set conditions differ slightly from the training ones (the paper:
"validation data points are not exactly equal"), and a *generalization* set at unseen
conditions score it. The headline error of a test is the paper's: the network's load
at the test's averaged length and speed (both directions) against the test's average
load; per-revolution errors are reported as well.

The other presets get the same campaign scaled to them: loads ×0.6 to ×1.4 of the
nominal load in five levels and speeds over what the vehicle does (car 4–30 m/s in
six, robot 1–2 m/s in five: below these gravity outweighs the patch in the signal); the generalization set is the finer grid between them.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from estimators.contact_patch import PatchConfig, estimate_contact_patch
from estimators.load_net import LoadNetwork, cached_path, train_load_network
from tire_env._validation import check_choice, check_real
from tire_env.params import TireParams, VehicleParams, get_vehicle
from tire_env.physics.tire import contact_half_length, effective_radius
from tire_env.sensors.encoder import Encoder
from tire_env.sensors.intelligent_tire import (
    MAX_SAMPLE_RATE,
    MIN_SAMPLE_RATE,
    AccelerometerSpec,
    IntelligentTire,
    default_accelerometer,
)
from tire_env.sensors.realism import DEFAULT as DEFAULT_REALISM
from tire_env.sensors.realism import (
    SensorRealism,
    get_realism,
    patch_of,
    pressure_ratio,
    texture_of,
)
from tire_env.sensors.tpms import ACCURACY, RESOLUTION, draw_offset, read_pressure

MPH = 0.44704
"""One mile per hour [m/s]."""

DEFAULT_SEED = 2016
"""Seed of the shipped weights and of ``tire-env reproduce trailer``."""

KINDS = ("train", "validation", "generalization")

MIN_VALID_FRACTION = 0.25
"""A test needs this fraction of valid revolutions in each direction to be a data point."""

SWEEP_RATES = (250.0, 500.0, 1000.0, 2000.0, 5000.0, 10000.0, 20000.0)
"""Sample rates of the error-versus-sample-rate study [Hz]."""


PROJECT_TRAINING: dict[str, Any] = {"block": 5, "weight_decay": 1e-3}
"""How the project's network is trained: blocks of five revolutions of both directions
(:func:`training_points`) and an L2 penalty of 1e-3 on the normalised weights. On the
``"paper"`` sensor the per-revolution lengths scatter (in-patch vibration), and with the
penalty of 1e-5 the ten-neuron net bends between the training loads (generalization
max 7.7 % against 1.9 % with 1e-3 at seed 2016)."""

TPMS_PRESSURES = (0.9, 1.0, 1.1)
"""Set pressures of the TPMS network's training campaign, × the tire's nominal: the
training matrix at each (a network with a pressure input is trained across pressures;
±10 % covers a tire between monthly checks, losing about 1 psi a month, ~3 % of a car
tire's 33–35 psi, and the warm-up of a drive, 2–4 psi above the cold pressure: NHTSA's
consumer guidance on tire pressure, "TireWise"). The validation and generalization campaigns stay at the nominal
pressure, with the sensor's drifts."""

TPMS_TRAINING: dict[str, Any] = {"block": 5, "weight_decay": 1e-4}
"""How the TPMS network is trained: as :data:`PROJECT_TRAINING` with a tenth of the
penalty. Its third input spans ±10 % where the length's does not, and at 1e-3 the
penalty flattens the pressure term: every nominal-pressure test came out low (validation
max at 10 kHz, trailer, seeds 2016–2019: 1.73 / 2.12 / 1.40 / 2.80 % with 1e-3, 1.25 /
1.79 / 1.43 / 1.03 % with 1e-4; ``docs/intelligent-tire.md``)."""

PAPER_TRAINING: dict[str, Any] = {"block": 1, "patience": 6, "holdout": 0.15,
                                  "weight_decay": 0.0}
"""How the paper's network is trained (its own algorithm, for the comparison): one point
per revolution (Fig. 9), Levenberg–Marquardt with early stopping after six failed
validation checks on a 15 % hold-out and no penalty — MATLAB's ``trainlm`` defaults for
the "two-layer feed-forward network" the paper names."""


# --- conditions --------------------------------------------------------------------------


@dataclass(frozen=True)
class TestCondition:
    """One test of the matrix: a set load and speed (and optionally a pressure)."""

    __test__ = False  # not a pytest test class

    load: float
    """set normal load [N]"""
    speed: float
    """set speed [m/s]"""
    pressure: float = 0.0
    """inflation pressure [Pa] (0: the tire's own)"""

    @property
    def label(self) -> str:
        p = f" {self.pressure / 1e5:.2f} bar" if self.pressure else ""
        return f"{self.load:.0f} N @ {self.speed:.2f} m/s{p}"


@dataclass(frozen=True)
class CampaignSettings:
    """How a campaign's runs are emulated (defaults: the trailer of the paper)."""

    revolutions: int = 15
    """evaluated revolutions per run (one direction). The paper does not give its run
    length; 15 turns of the trailer tire (~31 m) is calibrated with the sensor's
    vibration density so that the paper's algorithm lands in its band (a longer run
    averages the per-revolution scatter away: at 60 turns its validation max is 2.6 %)"""
    settle_revolutions: int = 2
    """revolutions discarded at the start of each run"""
    grade: float = 0.015
    """road grade (rise over run) [-]; uphill in one direction, downhill in the other"""
    load_fluctuation: float = 0.012
    """RMS of the air-spring load fluctuation, fraction of the set load [-]"""
    load_time: float = 0.3
    """correlation time of the load fluctuation [s]"""
    speed_fluctuation: float = 0.004
    """RMS of the cruise speed fluctuation, fraction of the set speed [-]"""
    speed_time: float = 2.0
    """correlation time of the speed fluctuation [s]"""
    speed_noise: float = 0.03
    """speed sensor (VBOX-like) noise RMS [m/s]"""
    speed_rate: float = 20.0
    """speed sensor update rate [Hz]"""
    condition_jitter: float = 0.0
    """uniform relative deviation of the realised set loads and speeds [-]"""
    physics_dt: float = 1e-3
    """physics step [s]"""
    encoder_counts: int = 2048
    """encoder counts per revolution"""

    def __post_init__(self) -> None:
        for name in ("revolutions", "settle_revolutions", "encoder_counts"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < (1 if name != "settle_revolutions" else 0):
                raise ValueError(f"CampaignSettings.{name}={v!r} must be a positive integer")
        for name, lo, hi in (("grade", -0.2, 0.2), ("load_fluctuation", 0.0, 0.2),
                             ("load_time", 1e-3, 100.0), ("speed_fluctuation", 0.0, 0.2),
                             ("speed_time", 1e-3, 100.0), ("speed_noise", 0.0, 5.0),
                             ("speed_rate", 0.1, 1e5), ("condition_jitter", 0.0, 0.2),
                             ("physics_dt", 1e-5, 1e-2)):
            check_real(f"CampaignSettings.{name}", getattr(self, name), lo, hi)


def _scaled_matrix(nominal: float, speeds: Sequence[float], factors: Sequence[float]
                   ) -> list[TestCondition]:
    return [TestCondition(round(nominal * f, 1), float(v)) for v in speeds for f in factors]


LOW_RATE_SPEEDS = (4.0, 5.5, 7.0, 8.5, 10.0, 11.5, 13.0, 14.5, 16.0, 17.5, 19.0, 22.0, 26.0,
                   30.0)
"""The car's training speeds below 1 kHz [m/s]. There a patch crossing is only a few
samples long (4.3 at 500 Hz and 50 km/h), and the timing's error depends on where the
samples fall on the lobes, a phase that changes with the speed on a scale of a fraction of
a m/s: the mean length of 90 revolutions at 500 Hz is 1.079 × the true one at 11 m/s,
1.050–1.071 between 13.5 and 14 m/s and 1.029 at 16 m/s (per-revolution scatter 2.9, ~5
and 12.7 %). Trained on six speeds the network learns six such biases and interpolates
between them (the steady 50 km/h run read up to 9.5 % low); fourteen speeds 1.5 m/s apart
where a crossing is shortest teach it their average."""


def test_matrix(vehicle: str | VehicleParams, kind: str = "train",
                sample_rate_hz: float | None = None) -> list[TestCondition]:
    """The test conditions of a campaign.

    ``train`` and ``validation``: the paper's Table 1 for the trailer (15/25/35 mph ×
    2000/3000/4000 N), for other vehicles the nominal load ×0.6/0.8/1/1.2/1.4 over their
    speed range (the car below 1 kHz ``sample_rate_hz``: :data:`LOW_RATE_SPEEDS`).
    ``generalization``: the unseen conditions of the finer grid (for the trailer
    2000–4000 N in 500 N steps × 15–35 mph in 5 mph steps, minus Table 1).
    """
    veh = get_vehicle(vehicle)
    check_choice("kind", kind, KINDS)
    if veh.name == "trailer":
        loads, speeds = (2000.0, 3000.0, 4000.0), tuple(s * MPH for s in (15, 25, 35))
        g_loads = (2000.0, 2500.0, 3000.0, 3500.0, 4000.0)
        g_speeds = tuple(s * MPH for s in (15, 20, 25, 30, 35))
    else:
        fz = veh.normal_load
        # five load levels: with three (×0.67/1/1.33) the net is pinned at three loads
        # only and misses the loads between them by up to ~6 %
        factors = (0.6, 0.8, 1.0, 1.2, 1.4)
        if veh.tire.radius < 0.2:  # the robot: ~95 rpm (1.26 m/s) on a 0.127 m wheel
            speeds = (1.0, 1.25, 1.5, 1.75, 2.0)
            g_speeds = (1.0, 1.125, 1.25, 1.375, 1.5, 1.625, 1.75, 1.875, 2.0)
        else:  # a car corner braked from 100 km/h: 4–30 m/s (below ~3 m/s the patch's
            # lobes of the MF-Swift footprint sink into the gravity ramp: on the "paper"
            # sensor the 2 m/s tests alone erred by up to 17 %; the envs' estimator leaves
            # revolutions outside the trained range unused, so the load holds there)
            speeds = (4.0, 7.0, 11.0, 16.0, 22.0, 30.0)
            g_speeds = (4.0, 5.5, 7.0, 9.0, 11.0, 13.5, 16.0, 19.0, 22.0, 26.0, 30.0)
            if sample_rate_hz is not None and sample_rate_hz < 1000.0:
                speeds = LOW_RATE_SPEEDS
                g_speeds = speeds + tuple(0.5 * (a + b) for a, b in zip(speeds[:-1], speeds[1:],
                                                                          strict=True))
        loads = tuple(round(fz * f, 1) for f in factors)
        g_loads = tuple(round(fz * f, 1) for f in (0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.4))
    if kind != "generalization":
        return [TestCondition(f, v) for v in speeds for f in loads]
    seen = {(f, v) for v in speeds for f in loads}
    return [TestCondition(f, v) for v in g_speeds for f in g_loads if (f, v) not in seen]


def tire_fingerprint(tire: TireParams) -> dict[str, float]:
    """The tire constants a load network depends on (stored with its weights)."""
    fp = {f.name: float(getattr(tire, f.name)) for f in dataclasses.fields(tire)}
    fp["liner_radius"] = float(tire.liner_radius)
    return fp


def campaign_settings(vehicle: str | VehicleParams) -> CampaignSettings:
    """Default settings for a vehicle (fewer revolutions where revolutions are slow)."""
    veh = get_vehicle(vehicle)
    if veh.name == "trailer":
        return CampaignSettings()
    if veh.tire.radius < 0.2:
        return CampaignSettings(revolutions=30, speed_noise=0.01, speed_rate=50.0)
    return CampaignSettings(revolutions=30)


def _centre(refined: bool) -> Any:
    """How revolutions are pooled: the project's estimator (refined) takes their median —
    a revolution whose peak was picked on the in-patch vibration is an outlier, not noise
    to average; the paper's algorithm their mean."""
    return np.median if refined else np.mean


# --- one run -----------------------------------------------------------------------------


@dataclass
class RunRecord:
    """Per-revolution results of one run (one direction of one test)."""

    test: int
    direction: int
    condition: TestCondition
    """realised set condition (with the campaign's jitter)"""
    length: np.ndarray
    length_unrefined: np.ndarray
    speed: np.ndarray
    load: np.ndarray
    """force-hub load over each passage [N]"""
    true_length: np.ndarray
    """tire-model contact length 2a over each passage [m]"""
    valid: np.ndarray
    reason: list[str]
    mean_load: float
    """average load of the whole run [N] (the paper's effective load)"""
    mean_speed: float
    """average true speed of the run [m/s]"""
    tpms: float = math.nan
    """the TPMS reading of the run's inflation pressure [Pa] (:mod:`tire_env.sensors.tpms`:
    the gauge pressure at the start, with the sensor's offset and its resolution)"""
    samples: Any = None
    """the raw samples (only when asked for)"""


def _ou(rng: np.random.Generator, n: int, dt: float, tau: float) -> np.ndarray:
    """Unit-variance Ornstein–Uhlenbeck samples at step dt (exact discretisation)."""
    from scipy.signal import lfilter

    a = math.exp(-dt / tau)
    x0 = rng.standard_normal()
    e = rng.standard_normal(n) * math.sqrt(1.0 - a * a)
    e[0] = x0
    return lfilter([1.0], [1.0, -a], e)


def simulate_run(vehicle: str | VehicleParams, condition: TestCondition, direction: int, *,
                 sample_rate_hz: float, rng: np.random.Generator,
                 settings: CampaignSettings | None = None, spec: AccelerometerSpec | None = None,
                 mounting_angle: float = 0.0, config: PatchConfig | None = None,
                 test: int = 0, keep_samples: bool = False,
                 realism: str | SensorRealism | None = DEFAULT_REALISM,
                 installation: tuple[float, float] | None = None,
                 tpms_offset: float = 0.0, radial_axis: bool = False) -> RunRecord:
    """Emulate one run and estimate its per-revolution length parameters (and read the
    TPMS at its start, with the sensor's fixed ``tpms_offset`` [Pa]); with
    ``radial_axis`` the estimator also reads the sensor's radial axis (the axis tilt's
    share of it removed from the circumferential: ``contact_patch.axis_tilt``)."""
    veh = get_vehicle(vehicle)
    st = settings or CampaignSettings()
    tire = veh.tire
    if condition.pressure:
        tire = dataclasses.replace(tire, inflation_pressure=condition.pressure)
    fs = check_real("sample_rate_hz", sample_rate_hz, MIN_SAMPLE_RATE, MAX_SAMPLE_RATE)
    spec = (spec or default_accelerometer(tire, sample_rate_hz=fs)).replace(
        sample_rate_hz=fs, mounting_angle=mounting_angle)
    r_sensor, r_load, r_speed, r_vbox, r_clock = rng.spawn(5)
    dt = st.physics_dt
    v_set, f_set = condition.speed, condition.load
    r_e0 = float(effective_radius(f_set, v_set, tire))
    duration = (st.revolutions + st.settle_revolutions + 1.5) * 2.0 * math.pi * r_e0 / v_set
    n = int(math.ceil(duration / dt)) + 1
    t = np.arange(n) * dt
    fz = f_set * (1.0 + st.load_fluctuation * _ou(r_load, n, dt, st.load_time))
    v = v_set * (1.0 + st.speed_fluctuation * _ou(r_speed, n, dt, st.speed_time))
    a_hub = np.gradient(v, dt)
    half = contact_half_length(fz, v, tire)
    omega = v / effective_radius(fz, v, tire)
    angle = np.concatenate(([0.0], np.cumsum(0.5 * dt * (omega[1:] + omega[:-1]))))
    grade = direction * math.atan(st.grade)
    sensor = IntelligentTire(tire, spec, rng=r_sensor,
                             encoder=Encoder(st.encoder_counts, sample_rate_hz=fs),
                             clock_offset=float(r_clock.uniform(0.0, 1.0 / fs)),
                             realism=realism, installation=installation)
    sensor.texture = texture_of("dry_asphalt")
    rc = sensor.constants  # the run's drawn pressure and temperature (None: ideal)
    p_gauge = tire.inflation_pressure if rc is None else \
        float(tire.inflation_pressure * pressure_ratio(sensor.realism, rc, patch_of(tire), 0.0))
    smp = sensor.step(t, angle, omega, half, hub_accel_x=a_hub, grade=grade, normal_load=fz)
    # VBOX-like speed: fixes at speed_rate with noise, held between fixes
    fix_t = np.arange(0.0, t[-1] + 1.0 / st.speed_rate, 1.0 / st.speed_rate)
    fix_v = np.interp(fix_t, t, v) + st.speed_noise * r_vbox.standard_normal(len(fix_t))
    idx = np.minimum(np.searchsorted(fix_t, smp.t, side="right") - 1, len(fix_t) - 1)
    v_meas = fix_v[np.maximum(idx, 0)]
    est = estimate_contact_patch(smp.t, smp.circumferential, smp.encoder_angle, v_meas,
                                 sample_rate_hz=fs, full_scale=spec.full_scale, config=config,
                                 radial=smp.radial if radial_axis else None)
    keep = np.arange(len(est)) >= st.settle_revolutions
    keep &= np.cumsum(keep) <= st.revolutions
    loads, lengths = [], []
    for a, b, te, tx, ok in zip(est.t_start[keep], est.t_end[keep], est.t_entry[keep],
                                est.t_exit[keep], est.valid[keep], strict=True):
        lo, hi = (te, tx) if ok else (a, b)
        sel = (smp.t >= lo) & (smp.t <= hi)
        if not np.any(sel):
            sel = (smp.t >= a) & (smp.t <= b)
        loads.append(float(np.mean(smp.true_normal_load[sel])))
        lengths.append(float(np.mean(smp.true_contact_length[sel])))
    return RunRecord(
        test=test, direction=direction, condition=condition, length=est.length[keep],
        length_unrefined=est.length_unrefined[keep], speed=est.speed[keep],
        load=np.array(loads), true_length=np.array(lengths), valid=est.valid[keep],
        reason=[r for r, k in zip(est.reasons, keep, strict=True) if k],
        mean_load=float(np.mean(fz)), mean_speed=float(np.mean(v)),
        tpms=float(read_pressure(p_gauge, tpms_offset)),
        samples=(smp, v_meas, est) if keep_samples else None)


# --- campaigns ---------------------------------------------------------------------------


@dataclass
class Campaign:
    """All runs of a campaign, with per-revolution arrays and per-test averages."""

    vehicle: str
    kind: str
    sample_rate_hz: float
    seed: int
    conditions: list[TestCondition]
    runs: list[RunRecord]
    settings: CampaignSettings
    spec: AccelerometerSpec
    tire: TireParams
    mounting_angle: float = 0.0
    elapsed_s: float = 0.0
    realism: str = DEFAULT_REALISM
    """name of the sensor's realism preset (tire_env.sensors.realism)"""
    _arrays: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    def revolutions(self) -> dict[str, np.ndarray]:
        """Per-revolution arrays over all runs: test, direction, length, length_unrefined,
        speed, load, true_length, valid, tpms (the run's TPMS reading)."""
        if not self._arrays:
            cols: dict[str, list[np.ndarray]] = {k: [] for k in (
                "test", "direction", "length", "length_unrefined", "speed", "load",
                "true_length", "valid", "tpms")}
            for r in self.runs:
                m = len(r.length)
                cols["test"].append(np.full(m, r.test))
                cols["tpms"].append(np.full(m, r.tpms))
                cols["direction"].append(np.full(m, r.direction))
                for k in ("length", "length_unrefined", "speed", "load", "true_length", "valid"):
                    cols[k].append(getattr(r, k))
            self._arrays = {k: np.concatenate(v) for k, v in cols.items()}
        return self._arrays

    def test_points(self, refined: bool = True, *, min_valid: float = MIN_VALID_FRACTION
                    ) -> dict[str, np.ndarray]:
        """Per-test averages over both directions (the paper's data points): length,
        speed, load, the TPMS pressure (``pressure``), the direction difference of the
        length (%), the valid fraction and the test index. A test whose runs have fewer than ``min_valid`` valid revolutions
        in either direction has no data point (the estimator gave no length there)."""
        rv = self.revolutions()
        key = "length" if refined else "length_unrefined"
        out: dict[str, list[float]] = {"length": [], "speed": [], "load": [], "pressure": [],
                                       "direction_diff_pct": [], "valid_fraction": [],
                                       "test": []}
        for i in range(len(self.conditions)):
            per_dir = []
            for d in (1, -1):
                sel = (rv["test"] == i) & (rv["direction"] == d)
                m = sel & rv["valid"]
                run = next(r for r in self.runs if r.test == i and r.direction == d)
                if np.any(m) and np.sum(m) >= min_valid * max(int(np.sum(sel)), 1):
                    per_dir.append((float(_centre(refined)(rv[key][m])),
                                    float(np.mean(rv["speed"][m])),
                                    run.mean_load, run.tpms))
            if len(per_dir) < 2:
                continue
            out["test"].append(i)
            lens, spds, lds, prs = zip(*per_dir, strict=True)
            out["pressure"].append(float(np.mean(prs)))
            out["length"].append(float(np.mean(lens)))
            out["speed"].append(float(np.mean(spds)))
            out["load"].append(float(np.mean(lds)))
            out["direction_diff_pct"].append(
                100.0 * (lens[0] - lens[-1]) / np.mean(lens) if len(lens) == 2 else 0.0)
            m_all = rv["test"] == i
            out["valid_fraction"].append(float(np.mean(rv["valid"][m_all])))
        return {k: np.array(v) for k, v in out.items()}


def run_campaign(vehicle: str | VehicleParams, kind: str = "train", *,
                 sample_rate_hz: float = 1000.0, seed: int = DEFAULT_SEED,
                 settings: CampaignSettings | None = None, spec: AccelerometerSpec | None = None,
                 conditions: Sequence[TestCondition] | None = None,
                 config: PatchConfig | None = None, keep_samples: bool = False,
                 realism: str | SensorRealism | None = DEFAULT_REALISM,
                 radial_axis: bool = False) -> Campaign:
    """Emulate a whole campaign: every test of :func:`test_matrix`, both directions.

    The seed is split with a SeedSequence: one child per campaign kind (so training and
    validation are independent), then one per test and direction. The tire's mounting
    angle is drawn once per seed (the same tire in every campaign of that seed). The
    validation campaign's set conditions deviate by up to ±3 % from the matrix.
    """
    veh = get_vehicle(vehicle)
    check_choice("kind", kind, KINDS)
    fs = check_real("sample_rate_hz", sample_rate_hz, MIN_SAMPLE_RATE, MAX_SAMPLE_RATE)
    st = settings or campaign_settings(veh)
    if kind == "validation" and st.condition_jitter == 0.0:
        st = dataclasses.replace(st, condition_jitter=0.03)
    root = np.random.SeedSequence(int(seed))
    tire_ss, *kind_ss = root.spawn(1 + len(KINDS))
    tire_rng = np.random.default_rng(tire_ss)
    mounting = float(tire_rng.uniform(-math.pi, math.pi))
    real = get_realism(realism)
    # the installed sensor's tilt and encoder phase: one tire, every run
    installation = (real.tilt_std * float(tire_rng.standard_normal()),
                    float(tire_rng.uniform(-math.pi, math.pi)))
    tpms_offset = draw_offset(tire_rng)  # the tire's TPMS sensor, every run
    rng = np.random.default_rng(kind_ss[KINDS.index(kind)])
    conds = list(conditions if conditions is not None else test_matrix(veh, kind, fs))
    t0 = time.perf_counter()
    jit_rng, *test_rngs = rng.spawn(1 + len(conds))
    runs: list[RunRecord] = []
    realised = []
    for i, (c, trng) in enumerate(zip(conds, test_rngs, strict=True)):
        if st.condition_jitter:
            u = jit_rng.uniform(-st.condition_jitter, st.condition_jitter, 2)
            c = dataclasses.replace(c, load=c.load * (1.0 + u[0]), speed=c.speed * (1.0 + u[1]))
        realised.append(c)
        for d, drng in zip((1, -1), trng.spawn(2), strict=True):
            runs.append(simulate_run(veh, c, d, sample_rate_hz=fs, rng=drng, settings=st,
                                     spec=spec, mounting_angle=mounting, config=config, test=i,
                                     keep_samples=keep_samples, realism=real,
                                     installation=installation, tpms_offset=tpms_offset,
                                     radial_axis=radial_axis))
    spec_used = (spec or default_accelerometer(veh, sample_rate_hz=fs)).replace(
        sample_rate_hz=fs, mounting_angle=mounting)
    return Campaign(veh.name, kind, fs, int(seed), realised, runs, st, spec_used, veh.tire,
                    mounting, time.perf_counter() - t0, realism=real.name)


# --- training and scoring ----------------------------------------------------------------


def training_points(campaign: Campaign, *, refined: bool = True, block: int = 5
                    ) -> dict[str, np.ndarray]:
    """The campaign's training points: blocks of ``block`` consecutive valid revolutions
    of a run, averaged together with the matching block of the opposite direction (the
    paper averages both directions to cancel the grade). Averaging matters: trained on
    single revolutions, the net sees the length's noise as large as the spread the load
    fluctuation causes within a test, learns a flattened slope inside each test and a
    steep one between them — a staircase that misses every load between the tests."""
    if isinstance(block, bool) or not isinstance(block, int) or block < 1:
        raise ValueError(f"block={block!r} must be a positive integer")
    key = "length" if refined else "length_unrefined"
    out: dict[str, list[float]] = {"length": [], "speed": [], "load": [], "pressure": [],
                                   "test": []}
    for i in range(len(campaign.conditions)):
        per_dir = []
        for d in (1, -1):
            run = next(r for r in campaign.runs if r.test == i and r.direction == d)
            m = run.valid
            per_dir.append((getattr(run, key)[m], run.speed[m], run.load[m], run.tpms))
        if any(len(p[0]) < MIN_VALID_FRACTION * campaign.settings.revolutions for p in per_dir):
            continue
        nb = min(len(p[0]) for p in per_dir) // block
        for b in range(nb):
            sl = slice(b * block, (b + 1) * block)
            out["length"].append(float(np.mean([_centre(refined)(p[0][sl]) for p in per_dir])))
            out["speed"].append(float(np.mean([np.mean(p[1][sl]) for p in per_dir])))
            out["load"].append(float(np.mean([np.mean(p[2][sl]) for p in per_dir])))
            out["pressure"].append(float(np.mean([p[3] for p in per_dir])))
            out["test"].append(i)
    return {k: np.array(v) for k, v in out.items()}


def train_on_campaign(campaign: Campaign, *, refined: bool = True, seed: int | None = None,
                      block: int = 5, tpms: bool = False, **train_kwargs: Any) -> LoadNetwork:
    """Train the load network on a campaign (:func:`training_points`; metadata filled in);
    with ``tpms``, the TPMS pressure is its third input."""
    pts = training_points(campaign, refined=refined, block=block)
    if len(pts["load"]) < 8:
        raise ValueError(f"the {campaign.kind} campaign gives only {len(pts['load'])} training "
                         f"points; cannot train")
    spec = campaign.spec
    meta = {
        "tire_name": campaign.vehicle,
        "tire_fingerprint": tire_fingerprint(campaign.tire),
        "sample_rate_hz": campaign.sample_rate_hz,
        "refinement": "centroid" if refined else "none",
        "sensor_realism": campaign.realism,
        "campaign_seed": campaign.seed,
        "training_block_revolutions": block,
        "sensor": {"range_g": spec.range_g, "noise_density": spec.noise_density,
                   "bandwidth_hz": spec.bandwidth, "adc_bits": spec.adc_bits,
                   "edge_length": spec.edge_length},
        "conditions": [[c.load, c.speed] for c in campaign.conditions],
    }
    if tpms:
        meta["tpms"] = {"resolution_pa": RESOLUTION, "accuracy_pa": ACCURACY}
    net, _ = train_load_network(pts["length"], pts["speed"], pts["load"],
                                pressure=pts["pressure"] if tpms else None,
                                seed=campaign.seed if seed is None else seed, metadata=meta,
                                **train_kwargs)
    return net


def score(network: LoadNetwork, campaign: Campaign, *, refined: bool = True
          ) -> dict[str, Any]:
    """Errors of a network on a campaign: per test (both directions averaged, the paper's
    data points) and per revolution; percentages of the true load."""
    pts = campaign.test_points(refined)
    three = network.n_inputs == 3  # the TPMS pressure as the third input
    pred, inside = network.predict(pts["length"], pts["speed"],
                                   pts["pressure"] if three else None)
    err = 100.0 * (pred - pts["load"]) / pts["load"]
    rv = campaign.revolutions()
    m = rv["valid"]
    key = "length" if refined else "length_unrefined"
    rpred, rin = network.predict(rv[key][m], rv["speed"][m], rv["tpms"][m] if three else None)
    rerr = 100.0 * (rpred - rv["load"][m]) / rv["load"][m]
    a = np.abs(err)
    ra = np.abs(rerr)
    return {
        "max_error_pct": float(a.max()) if a.size else float("nan"),
        "mean_error_pct": float(a.mean()) if a.size else float("nan"),
        "test_errors_pct": [float(e) for e in err],
        "test_in_range": [bool(b) for b in inside],
        "revolution_p95_error_pct": float(np.percentile(ra, 95)) if ra.size else float("nan"),
        "revolution_max_error_pct": float(ra.max()) if ra.size else float("nan"),
        "revolution_mean_error_pct": float(ra.mean()) if ra.size else float("nan"),
        "revolution_errors_pct": rerr,
        "revolution_in_range_fraction": float(np.mean(rin)) if rin.size else 0.0,
        "valid_fraction": float(np.mean(m)) if m.size else 0.0,
        "direction_diff_pct_max": float(np.max(np.abs(pts["direction_diff_pct"]))),
        "tests": len(pts["load"]),
        "tests_without_estimate": len(campaign.conditions) - len(pts["load"]),
        "revolutions": int(np.sum(m)),
    }


def _public(s: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in s.items() if not isinstance(v, np.ndarray)}


@dataclass
class Study:
    """A trained network and its scores on the three campaigns."""

    network: LoadNetwork
    network_unrefined: LoadNetwork
    campaigns: dict[str, Campaign]
    scores: dict[str, dict[str, Any]]
    scores_unrefined: dict[str, dict[str, Any]]
    elapsed_s: float


def run_study(vehicle: str | VehicleParams = "trailer", *, sample_rate_hz: float = 1000.0,
              seed: int = DEFAULT_SEED, settings: CampaignSettings | None = None,
              kinds: Sequence[str] = KINDS, keep_samples: bool = False,
              unrefined: bool = True,
              realism: str | SensorRealism | None = DEFAULT_REALISM,
              tpms: bool = False, radial_axis: bool = False) -> Study:
    """Emulate the campaigns, train on the training one, score on all of them, with and
    without sub-sample refinement (the project's estimator and the paper's algorithm);
    with ``tpms``, the project's network also reads the TPMS pressure (the paper's does
    not) and is trained on the training matrix at each of :data:`TPMS_PRESSURES` (it is
    scored on the nominal-pressure training campaign, as the two-input network). With
    ``radial_axis`` every campaign's estimator reads the radial axis too (the unrefined
    figures then see the corrected circumferential signal as well)."""
    t0 = time.perf_counter()
    camps = {k: run_campaign(vehicle, k, sample_rate_hz=sample_rate_hz, seed=seed,
                             settings=settings, keep_samples=keep_samples and k == "validation",
                             realism=realism, radial_axis=radial_axis)
             for k in kinds}
    if tpms:  # the training matrix at each of TPMS_PRESSURES
        veh = get_vehicle(vehicle)
        conds = [dataclasses.replace(c, pressure=f * veh.tire.inflation_pressure)
                 for f in TPMS_PRESSURES for c in test_matrix(veh, "train", sample_rate_hz)]
        across = run_campaign(veh, "train", sample_rate_hz=sample_rate_hz, seed=seed,
                              settings=settings, conditions=conds, realism=realism,
                              radial_axis=radial_axis)
        net = train_on_campaign(across, refined=True, tpms=True, **TPMS_TRAINING)
    else:
        net = train_on_campaign(camps["train"], refined=True, **PROJECT_TRAINING)
    net_u = train_on_campaign(camps["train"], refined=False, **PAPER_TRAINING) \
        if unrefined else net
    scores = {k: score(net, c, refined=True) for k, c in camps.items()}
    scores_u = {k: score(net_u, c, refined=False) for k, c in camps.items()} if unrefined else {}
    figures = {f"{k}_{m}": scores[k][f"{m}_error_pct"] for k in camps for m in ("max", "mean")}
    figures.update({f"{k}_revolution_p95": scores[k]["revolution_p95_error_pct"] for k in camps})
    net.metadata["figures_pct"] = figures
    return Study(net, net_u, camps, scores, scores_u, time.perf_counter() - t0)


def retrain_load(vehicle: str | VehicleParams, *, sample_rate_hz: float = 1000.0,
                 seed: int = DEFAULT_SEED, out: str | Path | None = None,
                 settings: CampaignSettings | None = None,
                 realism: str | SensorRealism | None = DEFAULT_REALISM
                 ) -> tuple[LoadNetwork, Study, Path]:
    """Train a load network for a vehicle's tire at a sample rate and write its ``.npz``
    (default: the per-user cache, :func:`estimators.load_net.cached_path`, where the envs
    look for a tire that no shipped network fits; never into the package).
    Deterministic: the same arguments give the same bytes."""
    veh = get_vehicle(vehicle)
    real = get_realism(realism)
    study = run_study(veh, sample_rate_hz=sample_rate_hz, seed=seed, settings=settings,
                      unrefined=False, realism=real)
    net = study.network
    net.metadata["created_by"] = (f"tire-env retrain-load --vehicle {veh.name} --sample-rate "
                                  f"{sample_rate_hz:g} --seed {seed} --sensor-realism "
                                  f"{real.name}")
    path = Path(out) if out is not None else cached_path(
        veh.name, tire_fingerprint(veh.tire), sample_rate_hz)
    path.parent.mkdir(parents=True, exist_ok=True)
    net.save(path)
    return net, study, path


_REPORT = frozenset({"reproduce_trailer", "sample_rate_sweep", "make_plots", "format_report",
                     "write_json"})


def __getattr__(name: str) -> Any:
    """The reproduction report lives in :mod:`tire_env.trailer_report` (it runs the
    studies above); ``tire_env.calibration.reproduce_trailer`` and the others are found
    there when first asked for."""
    if name in _REPORT:
        from tire_env import trailer_report

        return getattr(trailer_report, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
