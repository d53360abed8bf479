"""Brush tire and single-wheel world, held to analytic cases with numbers."""

from __future__ import annotations

import numpy as np
import pytest

from tire_env.metrics import ideal_distance_uniform, ideal_stopping_distance
from tire_env.params import GRAVITY, get_vehicle
from tire_env.physics import tire as T
from tire_env.physics.wheel import (
    WheelModel,
    initial_state,
    simulate,
    simulate_batch,
    step,
)
from tire_env.surfaces import Road, Surface

CAR = get_vehicle("passenger_car")
FLAT = Surface("flat_0.8", 0.8, 0.8, 0.8, 10.0)  # μ independent of sliding speed


def test_brush_equals_pacejka_for_equal_friction() -> None:
    # μ_s = μ_k: Pacejka (2012, eq. 3.21): μ = μ(3θσ − 3(θσ)² + (θσ)³) up to σ = 1/θ.
    fz, cx, mu = 4000.0, 80e3, 0.9
    theta = cx / (3 * mu * fz)
    kappa = -np.linspace(0.0, 0.5, 501)
    sigma = np.abs(kappa / (1 + kappa))
    ts = np.minimum(theta * sigma, 1.0)
    expected = -mu * (3 * ts - 3 * ts**2 + ts**3)
    got = T.brush_mu(kappa, np.full_like(kappa, fz), cx, 0.0, Surface("m", mu, mu, mu, 1.0))
    np.testing.assert_allclose(got, expected, atol=1e-12)


def test_slip_stiffness_is_the_initial_slope() -> None:
    fz, v = CAR.normal_load, 20.0
    a = T.contact_half_length(fz, v, CAR.tire)
    cx = T.slip_stiffness(a, fz, CAR.tire)
    k = 1e-6
    slope = T.mu_slip_curve(FLAT, k, normal_load=fz, speed=v, tire=CAR.tire) / k
    assert slope == pytest.approx(cx / fz, rel=1e-4)
    # at the nominal load C_κ = 2 c_p a² (Pacejka 2012, eq. 3.10), ≈ 15 Fz for the car: the
    # soft end of passenger-car tires (Magic Formula p_Kx1 = K_xκ/Fz0 of about 15–25)
    assert CAR.tire.nominal_load == CAR.normal_load
    assert cx == pytest.approx(2 * CAR.tire.tread_stiffness * a * a, rel=1e-12)
    assert 14.0 < cx / fz < 25.0


# MF-Swift's contact-length law with the published coefficients of its 6.1 example tyre
# (q_ra1 = 0.671, q_ra2 = 0.733), evaluated here independently of tire.py
Q_RA1, Q_RA2 = 0.671, 0.733
# the review's figures for the car's tire at 2 / 3 / 4 kN (issue: "about 86/109/129 mm")
REVIEW_LENGTHS_MM = (86.0, 109.0, 129.0)


def test_contact_length_follows_the_mf_swift_law() -> None:
    loads = np.array([2000.0, 3000.0, 4000.0])
    r0, kz = CAR.tire.radius, CAR.tire.vertical_stiffness  # nominal pressure, standstill
    x = loads / kz / r0
    law = 2 * r0 * (Q_RA2 * x + Q_RA1 * np.sqrt(x))
    got = 2 * T.contact_half_length(loads, 0.0, CAR.tire)
    np.testing.assert_allclose(got, law, rtol=1e-12)
    np.testing.assert_allclose(got, np.array(REVIEW_LENGTHS_MM) / 1e3, rtol=0.15)
    # the mean patch pressure Fz/(2a·w) is of the order of the inflation pressure (the
    # rigid-circle chord of before gave 0.3–0.45 of it)
    ratio = loads / (got * CAR.tire.width) / CAR.tire.inflation_pressure
    assert np.all((ratio > 0.5) & (ratio < 1.2)), ratio


