"""Reliability: bad input at every boundary, sensor faults (detection, hold, recovery),
reproducibility across processes, and the load-network files the env reads."""

from __future__ import annotations

import dataclasses
import json
import math
import pickle
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import tire_env  # noqa: F401  (registers the ids)
from agents import cli
from agents.classical import make_controller
from estimators.csv_io import estimate_from_csv, read_samples_csv
from estimators.kalman import KalmanParams
from estimators.load_net import LoadNetwork, load_shipped, shipped_path
from estimators.pipeline import EstimatorPipeline, PipelineConfig, StepSamples
from tire_env.envs.faults import FAULT_KINDS, Fault, random_faults, resolve_faults
from tire_env.params import BrakeParams, TireParams, VehicleParams, get_vehicle
from tire_env.sensors.intelligent_tire import AccelerometerSpec
from tire_env.sensors.vehicle import GnssParams
from tire_env.surfaces import Road, Surface

ABS = "tire_env/ABS-v0"
CAR = get_vehicle("passenger_car")


# ======================================================================================
# bad input: one clear exception naming the parameter, never a deep traceback
# ======================================================================================

ENV_CASES = [
    ({"initial_speed": "fast"}, TypeError, "initial_speed"),
    ({"initial_speed": True}, TypeError, "initial_speed"),
    ({"initial_speed": (1.0, math.inf)}, ValueError, "initial_speed"),
    ({"noise": math.nan}, ValueError, "noise"),
    ({"noise": "1"}, TypeError, "noise"),
    ({"control_rate_hz": math.nan}, ValueError, "control_rate_hz"),
    ({"control_rate_hz": 30.0}, ValueError, "control_rate_hz"),
    ({"physics_rate_hz": 1e6}, ValueError, "physics_rate_hz"),
    ({"sensor_rate_hz": 30000.0}, ValueError, "sensor_rate_hz"),
    ({"world": None}, ValueError, "world"),
    ({"load_transfer": "no"}, ValueError, "load_transfer"),
    ({"vehicle": CAR.replace(name="my_car", tire=TireParams(radius=0.35))}, ValueError,
     "vehicle"),  # a tire of its own has no network (a renamed car keeps the car's)
    ({"vehicle": CAR.replace(tire=TireParams(radius=0.35))}, ValueError, "radius"),
    ({"load_network": "/nonexistent/weights.npz"}, ValueError, "load network"),
    ({"stop_speed": 5.0}, ValueError, "stop_speed"),
    ({"faults": "sometimes"}, ValueError, "faults"),
    ({"faults": 3}, TypeError, "faults"),
    ({"faults": [{"kind": "melt"}]}, ValueError, "kind"),
    ({"faults": [{"kind": "bias_step", "bias": 0.0}]}, ValueError, "bias"),
    ({"faults": [{"kind": "dropout", "sensor": "gps"}]}, ValueError, "sensor"),
    ({"faults": [{"kind": "delay", "delay": 0}]}, ValueError, "delay"),
    ({"faults": [{"kind": "gnss_outage", "bias": 1.0}]}, ValueError, "bias"),
    ({"faults": [{"kind": "dropout", "start": -1.0}]}, ValueError, "start"),
    ({"faults": [{"kind": "dropout", "duration": 0.0}]}, ValueError, "duration"),
    ({"faults": [{"kind": "dropout", "probability": 1.5}]}, ValueError, "probability"),
    ({"faults": [{"kind": "missing_counts", "counts": 2.5}]}, TypeError, "counts"),
    ({"faults": [{"kind": "dropout", "colour": "red"}]}, ValueError, "colour"),
    ({"faults": [{"start": 1.0}]}, ValueError, "kind"),
    ({"faults": "random", "observation": "true"}, ValueError, "faults"),
]


@pytest.mark.parametrize("kwargs, exc, name", ENV_CASES,
                         ids=[f"{list(k)[0]}-{n}" for k, _, n in ENV_CASES])
def test_bad_env_keyword(kwargs: dict, exc: type, name: str) -> None:
    with pytest.raises(exc) as err:
        gym.make(ABS, **kwargs)
    assert name in str(err.value)


