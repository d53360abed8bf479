"""Physical parameters: one frozen dataclass per component, and the vehicle presets.

Units are SI throughout and given in brackets beside each field. Derived quantities are
properties. Every field is checked in ``__post_init__``: a bad value raises
:class:`ValueError` naming the field, its value and the allowed range.

Presets (docs/physics.md, docs/environments.md "Vehicles and roads"), behind :func:`get_vehicle` and :data:`VEHICLES`:

* ``passenger_car`` — one front corner of a ~1500 kg car, R = 0.31 m.
* ``trailer`` — the paper's quarter-car tire-testing trailer (Table 1: normal load
  2000/3000/4000 N held by an air spring; nominal 3000 N).
* ``robot`` — the paper's ground robot: 29.5 kg in total, m_b = 29.5/4 kg per wheel,
  0.254 m wheel diameter, 24 V brushed DC motors that also brake.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from dataclasses import dataclass, field
from types import MappingProxyType

from tire_env._validation import bounded, check_choice, validate_fields

GRAVITY = 9.81  # [m/s^2]


@dataclass(frozen=True)
class TireParams:
    """Brush tire: contact geometry, tread and carcass stiffness, load sensitivity,
    rolling resistance. These are the tire's: a road surface sets friction only.

    The contact half-length ``a`` follows from the vertical deflection
    ``δ = Fz / k_z(v, p)`` by MF-Swift's contact-length law
    ``a = R (q_ra2 δ/R + q_ra1 √(δ/R))`` (Besselink 2000; Pacejka 2012, ch. 10;
    :func:`tire_env.physics.tire.contact_geometry`); the same ``a`` sets the brush slip
    stiffness ``C_κ = 2 c_p a² exp(p_Kx3 dfz)`` (Pacejka 2012, eqs. 3.10 and 4.E15), the
    relaxation length ``σ_κ = C_κ/k_x`` and the contact patch that the in-tire
    accelerometer sees (one source of truth). The friction coefficients of the surface
    scale by ``1 + p_Dx2 dfz`` with ``dfz = (Fz − Fz0)/Fz0`` (Pacejka 2012, §4.3.2).
    See docs/physics.md, "Tire and surfaces".
    """

    radius: float = bounded(0.31, 0.0, 5.0, low_open=True, doc="unloaded radius R [m]")
    width: float = bounded(0.205, 0.0, 2.0, low_open=True, doc="tread width [m]")
    vertical_stiffness: float = bounded(
        250e3, 0.0, low_open=True, doc="k_z at the reference pressure, standstill [N/m]")
    reference_pressure: float = bounded(2.3e5, 0.0, low_open=True, doc="p_ref [Pa]")
    inflation_pressure: float = bounded(2.3e5, 0.0, 2e6, low_open=True, doc="p [Pa]")
    pressure_exponent: float = bounded(
        0.8, 0.0, 3.0, doc="k_z ∝ (p/p_ref)^n, n [-]")
    speed_stiffening: float = bounded(
        0.003, 0.0, 0.1, doc="centrifugal stiffening c_v: k_z(v) = k_z(0)(1 + c_v|v|) [s/m]")
    contact_length_sqrt: float = bounded(
        0.671, 0.0, 5.0, low_open=True,
        doc="q_ra1, square-root term of MF-Swift's contact-length law (MF-Swift 6.1 "
            "example tyre: 0.671) [-]")
    contact_length_linear: float = bounded(
        0.733, 0.0, 5.0,
        doc="q_ra2, linear term of MF-Swift's contact-length law (MF-Swift 6.1 example "
            "tyre: 0.733) [-]")
    tread_stiffness: float = bounded(
        9.30e6, 0.0, low_open=True, doc="brush stiffness per unit length c_p [N/m^2]")
    nominal_load: float = bounded(
        3678.75, 0.0, low_open=True,
        doc="Fz0 of the load-sensitivity laws (Magic Formula FNOMIN) [N]; the car's "
            "static corner load 1500 kg·g/4")
    friction_load_sensitivity: float = bounded(
        -0.1, -0.5, 0.5,
        doc="p_Dx2/p_Dx1: relative change of μ per unit dfz (Pacejka 2012, §4.3.2; "
            "typical −0.05…−0.1) [-]")
    stiffness_load_exponent: float = bounded(
        -0.3, -2.0, 2.0,
        doc="p_Kx3: C_κ ∝ a² exp(p_Kx3 dfz) (Pacejka 2012, eq. 4.E15) [-]")
    carcass_stiffness: float = bounded(
        6.0e5, 0.0, low_open=True, doc="longitudinal carcass stiffness k_x [N/m]")
    rolling_resistance: float = bounded(0.012, 0.0, 0.2, doc="coefficient f_r [-]")
    liner_thickness: float = bounded(
        0.012, 0.0, 0.2, doc="tread + belt thickness between road and inner liner [m]")

    def __post_init__(self) -> None:
        validate_fields(self)
        if self.liner_thickness >= self.radius:
            raise ValueError(
                f"TireParams.liner_thickness={self.liner_thickness!r} must be smaller than "
                f"radius={self.radius!r}")

    def vertical_stiffness_at(self, speed: float) -> float:
        """k_z(v, p) [N/m] at a forward speed [m/s] and this tire's inflation pressure."""
        return self.pressure_stiffness * (1.0 + self.speed_stiffening * abs(speed))

    @functools.cached_property
    def pressure_stiffness(self) -> float:
        """k_z at standstill and the inflation pressure [N/m]."""
        ratio = self.inflation_pressure / self.reference_pressure
        return self.vertical_stiffness * ratio**self.pressure_exponent

    @property
    def liner_radius(self) -> float:
        """Radius of the inner liner, where the accelerometer sits [m]."""
        return self.radius - self.liner_thickness


