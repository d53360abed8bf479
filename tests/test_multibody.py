"""The pymunk half car and the road profile, held to rigid-body statics and analytic stops."""

from __future__ import annotations

import dataclasses
import math
import pickle

import numpy as np
import pytest

from tire_env.params import (
    GRAVITY,
    BrakeParams,
    SuspensionParams,
    TireParams,
    VehicleParams,
    get_vehicle,
)
from tire_env.physics.multibody import (
    EXTRA_TRACE_KEYS,
    MultibodyParams,
    MultibodyWorld,
    simulate_multibody,
)
from tire_env.physics.road_profile import (
    ISO_8608_CLASSES,
    Bump,
    RoadProfile,
    RoughRoad,
    iso8608_psd,
)
from tire_env.physics.tire import contact_half_length
from tire_env.physics.wheel import TRACE_KEYS, WheelModel, simulate
from tire_env.surfaces import Road, Surface

CAR = get_vehicle("passenger_car")
ROBOT = get_vehicle("robot")
MU = 0.8
FLAT = Surface("flat_0.8", MU, MU, MU, 10.0)  # μ independent of sliding speed
V0 = 27.78  # 100 km/h
# the analytic stops hold for a tire without load sensitivity of friction (with it the
# loaded front loses μ and the unloaded rear gains less: test_load_transfer_…)
CAR_NO_LS = CAR.replace(tire=dataclasses.replace(CAR.tire, friction_load_sensitivity=0.0))


def _finite(trace: dict[str, np.ndarray]) -> bool:
    return all(np.all(np.isfinite(v)) for v in trace.values())


def _conservative(vehicle: VehicleParams) -> VehicleParams:
    """No dampers, no rolling resistance: nothing dissipates but the tire's slip."""
    su = vehicle.suspension
    return vehicle.replace(
        tire=dataclasses.replace(vehicle.tire, rolling_resistance=0.0),
        suspension=SuspensionParams(stiffness=su.stiffness, damping=0.0, travel=su.travel,
                                    unsprung_mass=su.unsprung_mass, tire_damping=0.0))


