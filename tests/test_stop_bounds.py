"""Wheel, brake, body and the ideal stop, held to analytic cases and independent bounds.

Rolling resistance is a moment on the wheel (no force on the body), so no stop beats
v₀²/(2g·μ_max); the ideal distance d* of each world is what that world can physically do
(checked against closed forms computed here); a drawn load is a payload by default; the
car's brake is a hydraulic ABS modulator (docs/physics.md, "Wheel, brake, body and the
ideal stop").
"""

from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import tire_env  # noqa: F401  (registers the ids)
from agents.classical import make_controller
from tire_env.core import wheel as kw
from tire_env.core.layout import F_R, WHEEL_FIELDS
from tire_env.metrics import HalfCar, ideal_stop, ideal_stopping_distance
from tire_env.params import GRAVITY, get_vehicle
from tire_env.physics import tire as T
from tire_env.physics.multibody import MultibodyWorld
from tire_env.physics.wheel import simulate
from tire_env.physics.world import QuasiStaticWorld
from tire_env.surfaces import Surface, get_surface

CAR = get_vehicle("passenger_car")
FLAT = Surface("flat_0.8", 0.8, 0.8, 0.8, 10.0)  # μ independent of sliding speed
UNIFORM = ("dry_asphalt", "wet_asphalt", "dry_concrete", "cobblestone_wet", "snow", "ice")


def _mu_max(surface: str | Surface, vehicle, v0: float, loads=None) -> float:
    """The highest |μ| the surface gives at any slip and speed of a stop from v0 (0 to v0;
    at 0 the sliding speed is 0, where the kinetic friction is highest), at the loads."""
    p = get_vehicle(vehicle)
    loads = [p.normal_load] if loads is None else loads
    slips = np.linspace(-1.0, 1.0, 4001)
    best = 0.0
    for fz in loads:
        for v in np.linspace(0.0, v0, 41):
            mu = T.mu_slip_curve(surface, slips, normal_load=float(fz), speed=float(v),
                                 tire=p.tire)
            best = max(best, float(np.max(np.abs(mu))))
    return best


# --- rolling resistance is a moment on the wheel ---------------------------------------------

@pytest.mark.parametrize("vehicle", ["passenger_car", "trailer", "robot"])
def test_free_rolling_coast_down_is_f_r_fz_over_m_plus_j_over_r2(vehicle: str) -> None:
    p = get_vehicle(vehicle)
    v0 = 2.0 if vehicle == "robot" else 25.0
    r = simulate(vehicle, "dry_asphalt", v0, 0.0, t_max=5.0)
    k = r["t"] > 1.0  # after the tire's first transient
    decel = -np.polyfit(r["t"][k], r["speed"][k], 1)[0]
    r_e = T.effective_radius(p.normal_load, float(np.mean(r["speed"][k])), p.tire)
    expected = p.tire.rolling_resistance * p.normal_load / (p.mass + p.wheel.inertia / r_e**2)
    assert decel == pytest.approx(expected, rel=0.01)
    # the moment leaves a shear at the patch: Fx = −m·decel (not zero, not f_r·Fz)
    fx = float(np.mean(r["friction_force"][k]))
    assert fx == pytest.approx(-p.mass * expected, rel=0.02)


def rolling_moment(fz: float, omega: float, r_e: float, f_r: float) -> float:
    """The kernel's rolling-resistance moment with the coefficient f_r."""
    c = np.zeros(len(WHEEL_FIELDS))
    c[F_R] = f_r
    return kw.rolling_moment(fz, omega, r_e, c)


def test_rolling_moment_fades_to_zero_at_standstill_and_is_none_locked() -> None:
    fz, r_e, f_r = 3679.0, 0.305, 0.012
    assert rolling_moment(fz, 50.0, r_e, f_r) == pytest.approx(f_r * fz * r_e, rel=1e-12)
    assert rolling_moment(fz, 0.0, r_e, f_r) == 0.0  # locked or at rest
    small = rolling_moment(fz, 0.05 / r_e, r_e, f_r)  # 5 cm/s of rolling: half of it
    assert small == pytest.approx(0.5 * f_r * fz * r_e, rel=1e-12)
    assert rolling_moment(fz, -50.0, r_e, f_r) == pytest.approx(-f_r * fz * r_e, rel=1e-12)
    # a free wheel rolls down to rest and never backwards
    r = simulate("passenger_car", "dry_asphalt", 0.3, 0.0, t_max=20.0, stop_at_rest=False)
    assert np.all(r["wheel_speed"] >= 0.0) and np.all(r["speed"] >= 0.0)