MAX_DEFLECTION = 0.25
"""Largest static tire deflection accepted, as a share of the unloaded radius (the
presets deflect 3–5 %; a run-flat tire at zero pressure ~20 %)."""


@dataclass(frozen=True)
class WheelParams:
    """Rotating parts of one corner."""

    inertia: float = bounded(
        1.2, 1e-4, 100.0,
        doc="spin inertia J of wheel, tire, hub, disc and reflected driveline [kg m^2] "
            "(plausible: 1e-4, a small robot wheel, to 100, a mining-truck wheel)")

    def __post_init__(self) -> None:
        validate_fields(self)


@dataclass(frozen=True)
class BrakeParams:
    """Friction brake actuator: a first-order lag toward the commanded torque, its rise
    limited to a build rate and its fall to a dump rate, torque in [0, max].

    :func:`hydraulic_brake` (the passenger car's default) and :func:`brake_by_wire` are
    the two named actuators (:data:`BRAKE_ACTUATORS`).
    """

    max_torque: float = bounded(2500.0, 0.0, low_open=True, doc="τ_max [N m]")
    time_constant: float = bounded(0.02, 0.0, 1.0, doc="lag T (0: none) [s]")
    rate_limit: float = bounded(
        3.0e4, 0.0, low_open=True, doc="dτ/dt limit while the torque rises (build) [N m/s]")
    dump_rate_limit: float = bounded(
        0.0, 0.0, doc="−dτ/dt limit while the torque falls (dump); 0: rate_limit [N m/s]")

    def __post_init__(self) -> None:
        validate_fields(self)

    @property
    def dump_rate(self) -> float:
        """The fall-rate limit [N m/s] (``dump_rate_limit``, or ``rate_limit`` if 0)."""
        return self.dump_rate_limit if self.dump_rate_limit > 0.0 else self.rate_limit