# --- statics --------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["passenger_car", "trailer", "robot"])
def test_static_loads_follow_the_centre_of_gravity(name: str) -> None:
    p = get_vehicle(name)
    w = MultibodyWorld(p, "dry_asphalt", initial_speed=10.0)
    m = p.total_mass / (p.wheels // 2)  # the half car
    b = p.wheelbase - p.cg_to_front
    assert w.static_loads[0] == pytest.approx(m * GRAVITY * b / p.wheelbase, rel=1e-12)
    assert sum(w.static_loads) == pytest.approx(m * GRAVITY, rel=1e-12)
    for _ in range(2000):  # free rolling stays at the equilibrium ...
        w.step(0.0)
    # ... plus the transfer of the rolling-resistance deceleration. The moment M_rr is
    # the normal force's offset e = f_r R_e ahead of the contact centre; the pitch balance
    # of car and spinning wheels, m|a|h + Fz_r b − Fz_f a − e m g = 2 J ω̇ with
    # 2 J ω̇ = −R_e ΣFx − e m g, leaves ΔFz = m |a| (h − R_e)/L: the drag acts as if at
    # the axle (Wong 2008, §1.2). Measured within 2e-4; the rest is the chassis' pitch.
    r_e = w.outputs.rolling_radius
    transfer = -w.chassis.ax * m * (p.cg_height - r_e) / p.wheelbase
    assert w.chassis.ax < 0.0  # it coasts down (the robot's CG is below its axles)
    assert w.outputs.fz == pytest.approx(w.static_loads[0] + transfer, rel=2e-4)
    assert w.rear_outputs.fz == pytest.approx(w.static_loads[1] - transfer, rel=2e-4)
    assert abs(w.chassis.pitch) < 1e-3
    assert abs(w.chassis.heave) < 2e-3


def test_trailer_front_load_equals_the_single_wheel_static_load() -> None:
    # CG mid-wheelbase: the half car's front wheel carries M g/4, the quasi-static load.
    trailer = get_vehicle("trailer")
    assert MultibodyWorld(trailer).static_loads[0] == pytest.approx(trailer.normal_load,
                                                                   rel=1e-12)


def test_normal_load_sets_a_payload() -> None:
    w = MultibodyWorld(CAR, FLAT)
    w.reset(20.0, normal_load=3000.0)
    assert w.static_loads[0] == pytest.approx(3000.0, rel=1e-12)
    m = w.masses["half_car"]
    assert m == pytest.approx(3000.0 * CAR.wheelbase / (GRAVITY * (CAR.wheelbase
                                                                 - CAR.cg_to_front)))
    for _ in range(2000):
        w.step(0.0)
    # rolling resistance: m |a| (h − R_e)/L (test_static_loads_follow_the_centre_of_gravity)
    transfer = -m * w.chassis.ax * (CAR.cg_height - w.outputs.rolling_radius) / CAR.wheelbase
    assert w.outputs.fz == pytest.approx(3000.0 + transfer, rel=5e-4)


# --- what must hold -------------------------------------------------------------------------

def test_load_transfer_under_constant_deceleration() -> None:
    # Both wheels locked on a constant-μ road: a constant deceleration m a = Σ μ λ(Fz_i) Fz_i
    # with the transferred loads, λ the tire's friction load factor; below μg, since
    # load transfer costs friction (λ falls with the load)
    from tire_env.physics.tire import friction_load_factor

    r = simulate_multibody(CAR, FLAT, V0, 5000.0, extras=True)
    steady = (r["t"] > 1.5) & (r["t"] < 3.0)  # after the pitch transient
    decel = -r["chassis_acceleration"][steady].mean()
    fz_f0, fz_r0 = MultibodyWorld(CAR, FLAT).static_loads
    m_half = CAR.total_mass / 2
    a = MU * GRAVITY
    for _ in range(50):  # fixed point of the load transfer
        t = m_half * a * CAR.cg_height / CAR.wheelbase
        a = MU * sum(friction_load_factor(fz, CAR.tire) * fz
                     for fz in (fz_f0 + t, fz_r0 - t)) / m_half
    assert decel == pytest.approx(a, rel=5e-3)
    assert a < 0.99 * MU * GRAVITY
    transfer = CAR.total_mass / 2 * decel * CAR.cg_height / CAR.wheelbase  # m a h / L
    assert transfer == pytest.approx(CAR.load_transfer_gain * decel, rel=1e-12)
    front = r["normal_load"][steady].mean()
    rear = r["rear_normal_load"][steady].mean()
    assert front == pytest.approx(fz_f0 + transfer, rel=0.05)
    assert rear == pytest.approx(fz_r0 - transfer, rel=0.05)
    # Stricter: the transfer itself within 5 % (measured +1.9 %: the dive moves the
    # chassis' CG forward, which the rigid formula ignores).
    assert (front - fz_f0) == pytest.approx(transfer, rel=0.05)
    assert (fz_r0 - rear) == pytest.approx(transfer, rel=0.05)
    assert r["pitch"][steady].mean() > 0.01  # nose down


def test_locked_stop_matches_the_quasi_static_world() -> None:
    mb = simulate_multibody(CAR_NO_LS, FLAT, V0, 5000.0, extras=True)
    qs = simulate(CAR_NO_LS, FLAT, V0, 5000.0)
    assert mb["distance"][-1] == pytest.approx(qs["distance"][-1], rel=0.03)
    assert mb["distance"][-1] == pytest.approx(V0**2 / (2 * GRAVITY * MU), rel=0.03)
    # both wheels locked after the brake builds
    late = mb["t"] > 0.4
    assert np.all(mb["wheel_speed"][late] == 0.0) and np.all(mb["rear_wheel_speed"][late] == 0.0)


def test_downhill_stops_longer_by_what_g_sin_theta_predicts() -> None:
    down = RoadProfile(grade=-5.0)
    th = down.angle
    flat = simulate_multibody(CAR_NO_LS, FLAT, V0, 5000.0)["distance"][-1]
    slope = simulate_multibody(CAR_NO_LS, FLAT, V0, 5000.0, profile=down)["distance"][-1]
    # along the road: m v̇ = −μ m g cos θ − m g sin θ  (θ < 0 downhill)
    analytic = V0**2 / (2 * GRAVITY * (MU * math.cos(th) + math.sin(th)))
    extra = analytic - V0**2 / (2 * GRAVITY * MU)
    assert slope - flat == pytest.approx(extra, rel=0.03)
    assert slope == pytest.approx(analytic, rel=0.03)
    # and uphill the other way
    up = simulate_multibody(CAR_NO_LS, FLAT, V0, 5000.0, profile=RoadProfile(grade=5.0))
    assert up["distance"][-1] < flat


def test_grade_tilts_gravity_and_loads_follow_cos_theta() -> None:
    prof = RoadProfile.from_angle(math.radians(-10.0))
    w = MultibodyWorld(CAR, FLAT, prof, initial_speed=10.0)
    level = MultibodyWorld(CAR, FLAT).static_loads
    assert w.static_loads[0] == pytest.approx(level[0] * math.cos(prof.angle), rel=1e-12)
    for _ in range(500):
        w.step(0.0)
    # free rolling downhill: m g (sin|θ| − f_r cos θ) accelerates the mass and the spins
    m = CAR.total_mass / 2
    push = m * GRAVITY * (math.sin(-prof.angle) - CAR.tire.rolling_resistance
                          * math.cos(prof.angle))
    expected = push / (m + 2 * CAR.wheel.inertia / w.outputs.rolling_radius**2)
    assert w.chassis.ax == pytest.approx(expected, rel=2e-3)


def test_energy_is_conserved_without_dampers() -> None:
    v = _conservative(CAR)
    # Rolling at 20 m/s after a 2 cm drop: the 0.5 % over 10 s.
    w = MultibodyWorld(v, "dry_asphalt")
    w.reset(20.0, heave=0.02)
    e0 = w.energy()["total"]
    for _ in range(10_000):
        w.step(0.0)
    assert abs(w.energy()["total"] / e0 - 1.0) < 0.005
    # Stricter, at standstill: the oscillation energy itself (12 J above the equilibrium)
    # neither grows nor leaks by more than a few percent in 10 s.
    eq = MultibodyWorld(v, "dry_asphalt").energy()["total"]
    w.reset(0.0, heave=0.02)
    osc = [w.energy()["total"] - eq]
    for k in range(10_000):
        w.step(0.0)
        if k % 50 == 0:
            osc.append(w.energy()["total"] - eq)
    assert osc[0] == pytest.approx(0.5 * 2 * CAR.suspension.stiffness * 0.02**2, rel=0.01)
    assert max(osc) < 1.02 * osc[0]
    assert osc[-1] > 0.95 * osc[0]


def test_halving_the_step_changes_the_stop_by_less_than_half_a_percent() -> None:
    d1 = simulate_multibody(CAR, "dry_asphalt", V0, 1250.0)["distance"][-1]
    d2 = simulate_multibody(CAR, "dry_asphalt", V0, 1250.0, dt=5e-4)["distance"][-1]
    assert abs(d2 / d1 - 1.0) < 0.005


# --- brake distribution, bumps, lift-off, robot ---------------------------------------------

@pytest.mark.parametrize("share", [0.7, 0.5, 1.0])
def test_brake_distribution_splits_one_command(share: float) -> None:
    w = MultibodyWorld(CAR, "dry_asphalt", brake_distribution=share, initial_speed=20.0)
    ratio = (1.0 - share) / share
    for k in range(300):
        w.step(min(1200.0, 8000.0 * k * w.dt))
        assert w.rear_state.brake == pytest.approx(ratio * w.state.brake, rel=1e-12, abs=1e-9)
    front = w.state.brake
    assert front / (front + w.rear_state.brake) == pytest.approx(share, rel=1e-12)
    assert MultibodyParams.for_vehicle(ROBOT).brake_distribution == 0.5
    assert MultibodyParams.for_vehicle(CAR).brake_distribution == 0.7


def test_front_wheel_drive_squats() -> None:
    w = MultibodyWorld(CAR, "dry_asphalt", initial_speed=5.0)
    for _ in range(1000):
        w.step(0.0, 600.0)
    assert w.state.drive > 500.0 and w.rear_state.drive == 0.0
    assert w.state.v > 7.0
    assert w.chassis.pitch < 0.0  # nose up
    assert w.rear_outputs.fz > w.static_loads[1]  # load moves to the rear


def test_bump_gives_a_load_excursion_with_the_contact_length_from_the_load() -> None:
    prof = RoadProfile(bumps=(Bump(position=10.0, height=0.02, length=0.6),))
    r = simulate_multibody(CAR, "dry_asphalt", 15.0, 0.0, profile=prof, t_max=1.5,
                           extras=True)
    fz0 = r["normal_load"][0]
    on_bump = (r["distance"] > 10.0) & (r["distance"] < 10.6)
    assert r["normal_load"][on_bump].max() > 1.5 * fz0
    # The rear wheel meets the bump a wheelbase later.
    i_f = np.argmax(r["normal_load"])
    i_r = np.argmax(r["rear_normal_load"])
    assert (r["t"][i_r] - r["t"][i_f]) * 15.0 == pytest.approx(CAR.wheelbase, rel=0.05)
    # One source of truth: the contact length is the tire's a(Fz, v) every physics step.
    a = contact_half_length(r["normal_load"], r["speed"], CAR.tire)
    np.testing.assert_allclose(r["contact_length"], 2 * a, rtol=1e-4)
    assert abs(r["normal_load"][-1] / fz0 - 1.0) < 0.01  # settled again


def test_wheel_lift_off_stays_finite() -> None:
    prof = RoadProfile(bumps=(Bump(position=5.0, height=0.08, length=0.4),))
    r = simulate_multibody(CAR, "dry_asphalt", 25.0, 300.0, profile=prof, t_max=2.0,
                           extras=True, stop_at_rest=False)
    assert _finite(r)
    airborne = r["normal_load"] == 0.0
    assert airborne.sum() > 10  # the front wheel leaves the road
    assert np.all(r["friction_force"][airborne] == 0.0)
    assert np.all(r["contact_length"][airborne] == 0.0)
    assert np.all(r["mu"][airborne] == 0.0)
    assert np.all(np.abs(r["suspension_front"]) <= 0.5 * CAR.suspension.travel + 1e-3)
    # landed and settled: static load plus the transfer of the braking deceleration
    transfer = CAR.load_transfer_gain * -r["chassis_acceleration"][-1]
    assert r["normal_load"][-1] == pytest.approx(r["normal_load"][0] + transfer, rel=0.01)


def test_robot_on_stiff_mounts_is_stable_at_1_ms() -> None:
    su = ROBOT.suspension
    # Explicit spring limit ω·dt < 2, with margin, for mount and tire.
    assert math.sqrt(su.stiffness / su.unsprung_mass) * 1e-3 < 0.6
    kz = ROBOT.tire.vertical_stiffness_at(5.0)
    assert math.sqrt(kz / su.unsprung_mass) * 1e-3 < 0.2
    rough = RoughRoad.iso8608("C", np.random.default_rng(7), length=20.0)
    prof = RoadProfile(rough=(rough,), bumps=(Bump(position=1.5, height=0.01, length=0.1),))
    r = simulate_multibody(ROBOT, "wet_asphalt", 1.3, 0.0, profile=prof, t_max=3.0,
                           extras=True, stop_at_rest=False)
    assert _finite(r)
    assert np.abs(r["suspension_front"]).max() < 0.5 * su.travel
    assert r["normal_load"].max() < 10 * r["normal_load"][0]
    assert 0.5 < r["speed"][-1] < 1.3  # rolling resistance and the impacts slow it
    # A drop settles: the mounts and tires ring down.
    w = MultibodyWorld(ROBOT, "wet_asphalt")
    w.reset(0.0, heave=0.003)
    heave = []
    for _ in range(1000):
        w.step(0.0)
        heave.append(w.chassis.heave)
    assert np.ptp(heave[:100]) > 1e-3
    assert np.ptp(heave[-300:]) < 1e-5
    # and it brakes to a stop, both wheels locked; the dive (h/L = 0.34) loads the front
    # wheel, which then takes longer to lock than the single-wheel robot at its static
    # load, so the stop is a little longer (measured +3 %)
    tau = ROBOT.brake.max_torque
    stop = simulate_multibody(ROBOT, FLAT, 1.3, tau, extras=True)
    assert _finite(stop) and stop["speed"][-1] <= 0.0
    assert stop["wheel_speed"][-1] == 0.0 and stop["rear_wheel_speed"][-1] == 0.0
    qs = simulate(ROBOT, FLAT, 1.3, tau)
    assert 1.0 < stop["distance"][-1] / qs["distance"][-1] < 1.1


# --- interface, determinism, pickling -------------------------------------------------------

def test_traces_have_the_single_wheel_keys() -> None:
    mb = simulate_multibody(CAR, "dry_asphalt", 10.0, 2000.0)
    assert tuple(mb) == TRACE_KEYS == tuple(simulate(CAR, "dry_asphalt", 10.0, 2000.0))
    assert len({len(v) for v in mb.values()}) == 1
    ex = simulate_multibody(CAR, "dry_asphalt", 10.0, 2000.0, extras=True)
    assert tuple(ex) == TRACE_KEYS + EXTRA_TRACE_KEYS
    assert mb["speed"][-1] <= 0.0 and mb["wheel_speed"][-1] == 0.0


def _roll(w: MultibodyWorld, n: int) -> np.ndarray:
    rows = []
    for k in range(n):
        s, o = w.step(1500.0 if k > 100 else 0.0, 0.0)
        rows.append(tuple(s) + tuple(o) + tuple(w.chassis) + tuple(w.rear_state))
    return np.array(rows)


def _rough_profile(seed: int) -> RoadProfile:
    return RoadProfile(rough=(RoughRoad.iso8608("B", np.random.default_rng(seed),
                                                length=100.0),),
                       bumps=(Bump(8.0, 0.02, 0.5),))


def test_same_inputs_give_bit_identical_trajectories() -> None:
    a = _roll(MultibodyWorld(CAR, Road.mu_jump("dry_asphalt", "snow", 10.0), _rough_profile(3),
                             initial_speed=20.0), 1200)
    b = _roll(MultibodyWorld(CAR, Road.mu_jump("dry_asphalt", "snow", 10.0), _rough_profile(3),
                             initial_speed=20.0), 1200)
    assert np.array_equal(a, b)
    c = _roll(MultibodyWorld(CAR, Road.mu_jump("dry_asphalt", "snow", 10.0), _rough_profile(4),
                             initial_speed=20.0), 1200)
    assert not np.array_equal(a, c)
    # reset rebuilds the space: an episode does not depend on the previous one
    w = MultibodyWorld(CAR, "dry_asphalt", _rough_profile(3), initial_speed=20.0)
    first = _roll(w, 500)
    w.reset(20.0)
    assert np.array_equal(_roll(w, 500), first)


def test_pickled_world_continues_the_trajectory() -> None:
    w = MultibodyWorld(CAR, "wet_asphalt", _rough_profile(5), initial_speed=22.0)
    _roll(w, 600)
    w2 = pickle.loads(pickle.dumps(w))
    assert w2.state == w.state and w2.outputs == w.outputs and w2.chassis == w.chassis
    assert w2.energy() == w.energy()
    a, b = _roll(w, 800), _roll(w2, 800)
    # pymunk's solver warm start is not restorable: equal to solver accuracy
    np.testing.assert_allclose(b, a, rtol=1e-7, atol=1e-8)
    w.reset(15.0)
    w2.reset(15.0)
    assert np.array_equal(_roll(w, 300), _roll(w2, 300))


# --- road profile ---------------------------------------------------------------------------

def test_cosine_bump_and_grade() -> None:
    prof = RoadProfile(grade=-5.0, bumps=[Bump(position=2.0, height=0.05, length=0.5)])
    assert prof.angle == pytest.approx(math.atan(-0.05))
    assert RoadProfile.from_angle(prof.angle).grade == pytest.approx(-5.0)
    x = np.array([1.9, 2.0, 2.25, 2.5, 2.6])
    np.testing.assert_allclose(prof.height(x), [0, 0, 0.05, 0, 0], atol=1e-15)
    xs = np.linspace(1.5, 3.0, 3001)
    fd = np.gradient(prof.height(xs), xs)
    np.testing.assert_allclose(prof.slope(xs)[1:-1], fd[1:-1], atol=1e-3)
    ev = prof.evaluator()
    for xi in xs[::37]:
        h, s = ev(float(xi))
        assert h == pytest.approx(float(prof.height(xi)), abs=1e-15)
        assert s == pytest.approx(float(prof.slope(xi)), abs=1e-12)
    assert RoadProfile().is_flat and RoadProfile().evaluator()(3.0) == (0.0, 0.0)


@pytest.mark.parametrize("iso_class", ["A", "B", "C"])
def test_rough_road_has_the_iso_8608_spectrum(iso_class: str) -> None:
    rr = RoughRoad.iso8608(iso_class, np.random.default_rng(11), length=2000.0)
    dx = 0.05
    x = np.arange(0.0, 2000.0, dx)
    h = RoadProfile(rough=(rr,)).height(x)
    band = iso8608_psd(np.linspace(0.011, 2.83, 200_001), iso_class).mean() * (2.83 - 0.011)
    assert rr.variance == pytest.approx(band, rel=0.01)
    assert h.var() == pytest.approx(band, rel=0.1)
    # Octave-band energies of the sampled profile (Hann-windowed periodogram) against
    # ∫ G_d(n) dn with G_d = G_d(n₀)(n/n₀)^-2; measured within 1.5 %.
    win = np.hanning(x.size)
    spec = 2.0 * np.abs(np.fft.rfft(h * win)) ** 2 * dx / (x.size * np.mean(win**2))
    n = np.fft.rfftfreq(x.size, dx)
    for lo in (0.05, 0.1, 0.2, 0.4, 0.8):
        sel = (n >= lo) & (n < 2 * lo)
        expected = ISO_8608_CLASSES[iso_class] * 0.1**2 * (1 / lo - 1 / (2 * lo))
        assert spec[sel].sum() * (n[1] - n[0]) == pytest.approx(expected, rel=0.03)
    # the fast evaluator agrees with the exact sum
    ev = RoadProfile(rough=(rr,)).evaluator()
    xs = np.random.default_rng(0).uniform(0.0, 2000.0, 500)
    got = np.array([ev(float(xi)) for xi in xs])
    assert np.abs(got[:, 0] - RoadProfile(rough=(rr,)).height(xs)).max() < 1e-4 * h.std()
    slope = RoadProfile(rough=(rr,)).slope(xs)
    assert np.abs(got[:, 1] - slope).max() < 1e-2 * slope.std()


def test_rough_road_is_placed_by_distance_and_seeded() -> None:
    a = RoughRoad.iso8608("B", np.random.default_rng(1), start=50.0, length=100.0)
    b = RoughRoad.iso8608("B", np.random.default_rng(1), start=50.0, length=100.0)
    assert a == b and hash(RoadProfile(rough=(a,))) == hash(RoadProfile(rough=(b,)))
    prof = RoadProfile(rough=(a,))
    assert np.all(prof.height(np.array([0.0, 49.9, 150.1, 300.0])) == 0.0)
    assert np.abs(prof.height(np.linspace(60, 140, 100))).max() > 1e-3
    assert pickle.loads(pickle.dumps(prof)) == prof


# --- bad input ------------------------------------------------------------------------------

@pytest.mark.parametrize("build, name", [
    (lambda: SuspensionParams(stiffness=-30e3), "stiffness"),
    (lambda: TireParams(vertical_stiffness=-1.0), "vertical_stiffness"),
    (lambda: CAR.replace(wheelbase=0.0), "wheelbase"),
    (lambda: CAR.replace(cg_to_front=3.0), "cg_to_front"),
    (lambda: MultibodyWorld(CAR.replace(cg_to_front=CAR.wheelbase)), "cg_to_front"),
    (lambda: MultibodyWorld(CAR.replace(cg_to_front=0.0)), "cg_to_front"),
    (lambda: MultibodyWorld(CAR.replace(suspension=SuspensionParams(unsprung_mass=400.0))),
     "unsprung_mass"),
    (lambda: MultibodyWorld(CAR, brake_distribution=0.0), "brake_distribution"),
    (lambda: MultibodyParams(brake_distribution=1.5), "brake_distribution"),
    (lambda: MultibodyParams(solver_iterations=0), "solver_iterations"),
    (lambda: MultibodyParams(pitch_gyration_radius=-1.0), "pitch_gyration_radius"),
    (lambda: MultibodyWorld(CAR, dt=0.0), "dt"),
    (lambda: MultibodyWorld(CAR).reset(-1.0), "speed"),
    (lambda: MultibodyWorld(CAR).reset(10.0, normal_load=-5.0), "normal_load"),
    (lambda: simulate_multibody(CAR, "dry_asphalt", float("nan"), 0.0), "initial_speed"),
    (lambda: simulate_multibody(CAR, "dry_asphalt", 10.0, float("inf")), "brake_torque"),
    (lambda: RoadProfile(grade=150.0), "grade"),
    (lambda: Bump(length=0.0), "length"),
    (lambda: RoughRoad.iso8608("Z", np.random.default_rng(0)), "iso_class"),
    (lambda: RoughRoad.iso8608("B", np.random.default_rng(0), length=-1.0), "length"),
])
def test_bad_input_names_the_field(build, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        build()


def test_bad_types_are_rejected() -> None:
    with pytest.raises(TypeError, match="rng"):
        RoughRoad.iso8608("B", 42)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="bumps"):
        RoadProfile(bumps=(1.0,))  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="params"):
        MultibodyWorld(CAR, params={"brake_distribution": 0.5})  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="profile"):
        MultibodyWorld(CAR, "dry_asphalt", "flat")  # type: ignore[arg-type]