def test_contact_length_grows_with_load_and_shrinks_with_speed_and_pressure() -> None:
    loads = np.array([2000.0, 3000.0, 4000.0])
    a = T.contact_half_length(loads, 10.0, CAR.tire)
    assert np.all(np.diff(a) > 0)
    assert T.contact_half_length(3000.0, 30.0, CAR.tire) < T.contact_half_length(
        3000.0, 5.0, CAR.tire)
    stiff = CAR.tire.__class__(inflation_pressure=3.0e5)
    assert T.contact_half_length(3000.0, 10.0, stiff) < T.contact_half_length(
        3000.0, 10.0, CAR.tire)
    # the law at the speed- and pressure-dependent deflection, exactly
    d = 3000.0 / T.vertical_stiffness(10.0, CAR.tire)
    x = d / CAR.tire.radius
    assert a[1] == pytest.approx(CAR.tire.radius * (Q_RA2 * x + Q_RA1 * np.sqrt(x)), rel=1e-12)


def test_tire_properties_do_not_change_with_the_surface() -> None:
    # relaxation length, slip stiffness and patch are the tire's: the same on every road
    from tire_env.core.layout import friction_constants, tire_constants
    from tire_env.core.tire import transient
    from tire_env.surfaces import SURFACES

    for veh in ("passenger_car", "trailer", "robot"):
        p = get_vehicle(veh)
        forces = [transient(p.normal_load, 10.0, 10.0 / p.rolling_radius, 0.0, 0.0,
                            tire_constants(p.tire), friction_constants(s))
                  for s in SURFACES.values()]
        sigma = {f[2] for f in forces}
        assert len(sigma) == 1 and len({f[0] for f in forces}) == 1, veh
        a = T.contact_half_length(p.normal_load, 10.0, p.tire)
        expected = T.slip_stiffness(a, p.normal_load, p.tire) / p.tire.carcass_stiffness
        assert sigma.pop() == pytest.approx(expected, rel=1e-12)


def test_friction_falls_with_load_and_slip_stiffness_grows_less_than_linearly() -> None:
    from tire_env.surfaces import SURFACES

    fz0 = CAR.tire.nominal_load
    for name in SURFACES:
        _, mu0 = T.peak(name, normal_load=fz0, speed=20.0)
        _, mu15 = T.peak(name, normal_load=1.5 * fz0, speed=20.0)
        drop = 1 - mu15 / mu0
        assert 0.03 <= drop <= 0.15, (name, drop)
    c0 = T.slip_stiffness(T.contact_half_length(fz0, 20.0, CAR.tire), fz0, CAR.tire)
    c15 = T.slip_stiffness(T.contact_half_length(1.5 * fz0, 20.0, CAR.tire), 1.5 * fz0,
                           CAR.tire)
    assert 1.0 < c15 / c0 < 1.5


def test_load_sensitivity_acts_in_the_kernel_and_its_numpy_reference() -> None:
    # the kernel (one wheel of floats and a batch of arrays through wheel.step) and the
    # numpy reference of the tests give the same, load-dependent friction
    import numpy_reference as ref

    from tire_env.surfaces import get_surface

    model = WheelModel.from_vehicle("passenger_car")
    surf = get_surface("dry_asphalt")
    v, u = 20.0, -0.004
    mus = []
    for fz in (CAR.tire.nominal_load, 1.5 * CAR.tire.nominal_load):
        w = 0.9 * v / T.effective_radius(fz, v, CAR.tire)
        arr = ref.tire_forces(np.array([v]), np.array([w]), np.array([u]), np.array([fz]),
                              CAR.tire, surf, ref.contact_damping(model, 1e-3))
        s0 = initial_state(v, model)._replace(omega=w, u=u)
        _, out = step(s0, 0.0, 0.0, model, surf, 1e-3, normal_load=fz)
        sb = initial_state(np.array([v, v]), model)._replace(omega=np.full(2, w),
                                                             u=np.full(2, u))
        _, out_b = step(sb, 0.0, 0.0, model, surf, 1e-3, normal_load=fz)
        assert out.mu == pytest.approx(float(arr.mu[0]), rel=1e-12)
        assert np.all(out_b.mu == out.mu)
        mus.append(out.mu)
    assert abs(mus[1]) < 0.97 * abs(mus[0])