PARAM_CASES = [
    (lambda: TireParams(radius=-1.0), ValueError, "TireParams.radius"),
    (lambda: BrakeParams(max_torque=math.inf), ValueError, "BrakeParams.max_torque"),
    (lambda: VehicleParams(wheels=3), ValueError, "VehicleParams.wheels"),
    (lambda: VehicleParams(tire="big"), TypeError, "VehicleParams.tire"),
    (lambda: Surface(mu_kinetic=1.5, mu_static=1.0), ValueError, "mu_kinetic"),
    (lambda: Surface(stribeck_speed="x"), TypeError, "stribeck_speed"),
    (lambda: Road([(5.0, "ice")]), ValueError, "Road.segments"),
    (lambda: Road.mu_jump("ice", "snow", math.nan), ValueError, "at"),
    (lambda: GnssParams(rate_hz=0.0), ValueError, "GnssParams.rate_hz"),
    (lambda: AccelerometerSpec(adc_bits=2), ValueError, "adc_bits"),
    (lambda: KalmanParams(mass=1.0, radius=0.3, inertia=-1.0), ValueError, "inertia"),
    (lambda: Fault("dropout", limit=3.0), ValueError, "limit"),
    (lambda: Fault("saturation", sensor="torque"), ValueError, "sensor"),
    (lambda: Fault("delay", delay=True), TypeError, "delay"),
    (lambda: PipelineConfig(kalman=KalmanParams(mass=375.0, radius=0.3, inertia=1.2),
                            nominal_load=3679.0, omega_glitch=-1.0), ValueError, "omega_glitch"),
    (lambda: PipelineConfig(kalman=KalmanParams(mass=375.0, radius=0.3, inertia=1.2),
                            nominal_load=3679.0, bias_window=1), ValueError, "bias_window"),
]


@pytest.mark.parametrize("make, exc, name", PARAM_CASES, ids=[n for _, _, n in PARAM_CASES])
def test_bad_parameter(make, exc: type, name: str) -> None:
    with pytest.raises(exc) as err:
        make()
    assert name in str(err.value)


CLI_CASES = [
    (["compare", "--speeds", "abc"], "--speeds"),
    (["compare", "--speeds", "nan"], "speed"),
    (["compare", "--seed", "x"], "--seed"),
    (["compare", "--observations", "weird"], "--observations"),
    (["compare", "--surfaces", "snow->"], "snow->"),
    (["compare", "--controllers", "ppo", "--policy", "/nonexistent/policy.zip"], "policy"),
    (["reproduce", "trailer", "--sample-rate", "5"], "--sample-rate"),
    (["reproduce", "trailer", "--revolutions", "0"], "--revolutions"),
    (["retrain-load", "--vehicle", "truck"], "--vehicle"),
    (["estimate-load", "/nonexistent/samples.csv"], "CSV"),
    (["estimate-load", "x.csv", "--patch-angle", "inf"], "--patch-angle"),
]


@pytest.mark.parametrize("argv, name", CLI_CASES, ids=[" ".join(a) for a, _ in CLI_CASES])
def test_bad_cli_flag_is_one_line_and_exit_2(argv: list[str], name: str, capsys,
                                             tmp_path: Path) -> None:
    if argv[0] == "estimate-load" and argv[1] == "x.csv":
        csv = tmp_path / "x.csv"
        csv.write_text("t,circumferential,encoder_angle,speed\n0,0,0,1\n0.001,0,0.01,1\n")
        argv = [argv[0], str(csv), *argv[2:]]
    with pytest.raises(SystemExit) as err:
        cli.main(argv)
    assert err.value.code == 2
    out = capsys.readouterr().err.strip().splitlines()
    assert name in out[-1] and "Traceback" not in "\n".join(out)