def hydraulic_brake(max_torque: float = 2500.0) -> BrakeParams:
    """A car's hydraulic brake behind an ABS modulator (inlet and outlet valve per wheel,
    return pump): torque builds at 25 kN·m/s, dumps at 62.5 kN·m/s, 20 ms lag.

    Sources of the numbers (ranges from the literature; the values are the middle of
    each range, not a measured unit):

    * Lag and build rate. The ABS literature models the hydraulic modulator as a lag of
      some tens of ms (first order, or first order plus a pure delay) between valve
      command and caliper pressure, with a limited pressure gradient (Savaresi & Tanelli
      2010, *Active Braking Control Systems Design for Vehicles*, Springer, the actuator
      model of their designs; Day 2014, *Braking of Road Vehicles*,
      Butterworth-Heinemann, the chapter on antilock braking): 15–25 kN·m/s of torque
      and 20–30 ms. The fast end of both, 25 kN·m/s and 20 ms, is used (a current
      unit); the middle (20 kN·m/s, 25 ms) lengthens the oracle's stop on dry asphalt
      by ~0.5 % from 100 km/h and ~1 % from 50 km/h (the build ramp; docs/physics.md).
    * In pressure: a front disc brake gives about 22 N·m per bar (one 57 mm piston,
      pad friction 0.4, effective radius 0.11 m: 2·0.4·(π/4·0.057²·1e5 Pa)·0.11 m), so
      2500 N·m is ~115 bar and 25 kN·m/s ~1100 bar/s.
    * Dump faster than build: the outlet valve vents the wheel cylinder into the
      low-pressure accumulator, the inlet valve feeds it from the master cylinder
      through a smaller pressure difference, so the pressure falls faster than it rises
      (Reif (ed.) 2014, *Brakes, Brake Control and Driver Assistance Systems*, Bosch
      Professional Automotive Information, Springer Vieweg, the ABS control cycle:
      short pressure-reduction phases, build-up in steps); 2.5× the build rate here.

    The valve actions of ``action_type="discrete"`` move the command at these rates
    (build: inlet open; hold: both closed, the torque stays; dump: outlet open).
    """
    return BrakeParams(max_torque=max_torque, time_constant=0.02, rate_limit=2.5e4,
                       dump_rate_limit=6.25e4)


def brake_by_wire(max_torque: float = 2500.0) -> BrakeParams:
    """An electro-mechanical / electro-hydraulic brake-by-wire actuator: 10 ms lag,
    60 kN·m/s both ways (0 → 1300 N m in ~20 ms); the car's brake before the hydraulic
    modulator became its default, kept as the named option ``"brake_by_wire"``."""
    return BrakeParams(max_torque=max_torque, time_constant=0.01, rate_limit=6.0e4)


BRAKE_ACTUATORS = MappingProxyType({"hydraulic": hydraulic_brake,
                                    "brake_by_wire": brake_by_wire})
"""The named brake actuators, each a function of τ_max (:meth:`VehicleParams.with_brake`)."""


@dataclass(frozen=True)
class MotorParams:
    """Drive motor at the wheel: torque and power limits, first-order lag."""

    max_torque: float = bounded(1200.0, 0.0, low_open=True, doc="τ_max at the wheel [N m]")
    max_power: float = bounded(40e3, 0.0, low_open=True, doc="P_max at the wheel [W]")
    time_constant: float = bounded(0.01, 0.0, 1.0, doc="lag T (0: none) [s]")
    torque_constant: float = bounded(
        1.0, 0.0, low_open=True,
        doc="torque per ampere at the wheel, for a current-based torque sensor [N m/A]")

    def __post_init__(self) -> None:
        validate_fields(self)

    def torque_limit(self, omega: float) -> float:
        """Largest drive torque at wheel speed ``omega`` [rad/s]: min(τ_max, P/|ω|)."""
        return min(self.max_torque, self.max_power / max(abs(omega), 1e-9))


@dataclass(frozen=True)
class SuspensionParams:
    """Corner suspension of the multibody world (spring-damper on a groove joint)."""

    stiffness: float = bounded(30e3, 0.0, low_open=True, doc="spring rate [N/m]")
    damping: float = bounded(3.0e3, 0.0, doc="damper rate [N s/m]")
    travel: float = bounded(0.12, 0.0, low_open=True, doc="groove length [m]")
    unsprung_mass: float = bounded(40.0, 0.0, low_open=True, doc="hub + wheel mass [kg]")
    tire_damping: float = bounded(100.0, 0.0, doc="tire vertical damping [N s/m]")

    def __post_init__(self) -> None:
        validate_fields(self)