def test_quick_brake_without_lag_locks_at_once() -> None:
    # An ideal brake (no lag, no rate limit) and a locked start stop in v²/(2gμ).
    ideal = CAR_NO_LS.replace(brake=BrakeParams(max_torque=5000.0, time_constant=0.0,
                                                rate_limit=1e9))
    r = simulate_multibody(ideal, FLAT, 20.0, 5000.0, initial_omega=0.0)
    assert r["distance"][-1] == pytest.approx(20.0**2 / (2 * GRAVITY * MU), rel=0.01)


@pytest.mark.parametrize("speed", [20.0, 3.0])  # 3 m/s: with the low-speed carcass damping
def test_multibody_wheel_step_equals_the_numpy_reference(speed) -> None:
    """The multibody step calls the core's wheel kernel; its numbers must be the numpy
    reference's (tests/numpy_reference.py) to round-off (here on a rough road, braking)."""
    from numpy_reference import (
        actuators,
        contact_damping,
        rolling_moment,
        spin_update,
        tire_forces,
    )

    prof = RoadProfile(rough=(RoughRoad.iso8608("B", np.random.default_rng(3), length=100.0),))
    world = MultibodyWorld(CAR, "wet_asphalt", prof)
    world.reset(speed)
    model = WheelModel.from_vehicle(CAR)
    tire = CAR.tire
    for k in range(400):
        w, dt = world._front, world.dt
        omega, u, brake, drive = w.omega, w.u, w.brake, w.drive
        _, _, _, _, (px, pz), (vx, vz), _, _ = world._kin
        x = px + vx * dt
        h, s = world._height_slope(x)
        n = math.sqrt(1.0 + s * s) if s != 0.0 else 1.0
        vt = (vx + s * vz) / n
        cmd = 800.0 + 600.0 * math.sin(0.05 * k)
        b, d = actuators(brake, drive, cmd, 0.0, omega, model, dt)
        state, out = world.step(cmd)
        tf = tire_forces(vt, omega, u, out.fz, tire, world.road.surface_at(x),
                         contact_damping(w.model, dt))
        m_rr = rolling_moment(out.fz, omega, tf.rolling_radius, tire.rolling_resistance)
        w_new, torque = spin_update(omega, d, b, tf.fx, tf.rolling_radius, model.inertia, dt,
                                    m_rr)
        got = (state.brake, state.drive, state.omega, out.wheel_torque, out.fx,
               out.half_length, out.rolling_radius)
        want = tuple(float(x) for x in (b, d, w_new, torque, tf.fx, tf.half_length,
                                        tf.rolling_radius))
        assert got == pytest.approx(want, rel=1e-11, abs=1e-9)