def test_locked_wheel_stops_in_v2_over_2g_mu() -> None:
    v0 = 27.78
    r = simulate("passenger_car", FLAT, v0, 5000.0)
    expected = v0**2 / (2 * GRAVITY * 0.8)
    assert r["distance"][-1] == pytest.approx(expected, rel=0.02)
    assert np.all(r["wheel_speed"][r["t"] > 0.3] == 0.0)  # locked after the brake builds
    assert r["speed"][-1] == 0.0


def test_free_rolling_tracks_speed_and_decays_by_rolling_resistance() -> None:
    v0 = 25.0
    r = simulate("passenger_car", "dry_asphalt", v0, 0.0, t_max=10.0)
    re = T.effective_radius(CAR.normal_load, r["speed"], CAR.tire)
    rel = np.abs(re * r["wheel_speed"] - r["speed"]) / r["speed"]
    assert rel.max() < 1e-3
    decel = (v0 - r["speed"][-1]) / r["t"][-1]
    # f_r·Fz decelerates the body and, through the tire, the spinning wheel: m + J/R_e².
    re0 = CAR.rolling_radius
    expected = CAR.tire.rolling_resistance * CAR.normal_load / (
        CAR.mass + CAR.wheel.inertia / re0**2)
    assert decel == pytest.approx(expected, rel=0.005)


@pytest.mark.parametrize("dt", [2.5e-4, 5e-4, 1e-3, 2e-3, 5e-3, 1e-2])
def test_braked_wheel_stays_at_rest(dt: float) -> None:
    r = simulate("passenger_car", "dry_asphalt", 15.0, 3000.0, dt=dt, t_max=6.0,
                 stop_at_rest=False)
    for key in ("speed", "wheel_speed", "mu", "distance", "slip"):
        assert np.all(np.isfinite(r[key])), key
    assert np.all(r["speed"] >= 0.0) and np.all(r["wheel_speed"] >= 0.0)
    stopped = np.argmax(r["speed"] == 0.0)
    assert stopped > 0
    assert np.all(r["speed"][stopped:] == 0.0)
    assert np.all(r["wheel_speed"][stopped + 1:] == 0.0)
    assert np.ptp(r["distance"][stopped:]) == 0.0


def test_robot_wheel_stays_at_rest_at_coarse_steps() -> None:
    for dt in (1e-3, 5e-3, 1e-2):
        r = simulate("robot", "wet_asphalt", 1.3, 12.0, dt=dt, t_max=3.0, stop_at_rest=False)
        assert np.all(np.isfinite(r["speed"])) and np.all(r["speed"] >= 0)
        assert r["speed"][-1] == 0.0 and r["wheel_speed"][-1] == 0.0


# 95 % of the torque that holds the peak force at the start (27.78 m/s): the peak μ of
# the speed-extended friction rises as the car slows (docs/physics.md, "Surfaces"), so a
# torque below it at the start stays below it all the way down.
_HOLD = 0.95 * float(T.effective_radius(CAR.normal_load, 27.78, CAR.tire)) * T.peak(
    "dry_asphalt", normal_load=CAR.normal_load, speed=27.78)[1] * CAR.normal_load


def _moderate(t: float, s: object) -> float:
    return min(_HOLD, 6000.0 * t)  # ramps, then holds near the peak


@pytest.mark.parametrize("brake", [5000.0, _moderate])
def test_halving_the_step_changes_the_stop_by_less_than_half_a_percent(brake) -> None:
    d1 = simulate("passenger_car", "dry_asphalt", 27.78, brake, dt=1e-3)["distance"][-1]
    d2 = simulate("passenger_car", "dry_asphalt", 27.78, brake, dt=5e-4)["distance"][-1]
    assert abs(d2 / d1 - 1) < 0.005