@dataclass(frozen=True)
class VehicleParams:
    """One instrumented corner and the vehicle it belongs to.

    The single-wheel world uses ``mass`` (the wheel's share m of the vehicle mass, the
    paper's m_b) in m·v̇ = Fx − F_rr and the static normal load ``normal_load``. The load
    transfer option and the multibody world use ``total_mass``, ``wheelbase`` and
    ``cg_height``.
    """

    name: str = "custom"
    total_mass: float = bounded(1500.0, 0.0, 1e5, low_open=True,
                                doc="vehicle mass M [kg] (plausible: up to 100 t)")
    wheels: int = 4
    wheelbase: float = bounded(2.6, 0.0, 20.0, low_open=True, doc="L [m]")
    cg_height: float = bounded(0.55, 0.0, 5.0, doc="h [m]")
    cg_to_front: float = bounded(1.3, 0.0, 20.0, doc="distance CG to front axle [m]")
    static_load: float = bounded(
        0.0, 0.0, 1e6, doc="normal load override [N]; 0 means mass·g (e.g. the trailer's "
                           "air spring); plausible up to 1 MN, and within MAX_DEFLECTION")
    drag_area: float = bounded(0.0, 0.0, 20.0, doc="C_d·A of the vehicle [m^2] (0: no aero)")
    air_density: float = bounded(1.2, 0.0, 5.0, doc="ρ [kg/m^3]")
    tire: TireParams = field(default_factory=TireParams)
    wheel: WheelParams = field(default_factory=WheelParams)
    brake: BrakeParams = field(default_factory=BrakeParams)
    motor: MotorParams = field(default_factory=MotorParams)
    suspension: SuspensionParams = field(default_factory=SuspensionParams)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"VehicleParams.name must be a non-empty string, got {self.name!r}")
        if isinstance(self.wheels, bool) or not isinstance(self.wheels, int) or self.wheels not in (
                2, 4):
            raise ValueError(f"VehicleParams.wheels={self.wheels!r} is not valid; allowed 2 or 4")
        validate_fields(self)
        for fname, cls in (("tire", TireParams), ("wheel", WheelParams), ("brake", BrakeParams),
                           ("motor", MotorParams), ("suspension", SuspensionParams)):
            if not isinstance(getattr(self, fname), cls):
                raise TypeError(f"VehicleParams.{fname} must be a {cls.__name__}, got "
                                f"{type(getattr(self, fname)).__name__}")
        defl = self.static_deflection
        if defl > MAX_DEFLECTION * self.tire.radius:
            raise ValueError(
                f"VehicleParams.static_load (normal load {self.normal_load:g} N) deflects "
                f"the tire by {defl:.3g} m, more than {MAX_DEFLECTION:g} of its radius "
                f"{self.tire.radius:g} m: not a tire that rolls (lower the load or raise "
                f"TireParams.vertical_stiffness)")
        if self.cg_to_front > self.wheelbase:
            raise ValueError(
                f"VehicleParams.cg_to_front={self.cg_to_front!r} puts the centre of gravity "
                f"outside the wheelbase; allowed range [0, wheelbase={self.wheelbase!r}]")

    @property
    def mass(self) -> float:
        """The wheel's share m of the vehicle mass [kg] (the paper's m_b = M/4)."""
        return self.total_mass / self.wheels

    @property
    def normal_load(self) -> float:
        """Static normal load Fz0 on the instrumented wheel [N]."""
        return self.static_load if self.static_load > 0.0 else self.mass * GRAVITY

    @property
    def load_transfer_gain(self) -> float:
        """ΔFz per unit deceleration on one front wheel, M·h/(L·n_front) [N/(m/s^2)]."""
        return self.total_mass * self.cg_height / (self.wheelbase * (self.wheels // 2))

    @property
    def static_deflection(self) -> float:
        """Tire deflection δ under the static load at standstill [m]."""
        return self.normal_load / self.tire.pressure_stiffness

    @property
    def rolling_radius(self) -> float:
        """Effective rolling radius R_e ≈ R − δ/3 at the static load [m] (Pacejka 2012, §7.2)."""
        return self.tire.radius - self.static_deflection / 3.0

    def replace(self, **changes: object) -> VehicleParams:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def with_brake(self, actuator: str) -> VehicleParams:
        """A copy with a named brake actuator (:data:`BRAKE_ACTUATORS`: "hydraulic" or
        "brake_by_wire") of this vehicle's τ_max."""
        kind = check_choice("brake", actuator, BRAKE_ACTUATORS)
        return self.replace(brake=BRAKE_ACTUATORS[kind](self.brake.max_torque))


def _passenger_car() -> VehicleParams:
    return VehicleParams(
        name="passenger_car",
        total_mass=1500.0, wheels=4, wheelbase=2.6, cg_height=0.55, cg_to_front=1.2,
        tire=TireParams(),
        wheel=WheelParams(inertia=1.2),
        # a hydraulic brake behind an ABS modulator (brake_by_wire: the fast option)
        brake=hydraulic_brake(2500.0),
        motor=MotorParams(max_torque=1200.0, max_power=40e3, time_constant=0.01),
        suspension=SuspensionParams(stiffness=30e3, damping=3.0e3, travel=0.12,
                                    unsprung_mass=40.0),
    )


def _trailer() -> VehicleParams:
    # The paper's quarter-car trailer (Fig. 1-2): an air spring holds the set load
    # (Table 1: 2000, 3000, 4000 N); the nominal 3000 N is the static load here.
    return VehicleParams(
        name="trailer",
        total_mass=4 * 3000.0 / GRAVITY, wheels=4, wheelbase=2.0, cg_height=0.5, cg_to_front=1.0,
        static_load=3000.0,
        tire=TireParams(radius=0.33, width=0.225, vertical_stiffness=220e3,
                        reference_pressure=2.4e5, inflation_pressure=2.4e5,
                        tread_stiffness=7.82e6, carcass_stiffness=5.0e5,
                        nominal_load=3000.0),
        wheel=WheelParams(inertia=1.4),
        brake=BrakeParams(max_torque=3000.0, time_constant=0.02, rate_limit=3.0e4),
        motor=MotorParams(max_torque=1000.0, max_power=40e3, time_constant=0.01),
        suspension=SuspensionParams(stiffness=60e3, damping=4.0e3, travel=0.15,
                                    unsprung_mass=45.0),
    )


def _robot() -> VehicleParams:
    # The paper's ground robot (Fig. 4): 29.5 kg in all, four 24 V brushed DC motors,
    # 0.254 m wheels (diameter), chassis 0.361 m wide x 0.438 m long, no suspension.
    # m_b = 29.5/4 kg. The motors both drive and brake the wheel; the torque sensor is the
    # motor current times the torque constant.
    return VehicleParams(
        name="robot",
        total_mass=29.5, wheels=4, wheelbase=0.35, cg_height=0.12, cg_to_front=0.175,
        tire=TireParams(radius=0.127, width=0.06, vertical_stiffness=20e3,
                        reference_pressure=1.0e5, inflation_pressure=1.0e5,
                        speed_stiffening=0.003, tread_stiffness=1.82e6,
                        nominal_load=29.5 * GRAVITY / 4,
                        carcass_stiffness=6.0e4, rolling_resistance=0.015,
                        liner_thickness=0.006),
        wheel=WheelParams(inertia=0.006),
        brake=BrakeParams(max_torque=16.0, time_constant=0.01, rate_limit=400.0),
        motor=MotorParams(max_torque=8.0, max_power=250.0, time_constant=0.005,
                          torque_constant=0.6),
        suspension=SuspensionParams(stiffness=2.0e5, damping=2.0e3, travel=0.01,
                                    unsprung_mass=0.8),
    )


VEHICLES = MappingProxyType({
    "passenger_car": _passenger_car(),
    "trailer": _trailer(),
    "robot": _robot(),
})
"""The vehicle presets by name (read-only)."""


def get_vehicle(vehicle: str | os.PathLike | VehicleParams) -> VehicleParams:
    """A preset by name, a TOML/JSON file (:mod:`tire_env.param_files`), or a user's
    :class:`VehicleParams` unchanged.

    Raises:
        ValueError: unknown preset name (the message lists the valid ones), or a bad file.
        TypeError: neither a name, a file nor a :class:`VehicleParams`.
    """
    if isinstance(vehicle, VehicleParams):
        return vehicle
    from tire_env.param_files import is_param_file, load_vehicle

    if is_param_file(vehicle):
        return load_vehicle(vehicle)
    if isinstance(vehicle, str):
        return VEHICLES[check_choice("vehicle", vehicle, VEHICLES)]
    raise TypeError(
        f"vehicle must be a preset name {sorted(VEHICLES)}, a .toml/.json file or a "
        f"VehicleParams, got "
        f"{type(vehicle).__name__}")