def test_locked_wheel_on_ice_gets_no_rolling_resistance() -> None:
    # Locked from the start: the stop is μ_k(v) alone. Rolling resistance on the body
    # (f_r 0.012 beside μ 0.05 on ice) would shorten it by ~20 %.
    ice = get_surface("ice")
    r = simulate("passenger_car", ice, 15.0, 5000.0, initial_omega=0.0, t_max=60.0)
    assert r["speed"][-1] == 0.0
    mu_max = _mu_max(ice, "passenger_car", 15.0)
    assert r["distance"][-1] >= 15.0**2 / (2 * GRAVITY * mu_max)
    # Locked, the whole patch slides at the body's speed: μ = λ·μ_k(v), λ = 1 + p_Dx2·dfz
    # (1 at the car's static load), and ice's fit decays to zero, μ_k = μ_k0·e^(−v/v_St)
    # (Burckhardt's e^(−c4·v) at s = 1). Then m·dv/dx = −λ μ_k(v) Fz/v integrates to
    # d = v_St/(g' μ_k0)·[(v0 − v_St)·e^(v0/v_St) + v_St], g' = λ·Fz/m (+ the few ms
    # before the wheel stops).
    assert ice.mu_sliding == 0.0
    p = CAR.tire
    lam = 1.0 + p.friction_load_sensitivity * (CAR.normal_load - p.nominal_load) / p.nominal_load
    g_eff = lam * CAR.normal_load / CAR.mass
    vst, v0 = ice.stribeck_speed, 15.0
    closed = vst / (g_eff * ice.mu_kinetic) * ((v0 - vst) * math.exp(v0 / vst) + vst)
    assert r["distance"][-1] == pytest.approx(closed, rel=2e-4)


# --- no stop beats v0²/(2g μ_max) --------------------------------------------------------

def _random_stop(world, rng: np.random.Generator, v0: float, brake_max: float,
                 t_max: float) -> float:
    """A stop under a random piecewise-constant brake command; the travelled distance."""
    t = 0.0
    while world.state.v > 0.0 and t < t_max:
        cmd = float(rng.choice([0.0, 0.3, 0.6, 1.0, 1.2])) * brake_max
        n = int(rng.integers(5, 60))
        for _ in range(n):
            world.step(cmd)
        t += n * world.dt
    assert world.state.v <= 0.05, "the stop did not end"
    return float(world.state.x)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(surface=st.sampled_from(UNIFORM), v0=st.floats(5.0, 30.0),
       seed=st.integers(0, 2**31 - 1), vehicle=st.sampled_from(["passenger_car", "trailer"]))
def test_no_quasi_static_stop_is_shorter_than_v2_over_2g_mu_max(surface, v0, seed, vehicle):
    p = get_vehicle(vehicle)
    world = QuasiStaticWorld(p, surface)
    world.reset(v0)
    d = _random_stop(world, np.random.default_rng(seed), v0, p.brake.max_torque, 400.0)
    assert d >= v0**2 / (2 * GRAVITY * _mu_max(surface, p, v0)) * (1 - 1e-9)


@pytest.mark.parametrize("surface, v0", [("snow", 12.0), ("wet_asphalt", 20.0),
                                         ("ice", 6.0)])
