"""The compiled core (tire_env/core) against the numpy reference (tests/numpy_reference.py):
to round-off over every vehicle preset and surface, both brake actuators, imposed and
quasi-static loads (with load transfer), μ-jumps, locks, spin-ups and standstill; and the
core run uncompiled (NUMBA_DISABLE_JIT=1) gives the compiled episode."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import numpy_reference as ref
import pytest

from tire_env.core import tire as kt
from tire_env.core import wheel as kw
from tire_env.core.layout import friction_constants, tire_constants
from tire_env.params import VEHICLES, get_vehicle
from tire_env.physics import tire as T
from tire_env.physics.wheel import (
    WheelModel,
    WheelState,
    _FrictionArrays,
    initial_state,
    step,
    wheel_constants,
)
from tire_env.physics.world import QuasiStaticWorld
from tire_env.surfaces import SURFACES, Road

ROOT = Path(__file__).resolve().parents[1]
RTOL = 1e-11  # round-off: the kernels and numpy differ at most in exp's last bit


def _close(got: object, want: object, rtol: float = RTOL, atol: float = 1e-12) -> None:
    np.testing.assert_allclose(np.asarray(got, dtype=float), np.asarray(want, dtype=float),
                               rtol=rtol, atol=atol)


def _friction_arrays(names: list[str]) -> _FrictionArrays:
    return _FrictionArrays(*(np.array([getattr(SURFACES[n], k) for n in names])
                             for k in _FrictionArrays._fields))


@pytest.mark.parametrize("vehicle", sorted(VEHICLES))
def test_tire_functions_equal_the_reference_on_every_surface(vehicle: str) -> None:
    tire = get_vehicle(vehicle).tire
    rng = np.random.default_rng(1)
    fz = np.concatenate([[0.0, 1e-3, tire.nominal_load, 50 * tire.nominal_load],
                         rng.uniform(0.0, 3.0 * tire.nominal_load, 400)])
    v = np.concatenate([[0.0, 0.0, 30.0, 60.0], rng.uniform(0.0, 60.0, 400)])
    a, r_e = T.contact_geometry(fz, v, tire)
    a_ref, r_ref = ref.contact_geometry(fz, v, tire)
    _close(a, a_ref)
    _close(r_e, r_ref)
    _close(T.vertical_stiffness(v, tire), ref.vertical_stiffness(v, tire))
    _close(T.slip_stiffness(a, fz, tire), ref.slip_stiffness(a_ref, fz, tire))
    _close(T.friction_load_factor(fz, tire), ref.friction_load_factor(fz, tire))
    # scalars in, floats out
    assert type(T.contact_half_length(3000.0, 10.0, tire)) is float
    assert T.contact_half_length(3000.0, 10.0, tire) == pytest.approx(
        float(ref.contact_geometry(3000.0, 10.0, tire)[0]), rel=RTOL)
    slip = np.linspace(-1.0, 1.0, 201)
    for name, surf in SURFACES.items():
        for speed in (0.0, 5.0, 30.0):
            got = T.mu_slip_curve(surf, slip, normal_load=tire.nominal_load, speed=speed,
                                  tire=tire)
            _close(got, ref.mu_slip_curve(surf, slip, tire.nominal_load, speed, tire))
            assert np.all(np.sign(got) == np.sign(slip)), name


def test_transient_tire_equals_the_reference_over_random_states() -> None:
    rng = np.random.default_rng(2)
    for vehicle in VEHICLES:
        p = get_vehicle(vehicle)
        model = WheelModel.from_vehicle(p)
        c = tire_constants(p.tire)
        damping = float(ref.contact_damping(model, 1e-3))
        for name, surf in SURFACES.items():
            fc = friction_constants(surf)
            n = 200
            v = rng.uniform(0.0, 40.0, n)
            v[:20] = 0.0
            fz = rng.uniform(0.0, 2.0 * p.normal_load, n)
            w = v / p.rolling_radius * rng.uniform(0.0, 1.3, n)
            u = rng.uniform(-0.02, 0.02, n)
            want = ref.tire_forces(v, w, u, fz, p.tire, surf, damping)
            got = np.array([kt.transient(fz[i], v[i], w[i], u[i], damping, c, fc)
                            for i in range(n)])
            _close(got[:, 0], want.half_length)
            _close(got[:, 1], want.rolling_radius)
            _close(got[:, 2], want.relaxation)
            _close(got[:, 4], want.mu, atol=1e-12)
            assert name and np.all(np.abs(got[:, 4]) < 2.0)


def _random_states(rng: np.random.Generator, model: WheelModel, n: int) -> WheelState:
    v = rng.uniform(0.0, 45.0, n)
    v[: n // 10] = 0.0  # at rest
    v[n // 10: n // 5] = rng.uniform(0.0, 0.3, n // 10)  # creeping to a stop
    r = float(np.mean(T.effective_radius(np.mean(model.normal_load), 10.0, model.tire)))
    w = v / r * rng.uniform(0.0, 1.4, n)
    w[n // 5: n // 4] = 0.0  # locked
    return WheelState(v=v, omega=w, u=rng.uniform(-0.01, 0.01, n),
                      brake=rng.uniform(0.0, 2000.0, n), drive=rng.uniform(-200, 600, n),
                      x=rng.uniform(0.0, 100.0, n), ax=rng.uniform(-10.0, 3.0, n),
                      angle=rng.uniform(0.0, 100.0, n))


@pytest.mark.parametrize("vehicle", sorted(VEHICLES))
@pytest.mark.parametrize("brake", ["hydraulic", "brake_by_wire"])
@pytest.mark.parametrize("load", ["static", "transfer", "imposed"])
def test_one_step_equals_the_reference(vehicle: str, brake: str, load: str) -> None:
    p = get_vehicle(vehicle).with_brake(brake)
    rng = np.random.default_rng(abs(hash((vehicle, brake, load))) % 2**32)
    n = 600
    names = list(SURFACES)
    surfaces = [names[i % len(names)] for i in range(n)]
    model = WheelModel.from_vehicle(p, load_transfer=load == "transfer",
                                    normal_load=rng.uniform(0.5, 1.5, n) * p.normal_load,
                                    mass=rng.uniform(0.8, 1.3, n) * p.mass)
    s = _random_states(rng, model, n)
    b = rng.uniform(-100.0, 1.3 * p.brake.max_torque, n)
    d = rng.uniform(-1.2, 1.2, n) * p.motor.max_torque
    fz = rng.uniform(0.0, 2.0 * p.normal_load, n) if load == "imposed" else None
    for dt in (1e-3, 5e-3):
        st, out = step(s, b, d, model, _friction_arrays(surfaces), dt, normal_load=fz)
        want_s, want_o = ref.step(s, b, d, model, _friction_arrays(surfaces), dt, fz)
        for k, val in want_s.items():
            _close(getattr(st, k), val, atol=1e-11)
        for k, val in want_o.items():
            _close(getattr(out, k), val, atol=1e-9)


def test_trajectories_equal_the_reference_through_locks_releases_and_mu_jumps() -> None:
    """A whole stop per wheel (ABS-like pulsing, locks, releases, the road's μ jumping
    under the wheel), the reference stepping the same commands: to round-off."""
    p = get_vehicle("passenger_car")
    n, dt = 64, 1e-3
    model = WheelModel.from_vehicle(p, load_transfer=True, normal_load=np.full(n, p.normal_load),
                                    mass=np.full(n, p.mass))
    roads = [Road.mu_jump("dry_asphalt", "ice", 10.0 + i) if i % 2 else
             Road.mu_jump("snow", "wet_asphalt", 5.0 + i) for i in range(n)]
    rng = np.random.default_rng(5)
    s = initial_state(rng.uniform(10.0, 35.0, n), model)
    sr = s
    for k in range(3000):
        fric = _FrictionArrays(*(np.array([getattr(r.surface_at(x), f) for r, x in
                                           zip(roads, s.x, strict=True)])
                                 for f in _FrictionArrays._fields))
        level = 0.9 * p.brake.max_torque * ((k // 50 + np.arange(n)) % 3 != 0)
        s, out = step(s, level, 0.0, model, fric, dt)
        want_s, _ = ref.step(sr, level, 0.0, model, fric, dt)
        sr = WheelState(**want_s)
        # hold the reference on the kernel's state (a Coulomb lock decides on one bit);
        # the per-step agreement and the drift over 50 steps are what is checked
        if k % 50 == 49:
            for f in WheelState._fields:
                _close(getattr(s, f), getattr(sr, f), rtol=1e-8, atol=1e-8)
            sr = s
    assert np.all(s.v < 35.0)


def test_single_wheel_kernel_equals_the_batch_kernel_bit_for_bit() -> None:
    """env i of a vector env and the single env run the same substep: advance on one
    wheel and advance_batch on N give the same bits."""
    rng = np.random.default_rng(9)
    p = get_vehicle("passenger_car")
    model = WheelModel.from_vehicle(p, load_transfer=True)
    c = wheel_constants(model, 1e-3)
    n = 32
    s = _random_states(rng, model, n)
    st = np.array(s)
    fcs = np.stack([friction_constants(SURFACES[nm]) for nm in
                    [list(SURFACES)[i % len(SURFACES)] for i in range(n)]])
    b = rng.uniform(0.0, 2000.0, n)
    d = rng.uniform(0.0, 500.0, n)
    batch, out = st.copy(), np.empty((7, n))
    rec = np.zeros((5, n, 11))
    kw.advance_batch(batch, out, np.broadcast_to(c, (n, c.size)), fcs, b, d, np.full(n, -1.0),
                     10, rec)
    for i in range(n):
        one, o1 = st[:, i].copy(), np.empty(7)
        rows = np.empty((10, 8))
        kw.advance(one, o1, c, fcs[i], b[i], d[i], -1.0, 10, 0.0, rows)
        assert one.tobytes() == batch[:, i].tobytes()
        assert o1.tobytes() == out[:, i].tobytes()
        assert rows[:, 1].tobytes() == rec[0, i, 1:].tobytes()  # the recorded angles


@pytest.mark.parametrize("surface", ["dry_asphalt", "ice"])
def test_a_step_that_would_reverse_the_body_ends_at_rest_after_v2_over_2a(surface: str
                                                                           ) -> None:
    """A full-brake stop from 2 m/s, step by step: the body speed never goes negative,
    and the last step, which at its deceleration would reverse the body, ends it at rest
    (v exactly 0) after the exact distance v²/(2|a|) of that deceleration, not v·dt."""
    car = get_vehicle("passenger_car")
    model = WheelModel.from_vehicle(car)
    s = initial_state(2.0, model)
    drag = 0.5 * car.air_density * car.drag_area / car.wheels
    for _ in range(20000):
        prev = s
        s, o = step(s, car.brake.max_torque, 0.0, model, SURFACES[surface], 1e-3)
        assert s.v >= 0.0
        if s.v == 0.0:
            break
    a = (o.fx - drag * prev.v * prev.v) / car.mass
    assert prev.v > 0.0 and prev.v + 1e-3 * a < 0.0  # the step would have reversed it
    assert s.x - prev.x == pytest.approx(prev.v**2 / (2.0 * -a), rel=1e-12)


def test_world_on_a_mu_jump_looks_up_the_surface_before_each_step() -> None:
    p = get_vehicle("passenger_car")
    road = Road.mu_jump("dry_asphalt", "ice", 3.0)
    world = QuasiStaticWorld(p, road)
    world.reset(25.0)
    into = QuasiStaticWorld(p, road)  # the rows written to an array instead
    into.reset(25.0)
    model = world.model
    s = WheelState(*(np.array([x]) for x in world.state))
    for _ in range(40):
        rows: list = []
        world.advance(10, 1200.0, 0.0, rows)
        out = np.empty((10, 8))
        into.advance(10, 1200.0, 0.0, out=out)
        assert out.tolist() == [list(r) for r in rows] and into.state == world.state
        for _ in range(10):
            st, _o = ref.step(s, 1200.0, 0.0, model, road.surface_at(float(s.x[0])), 1e-3)
            s = WheelState(**st)
        for f in WheelState._fields:
            _close(getattr(world.state, f), getattr(s, f)[0], rtol=1e-9, atol=1e-10)
        s = WheelState(*(np.array([x]) for x in world.state))
    assert world.state.x > 3.0 and world.surface.name == "ice"


_EPISODE = """
import json, sys
import gymnasium as gym
import numpy as np
import tire_env
from tire_env.core import _jit
if sys.argv[2] == "single":
    env = gym.make("tire_env/ABS-v0", observation=sys.argv[1])
    obs, _ = env.reset(seed=3)
    out = [obs.tolist()]
    for k in range(15):
        obs, r, term, trunc, info = env.step(np.array([0.8 if k % 4 else 0.2], np.float32))
        out.append(obs.tolist() + [r, info["true"]["speed"]])
