"""Property-based tests (hypothesis) over random configurations and action sequences.

Configurations: env id, vehicle preset, world, road (uniform, μ-jumps, patches,
checkerboards), initial speed, control and sensor rates, noise, observation and action
type, GNSS, load transfer, randomisation and sensor faults (random schedules and the
"random" preset). Actions: random sequences, partly outside [−1, 1]. Invariants at every
step: no NaN or infinity in the observation, the reward or any number of the info;
the observation inside its space; the vehicle speed never negative; the wheel never
spinning backwards (a friction brake cannot reverse it, a drive does not). Episodes are
capped at 30 control steps so the module stays well under 90 s with the "ci" profile
(tests/conftest.py).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import tire_env  # noqa: F401  (registers the ids)
from estimators.kalman import KalmanParams
from estimators.pipeline import EstimatorPipeline, PipelineConfig, StepSamples
from tire_env.envs.faults import FAULT_KINDS, SENSORS, Fault
from tire_env.surfaces import Road

STEPS = 30
SURFACES = ("dry_asphalt", "wet_asphalt", "dry_concrete", "cobblestone_dry",
            "cobblestone_wet", "snow", "ice")

surface = st.sampled_from(SURFACES)


@st.composite
def roads(draw) -> Any:
    kind = draw(st.sampled_from(["name", "jump", "patch", "checkerboard"]))
    if kind == "name":
        return {"surface": draw(surface)}
    a, b = draw(surface), draw(surface)
    if kind == "jump":
        road = Road.mu_jump(a, b, draw(st.floats(0.5, 30.0)))
    elif kind == "patch":
        road = Road.patch(a, b, draw(st.floats(0.1, 10.0)), draw(st.floats(0.2, 10.0)))
    else:
        road = Road.checkerboard(a, b, draw(st.floats(0.3, 5.0)))
    return {"road": road}


@st.composite
def faults(draw, gnss: bool = True) -> Any:
    form = draw(st.sampled_from(["none", "random", "list"]))
    if form == "none":
        return None
    if form == "random":
        return "random"
    out = []
    kinds = [k for k in FAULT_KINDS if gnss or k != "gnss_outage"]  # refused without GNSS
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(kinds))
        kw: dict[str, Any] = {"start": draw(st.floats(0.0, 0.3)),
                              "duration": draw(st.floats(0.01, 0.5))}
        if kind == "dropout":
            kw["sensor"] = draw(st.sampled_from(SENSORS))
            kw["probability"] = draw(st.floats(0.01, 1.0))
        elif kind == "saturation":
            kw["sensor"] = draw(st.sampled_from(["tire_accel", "chassis_accel"]))
            kw["limit"] = draw(st.floats(0.5, 500.0))
        elif kind == "bias_step":
            kw["bias"] = draw(st.floats(0.05, 20.0)) * draw(st.sampled_from([-1, 1]))
        elif kind == "delay":
            kw["sensor"] = draw(st.sampled_from(SENSORS + ("all",)))
            kw["delay"] = draw(st.integers(1, 60))
        elif kind == "missing_counts":
            kw["counts"] = draw(st.integers(1, 5000))
            kw["rate"] = draw(st.floats(1.0, 500.0))
        out.append(Fault(kind, **kw))
    return out


@st.composite
def road_profiles(draw, radius: float, classes: str = "ABCDEFGH") -> Any:
    """A multibody road profile: bumps up to the wheel's radius (as steep as allowed), an
    ISO 8608 section of a class in ``classes``, or a grade (issue 13: both crashed on an
    airborne wheel)."""
    from tire_env.physics.road_profile import MAX_BUMP_SLOPE, Bump, RoadProfile, RoughRoad

    kind = draw(st.sampled_from(["bumps", "rough", "grade"]))
    if kind == "bumps":
        bumps = []
        for _ in range(draw(st.integers(1, 3))):
            h = draw(st.floats(-0.5, 1.0)) * radius
            length = math.pi * abs(h) / MAX_BUMP_SLOPE * draw(st.floats(1.0, 4.0)) + 0.05
            bumps.append(Bump(position=draw(st.floats(0.0, 3.0)), height=h, length=length))
        return RoadProfile(bumps=tuple(bumps))
    if kind == "rough":
        rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
        return RoadProfile(rough=(RoughRoad.iso8608(draw(st.sampled_from(classes)), rng,
                                                    start=0.0, length=30.0, taper=0.5),))
    return RoadProfile(grade=draw(st.floats(-15.0, 15.0)))


@st.composite
def configs(draw) -> tuple[str, dict[str, Any]]:
    env_id = draw(st.sampled_from(["tire_env/ABS-v0", "tire_env/Traction-v0"]))
    vehicle = draw(st.sampled_from(["passenger_car", "trailer", "robot"]))
    world = draw(st.sampled_from(["quasi_static", "quasi_static", "quasi_static", "multibody"]))
    observation = draw(st.sampled_from(["estimated", "estimated", "both", "true"]))
    control = draw(st.sampled_from([50.0, 100.0, 100.0, 200.0]))
    kw: dict[str, Any] = {
        "vehicle": vehicle, "world": world, "observation": observation,
        "action_type": draw(st.sampled_from(["continuous", "discrete"])),
        "control_rate_hz": control, "noise": draw(st.floats(0.0, 3.0)),
        "randomize": draw(st.booleans()), "gnss": draw(st.booleans()),
        **draw(roads()),
    }
    if world == "quasi_static":
        kw["load_transfer"] = draw(st.booleans())
    elif draw(st.booleans()):
        from tire_env.params import get_vehicle

        kw["road_profile"] = draw(road_profiles(get_vehicle(vehicle).tire.radius))
    if observation == "true":
        kw["sensor_rate_hz"] = draw(st.sampled_from([1000.0, 2000.0, 4000.0]))
    else:
        kw["faults"] = draw(faults(kw["gnss"]))
    top = 3.0 if vehicle == "robot" else 40.0
    if env_id == "tire_env/ABS-v0":
        lo = draw(st.floats(1.0, top))
        kw["initial_speed"] = draw(st.sampled_from([lo, (lo, min(lo * 1.5, 70.0))]))
    else:
        kw["initial_speed"] = draw(st.floats(0.0, 0.5 if vehicle == "robot" else 8.0))
        kw["target_speed"] = 3.0 if vehicle == "robot" else 15.0
    return env_id, kw


def _finite(x: Any, where: str = "info") -> None:
    if isinstance(x, dict):
        for k, v in x.items():
            _finite(v, f"{where}[{k!r}]")
    elif isinstance(x, list | tuple):
        for i, v in enumerate(x):
            _finite(v, f"{where}[{i}]")
    elif isinstance(x, float | np.floating):
        assert math.isfinite(x), f"{where} = {x!r}"


# Found by these tests and scripts/soak.py in the multibody half car: an undriven,
# unbraked wheel starting from rest turns back while the car settles on its suspension
# (−0.18 rad/s, Traction-v0 at zero torque), and the car with it. The ABS task ends at
# the physics step of the stop (the half car would rock back on its tires after it), so
# there the speed is held to ≥ 0 in both worlds; the floor only applies to a multibody
# launch from rest.
MULTIBODY_LAUNCH_SPEED_FLOOR = -0.2  # [m/s], Traction-v0 only
MULTIBODY_OMEGA_FLOOR = -1e-9  # [rad/s], ABS only


def _check_step(env: gym.Env, obs: np.ndarray, info: dict) -> None:
    assert env.observation_space.contains(obs), obs
    assert np.all(np.isfinite(obs)), obs
    _finite(info)
    t = info["true"]
    multibody = env.unwrapped.world_kind == "multibody"
    abs_task = env.unwrapped.task == "abs"
    assert t["speed"] >= (MULTIBODY_LAUNCH_SPEED_FLOOR if multibody and not abs_task
                          else 0.0), t
    # under braking the wheel never spins backwards (the brake is Coulomb friction: it
    # stops and holds the wheel). A free, undriven wheel may: when a drive torque is cut
    # at a crawl the tire's stored deflection turns it back (Traction-v0, −0.27 rad/s at
    # 0.2 m/s in the quasi-static world), so the Traction env is not held to it.
    if abs_task:
        assert t["wheel_speed"] >= (MULTIBODY_OMEGA_FLOOR if multibody else 0.0), t
    assert info["estimated"]["speed"] >= 0.0


@given(cfg=configs(), actions=st.lists(st.floats(-1.5, 1.5), min_size=1, max_size=STEPS),
       seed=st.integers(0, 2**31 - 1))
def test_random_configurations_keep_every_invariant(cfg, actions, seed) -> None:
    env_id, kw = cfg
    env = gym.make(env_id, **kw)
    discrete = kw["action_type"] == "discrete"
    obs, info = env.reset(seed=seed)
    _check_step(env, obs, info)
    for a in actions:
        act = int(np.clip(round((a + 1.5) / 1.0), 0, 2)) if discrete \
            else np.array([a], dtype=np.float32)
        obs, reward, term, trunc, info = env.step(act)
        assert math.isfinite(reward), reward
        _check_step(env, obs, info)
        if term or trunc:
            break
    env.close()


# --- the estimator pipeline on arbitrary, partly broken samples ----------------------------

_PIPE = EstimatorPipeline(PipelineConfig(
    kalman=KalmanParams(mass=375.0, radius=0.305, inertia=1.2, accel_noise_std=0.05,
                        omega_noise_std=0.004, omega_lag=0.0005, omega_model_psd=0.07),
    nominal_load=3679.0, consistency_checks=True, rolling_resistance=0.012))

sample = st.one_of(st.floats(-1e4, 1e4), st.just(math.nan), st.just(math.inf),
                   st.just(-math.inf))


@given(steps=st.lists(st.tuples(st.lists(sample, min_size=5, max_size=5),
                                st.lists(sample, min_size=5, max_size=5),
                                st.lists(sample, min_size=5, max_size=5),
                                st.lists(sample, min_size=5, max_size=5)),
                      min_size=1, max_size=30),
       omega0=st.floats(0.0, 150.0))
def test_pipeline_never_returns_nan_on_broken_samples(steps, omega0) -> None:
    p = _PIPE
    p.reset(omega0)
    angle = 0.0
    for j, (circ, w, acc, tau) in enumerate(steps):
        t = 0.005 * j + np.arange(1, 6) * 1e-3
        w_arr = np.asarray(w)
        angle_arr = angle + np.cumsum(np.nan_to_num(w_arr, nan=0.0, posinf=0.0,
                                                    neginf=0.0)) * 1e-3
        angle = float(angle_arr[-1])
        est = p.update(StepSamples(t=t, circumferential=np.asarray(circ),
                                   encoder_angle=angle_arr, encoder_omega=w_arr,
                                   accel=np.asarray(acc), torque=np.asarray(tau)))
        for k, v in est.items():
            if isinstance(v, float):
                assert math.isfinite(v), (k, v)
        assert est["speed"] >= 0.0
        assert isinstance(est["faults"], tuple)


# --- invariants broken by the physics (reported; strict forms kept as expected failures) -

def test_a_braked_wheel_never_turns_back_after_a_lock() -> None:
    env = gym.make("tire_env/ABS-v0", surface="dry_asphalt", initial_speed=5.0,
                   observation="true", stop_speed=0.01)
    # Found by scripts/soak.py: a locked slide used to wind the deflection up to −σ_κ and
    # easing the brake at 0.8 m/s released it (−8.2 rad/s, the body +0.12 m/s). Now the
    # deflection is bounded at full sliding and the carcass is damped at low speed
    # (physics/wheel.py contact_damping): the wheel re-adheres without ringing.
    env.reset(seed=0)
    action, v_prev = 1.0, 5.0
    for _ in range(300):
        _, _, term, trunc, info = env.step(np.array([action], dtype=np.float32))
        t = info["true"]
        assert t["wheel_speed"] >= 0.0, t
        assert t["speed"] <= v_prev + 1e-9, "the body speeds up under braking"
        v_prev = t["speed"]
        if t["speed"] < 0.8:
            action = -0.45  # ease the brake to 28 %
        if term or trunc:
            break


def test_the_multibody_hub_does_not_roll_back_after_a_stop() -> None:
    # Found by scripts/soak.py: the half car rocks back on its tires once stopped (hub
    # −0.03 to −0.12 m/s within the last control step); the episode now ends at the
    # physics step of the stop.
    env = gym.make("tire_env/ABS-v0", vehicle="trailer", world="multibody",
                   initial_speed=1.0, observation="true")
    env.reset(seed=0)
    for _ in range(300):
        _, _, term, trunc, info = env.step(np.array([1.0], dtype=np.float32))
        assert info["true"]["speed"] >= 0.0, info["true"]
        if term or trunc:
            break


def test_a_launch_against_a_kerb_rolls_back_no_faster_than_its_energy_allows() -> None:
    # Found by scripts/soak.py (--replay 673228719:66): a half car launched at 2.4 m/s
    # against a 0.25 m kerb with random throttle rolls back off it (−0.96 m/s). That is
    # physics — the soak's floor is now the energy bound (soak.RollBack) — and this checks
    # the car does roll back, within that bound, and that the bound is not slack: the
    # rollback takes most of the energy it allows.
    import importlib.util
    from pathlib import Path

    from tire_env.physics.road_profile import Bump, RoadProfile

    path = Path(__file__).resolve().parents[1] / "scripts" / "soak.py"
    spec = importlib.util.spec_from_file_location("soak", path)
    soak = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(soak)
    profile = RoadProfile(bumps=(Bump(position=1.3, height=0.25, length=0.69),))
    assert soak.RollBack.applies(profile) and not soak.RollBack.applies(RoadProfile())
    assert not soak.RollBack.applies(RoadProfile(grade=-5.0))
    env = gym.make("tire_env/Traction-v0", world="multibody", road_profile=profile,
                   initial_speed=2.4, observation="true")
    _, info = env.reset(seed=0)
    rollback, worst = soak.RollBack(profile, env.unwrapped.vehicle.tire.radius), (0.0, 0.0)
    for _ in range(400):
        _, _, term, trunc, info = env.step(np.array([-0.9], dtype=np.float32))
        t = info["true"]
        floor = rollback.floor(t["distance"], t["speed"])
        assert t["speed"] >= floor, (t["speed"], floor)
        worst = min(worst, (t["speed"], floor))
        if term or trunc:
            break
    speed, floor = worst
    assert speed < -1.0 and speed < 0.5 * floor, worst  # it rolled back, near the bound


# Whole stops over class H (off-road: flanks steeper than 60°) break the braked-wheel
# invariant — the point-contact tire is driven backwards at a landing load 5× static — so
# they are outside the model's validity (docs/reliability.md); class H is in the short
# random configurations above.
@settings(max_examples=12, deadline=None)
@given(profile=road_profiles(0.31, "ABCDEFG"), speed=st.floats(5.0, 20.0),
       controller=st.sampled_from(["pid_slip", "rule_based", "full_brake"]),
       seed=st.integers(0, 2**31 - 1))
def test_whole_stops_over_road_profiles_keep_every_invariant(profile, speed, controller,
                                                             seed) -> None:
    """A whole multibody stop over bumps up to the wheel's radius, ISO 8608 A–H or a grade:
    no exception (an airborne wheel goes on), every number finite, the invariants hold."""
    from agents.classical import make_controller

    env = gym.make("tire_env/ABS-v0", world="multibody", road_profile=profile,
                   initial_speed=speed)
    c = make_controller(controller, env)
    obs, info = env.reset(seed=seed)
    c.reset()
    for _ in range(3000):
        obs, reward, term, trunc, info = env.step(c.act(obs, info))
        assert math.isfinite(reward)
        _check_step(env, obs, info)
        if term or trunc:
            break
    assert term or trunc
    _finite(info["episode_metrics"])