def test_no_half_car_stop_is_shorter_than_v2_over_2g_mu_max(surface: str, v0: float) -> None:
    # Both axles' shear is bounded by μ_max·ΣFz = μ_max·m g on the level.
    world = MultibodyWorld(CAR, surface)
    world.reset(v0)
    loads = np.array(world.static_loads)
    d = _random_stop(world, np.random.default_rng(1), v0, CAR.brake.max_torque, 200.0)
    mu_max = _mu_max(surface, CAR, v0, loads=[0.3 * loads.min(), *loads, 1.6 * loads.max()])
    assert d >= v0**2 / (2 * GRAVITY * mu_max)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(surface=st.sampled_from(UNIFORM), v0=st.floats(8.0, 28.0),
       seed=st.integers(0, 2**31 - 1))
def test_random_actions_in_the_env_never_reach_efficiency_above_one(surface, v0, seed):
    env = gym.make("tire_env/ABS-v0", surface=surface, initial_speed=v0, observation="true")
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    while True:
        a = np.array([rng.choice([-1.0, 0.0, 0.4, 1.0])], dtype=np.float32)
        for _ in range(int(rng.integers(1, 8))):
            _, _, term, trunc, info = env.step(a)
            if term or trunc:
                break
        if term or trunc:
            break
    assert term
    m = info["episode_metrics"]
    assert m["efficiency"] <= 1.0
    assert m["stopping_distance"] >= v0**2 / (2 * GRAVITY * _mu_max(surface, CAR, v0))


@pytest.mark.parametrize("controller", ["full_brake", "rule_based", "pid_slip",
                                        "adaptive_slip", "oracle"])
@pytest.mark.parametrize("surface", [  # ice and snow take ~10 s each: run with -m slow
    pytest.param(s, marks=pytest.mark.slow) if s in ("ice", "snow") else s for s in UNIFORM])
def test_every_controller_has_efficiency_at_most_one(controller: str, surface: str) -> None:
    v0 = 50 / 3.6
    env = gym.make("tire_env/ABS-v0", surface=surface, initial_speed=v0)
    ctrl = make_controller(controller, env)
    obs, info = env.reset(seed=3)
    ctrl.reset()
    while True:
        obs, _, term, trunc, info = env.step(ctrl.act(obs, info))
        if term or trunc:
            break
    assert term
    m = info["episode_metrics"]
    assert 0.0 < m["efficiency"] <= 1.0, m
    assert m["stopping_distance"] >= v0**2 / (2 * GRAVITY * _mu_max(surface, CAR, v0))


# --- the ideal distance of each world ---------------------------------------------------

def test_quasi_static_ideal_is_v2_over_2g_mu_peak_with_or_without_payload() -> None:
    mu_pk = T.peak(FLAT, normal_load=CAR.normal_load, speed=20.0)[1]
    for k in (0.85, 1.0, 1.15):
        fz = k * CAR.normal_load
        d = ideal_stopping_distance(27.78, FLAT, CAR, fz)  # payload: m·k
        mu_k = T.peak(FLAT, normal_load=fz, speed=20.0)[1]
        assert d == pytest.approx(27.78**2 / (2 * GRAVITY * mu_k), rel=1e-3)
        down = ideal_stopping_distance(27.78, FLAT, CAR, fz, mass=CAR.mass)  # downforce
        assert down == pytest.approx(27.78**2 * CAR.mass / (2 * mu_k * fz), rel=1e-3)
    assert mu_pk == pytest.approx(0.8, rel=1e-6)