def test_moderate_brake_stays_off_lock_and_beats_the_locked_wheel() -> None:
    r = simulate("passenger_car", "dry_asphalt", 27.78, _moderate)
    locked = simulate("passenger_car", "dry_asphalt", 27.78, 5000.0)
    assert r["slip"][r["speed"] > 5].min() > -0.2
    assert r["distance"][-1] < 0.85 * locked["distance"][-1]
    _, mu_pk = T.peak("dry_asphalt", normal_load=CAR.normal_load, speed=0.0)  # highest
    bound = ideal_distance_uniform(27.78, mu_pk)
    assert r["distance"][-1] > bound  # the bound holds


def test_stable_from_60_mps_to_standstill() -> None:
    for brake in (0.0, 1000.0, 5000.0):
        r = simulate("passenger_car", "dry_asphalt", 60.0, brake, t_max=15.0)
        assert all(np.all(np.isfinite(v)) for v in r.values())
        assert np.all(r["speed"] <= 60.0 + 1e-9)
        assert np.all(np.abs(r["mu"]) <= 1.3)


@pytest.mark.parametrize("v", [20.0, 2.0])  # 2 m/s: the low-speed carcass damping is on
def test_steady_state_of_the_transient_equals_the_curve(v) -> None:
    # Hold the wheel at a fixed slip (prescribed ω, a wheel and a body of huge inertia: the
    # body must not decelerate within the step, which shifts the slip) until u relaxes.
    model = WheelModel.from_vehicle("passenger_car")._replace(inertia=1e15, mass=1e15)
    kappa = -0.08
    s = initial_state(v, model)
    re = T.effective_radius(CAR.normal_load, v, CAR.tire)
    for _ in range(2000):
        s = s._replace(v=v, omega=(1 + kappa) * v / re, x=0.0)
        s, out = step(s, 0.0, 0.0, model, FLAT, 1e-3)
    s = s._replace(v=v, omega=(1 + kappa) * v / re)
    s, out = step(s, 0.0, 0.0, model, FLAT, 1e-3)
    expected = T.mu_slip_curve(FLAT, kappa, normal_load=CAR.normal_load, speed=v)
    assert out.mu == pytest.approx(float(expected), rel=1e-3)


def test_batch_equals_runs_one_by_one() -> None:
    roads = ["dry_asphalt", "snow", Road.mu_jump("dry_asphalt", "ice", 20.0), "wet_asphalt"]
    speeds = np.array([27.78, 15.0, 25.0, 8.0])
    brakes = np.array([5000.0, 300.0, 1200.0, 900.0])
    # 8 s: past the μ-jump and the dry stops, not the whole slide on ice (30 s)
    batch = simulate_batch("passenger_car", roads, speeds, brakes, t_max=8.0)
    for i in range(4):
        single = simulate("passenger_car", roads[i], float(speeds[i]), float(brakes[i]),
                          t_max=8.0)
        assert len(single["t"]) == len(batch[i]["t"])
        for key in single:
            # acceleration is a difference quotient (Δv/dt): round-off × 1/dt
            atol = 1e-9 if key == "acceleration" else 1e-12
            np.testing.assert_allclose(batch[i][key], single[key], rtol=1e-12, atol=atol,
                                       err_msg=key)