def _write_csv(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


CSV_CASES = [
    ("", "empty"),
    ("t,circumferential\n0,1\n", "encoder_angle"),
    ("t,circumferential,encoder_angle,speed\n0,1,0\n", "row 1"),
    ("t,circumferential,encoder_angle,speed\n0,abc,0,1\n", "row 1"),
]


@pytest.mark.parametrize("text, name", CSV_CASES, ids=[n for _, n in CSV_CASES])
def test_bad_sensor_csv(tmp_path: Path, text: str, name: str) -> None:
    with pytest.raises(ValueError) as err:
        read_samples_csv(_write_csv(tmp_path / "s.csv", text))
    assert name in str(err.value)


def test_csv_with_non_increasing_time_is_refused(tmp_path: Path) -> None:
    p = _write_csv(tmp_path / "s.csv", "t,circumferential,encoder_angle,speed\n"
                   "0.002,0,0,1\n0.001,0,0.1,1\n0.000,0,0.2,1\n")
    with pytest.raises(ValueError, match="t must be finite and strictly increasing"):
        estimate_from_csv(p)


# --- the load network files the env reads (load_network=) ---------------------------------

def _shipped_copy(tmp_path: Path, name: str = "w.npz") -> Path:
    dst = tmp_path / name
    dst.write_bytes(shipped_path("passenger_car", 1000.0).read_bytes())
    return dst


def _with_metadata(src: Path, dst: Path, **changes) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "metadata.npy":
                import io

                meta_arr = np.load(io.BytesIO(data))
                meta = json.loads(bytes(meta_arr.astype(np.uint8)).decode())
                for k, v in changes.items():
                    if isinstance(v, dict) and isinstance(meta.get(k), dict):
                        meta[k] = {**meta[k], **v}
                    else:
                        meta[k] = v
                buf = io.BytesIO()
                np.lib.format.write_array(buf, np.frombuffer(
                    json.dumps(meta).encode(), dtype=np.uint8), allow_pickle=False)
                data = buf.getvalue()
            zout.writestr(item, data)
    return dst


def test_shipped_weights_carry_version_and_training_settings() -> None:
    net = load_shipped("passenger_car", 1000.0)
    meta = net.metadata
    assert meta["format_version"] == 1
    assert meta["tire_name"] == "passenger_car" and meta["sample_rate_hz"] == 1000.0
    assert meta["tire_fingerprint"]["radius"] == CAR.tire.radius
    assert meta["inputs"] == ["length", "speed"]


@pytest.mark.parametrize("damage, name", [
    ("random", "corrupt"), ("truncated", "corrupt"), ("empty", "corrupt"),
    ("version", "format version"), ("rate", "sensor_rate_hz"), ("tire", "radius"),
])
def test_env_refuses_a_damaged_or_mismatched_load_network(tmp_path: Path, damage: str,
                                                          name: str) -> None:
    good = _shipped_copy(tmp_path)
    bad = tmp_path / "bad.npz"
    if damage == "random":
        bad.write_bytes(np.random.default_rng(0).bytes(4096))
    elif damage == "truncated":
        bad.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    elif damage == "empty":
        bad.write_bytes(b"")
    elif damage == "version":
        _with_metadata(good, bad, format_version=99)
    elif damage == "rate":
        _with_metadata(good, bad, sample_rate_hz=2000.0)
    elif damage == "tire":
        _with_metadata(good, bad, tire_fingerprint={"radius": 0.40})
    with pytest.raises(ValueError) as err:
        gym.make(ABS, load_network=str(bad))
    assert name in str(err.value)
    gym.make(ABS, load_network=str(good))  # the intact copy loads


def test_env_refuses_a_pressure_network() -> None:
    net = load_shipped("passenger_car", 1000.0)
    a = net.arrays()
    a["w1"] = np.hstack([a["w1"], np.zeros((a["w1"].shape[0], 1))])
    for key in ("x_mean", "x_scale", "input_low", "input_high"):
        a[key] = np.append(a[key], 1.0)
    three = LoadNetwork(**a, metadata=dict(net.metadata))
    with pytest.raises(ValueError, match="load_network takes 3 inputs"):
        gym.make(ABS, load_network=three)


# ======================================================================================
# sensor faults: detected, flagged, held, recovered
# ======================================================================================

def _finite_info(info: dict) -> bool:
    for part in (info["true"], info["estimated"]):
        for v in part.values():
            if isinstance(v, float) and not math.isfinite(v):
                return False
    return True


def _run_stop(faults, *, surface: str, controller: str, seed: int = 7, gnss: bool = False,
              v0: float = 25.0, **kw) -> list[tuple[np.ndarray, dict]]:
    env = gym.make(ABS, surface=surface, initial_speed=v0, faults=faults, gnss=gnss, **kw)
    ctrl = make_controller(controller, env)
    obs, info = env.reset(seed=seed)
    ctrl.reset()
    steps = []
    while True:
        obs, r, term, trunc, info = env.step(ctrl.act(obs, info))
        assert math.isfinite(r)
        steps.append((obs, info))
        if term or trunc:
            return steps


# (fault, what the estimators report while it is active, or None: not detectable)
FAULT_CASES = {
    "dropout_tire": (dict(kind="dropout", sensor="tire_accel"), "tire_accel_missing"),
    "dropout_chassis": (dict(kind="dropout", sensor="chassis_accel"), "accel_missing"),
    "dropout_chassis_30pct": (dict(kind="dropout", sensor="chassis_accel", probability=0.3),
                              "accel_missing"),
    "dropout_encoder": (dict(kind="dropout", sensor="encoder"), "encoder_missing"),
    "dropout_torque": (dict(kind="dropout", sensor="torque"), "torque_missing"),
    "saturation_tire": (dict(kind="saturation", sensor="tire_accel"), None),
    "saturation_chassis": (dict(kind="saturation", sensor="chassis_accel"), None),
    "encoder_stuck": (dict(kind="encoder_stuck"), "encoder_stuck"),
    "missing_counts": (dict(kind="missing_counts"), "encoder_glitch"),
    "bias_step_+1": (dict(kind="bias_step", bias=1.0), "accel_inconsistent"),
    "bias_step_-0.5": (dict(kind="bias_step", bias=-0.5), "accel_inconsistent"),
    "bias_step_+3": (dict(kind="bias_step", bias=3.0), "accel_inconsistent"),
    "delay_encoder": (dict(kind="delay", sensor="encoder", delay=10), None),
    "delay_chassis": (dict(kind="delay", sensor="chassis_accel", delay=20), None),
    "delay_all": (dict(kind="delay", sensor="all", delay=5), None),
}
# (surface, controller, fault start, duration): a dry stop lasts ~2.2 s, a snow one ~12 s
RUNS = [("dry_asphalt", "pid_slip", 0.4, 0.6), ("snow", "rule_based", 1.0, 1.0)]


@pytest.mark.parametrize("run", RUNS, ids=[r[0] for r in RUNS])
@pytest.mark.parametrize("case", list(FAULT_CASES))
def test_fault_is_flagged_held_and_recovered(case: str, run: tuple) -> None:
    spec, expected = FAULT_CASES[case]
    surface, controller, start, duration = run
    steps = _run_stop([Fault(start=start, duration=duration, **spec)], surface=surface,
                      controller=controller)
    seen, after_v, after_mu, clean_after = set(), [], [], []
    for obs, info in steps:
        assert np.all(np.isfinite(obs)) and _finite_info(info), info["time"]
        e, t, now = info["estimated"], info["true"], info["time"]
        if start <= now < start + duration:
            seen |= set(e["faults"])
            assert info["faults"] == (spec["kind"],)
            if expected is not None and expected in e["faults"]:
                assert obs[8] == 0.0 and not e["valid"]
        elif now >= start + duration + 0.5:
            assert info["faults"] == ()
            clean_after.append(not [d for d in e["faults"] if d != "load_stale"])
            if t["speed"] > 3.0:
                after_v.append(abs(e["speed"] - t["speed"]) / t["speed"])
                after_mu.append(abs(e["mu"] - t["mu"]))
    if expected is not None:
        assert expected in seen, seen
    assert after_v, "the stop ended too soon to score the recovery"
    assert max(after_v) <= 0.05, max(after_v)
    assert max(after_mu) <= 0.1, max(after_mu)
    assert all(clean_after), "a detection outlived its fault by 0.5 s"


def test_chassis_saturation_in_hard_braking_is_flagged() -> None:
    # 0.4 g clipping only bites when braking harder than that (dry asphalt, not snow)
    steps = _run_stop([Fault("saturation", sensor="chassis_accel", start=0.4, duration=0.6)],
                      surface="dry_asphalt", controller="rule_based")
    seen = {d for _, i in steps if 0.4 <= i["time"] < 1.0 for d in i["estimated"]["faults"]}
    assert "accel_inconsistent" in seen


def test_tire_saturation_is_flagged_and_the_load_held() -> None:
    steps = _run_stop([Fault("saturation", sensor="tire_accel", start=1.0, duration=1.0)],
                      surface="snow", controller="pid_slip")
    during = [i["estimated"] for _, i in steps if 1.0 <= i["time"] < 2.0]
    assert any("tire_accel_saturated" in e["faults"] for e in during)
    assert any(not e["valid_load"] for e in during)


def test_gnss_outage_is_flagged_and_aiding_resumes() -> None:
    steps = _run_stop([Fault("gnss_outage", start=1.0, duration=1.5)], surface="snow",
                      controller="pid_slip", gnss=True)
    during = [i["estimated"] for _, i in steps if 1.6 <= i["time"] < 2.45]
    assert during and all("gnss_outage" in e["faults"] and not e["valid_gnss"]
                          for e in during)
    after = [i for _, i in steps if i["time"] >= 3.0 and i["true"]["speed"] > 3.0]
    assert all(i["estimated"]["valid_gnss"] for i in after)
    assert max(abs(i["estimated"]["speed"] / i["true"]["speed"] - 1) for i in after) <= 0.05


def test_random_faults_are_drawn_per_episode_from_the_seed() -> None:
    a = gym.make(ABS, faults="random", initial_speed=15.0)
    b = gym.make(ABS, faults="random", initial_speed=15.0)
    schedules = []
    for seed in (1, 2, 3):
        a.reset(seed=seed)
        b.reset(seed=seed)
        fa, fb = a.unwrapped.sensing.injector.faults, b.unwrapped.sensing.injector.faults
        assert fa == fb and 1 <= len(fa) <= 3
        schedules.append(fa)
        for _ in range(60):
            ra = a.step(np.array([0.0], dtype=np.float32))
            rb = b.step(np.array([0.0], dtype=np.float32))
            np.testing.assert_array_equal(ra[0], rb[0])
            assert ra[4]["estimated"] == rb[4]["estimated"]
    assert len(set(schedules)) == 3
    kinds = {f.kind for s in (random_faults(np.random.default_rng(i), gnss=True)
                              for i in range(200)) for f in s}
    assert kinds == set(FAULT_KINDS)


def test_a_fault_that_never_starts_changes_nothing() -> None:
    late = [Fault("dropout", sensor="chassis_accel", start=100.0)]
    a = _run_stop(None, surface="wet_asphalt", controller="pid_slip")
    b = _run_stop(late, surface="wet_asphalt", controller="pid_slip")
    assert len(a) == len(b)
    for (oa, ia), (ob, ib) in zip(a, b, strict=True):
        np.testing.assert_array_equal(oa, ob)
        assert ia["estimated"] == ib["estimated"]


@pytest.mark.parametrize("kw", [
    {"surface": "dry_asphalt", "controller": "rule_based"},
    {"surface": "snow", "controller": "pid_slip", "v0": 15.0},
    {"surface": "ice", "controller": "full_brake", "v0": 10.0},
    {"surface": "dry_asphalt", "controller": "adaptive_slip", "world": "multibody"},
    {"surface": "snow", "controller": "pid_slip", "vehicle": "robot", "v0": 2.0},
    {"surface": "wet_asphalt", "controller": "pid_slip", "vehicle": "trailer", "gnss": True},
])
def test_without_faults_detection_changes_no_number(kw: dict) -> None:
    kw = dict(kw)
    ctrl_name, surface = kw.pop("controller"), kw.pop("surface")
    v0 = kw.pop("v0", 25.0)
    runs = []
    for detect in (True, False):
        env = gym.make(ABS, surface=surface, initial_speed=v0, **kw)
        p = env.unwrapped.sensing.pipeline
        p.config = dataclasses.replace(p.config, detect_faults=detect)
        ctrl = make_controller(ctrl_name, env)
        obs, info = env.reset(seed=11)
        ctrl.reset()
        out = []
        while True:
            obs, r, term, trunc, info = env.step(ctrl.act(obs, info))
            e = dict(info["estimated"])
            if detect:
                assert e.pop("faults") == (), e
            else:
                e.pop("faults")
            out.append((obs.tobytes(), r, e))
            if term or trunc:
                break
        runs.append(out)
    assert runs[0] == runs[1]


def _pipeline() -> EstimatorPipeline:
    kp = KalmanParams(mass=375.0, radius=0.305, inertia=1.2, accel_noise_std=0.05,
                      omega_noise_std=0.004, omega_lag=0.0005, omega_model_psd=0.07)
    return EstimatorPipeline(PipelineConfig(kalman=kp, nominal_load=3679.0,
                                            consistency_checks=True))


def _braking(j: int, k: int = 10, rng=None) -> StepSamples:
    """A steady stop at 5 m/s^2 from 25 m/s: Fx = −1875 N, τ = R·Fx + J·ω̇."""
    t = 0.01 * j + np.arange(1, k + 1) * 1e-3
    v = 25.0 - 5.0 * t
    w = v / 0.305
    noise = (lambda s: rng.normal(0.0, s, k)) if rng is not None else (lambda s: 0.0)
    tau = 0.305 * -1875.0 + 1.2 * (-5.0 / 0.305)
    return StepSamples(t=t, circumferential=np.zeros(k), encoder_angle=25.0 * t / 0.305
                       - 2.5 * t * t / 0.305, encoder_omega=w + noise(0.004),
                       accel=np.full(k, -5.0) + noise(0.05), torque=np.full(k, tau) + noise(10))


def test_a_long_accelerometer_dropout_does_not_diverge() -> None:
    # The steady-state gain with the a_x column removed has an eigenvalue > 1 (the
    # estimate diverged to 1e78 within two seconds); the pipeline now switches to the
    # full filter while a measurement is missing.
    rng = np.random.default_rng(0)
    p = _pipeline()
    p.reset(25.0 / 0.305)
    for j in range(300):
        s = _braking(j, rng=rng)
        if 50 <= j < 250:
            s = s._replace(accel=np.full(10, np.nan))
        est = p.update(s)
        v_true = 25.0 - 5.0 * float(s.t[-1])
        assert abs(est["speed"] - v_true) < 0.3, (j, est["speed"], v_true)
        assert abs(est["friction_force"] + 1875.0) < 300.0, (j, est["friction_force"])
    assert not p._full_on[0] or p._clean[0] > 0  # back to (or on its way to) the fast path


def test_a_bias_step_is_excluded_and_readmitted() -> None:
    rng = np.random.default_rng(1)
    p = _pipeline()
    p.reset(25.0 / 0.305)
    flags = []
    for j in range(200):
        s = _braking(j, rng=rng)
        if 60 <= j < 120:
            s = s._replace(accel=s.accel + 1.0)
        flags.append("accel_inconsistent" in p.update(s)["faults"])
    assert not any(flags[:60]) and all(flags[64:120]) and not any(flags[135:])


# ======================================================================================
# reproducibility: same seed, same episode — after pickling and in subprocesses
# ======================================================================================

ENV_KW = {"faults": "random", "randomize": True, "initial_speed": (10.0, 30.0)}


def _actions(n: int, k: int = 1) -> np.ndarray:
    return np.random.default_rng(3).uniform(-1, 1, size=(n, k, 1)).astype(np.float32)


def test_pickled_env_with_faults_continues_identically() -> None:
    env = gym.make(ABS, **ENV_KW)
    env.reset(seed=4)
    for a in _actions(30)[:, 0]:
        env.step(a)
    clone = pickle.loads(pickle.dumps(env))
    for a in _actions(60)[:, 0]:
        r1, r2 = env.step(a), clone.step(a)
        np.testing.assert_array_equal(r1[0], r2[0])
        assert r1[1] == r2[1] and r1[4]["estimated"] == r2[4]["estimated"]
        if r1[2] or r1[3]:
            break


def _make_env() -> gym.Env:
    import tire_env  # noqa: F401, F811  (registers the ids in a fresh subprocess)

    return gym.make(ABS, **ENV_KW)


def test_async_vector_env_matches_sync() -> None:
    fns = [_make_env, _make_env]
    sync = gym.vector.SyncVectorEnv(fns)
    asyn = gym.vector.AsyncVectorEnv(fns, context="spawn")
    try:
        o1, _ = sync.reset(seed=[5, 6])
        o2, _ = asyn.reset(seed=[5, 6])
        np.testing.assert_array_equal(o1, o2)
        for a in _actions(60, 2):
            r1, r2 = sync.step(a), asyn.step(a)
            for x, y in zip(r1[:4], r2[:4], strict=True):
                np.testing.assert_array_equal(x, y)
    finally:
        sync.close()
        asyn.close()


def test_sb3_subproc_vec_env_matches_dummy() -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    dummy = DummyVecEnv([_make_env, _make_env])
    sub = SubprocVecEnv([_make_env, _make_env], start_method="forkserver")
    try:
        dummy.seed(21)
        sub.seed(21)
        np.testing.assert_array_equal(dummy.reset(), sub.reset())
        for a in _actions(50, 2):
            o1, r1, d1, _ = dummy.step(a)
            o2, r2, d2, _ = sub.step(a)
            np.testing.assert_array_equal(o1, o2)
            # DummyVecEnv keeps rewards in float32, SubprocVecEnv passes float64 on
            np.testing.assert_array_equal(r1.astype(np.float32), r2.astype(np.float32))
            np.testing.assert_array_equal(d1, d2)
    finally:
        dummy.close()
        sub.close()


def test_resolve_faults_accepts_the_documented_forms() -> None:
    f = Fault("bias_step", start=1.0, duration=0.5, bias=-2.0)
    assert resolve_faults(None) == ()
    assert resolve_faults("random") == "random"
    assert resolve_faults(f) == (f,)
    assert resolve_faults([f.__dict__ | {}]) == (f,)
    assert resolve_faults({"kind": "encoder_stuck"}) == (Fault("encoder_stuck"),)
    assert Fault("saturation", sensor="chassis_accel").limit == pytest.approx(0.4 * 9.81)
    assert Fault("dropout").end == math.inf