def _half_car_balance(car: HalfCar, f_r: float, mu_f: float, mu_r: float, regime: str
                      ) -> float:
    """a of the half car from its force and moment balance as one linear system (derived
    independently of tire_env.metrics), μ constant. Unknowns a, B_f, B_r, ΔFz (braking
    forces positive). ``regime``: "front" or "rear" (that axle at μ, the other following
    the brake ratio ρ through τ + f_r·Fz·R = R·B + J·a/R), "front_locked" or
    "rear_locked" (that axle sliding at μ, no moment and no spin-down, the other at its
    μ)."""
    m, rho, j, r = car.mass, car.brake_ratio, car.inertia, car.rolling_radius
    h, L = car.cg_height, car.wheelbase
    c, sn = math.cos(car.grade), math.sin(car.grade)
    fz_f0, fz_r0, P = car.front_load * c, car.rear_load * c, m * GRAVITY * sn
    spinning = 1 if regime.endswith("locked") else 2
    rows = [[m, -1.0, -1.0, 0.0],  # m a − B_f − B_r = P
            [-(m * h + spinning * j / r) / L, 0.0, 0.0, 1.0]]  # ΔFz − (m h + nJ/R)a/L = −P h/L
    rhs = [P, -P * h / L]
    if regime in ("front", "front_locked", "rear_locked"):
        mu = mu_f
        rows.append([0.0, 1.0, 0.0, -mu])  # B_f = μ_f (Fz_f0 + ΔFz)
        rhs.append(mu * fz_f0)
    if regime in ("rear", "front_locked", "rear_locked"):
        mu = mu_r
        rows.append([0.0, 0.0, 1.0, mu])  # B_r = μ_r (Fz_r0 − ΔFz)
        rhs.append(mu * fz_r0)
    if regime in ("front", "rear"):
        # R B_r + J a/R − f_r (Fz_r0 − ΔFz) R = ρ (R B_f + J a/R − f_r (Fz_f0 + ΔFz) R)
        rows.append([j / r * (1 - rho), -rho * r, r, f_r * r * (1 + rho)])
        rhs.append(f_r * r * (fz_r0 - rho * fz_f0))
    return float(np.linalg.solve(np.array(rows), np.array(rhs))[0])


def _half_car_closed_form(mu: float, mu_lock: float, car: HalfCar, f_r: float) -> float:
    """a_max for a load- and speed-independent peak μ and locked μ: the first axle to
    reach its peak with both rolling, or that axle locked and the other at its peak."""
    a_front = _half_car_balance(car, f_r, mu, mu, "front")
    a_rear = _half_car_balance(car, f_r, mu, mu, "rear")
    if a_front <= a_rear:
        return max(a_front, _half_car_balance(car, f_r, mu_lock, mu, "front_locked"))
    return max(a_rear, _half_car_balance(car, f_r, mu, mu_lock, "rear_locked"))


@pytest.mark.parametrize("mu_lock", [0.55, 0.78])
@pytest.mark.parametrize("grade", [0.0, 0.05, -0.05])
@pytest.mark.parametrize("phi", [0.55, 0.7, 0.85])
def test_half_car_ideal_matches_its_closed_form(phi: float, grade: float, mu_lock: float,
                                               monkeypatch) -> None:
    # The balance with a constant μ (the tire's peak replaced by 0.8 and the locked wheel's
    # μ by mu_lock at every load and speed), against the balance solved as a linear
    # system: rolling resistance in the torques, the grade in the loads and the push,
    # and the locked axle where locking it lets the other reach its peak.
    import tire_env.metrics as M

    def table(value: float):
        return lambda surface, tire, fz: (
            fz * M._LOAD_STEPS, np.full((len(M._LOAD_STEPS), len(M.SPEED_GRID)), value))

    monkeypatch.setattr(M, "_peak_by_load", table(0.8))
    monkeypatch.setattr(M, "_lock_by_load", table(mu_lock))
    car = MultibodyWorld(CAR, FLAT, brake_distribution=phi).ideal_model._replace(
        grade=grade, drag=0.0)
    a = M.half_car_decel_limit(FLAT, FLAT, CAR.tire, car)
    expected = _half_car_closed_form(0.8, mu_lock, car, CAR.tire.rolling_resistance)
    np.testing.assert_allclose(a, expected, rtol=1e-9)
    a_front = _half_car_balance(car, CAR.tire.rolling_resistance, 0.8, 0.8, "front")
    a_rear = _half_car_balance(car, CAR.tire.rolling_resistance, 0.8, 0.8, "rear")
    if grade == 0.0:
        # a fixed distribution stops longer than μ g (the ideal distribution would reach
        # it) with both wheels rolling; the front limits when φ_b is above the ideal
        # distribution at 0.8 g
        assert min(a_front, a_rear) < 0.8 * GRAVITY
        ideal_phi = (car.front_load + 0.8 * GRAVITY * car.mass * car.cg_height
                     / car.wheelbase) / (car.mass * GRAVITY)
        assert (a_front < a_rear) == (phi > ideal_phi)
    # locking the axle that limits lets the other brake up to its peak: that wins where
    # the locked μ is near the peak (snow-like), and where the distribution is far from
    # the ideal one (φ 0.55 or 0.85) even at a locked μ well below it; near the ideal
    # distribution (φ 0.7) on an asphalt-like curve both wheels rolling stop shorter
    locked_wins = expected > min(a_front, a_rear) * (1 + 1e-9)
    assert locked_wins == (not (phi == 0.7 and mu_lock == 0.55)), (expected, a_front, a_rear)