else:  # the native vector env, 4 wheels on 2 threads (ranges of 2 wheels)
    from tire_env.envs import _vector_parts, vector_sensors
    _vector_parts.SHARD_ROWS = 2
    vector_sensors._SENSE_ROWS = vector_sensors._SENSE_MIN = 2
    env = gym.make_vec("tire_env/ABS-v0", num_envs=4, vectorization_mode="vector_entry_point",
                       observation=sys.argv[1], num_threads=2)
    obs, _ = env.reset(seed=3)
    out = [obs.ravel().tolist()]
    for k in range(15):
        a = np.full((4, 1), 0.8 if k % 4 else 0.2, np.float32)
        obs, r, term, trunc, info = env.step(a)
        out.append(obs.ravel().tolist() + r.tolist() + info["true"]["speed"].tolist())
print(json.dumps({"jit": _jit.JIT, "rows": out}))
"""


@pytest.mark.parametrize("observation, kind", [("true", "single"), ("estimated", "single"),
                                               ("estimated", "vector")])
def test_uncompiled_core_runs_the_same_episode(observation: str, kind: str) -> None:
    """NUMBA_DISABLE_JIT=1: the same source runs as plain Python, with the compiled run's
    episode (to round-off: libm's and LLVM's exp may differ in the last bit); the native
    vector env too, on its threads."""
    runs = {}
    for disable in ("0", "1"):
        env = dict(os.environ, NUMBA_DISABLE_JIT=disable,
                   PYTHONPATH=os.pathsep.join([str(ROOT)] + sys.path))
        res = subprocess.run([sys.executable, "-c", _EPISODE, observation, kind], env=env,
                             capture_output=True, text=True, timeout=600, cwd=ROOT)
        assert res.returncode == 0, res.stderr[-2000:]
        runs[disable] = json.loads(res.stdout.strip().splitlines()[-1])
    assert runs["0"]["jit"] is True and runs["1"]["jit"] is False
    flat = {k: np.concatenate([np.asarray(r, dtype=float) for r in run["rows"]])
            for k, run in runs.items()}
    extra = 2 if kind == "single" else 2 * 4  # (reward and true speed of each env)
    assert flat["0"].size == 15 * extra + 16 * len(runs["0"]["rows"][0])
    _close(flat["1"], flat["0"], rtol=1e-9, atol=1e-9)