def test_load_transfer_raises_the_front_load_while_braking() -> None:
    r = simulate("passenger_car", FLAT, 20.0, 5000.0, load_transfer=True)
    decel = -r["acceleration"][len(r["t"]) // 2]
    gain = CAR.total_mass * CAR.cg_height / (CAR.wheelbase * 2)
    assert r["normal_load"][len(r["t"]) // 2] == pytest.approx(
        CAR.normal_load + gain * decel, rel=1e-3)


def test_drive_torque_launches_the_wheel_from_rest() -> None:
    r = simulate("passenger_car", "snow", 0.0, 0.0, drive_torque=200.0, t_max=3.0)
    assert r["speed"][-1] > 3.0
    assert np.all(np.isfinite(r["slip"]))
    # the motor's power limit bounds the torque
    r = simulate("passenger_car", "dry_asphalt", 30.0, 0.0, drive_torque=1e4, t_max=0.5)
    power = r["drive_torque"] * r["wheel_speed"]
    # the limit is taken at the step's starting ω; the wheel speeds up within the step
    assert power.max() <= CAR.motor.max_power * 1.005


@pytest.mark.parametrize("kwargs, name", [
    ({"initial_speed": -1.0}, "initial_speed"),
    ({"initial_speed": float("nan")}, "initial_speed"),
    ({"dt": 0.0}, "dt"),
    ({"dt": 0.5}, "dt"),
    ({"t_max": -1.0}, "t_max"),
    ({"brake_torque": float("inf")}, "brake_torque"),
    ({"road": "tarmac"}, "surface"),
    ({"vehicle": "truck"}, "vehicle"),
])
def test_simulate_rejects_bad_input(kwargs: dict, name: str) -> None:
    args = {"vehicle": "passenger_car", "road": "dry_asphalt", "initial_speed": 10.0,
            "brake_torque": 100.0}
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        simulate(args.pop("vehicle"), args.pop("road"), args.pop("initial_speed"),
                 args.pop("brake_torque"), **args)


def test_simulate_rejects_a_callable_returning_nan() -> None:
    with pytest.raises(ValueError, match="brake_torque"):
        simulate("passenger_car", "dry_asphalt", 10.0, lambda t, s: float("nan"))


def test_ideal_distance_on_a_speed_independent_surface_is_analytic() -> None:
    d = ideal_stopping_distance(27.78, FLAT, "passenger_car")
    mu_pk = T.peak(FLAT, normal_load=CAR.normal_load, speed=20.0)[1]
    assert mu_pk == pytest.approx(0.8, rel=1e-6)
    # v₀²/(2g·μ_peak): rolling resistance is a moment on the wheel, no force on the body
    assert d == pytest.approx(27.78**2 / (2 * GRAVITY * 0.8), rel=1e-3)
    assert d == pytest.approx(ideal_distance_uniform(27.78, 0.8), rel=1e-3)


def test_ideal_distance_through_a_mu_jump() -> None:
    low = FLAT.replace(name="low", mu_static=0.2, mu_kinetic=0.2, mu_sliding=0.2)
    d = ideal_stopping_distance(25.0, Road.mu_jump(FLAT, low, 20.0), "passenger_car")
    v_jump2 = 25.0**2 - 2 * GRAVITY * 0.8 * 20.0
    expected = 20.0 + v_jump2 / (2 * GRAVITY * 0.2)
    assert d == pytest.approx(expected, rel=2e-3)
    # every simulated stop is longer than the bound
    r = simulate("passenger_car", "wet_asphalt", 25.0, _moderate)
    assert r["distance"][-1] > ideal_stopping_distance(25.0, "wet_asphalt", "passenger_car")


@pytest.mark.parametrize("kappa", [-1.0, -0.5, 0.5, 1.0])
def test_deflection_beyond_full_sliding_is_bounded_and_changes_no_force(kappa) -> None:
    # A locked (or spinning) wheel slides over the whole patch: the brush force no longer
    # depends on u, so u is held at the full-slide deflection instead of winding up to
    # κ·σ_κ (several times what the carcass can hold) — and the force is the same.
    from numpy_reference import tire_forces

    surf = Surface("dry", 1.2, 1.0, 0.7, 15.0)
    model = WheelModel.from_vehicle("passenger_car")._replace(inertia=1e15)
    v = 20.0
    re = T.effective_radius(CAR.normal_load, v, CAR.tire)
    s = initial_state(v, model)
    for _ in range(1000):
        s = s._replace(v=v, omega=(1 + kappa) * v / re, x=0.0)
        s, out = step(s, 0.0, 0.0, model, surf, 1e-3)
    tf = tire_forces(v, s.omega, s.u, CAR.normal_load, CAR.tire, surf)
    limit = tf.slide_braking if kappa < 0 else tf.slide_driving
    assert s.u == pytest.approx(limit, rel=1e-12)
    # the full-slide deflection σ_κ/(1 + θ) braking, σ_κ/(θ − 1) driving, θ = C_κ/(3 μ_s Fz)
    theta = T.slip_stiffness(tf.half_length, CAR.normal_load, CAR.tire) / (
        3 * 1.2 * CAR.normal_load)
    assert abs(limit) == pytest.approx(tf.relaxation / (theta + (1 if kappa < 0 else -1)),
                                       rel=1e-12)
    assert abs(limit) < 0.7 * abs(kappa) * tf.relaxation  # the bound binds
    unbounded = tire_forces(v, s.omega, kappa * tf.relaxation, CAR.normal_load, CAR.tire, surf)
    assert tf.fx == pytest.approx(unbounded.fx, rel=1e-12)
    expected = T.mu_slip_curve(surf, kappa, normal_load=CAR.normal_load, speed=v)
    assert out.mu == pytest.approx(float(expected), rel=1e-3)


@pytest.mark.parametrize("vehicle, load_transfer", [("passenger_car", False),
                                                    ("passenger_car", True), ("robot", False),
                                                    ("trailer", True)])
def test_world_advance_equals_its_steps_bit_for_bit(vehicle: str, load_transfer: bool) -> None:
    """QuasiStaticWorld.advance (n steps in one kernel call) gives the states, outputs,
    time and sensing rows (appended to a list, or written to an array) of as many
    QuasiStaticWorld.step calls, to the last bit: braking to a lock and to rest,
    releasing, driving, on several surfaces."""
    from tire_env.physics.world import QuasiStaticWorld

    p = get_vehicle(vehicle)
    rng = np.random.default_rng(7)
    for surface in ("dry_asphalt", "wet_asphalt", "snow", "ice"):
        fused = QuasiStaticWorld(p, surface, dt=1e-3, load_transfer=load_transfer)
        stepped = QuasiStaticWorld(p, surface, dt=1e-3, load_transfer=load_transfer)
        into = QuasiStaticWorld(p, surface, dt=1e-3, load_transfer=load_transfer)  # out=
        speed = 3.0 if vehicle == "robot" else 25.0
        for w in (fused, stepped, into):
            w.reset(speed)
        slip_min = 0.0
        for k in range(400):
            brake = float(rng.uniform(0.0, 1.2)) * p.brake.max_torque * (k % 5 != 0)
            if k % 40 < 8:  # now and then a hard stretch, to a lock (with any brake)
                brake = 1.2 * p.brake.max_torque
            drive = float(rng.uniform(-0.2, 1.0)) * p.motor.max_torque * (k % 7 == 3)
            n = 3 * int(rng.integers(1, 13))  # held long enough for the hydraulic brake
            rows: list[tuple[float, ...]] = []
            fused.advance(n, brake, drive, rows)
            out = np.full((n + 1, 8), np.nan)
            into.advance(n, brake, drive, out=out[1:])
            expect = []
            for _ in range(n):
                s, o = stepped.step(brake, drive)
                slip_min = min(slip_min, o.slip)
                expect.append((stepped.time, s.angle, s.omega, o.half_length, s.ax,
                               o.wheel_torque, s.v, o.fz))
            assert _bits(fused.state) == _bits(stepped.state)
            assert _bits(fused.outputs) == _bits(stepped.outputs)
            assert _bits((fused.time,)) == _bits((stepped.time,))
            assert _bits(rows) == _bits(expect)
            assert _bits(into.state) == _bits(fused.state)
            assert _bits([tuple(r) for r in out[1:].tolist()]) == _bits(expect)
        assert stepped.state.v < speed  # it braked
        assert slip_min < -0.3  # the cases include hard braking past the peak slip


def _bits(values: object) -> bytes:
    return np.asarray(values, dtype=float).tobytes()