def _half_car_limit(surface: str, car: HalfCar, v: float, tire=CAR.tire) -> float:
    """a_max of the half car at speed v by a scalar fixed point on T.peak and the locked
    wheel's T.mu_slip_curve at each axle's load (an independent route: the tire module,
    not the metrics tables), level road, no aero."""
    rho, j, r, m, f_r = car.brake_ratio, car.inertia, car.rolling_radius, car.mass, \
        tire.rolling_resistance

    def mu_peak(fz: float) -> float:
        return T.peak(surface, normal_load=fz, speed=v, points=20001, tire=tire)[1]

    def mu_lock(fz: float) -> float:
        return abs(float(T.mu_slip_curve(surface, -1.0, normal_load=fz, speed=v, tire=tire)))

    def solve(regime: str) -> float:
        a = GRAVITY
        for _ in range(80):
            n_spin = 1 if regime.endswith("locked") else 2
            dfz = (m * a * car.cg_height + n_spin * j * a / r) / car.wheelbase
            fz_f, fz_r = car.front_load + dfz, car.rear_load - dfz
            if regime == "front":
                fx_f = mu_peak(fz_f) * fz_f
                fx_r = rho * fx_f + (rho - 1) * j * a / r**2 + f_r * (fz_r - rho * fz_f)
            elif regime == "rear":
                fx_r = mu_peak(fz_r) * fz_r
                fx_f = fx_r / rho + (1 / rho - 1) * j * a / r**2 + f_r * (fz_f - fz_r / rho)
            elif regime == "front_locked":
                fx_f, fx_r = mu_lock(fz_f) * fz_f, mu_peak(fz_r) * fz_r
            else:
                fx_f, fx_r = mu_peak(fz_f) * fz_f, mu_lock(fz_r) * fz_r
            a = (fx_f + fx_r) / m
        return a

    a_front, a_rear = solve("front"), solve("rear")
    if a_front <= a_rear:
        return max(a_front, solve("front_locked"))
    return max(a_rear, solve("rear_locked"))


def test_half_car_ideal_holds_with_a_load_sensitive_tire_against_a_scalar_solution() -> None:
    # The same balance solved by the scalar fixed point, on a real surface.
    from tire_env.metrics import decel_limit

    for surface in ("wet_asphalt", "snow", "ice"):
        car = MultibodyWorld(CAR, surface).ideal_model._replace(drag=0.0)
        got = decel_limit(get_surface(surface), CAR, 20.0, car.front_load, half_car=car)
        assert got == pytest.approx(_half_car_limit(surface, car, 20.0), rel=2e-3), surface


def _multibody_ideal(vehicle, loads: tuple[float, ...]) -> tuple[list[float], list[HalfCar]]:
    env = gym.make("tire_env/ABS-v0", world="multibody", surface="wet_asphalt",
                   initial_speed=20.0, observation="true", vehicle=vehicle)
    ideal, cars = [], []
    for k in loads:
        env.reset(seed=0, options={"normal_load": k * CAR.normal_load})
        ideal.append(env.unwrapped.ideal_distance)
        cars.append(env.unwrapped.world.ideal_model)
    return ideal, cars


