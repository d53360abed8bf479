"""Multibody world: a pymunk half car (chassis, two hubs, suspensions) on a road profile.

Model (docs/physics.md, "The multibody world"). The vertical x–z plane of the car is pymunk's 2-D
plane, in road axes: x along the road's mean plane (forward), z normal to it (up). The
world holds one side of the vehicle — a half car with one front and one rear wheel — so
that its front wheel is the same corner as the single-wheel world's:

* mass of the half car ``m = M / (wheels/2)`` (M/2 for a four-wheeled vehicle), of which
  each hub (wheel, upright, brake) carries the unsprung mass ``m_u`` of
  :class:`~tire_env.params.SuspensionParams` and the chassis the rest,
  ``m_s = m − 2 m_u``; the chassis' centre of gravity is placed so that the centre of
  gravity of the half car is ``cg_to_front`` behind the front axle and ``cg_height``
  above the road. Static loads therefore follow the CG: ``Fz_f = m g b/L``,
  ``Fz_r = m g a/L`` (a = cg_to_front, b = L − a), and the load transfer under a
  deceleration a_x is ``m a_x h / L`` = ``VehicleParams.load_transfer_gain · a_x``.
* chassis pitch inertia ``I = m_s k²`` with ``k² = DI · a_s b_s``, a_s and b_s the
  distances of the chassis CG to the axles and DI the dynamic index (default 1, typical
  of passenger cars: 0.8–1.2; Gillespie 1992, *Fundamentals of Vehicle Dynamics*, §5);
  :class:`MultibodyParams` may set k directly.
* each hub hangs in a vertical :class:`pymunk.GrooveJoint` of the suspension travel in
  the chassis frame (static position mid-travel; the ends are hard bump stops) and on a
  :class:`pymunk.DampedSpring` (stiffness, damping from the vehicle's suspension). The
  robot preset has no suspension; its ``SuspensionParams`` are stiff, short mounts
  (200 kN/m, ±5 mm), stable at the 1 ms step (natural frequencies below).

Tire–road contact is ours, not a pymunk collision. Per physics step and wheel, at the
hub position pymunk is about to integrate to (pymunk's step moves positions with the
old velocities first, then applies forces, so evaluating there makes the coupled scheme
the same symplectic Euler pymunk uses for its own springs):

* road height h and slope s at the hub's x (point follower, :mod:`road_profile`);
  loaded radius ``R_l = (z − h)/√(1+s²)``, deflection ``δ = R − R_l``;
* ``Fz = k_z(v)·δ + c_t·δ̇`` along the road normal, never negative, zero when
  the tire lifts off (δ ≤ 0), where everything downstream stays finite;
* the brush tire, actuators, wheel spin and tire transient are the single-wheel world's
  kernels (:func:`tire_env.core.wheel.wheel` before pymunk's step,
  :func:`tire_env.core.wheel.deflection` after it) with v the hub's speed along the
  road tangent; the half-length a from that Fz is the one the accelerometer sees;
* forces on the hub at its centre: Fx along the road tangent and Fz along the normal.
  The road force acts at the contact patch, R_l below the hub: the wheel's spin
  equation takes ``R_e·Fx`` of its moment and the rolling-resistance moment
  ``M_rr = f_r·Fz·R_e`` (the normal pressure's offset ahead of the contact centre; J ω̇
  = τ − R_e Fx − M_rr, wheel.py, as in the single-wheel world), and the rest — the
  brake and drive reaction ``τ`` and ``(R_l − R_e)·Fx`` — goes into the chassis as a
  pitch torque (the upright slides in the chassis, so it transmits moments: 0 %
  anti-dive and anti-squat). The half car's
  moment balance is then exact, with the longitudinal forces at road level, and the
  load transfer is the rigid-body ``m a_x h/L`` up to the chassis' own pitch motion.

Brake and drive. One brake command, the instrumented (front) wheel's torque as in the
single-wheel world; the rear wheel gets ``(1 − φ_b)/φ_b`` times the front command through
a fixed brake-force distribution φ_b = front share (default 0.7, the ideal distribution of
the passenger car at ≈ 0.8 g; 0.5 for the robot's four equal motors), its actuator
scaled alike (τ_max and rate limit), so both brakes follow one command with one lag.
The drive splits the same way with φ_d (default 1: front-wheel drive; robot 0.5).

Grade. The road frame stays horizontal and gravity is tilted,
``g = (−g sin θ, −g cos θ)``, θ = atan(grade/100), uphill positive: exact for a constant
grade, and bumps and roughness stay heights normal to the road. With all wheels locked
on a slope the deceleration is ``g(μ cos θ + sin θ)`` (the normal load is m g cos θ).

Time step. One pymunk step per physics step (default 1 ms), forces applied every step.
Highest natural frequencies: passenger car hub on the tire √(k_z(1+c_v v)/m_u) ≈ 86 rad/s
(ω·dt ≈ 0.09); robot hub on its mount √(k_s/m_u) = 500 rad/s (ω·dt = 0.5, within the
explicit spring's limit of 2; the mount damper is integrated implicitly by pymunk) and
on its tire 160 rad/s.

Determinism and pickling. The same inputs give bit-identical trajectories (pymunk is
deterministic; nothing here depends on wall time or dict order). ``reset`` rebuilds the
pymunk space, so an episode never depends on the previous one. Pickling stores the
parameters and the full state and rebuilds the space; pymunk keeps its constraint
solver's warm-start impulses private, so a restored world continues the trajectory to
solver accuracy (measured: speeds within 2e-13 m/s, loads within 3e-10 N after 3 s), not
bit for bit, and is bit-identical again after ``reset``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import pymunk

from tire_env._validation import bounded, check_real, validate_fields
from tire_env.core.layout import RADIUS, friction_constants
from tire_env.core.wheel import deflection as _deflection
from tire_env.core.wheel import wheel as _wheel_kernel
from tire_env.params import GRAVITY, VehicleParams, get_vehicle
from tire_env.physics.road_profile import RoadProfile, as_profile
from tire_env.physics.tire import SPEED_EPS, contact_half_length, effective_radius
from tire_env.physics.wheel import (
    TRACE_KEYS,
    Torque,
    WheelModel,
    WheelOutputs,
    WheelState,
    _check_command,
    _torque_fn,
    wheel_constants,
)
from tire_env.surfaces import Road, Surface, as_road

# pymunk's C calls, without its Python properties (Vec2d objects, assertions): the same
# numbers, a third of the step's cost
_lib = pymunk._chipmunk_cffi.lib
_set_force = _lib.cpBodySetForce
_set_torque = _lib.cpBodySetTorque
_space_step = _lib.cpSpaceStep
_get_pos = _lib.cpBodyGetPosition
_get_vel = _lib.cpBodyGetVelocity
_get_angle = _lib.cpBodyGetAngle
_get_omega = _lib.cpBodyGetAngularVelocity
_new = tuple.__new__
_sqrt = math.sqrt

__all__ = [
    "ChassisState",
    "EXTRA_TRACE_KEYS",
    "MultibodyParams",
    "MultibodyWorld",
    "simulate_multibody",
]


@dataclass(frozen=True)
class MultibodyParams:
    """Parameters of the half car that :class:`~tire_env.params.VehicleParams` lacks.

    :meth:`for_vehicle` gives the defaults for a preset.
    """

    brake_distribution: float = bounded(
        0.7, 0.0, 1.0, low_open=True,
        doc="front share φ_b of the brake force; rear torque = front·(1 − φ_b)/φ_b [-]")
    drive_distribution: float = bounded(
        1.0, 0.0, 1.0, low_open=True,
        doc="front share φ_d of the drive torque (1: front-wheel drive) [-]")
    dynamic_index: float = bounded(
        1.0, 0.0, 3.0, low_open=True, doc="pitch dynamic index DI = k²/(a_s b_s) [-]")
    pitch_gyration_radius: float = bounded(
        0.0, 0.0, 20.0, doc="chassis pitch radius of gyration k (0: √(DI a_s b_s)) [m]")
    solver_iterations: int = 10
    """pymunk constraint-solver iterations per step [-]"""

    def __post_init__(self) -> None:
        it = self.solver_iterations
        if isinstance(it, bool) or not isinstance(it, int | np.integer) or not 1 <= it <= 1000:
            raise ValueError(
                f"MultibodyParams.solver_iterations={it!r} is not valid; allowed 1 … 1000")
        validate_fields(self)
        object.__setattr__(self, "solver_iterations", int(it))

    @classmethod
    def for_vehicle(cls, vehicle: str | VehicleParams) -> MultibodyParams:
        """Defaults for a vehicle: φ_b 0.7 and front-wheel drive; the robot's four equal
        motors brake and drive 50/50."""
        p = get_vehicle(vehicle)
        if p.name == "robot":
            return cls(brake_distribution=0.5, drive_distribution=0.5)
        return cls()

    def replace(self, **changes: Any) -> MultibodyParams:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


class ChassisState(NamedTuple):
    """Chassis and suspension after a step (road axes; see the module docstring)."""

    v: float
    """chassis CG speed along the road [m/s]"""
    vz: float
    """chassis CG speed normal to the road [m/s]"""
    ax: float
    """chassis CG acceleration along the road over the last step [m/s^2]"""
    pitch: float
    """pitch angle, ISO 8855 sign: positive nose down (braking dive) [rad]"""
    pitch_rate: float
    """pitch rate, positive nose down [rad/s]"""
    heave: float
    """CG height above its design (static, standstill, level) position [m]"""
    suspension_front: float
    """front suspension compression from the design position [m]"""
    suspension_rear: float
    """rear suspension compression from the design position [m]"""
    tire_deflection_front: float
    """front tire vertical deflection δ (0: lifted off) [m]"""
    tire_deflection_rear: float
    """rear tire vertical deflection δ [m]"""


class _Geometry(NamedTuple):
    """Derived masses and design positions of the half car (front axle at x = 0)."""

    m_half: float
    m_sprung: float
    m_unsprung: float
    pitch_inertia: float
    load_front: float  # static, level, standstill [N]
    load_rear: float
    chassis_x: float  # chassis CG, design [m]
    chassis_z: float
    hub_z_front: float
    hub_z_rear: float
    spring_length: float  # design distance between the spring's anchors [m]
    rest_front: float
    rest_rear: float


def _geometry(p: VehicleParams, mp: MultibodyParams, front_load: float | None) -> _Geometry:
    g, L, a = GRAVITY, p.wheelbase, p.cg_to_front
    b = L - a
    su = p.suspension
    if front_load is None:
        m_half = p.total_mass / (p.wheels // 2)
    else:
        if b <= 0.0:
            raise ValueError("normal_load cannot be set with the centre of gravity on the rear "
                             f"axle (VehicleParams.cg_to_front={a!r} = wheelbase)")
        m_half = front_load * L / (g * b)
    m_u = su.unsprung_mass
    m_s = m_half - 2.0 * m_u
    if m_s <= 0.0:
        raise ValueError(
            f"SuspensionParams.unsprung_mass={m_u!r} leaves no sprung mass: two hubs of it "
            f"exceed the half car's mass {m_half:g} kg")
    fz_f, fz_r = m_half * g * b / L, m_half * g * a / L
    for name, fz in (("front", fz_f), ("rear", fz_r)):
        if fz <= m_u * g:
            raise ValueError(
                f"VehicleParams.cg_to_front={a!r} leaves the {name} suspension unloaded "
                f"(static {name} load {fz:g} N ≤ the hub's weight); move the centre of "
                f"gravity inside the wheelbase")
    kz0 = p.tire.pressure_stiffness
    r = p.tire.radius
    zf, zr = r - fz_f / kz0, r - fz_r / kz0
    if min(zf, zr) <= 0.1 * r:
        raise ValueError("TireParams.vertical_stiffness is too low for the static load: the "
                         "tire would deflect by more than 90 % of its radius")
    x_s = (m_half * (-a) - m_u * (0.0 - L)) / m_s
    z_s = (m_half * p.cg_height - m_u * (zf + zr)) / m_s
    if mp.pitch_gyration_radius > 0.0:
        k2 = mp.pitch_gyration_radius ** 2
    else:
        a_s, b_s = -x_s, x_s + L
        if a_s <= 0.0 or b_s <= 0.0:
            raise ValueError(
                "MultibodyParams.pitch_gyration_radius must be set: the chassis' centre of "
                f"gravity lies outside the axles (a_s={a_s:g} m, b_s={b_s:g} m)")
        k2 = mp.dynamic_index * a_s * b_s
    spring = su.travel + r
    return _Geometry(
        m_half=m_half, m_sprung=m_s, m_unsprung=m_u, pitch_inertia=m_s * k2,
        load_front=fz_f, load_rear=fz_r, chassis_x=x_s, chassis_z=z_s, hub_z_front=zf,
        hub_z_rear=zr, spring_length=spring,
        rest_front=spring + (fz_f - m_u * g) / su.stiffness,
        rest_rear=spring + (fz_r - m_u * g) / su.stiffness)


class _Wheel:
    """Mutable state and constants of one wheel of the half car (internal)."""

    __slots__ = ("model", "consts", "x_axle", "omega", "u", "brake", "drive", "angle",
                 "state", "outputs", "delta", "road_h")

    def __init__(self, model: WheelModel, x_axle: float, dt: float):
        self.model = model
        self.consts = wheel_constants(model, dt)
        self.x_axle = x_axle
        self.omega = self.u = self.brake = self.drive = self.angle = 0.0
        self.delta = self.road_h = 0.0
        self.state: WheelState = WheelState(0.0, 0.0, 0.0, 0.0, 0.0, x_axle, 0.0, 0.0)
        self.outputs: WheelOutputs = WheelOutputs(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


class MultibodyWorld:
    """The pymunk half car on a road with a profile (module docstring).

    It presents the interface of :class:`~tire_env.physics.world.QuasiStaticWorld`:
    ``reset``, ``step(brake_cmd, drive_cmd) -> (state, outputs)`` of the instrumented
    (front) wheel as :class:`~tire_env.physics.wheel.WheelState` and
    :class:`~tire_env.physics.wheel.WheelOutputs`, ``surface``, ``road``, ``time``,
    ``snapshot()``; beyond it the rear wheel (``rear_state``, ``rear_outputs``), the
    chassis (:class:`ChassisState`, ``pitch``), :meth:`energy` and :meth:`state_dict`.

    Args:
        vehicle: preset name or :class:`~tire_env.params.VehicleParams`.
        road: surface name, :class:`~tire_env.surfaces.Surface` or
            :class:`~tire_env.surfaces.Road` (friction by distance).
        profile: :class:`~tire_env.physics.road_profile.RoadProfile` (default flat, level).
        dt: physics step = pymunk step [s].
        params: half-car parameters (default :meth:`MultibodyParams.for_vehicle`).
        brake_distribution: front share φ_b of the brake force (overrides ``params``).
        drive_distribution: front share φ_d of the drive torque (overrides ``params``).
        initial_speed: speed of the first :meth:`reset` [m/s].
    """

    kind = "multibody"

    def __init__(self, vehicle: str | VehicleParams, road: str | Surface | Road = "dry_asphalt",
                 profile: RoadProfile | None = None, *, dt: float = 1e-3,
                 params: MultibodyParams | None = None, brake_distribution: float | None = None,
                 drive_distribution: float | None = None, initial_speed: float = 0.0):
        self.vehicle = get_vehicle(vehicle)
        self.road = as_road(road)
        self.profile = as_profile(profile)
        self.dt = check_real("dt", dt, 0.0, 0.01, low_open=True)
        mp = MultibodyParams.for_vehicle(self.vehicle) if params is None else params
        if not isinstance(mp, MultibodyParams):
            raise TypeError(f"params must be a MultibodyParams, got {type(mp).__name__}")
        if brake_distribution is not None:
            mp = mp.replace(brake_distribution=brake_distribution)
        if drive_distribution is not None:
            mp = mp.replace(drive_distribution=drive_distribution)
        self.params = mp
        self._front_load: float | None = None
        self._geometry = _geometry(self.vehicle, mp, None)
        self.reset(initial_speed)

    # ---- construction ------------------------------------------------------------------------
    @property
    def rear_ratios(self) -> tuple[float, float]:
        """(brake, drive) command of the rear wheel per unit front command [-]:
        (1 − φ)/φ for the brake and drive distributions φ."""
        mp = self.params
        return ((1.0 - mp.brake_distribution) / mp.brake_distribution,
                (1.0 - mp.drive_distribution) / mp.drive_distribution)

    def _models(self) -> tuple[WheelModel, WheelModel]:
        front = WheelModel.from_vehicle(self.vehicle)
        rb, rd = self.rear_ratios
        rear = front._replace(brake_max=front.brake_max * rb, brake_rate=front.brake_rate * rb,
                              brake_dump_rate=front.brake_dump_rate * rb,
                              motor_max=front.motor_max * rd,
                              motor_power=front.motor_power * rd)
        return front, rear

    def _build_space(self) -> None:
        geo, su = self._geometry, self.vehicle.suspension
        L, half = self.vehicle.wheelbase, 0.5 * su.travel
        space = pymunk.Space()
        space.iterations = self.params.solver_iterations
        th = self.profile.angle
        space.gravity = (-GRAVITY * math.sin(th), -GRAVITY * math.cos(th))
        chassis = pymunk.Body(geo.m_sprung, geo.pitch_inertia)
        chassis.position = (geo.chassis_x, geo.chassis_z)
        space.add(chassis)
        hubs = []
        for x_axle, z_hub, rest in ((0.0, geo.hub_z_front, geo.rest_front),
                                    (-L, geo.hub_z_rear, geo.rest_rear)):
            hub = pymunk.Body(geo.m_unsprung, math.inf)  # the upright: no spin in pymunk
            hub.position = (x_axle, z_hub)
            cx, cz = x_axle - geo.chassis_x, z_hub - geo.chassis_z
            groove = pymunk.GrooveJoint(chassis, hub, (cx, cz + half), (cx, cz - half), (0, 0))
            spring = pymunk.DampedSpring(chassis, hub, (cx, cz + geo.spring_length), (0, 0),
                                         rest, su.stiffness, su.damping)
            space.add(hub, groove, spring)
            hubs.append(hub)
        self._space, self._chassis = space, chassis
        self._hub_f, self._hub_r = hubs
        self._cp_space = space._space
        self._gravity = tuple(space.gravity)
        self._ptrs = (chassis._body, hubs[0]._body, hubs[1]._body)
        self._grooves = ((0.0 - geo.chassis_x, geo.hub_z_front - geo.chassis_z),
                         (-L - geo.chassis_x, geo.hub_z_rear - geo.chassis_z))

    def reset(self, speed: float, *, road: str | Surface | Road | None = None,
              normal_load: float | None = None, omega: float | None = None,
              heave: float = 0.0) -> WheelState:
        """Static equilibrium, free rolling at ``speed`` [m/s], t = 0, space rebuilt.

        Args:
            speed: forward speed v₀ [m/s].
            road: a new road (surfaces by distance), else the current one.
            normal_load: the front wheel's static load on the level [N], realised by
                scaling the sprung mass (a payload; CG position unchanged). ``None``
                keeps the vehicle's own mass (load ``m g b/L``).
            omega: front wheel speed [rad/s] (e.g. 0: start locked); the rear wheel gets
                the same slip. Default: free rolling.
            heave: lift the chassis this far above the equilibrium [m] (a drop test).
        """
        v0 = check_real("speed", speed, 0.0, 100.0)
        heave = check_real("heave", heave, -0.5, 0.5)
        if road is not None:
            self.road = as_road(road)
        if normal_load is not None:
            normal_load = check_real("normal_load", normal_load, 0.0, low_open=True)
        if normal_load != self._front_load:
            self._geometry = _geometry(self.vehicle, self.params, normal_load)
            self._front_load = normal_load
        p, geo, tire = self.vehicle, self._geometry, self.vehicle.tire
        self._height_slope = self.profile.evaluator()
        self._surface_fn = (self.road.surface_at if not self.road.is_uniform
                            else (lambda x, s=self.road.surfaces[0]: s))
        self._build_space()
        front_model, rear_model = self._models()
        self._ratios = self.rear_ratios
        L, g = p.wheelbase, GRAVITY
        self._front = _Wheel(front_model, 0.0, self.dt)
        self._rear = _Wheel(rear_model, -L, self.dt)
        self._fc_surface: Any = None
        self._fc: Any = None
        self._kz0, self._kzv = tire.pressure_stiffness, tire.speed_stiffening
        self._c_t = p.suspension.tire_damping
        self._aero = 0.5 * p.air_density * p.drag_area / (p.wheels // 2)

        # Equilibrium under the normal component of (tilted) gravity, at this speed.
        gn = g * math.cos(self.profile.angle)
        scale = math.cos(self.profile.angle)
        k_s, m_u = p.suspension.stiffness, geo.m_unsprung
        loads = (geo.load_front * scale, geo.load_rear * scale)
        targets, locals_ = [], []
        for (gx, gz), x_axle, fz, fz0 in zip(self._grooves, (0.0, -L), loads,
                                             (geo.load_front, geo.load_rear), strict=True):
            sag = ((fz0 - m_u * g) - (fz - m_u * gn)) / k_s  # hub lower by this
            h, s = self._height_slope(x_axle)
            delta = fz / (self._kz0 * (1.0 + self._kzv * v0))
            targets.append((x_axle, h + (tire.radius - delta) * math.sqrt(1.0 + s * s)))
            locals_.append((gx, gz - sag))
        (pfx, pfz), (prx, prz) = targets
        (qfx, qfz), (qrx, qrz) = locals_
        phi = math.atan2(pfz - prz, pfx - prx) - math.atan2(qfz - qrz, qfx - qrx)
        c, s = math.cos(phi), math.sin(phi)
        cx, cz = pfx - (c * qfx - s * qfz), pfz - (s * qfx + c * qfz)
        self._chassis.position = (cx, cz + heave)
        self._chassis.angle = phi
        self._hub_f.position = (pfx, pfz)
        self._hub_r.position = (cx + c * qrx - s * qrz, cz + s * qrx + c * qrz)
        for body in (self._chassis, self._hub_f, self._hub_r):
            body.velocity = (v0, 0.0)

        self.time = 0.0
        for w, fz in ((self._front, loads[0]), (self._rear, loads[1])):
            w.outputs = self._rest_outputs(fz, v0)
        ref, rer = self._front.outputs.rolling_radius, self._rear.outputs.rolling_radius
        if omega is None:
            self._front.omega, self._rear.omega = v0 / ref, v0 / rer
        else:
            w0 = check_real("omega", omega, -1e4, 1e4)
            self._front.omega, self._rear.omega = w0, w0 * ref / rer
        self._read_bodies()
        for w in (self._front, self._rear):
            w.u = w.brake = w.drive = w.angle = 0.0
            w.state = WheelState(v=v0, omega=w.omega, u=0.0, brake=0.0, drive=0.0,
                                 x=w.x_axle, ax=0.0, angle=0.0)
            re = w.outputs.rolling_radius
            w.outputs = w.outputs._replace(slip=(re * w.omega - v0) / max(v0, SPEED_EPS))
        self._v_prev, self._chassis_cache = v0, None
        self._vz_prev = 0.0
        # the chassis accelerometer is mounted level, and the ride heights zeroed, at rest
        self._angle0 = float(self._chassis.angle)
        self._ride0 = self._compressions()
        return self.state

    def _rest_outputs(self, fz: float, v: float) -> WheelOutputs:
        tire = self.vehicle.tire
        return WheelOutputs(fz=fz, fx=0.0, mu=0.0, slip=0.0,
                            half_length=contact_half_length(fz, v, tire), wheel_torque=0.0,
                            rolling_radius=effective_radius(fz, v, tire))

    def _read_kin(self) -> tuple:
        """(chassis position, velocity, angle, angular velocity, front hub position,
        velocity, rear hub position, velocity) as floats and float pairs."""
        ch, hf, hr = self._ptrs
        p, v = _get_pos(ch), _get_vel(ch)
        pf, vf, pr, vr = _get_pos(hf), _get_vel(hf), _get_pos(hr), _get_vel(hr)
        return ((p.x, p.y), (v.x, v.y), _get_angle(ch), _get_omega(ch), (pf.x, pf.y),
                (vf.x, vf.y), (pr.x, pr.y), (vr.x, vr.y))

    def _read_bodies(self) -> None:
        self._kin = self._read_kin()
        for w, i in ((self._front, 4), (self._rear, 6)):
            px, pz = self._kin[i]
            h, s = self._height_slope(px)
            n = math.sqrt(1.0 + s * s)
            w.road_h = h
            w.delta = max(self.vehicle.tire.radius - (pz - h) / n, 0.0)

    # ---- stepping ----------------------------------------------------------------------------
    def _wheel(self, w: _Wheel, px: float, pz: float, vx: float, vz: float,
               brake_cmd: float, drive_cmd: float, body_ptr: Any
               ) -> tuple[float, float, float, float, float, float, float, float, float,
                          float, float, float]:
        """Contact, tire and spin of one wheel; applies the hub force. Returns the chassis
        torque share and what the post-step update needs.

        Actuators, tire and spin are the single-wheel world's kernel
        :func:`tire_env.core.wheel.wheel` (tests/test_multibody.py holds this step to the
        numpy reference of the tests)."""
        dt, c = self.dt, w.consts
        # Where pymunk will evaluate: it moves positions with the old velocity first.
        x, z = px + vx * dt, pz + vz * dt
        h, s = self._height_slope(x)
        n = _sqrt(1.0 + s * s) if s != 0.0 else 1.0
        loaded = (z - h) / n
        vt = (vx + s * vz) / n  # along the road tangent t = (1, s)/n
        delta = c[RADIUS] - loaded
        if delta > 0.0:
            # Fz = k_z(v)·δ + c_t·δ̇, δ̇ = −(normal hub speed)
            fz = self._kz0 * (1.0 + self._kzv * abs(vt)) * delta - self._c_t * (vz - s * vx) / n
            fz = fz if fz > 0.0 else 0.0
        else:
            delta, fz = 0.0, 0.0
        w.delta, w.road_h = delta, h
        # actuators, the brush tire at the transient slip, the wheel spin with the
        # rolling-resistance moment and the brake as Coulomb friction: the kernel
        surface = self._surface_fn(x)
        if surface is not self._fc_surface:
            self._fc_surface, self._fc = surface, friction_constants(surface)
        brake, drive, a, r_e, sigma, theta, mu, fx, w_new, torque = _wheel_kernel(
            w.omega, w.u, w.brake, w.drive, brake_cmd, drive_cmd, fz, vt, c, self._fc)
        _set_force(body_ptr, ((fx - fz * s) / n, (fx * s + fz) / n))
        w.brake, w.drive = brake, drive
        # Chassis share of the contact moment (docstring): the reaction τ of brake and
        # drive plus (R_l − R_e)·Fx; the rolling-resistance moment is the wheel's.
        return (torque + loaded * fx - r_e * fx, fx, mu, a, r_e, sigma, theta,
                fz, w_new, torque, s, n)

    def step(self, brake_cmd: float, drive_cmd: float = 0.0) -> tuple[WheelState, WheelOutputs]:
        """One physics step with the brake and drive torque commands of the front wheel [N m].

        Returns:
            (state, outputs) of the instrumented front wheel, as the single-wheel world's.
        """
        dt = self.dt
        _, (cvx, cvz), _, _, (fpx, fpz), (fvx, fvz), (rpx, rpz), (rvx, rvz) = self._kin
        rb, rd = self._ratios
        f, r = self._front, self._rear
        ch, hf, hr = self._ptrs
        out_f = self._wheel(f, fpx, fpz, fvx, fvz, brake_cmd, drive_cmd, hf)
        out_r = self._wheel(r, rpx, rpz, rvx, rvz, brake_cmd * rb, drive_cmd * rd, hr)
        _set_torque(ch, out_f[0] + out_r[0])
        if self._aero > 0.0:
            _set_force(ch, (-self._aero * cvx * abs(cvx), 0.0))
        _space_step(self._cp_space, dt)
        self.time += dt
        self._kin = kin = self._read_kin()
        for w, (_, fx, mu, a, r_e, sigma, theta, fz, w_new, torque, s, n), v_old, \
                (vx, vz), px in (
                (f, out_f, (fvx + out_f[10] * fvz) / out_f[11], kin[5], kin[4][0]),
                (r, out_r, (rvx + out_r[10] * rvz) / out_r[11], kin[7], kin[6][0])):
            v_new = (vx + s * vz) / n
            # the deflection from the new speeds, relaxation implicit (the kernel)
            w.u = u_new = _deflection(w.u, v_new, w_new, r_e, sigma, theta, w.consts)
            w.angle += 0.5 * dt * (w.omega + w_new)
            w.omega = w_new
            w.state = _new(WheelState, (v_new, w_new, u_new, w.brake, w.drive, px,
                                        (v_new - v_old) / dt, w.angle))
            w.outputs = _new(WheelOutputs, (
                fz, fx, mu if fz > 0.0 else 0.0,
                (r_e * w_new - v_new) / max(v_new, SPEED_EPS),
                a, torque, r_e))
        self._v_prev, self._vz_prev, self._chassis_cache = cvx, cvz, None
        return f.state, f.outputs

    def _compressions(self) -> tuple[float, float]:
        """Front and rear hub heights in the chassis frame from the design position [m]."""
        (cpx, cpz), _, ang, _, pf, _, pr, _ = self._kin
        c, s = math.cos(ang), math.sin(ang)
        (fx, fz), (rx, rz) = pf, pr
        (_, gzf), (_, gzr) = self._grooves
        return (-s * (fx - cpx) + c * (fz - cpz) - gzf, -s * (rx - cpx) + c * (rz - cpz) - gzr)

    def chassis_accelerometer(self) -> tuple[float, float]:
        """What the chassis' longitudinal accelerometer and its ride-height sensors read
        after the last step.

        Returns:
            (f, pitch): the specific force a − g along the chassis' longitudinal axis at
            its centre of gravity over the last step [m/s^2] (a strapdown accelerometer
            mounted level at standstill: braking dive tilts it and it reads −g·sin θ of
            gravity on top of the deceleration; on a grade it reads g·sin(grade) too), and
            the pitch the front and rear ride-height sensors give, (Δs_r − Δs_f)/L, nose
            up positive like the accelerometer's tilt [rad] (the suspension only: the
            tires' own deflection is not seen).
        """
        (cpx, cpz), (cvx, cvz), ang, _, (fx, fz), _, (rx, rz), _ = self._kin
        dt = self.dt
        gx, gz = self._gravity
        a = ang - self._angle0
        f = ((cvx - self._v_prev) / dt - gx) * math.cos(a) + \
            ((cvz - self._vz_prev) / dt - gz) * math.sin(a)
        c, s = math.cos(ang), math.sin(ang)
        (_, gzf), (_, gzr) = self._grooves
        cf = -s * (fx - cpx) + c * (fz - cpz) - gzf  # as _compressions
        cr = -s * (rx - cpx) + c * (rz - cpz) - gzr
        pitch = ((cr - self._ride0[1]) - (cf - self._ride0[0])) / self.vehicle.wheelbase
        return f, pitch

    @property
    def chassis(self) -> ChassisState:
        """Chassis and suspension after the last step (computed when asked for)."""
        if self._chassis_cache is None:
            self._chassis_cache = self._chassis_state(self._v_prev)
        return self._chassis_cache

    def _chassis_state(self, v_old: float) -> ChassisState:
        (cpx, cpz), (cvx, cvz), ang, w, _, _, _, _ = self._kin
        geo = self._geometry
        comp = self._compressions()
        return ChassisState(v=cvx, vz=cvz, ax=(cvx - v_old) / self.dt, pitch=-ang,
                            pitch_rate=-w, heave=cpz - geo.chassis_z,
                            suspension_front=comp[0], suspension_rear=comp[1],
                            tire_deflection_front=self._front.delta,
                            tire_deflection_rear=self._rear.delta)

    # ---- views ---------------------------------------------------------------------------------
    @property
    def state(self) -> WheelState:
        """State of the instrumented (front) wheel; ``x`` is its travelled distance [m]."""
        return self._front.state

    @property
    def outputs(self) -> WheelOutputs:
        """Forces of the last step on the instrumented (front) wheel: the true normal load
        ``fz`` and contact half-length ``half_length`` every physics step."""
        return self._front.outputs

    @property
    def rear_state(self) -> WheelState:
        """State of the rear wheel (``x``: its position, −L at reset) [SI]."""
        return self._rear.state

    @property
    def rear_outputs(self) -> WheelOutputs:
        """Forces of the last step on the rear wheel."""
        return self._rear.outputs

    @property
    def pitch(self) -> float:
        """Chassis pitch, positive nose down [rad]."""
        return self.chassis.pitch

    @property
    def surface(self) -> Surface:
        """Surface under the front wheel now."""
        return self.road.surface_at(self.state.x)

    @property
    def static_loads(self) -> tuple[float, float]:
        """Static (front, rear) normal loads at standstill on this profile's grade [N]."""
        c = math.cos(self.profile.angle)
        return self._geometry.load_front * c, self._geometry.load_rear * c

    @property
    def ideal_model(self) -> Any:
        """What the ideal stop of this half car needs (:class:`tire_env.metrics.HalfCar`):
        its mass, static loads, brake ratio, geometry, wheel spin, grade and aero."""
        from tire_env.metrics import HalfCar

        geo, p = self._geometry, self.vehicle
        return HalfCar(mass=geo.m_half, front_load=geo.load_front, rear_load=geo.load_rear,
                       brake_ratio=self.rear_ratios[0], wheelbase=p.wheelbase,
                       cg_height=p.cg_height, inertia=p.wheel.inertia,
                       rolling_radius=effective_radius(geo.load_front, 0.0, p.tire),
                       grade=self.profile.angle,
                       drag=0.5 * p.air_density * p.drag_area / (p.wheels // 2))

    @property
    def masses(self) -> dict[str, float]:
        """Half-car masses [kg] and the chassis pitch inertia [kg m^2]."""
        g = self._geometry
        return {"half_car": g.m_half, "sprung": g.m_sprung, "unsprung": g.m_unsprung,
                "pitch_inertia": g.pitch_inertia}

    def energy(self) -> dict[str, float]:
        """Mechanical energy of chassis and wheels [J], gravity referred to the road plane:
        kinetic (bodies and wheel spin), gravity, suspension springs, tire springs."""
        geo, p = self._geometry, self.vehicle
        (cpx, cpz), (cvx, cvz), ang, w, pf, vf, pr, vr = self._kin
        gx, gz = self._space.gravity
        kinetic = 0.5 * geo.m_sprung * (cvx * cvx + cvz * cvz) + 0.5 * geo.pitch_inertia * w * w
        gravity = -geo.m_sprung * (gx * cpx + gz * cpz)
        for (px, pz), (vx, vz) in ((pf, vf), (pr, vr)):
            kinetic += 0.5 * geo.m_unsprung * (vx * vx + vz * vz)
            gravity -= geo.m_unsprung * (gx * px + gz * pz)
        kinetic += 0.5 * p.wheel.inertia * (self._front.omega ** 2 + self._rear.omega ** 2)
        c, s = math.cos(ang), math.sin(ang)
        springs = 0.0
        for (px, pz), (ax, az), rest in zip(
                (pf, pr), self._grooves, (geo.rest_front, geo.rest_rear), strict=True):
            az += geo.spring_length
            wx, wz = cpx + c * ax - s * az, cpz + s * ax + c * az
            springs += 0.5 * p.suspension.stiffness * (math.hypot(px - wx, pz - wz) - rest) ** 2
        tire = 0.0
        for wheel, v in ((self._front, vf[0]), (self._rear, vr[0])):
            tire += 0.5 * self._kz0 * (1.0 + self._kzv * abs(v)) * wheel.delta ** 2
        return {"kinetic": kinetic, "gravity": gravity, "suspension": springs, "tire": tire,
                "total": kinetic + gravity + springs + tire}

    # ---- state and pickling ------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Plain-data copy of the mutable state: bodies, wheels, time, last outputs."""
        wheels = {}
        for name, w in (("front", self._front), ("rear", self._rear)):
            wheels[name] = {"omega": w.omega, "u": w.u, "brake": w.brake, "drive": w.drive,
                            "angle": w.angle, "state": tuple(w.state),
                            "outputs": tuple(w.outputs)}
        kin = tuple(tuple(k) if isinstance(k, tuple) else k for k in self._kin)
        return {"time": self.time, "kinematics": kin, "wheels": wheels, "v_prev": self._v_prev,
                "vz_prev": self._vz_prev, "angle0": self._angle0, "ride0": self._ride0,
                "chassis": tuple(self.chassis), "front_load": self._front_load,
                "state": tuple(self.state), "outputs": tuple(self.outputs)}

    snapshot = state_dict

    def load_state_dict(self, d: dict[str, Any]) -> None:
        """Restore a :meth:`state_dict` of a world with the same parameters."""
        if d["front_load"] != self._front_load:
            self.reset(0.0, normal_load=d["front_load"])
        self._build_space()
        (cp, cv, ang, w, pf, vf, pr, vr) = d["kinematics"]
        ch = self._chassis
        ch.position, ch.velocity, ch.angle, ch.angular_velocity = cp, cv, ang, w
        self._hub_f.position, self._hub_f.velocity = pf, vf
        self._hub_r.position, self._hub_r.velocity = pr, vr
        self.time = d["time"]
        for name, wheel in (("front", self._front), ("rear", self._rear)):
            s = d["wheels"][name]
            wheel.omega, wheel.u, wheel.brake, wheel.drive, wheel.angle = (
                s["omega"], s["u"], s["brake"], s["drive"], s["angle"])
            wheel.state, wheel.outputs = WheelState(*s["state"]), WheelOutputs(*s["outputs"])
        self._read_bodies()
        self._v_prev, self._chassis_cache = d["v_prev"], ChassisState(*d["chassis"])
        self._vz_prev, self._angle0 = d["vz_prev"], d["angle0"]
        self._ride0 = tuple(d["ride0"])

    def __getstate__(self) -> dict[str, Any]:
        return {"vehicle": self.vehicle, "road": self.road, "profile": self.profile,
                "dt": self.dt, "params": self.params, "data": self.state_dict()}

    def __setstate__(self, st: dict[str, Any]) -> None:
        self.__init__(st["vehicle"], st["road"], st["profile"], dt=st["dt"],
                      params=st["params"])
        self.load_state_dict(st["data"])


# --- simulate ------------------------------------------------------------------------------

EXTRA_TRACE_KEYS = ("pitch", "heave", "chassis_speed", "chassis_acceleration",
                    "suspension_front", "suspension_rear", "rear_speed", "rear_wheel_speed",
                    "rear_slip", "rear_normal_load", "rear_friction_force", "rear_brake_torque",
                    "rear_contact_length")
"""Keys :func:`simulate_multibody` adds with ``extras=True``."""


def simulate_multibody(vehicle: str | VehicleParams, road: Any, initial_speed: float,
                       brake_torque: Torque, *, drive_torque: Torque = 0.0,
                       profile: RoadProfile | None = None, dt: float = 1e-3,
                       t_max: float = 30.0, stop_at_rest: bool = True,
                       initial_omega: float | None = None, params: MultibodyParams | None = None,
                       brake_distribution: float | None = None, normal_load: float | None = None,
                       extras: bool = False) -> dict[str, np.ndarray]:
    """Run the half car until the front wheel is at rest (or ``t_max``).

    The twin of :func:`~tire_env.physics.wheel.simulate`: same arguments where they
    exist, same trace keys (:data:`~tire_env.physics.wheel.TRACE_KEYS`) for the
    instrumented front wheel, plus :data:`EXTRA_TRACE_KEYS` with ``extras=True``.
    Torque callables receive ``(t, front WheelState)``. At rest means the front hub's
    speed has reached 0 with the wheel still.
    """
    v0 = check_real("initial_speed", initial_speed, 0.0, 100.0)
    t_max = check_real("t_max", t_max, 0.0, 3600.0, low_open=True)
    brake_fn = _torque_fn("brake_torque", brake_torque)
    drive_fn = _torque_fn("drive_torque", drive_torque)
    world = MultibodyWorld(vehicle, road, profile, dt=dt, params=params,
                           brake_distribution=brake_distribution)
    world.reset(v0, omega=initial_omega, normal_load=normal_load)
    n_steps = int(math.ceil(t_max / world.dt - 1e-9))

    def row(t: float) -> tuple:
        s, o = world.state, world.outputs
        base = (t, s.v, s.omega, o.slip, o.fz, o.fx, o.mu, s.x, s.brake, s.drive,
                o.wheel_torque, 2.0 * o.half_length, s.ax)
        if not extras:
            return base
        c, rs, ro = world.chassis, world.rear_state, world.rear_outputs
        return base + (c.pitch, c.heave, c.v, c.ax, c.suspension_front, c.suspension_rear,
                       rs.v, rs.omega, ro.slip, ro.fz, ro.fx, rs.brake, 2.0 * ro.half_length)

    rows = [row(0.0)]
    for k in range(1, n_steps + 1):
        t = (k - 1) * world.dt
        s = world.state
        b, d = brake_fn(t, s), drive_fn(t, s)
        _check_command("brake_torque", b, t)
        _check_command("drive_torque", d, t)
        world.step(b, d)
        rows.append(row(k * world.dt))
        if stop_at_rest and world.state.v <= 0.0 and abs(world.state.omega) <= 1e-6:
            break
    keys = TRACE_KEYS + (EXTRA_TRACE_KEYS if extras else ())
    cols = [np.array(c, dtype=float) for c in zip(*rows, strict=True)]
    return dict(zip(keys, cols, strict=True))