def test_multibody_ideal_follows_the_payload_only_through_the_tire() -> None:
    # A payload scales the half car's mass and loads together (docs/physics.md, "Load
    # randomisation"): d* was 210.6/179.1/155.7 m at 0.85/1/1.15 × load when it divided
    # Fz by the quarter-car mass. Without load sensitivity of the tire the deceleration
    # the axles give is the same at every payload (the brush curve's peak moves only
    # through a²/Fz, and the wheels' spin inertia is a smaller share of a heavier car).
    loads = (0.85, 1.0, 1.15)
    flat = dataclasses.replace(CAR.tire, friction_load_sensitivity=0.0,
                               stiffness_load_exponent=0.0)
    ideal, _ = _multibody_ideal(CAR.replace(tire=flat), loads)
    assert max(ideal) / min(ideal) < 1.01, ideal
    # With the load-sensitive tire a payload costs friction (λ = 1 + p_Dx2·dfz at each
    # axle's load, the front's raised further by the load transfer), as much as the
    # scalar fixed point says: d* ∝ 1/a_max, taken at v0/√2 (half of v0² lies above it)
    ideal, cars = _multibody_ideal(CAR, loads)
    a = [_half_car_limit("wet_asphalt", car, 20.0 / math.sqrt(2.0)) for car in cars]
    for i in (0, 2):
        assert ideal[i] / ideal[1] == pytest.approx(a[1] / a[i], rel=2e-3), (ideal, a)
    assert ideal[0] < ideal[1] < ideal[2]
    # and it is the half car's, not the quarter car's: longer than v²/(2g μ_peak)
    mu_pk = T.peak("wet_asphalt", normal_load=CAR.normal_load, speed=10.0)[1]
    assert ideal[1] > 20.0**2 / (2 * GRAVITY * mu_pk)


@pytest.mark.parametrize(("controller", "surface", "grade"), [
    ("full_brake", "wet_asphalt", 0.0), ("pid_slip", "wet_asphalt", 0.0),
    ("oracle", "wet_asphalt", 0.0), ("oracle", "wet_asphalt", 5.0),
    ("pid_slip", "wet_asphalt", -5.0),
    # the oracle on snow reached 1.011 from 50 km/h (1.012 from 100) while d* took the
    # first axle's peak as the bound and left the rolling moments out of the torques
    ("oracle", "snow", 0.0), ("full_brake", "ice", 0.0)])
def test_multibody_efficiency_is_at_most_one(controller: str, surface: str, grade: float
                                             ) -> None:
    from tire_env.physics.road_profile import RoadProfile

    v0 = 50 / 3.6 if surface == "snow" else 15.0
    env = gym.make("tire_env/ABS-v0", world="multibody", surface=surface,
                   initial_speed=v0, observation="both",
                   road_profile=RoadProfile(grade=grade) if grade else None)
    ctrl = make_controller(controller, env)
    obs, info = env.reset(seed=0)
    ctrl.reset()
    while True:
        obs, _, term, trunc, info = env.step(ctrl.act(obs, info))
        if term or trunc:
            break
    assert term and 0.0 < info["episode_metrics"]["efficiency"] <= 1.0, info["episode_metrics"]


# --- load randomisation is a payload by default ---------------------------------------------

def _locked_stop(**kw) -> list[float]:
    env = gym.make("tire_env/ABS-v0", surface="wet_asphalt", initial_speed=20.0,
                   observation="true", **kw)
    out = []
    for k in (0.85, 1.0, 1.15):
        env.reset(seed=0, options={"normal_load": k * CAR.normal_load})
        while True:
            _, _, term, trunc, info = env.step(np.array([1.0], dtype=np.float32))
            if term or trunc:
                break
        out.append(info["episode_metrics"]["stopping_distance"])
    return out


def test_a_drawn_load_is_a_payload_and_downforce_is_an_option() -> None:
    payload = _locked_stop()
    # mass and load together: the locked stop hardly moves (it was 342/291/253 m-like)
    assert max(payload) / min(payload) < 1.05
    down = _locked_stop(load_model="downforce")
    assert down[0] / down[2] == pytest.approx(1.15 / 0.85, rel=0.05)
    with pytest.raises(ValueError, match="load_model"):
        gym.make("tire_env/ABS-v0", load_model="ballast")
    with pytest.raises(ValueError, match="load_model"):
        gym.make("tire_env/ABS-v0", world="multibody", load_model="downforce")


def test_randomised_episodes_carry_their_payload_mass() -> None:
    env = gym.make("tire_env/ABS-v0", randomize=True, observation="true")
    for seed in range(5):
        env.reset(seed=seed)
        u = env.unwrapped
        fz = u.scenario.normal_load
        assert u.world.model.mass == pytest.approx(CAR.mass * fz / CAR.normal_load,
                                                   rel=1e-12)
        assert u.ideal_distance == pytest.approx(ideal_stop(
            u.scenario.initial_speed, u.scenario.road, CAR, fz)[0], rel=1e-12)


# --- the hydraulic brake -------------------------------------------------------------------

def _brake_response(vehicle, cmd_fn, t_end: float = 0.3, dt: float = 1e-3) -> np.ndarray:
    world = QuasiStaticWorld(vehicle, "dry_asphalt", dt=dt)
    world.reset(20.0, omega=20.0 / vehicle.rolling_radius)
    out = []
    for k in range(int(round(t_end / dt))):
        world.step(cmd_fn(k * dt))
        out.append(world.state.brake)
    return np.array(out)


def test_hydraulic_brake_builds_at_25_knm_per_s_with_a_20_ms_lag_and_dumps_faster() -> None:
    br = CAR.brake
    assert (br.rate_limit, br.dump_rate, br.time_constant) == (2.5e4, 6.25e4, 0.02)
    up = _brake_response(CAR, lambda t: 2500.0)
    rate = np.diff(up) / 1e-3
    # the build-rate limit, held until the lag's own rate (τ_max − τ)/T falls below it at
    # τ = 2500 − 0.02·25e3 = 2000 N m; then the exponential tail: 90 % at
    # 2000/25e3 + T·ln(500/250)
    assert rate.max() == pytest.approx(2.5e4, rel=1e-9)
    t_90 = (np.argmax(up >= 0.9 * 2500.0) + 1) * 1e-3
    assert t_90 == pytest.approx(2000.0 / 2.5e4 + 0.02 * math.log(500.0 / 250.0), abs=2e-3)
    down = _brake_response(CAR, lambda t: 2500.0 if t < 0.2 else 0.0)
    fall = -np.diff(down[200:]) / 1e-3
    assert fall.max() == pytest.approx(6.25e4, rel=1e-9)  # dumps 2.5× faster
    t_dump = (np.argmax(down[200:] <= 0.1 * down[199]) + 1) * 1e-3
    assert t_dump < 0.6 * t_90


def test_brake_by_wire_is_the_named_fast_option() -> None:
    bbw = CAR.with_brake("brake_by_wire").brake
    assert (bbw.rate_limit, bbw.dump_rate, bbw.time_constant, bbw.max_torque) == (
        6.0e4, 6.0e4, 0.01, 2500.0)
    env = gym.make("tire_env/ABS-v0", brake="brake_by_wire")
    assert env.unwrapped.vehicle.brake == bbw
    with pytest.raises(ValueError, match="brake"):
        gym.make("tire_env/ABS-v0", brake="drum")
    # the wheel locks later after a full-brake onset with the hydraulic brake
    def lock_time(vehicle) -> float:
        r = simulate(vehicle, "dry_asphalt", 27.78, 2500.0)
        return float(r["t"][np.argmax(r["slip"] < -0.9)])
    fast, hydraulic = lock_time(CAR.with_brake("brake_by_wire")), lock_time(CAR)
    assert hydraulic > fast + 0.03


def test_discrete_valves_build_hold_and_dump_at_the_modulator_rates() -> None:
    env = gym.make("tire_env/ABS-v0", action_type="discrete", observation="true")
    env.reset(seed=0)
    u = env.unwrapped
    assert u.build_rate == pytest.approx(2.5e4 / 2500.0)
    assert u.dump_rate == pytest.approx(6.25e4 / 2500.0)
    for _ in range(5):
        env.step(2)  # build
    held = float(u.world.state.brake)
    assert held > 0.0
    env.step(1)  # hold: both valves closed, the torque stays
    after = float(u.world.state.brake)
    assert after == pytest.approx(held, rel=1e-6)
    env.step(0)  # dump
    assert float(u.world.state.brake) < held
