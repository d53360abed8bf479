"""The quasi-static single-wheel world as an object: state, road lookup, stepping.

A thin holder around the pure functions of :mod:`tire_env.physics.wheel`; the envs and
the multibody world present the same interface, so an env can swap worlds.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tire_env._validation import check_real
from tire_env.core import wheel as kw
from tire_env.core.layout import RECORD_FIELDS, friction_constants
from tire_env.params import VehicleParams, get_vehicle
from tire_env.physics.tire import contact_half_length, effective_radius
from tire_env.physics.wheel import (
    WheelModel,
    WheelOutputs,
    WheelState,
    _friction_vector,
    initial_state,
    step,
    wheel_constants,
)
from tire_env.surfaces import Road, Surface, as_road


class QuasiStaticWorld:
    """One corner on a road: Fz static (optionally with quasi-static load transfer).

    Args:
        vehicle: preset name or :class:`VehicleParams`.
        road: surface name, :class:`Surface` or :class:`Road`.
        dt: physics step [s].
        load_transfer: front-wheel load transfer from the deceleration (off by default).
    """

    kind = "quasi_static"

    def __init__(self, vehicle: str | VehicleParams, road: str | Surface | Road, *,
                 dt: float = 1e-3, load_transfer: bool = False):
        self.vehicle = get_vehicle(vehicle)
        self.dt = check_real("dt", dt, 0.0, 0.01, low_open=True)
        self.load_transfer = bool(load_transfer)
        self.road = as_road(road)
        self.model = WheelModel.from_vehicle(self.vehicle, load_transfer=self.load_transfer)
        # model, dt, road, their constants, the one-surface road's friction constants
        self._fast: list | None = None
        self.time = 0.0
        self.state: WheelState = initial_state(0.0, self.model)
        self.outputs: WheelOutputs = self._rest_outputs()

    def reset(self, speed: float, *, road: str | Surface | Road | None = None,
              normal_load: float | None = None, omega: float | None = None,
              mass: float | None = None) -> WheelState:
        """Free rolling at ``speed`` [m/s] at t = 0, optionally on a new road and with a new
        static load ``normal_load`` [N] and mass ``mass`` [kg] of the wheel's share of the
        vehicle. A load without a mass is a payload: the mass is m·Fz/Fz0 (the vehicle's
        own m at its own load); give ``mass`` for anything else (e.g. the vehicle's m for
        a load that is downforce)."""
        if road is not None:
            self.road = as_road(road)
        fz0 = self.vehicle.normal_load if normal_load is None else check_real(
            "normal_load", normal_load, 0.0, low_open=True)
        m = self.vehicle.mass * fz0 / self.vehicle.normal_load if mass is None else \
            check_real("mass", mass, 0.0, low_open=True)
        self.model = WheelModel.from_vehicle(self.vehicle, load_transfer=self.load_transfer,
                                             normal_load=fz0, mass=m)
        self.time = 0.0
        self.state = initial_state(float(speed), self.model, omega=omega)
        self.outputs = self._rest_outputs()
        return self.state

    def _rest_outputs(self) -> WheelOutputs:
        s, m = self.state, self.model
        a = contact_half_length(m.normal_load, s.v, m.tire)
        r_e = effective_radius(m.normal_load, s.v, m.tire)
        return WheelOutputs(fz=m.normal_load, fx=0.0, mu=0.0, slip=0.0, half_length=a,
                            wheel_torque=0.0, rolling_radius=r_e)

    @property
    def surface(self) -> Surface:
        """Surface under the wheel now."""
        return self.road.surface_at(self.state.x)

    def step(self, brake_cmd: float, drive_cmd: float = 0.0) -> tuple[WheelState, WheelOutputs]:
        """One physics step with the given brake and drive torque commands [N m]."""
        s = self.state
        if np.ndim(s.v) == 0:
            return self.advance(1, brake_cmd, drive_cmd)
        self.state, self.outputs = step(s, brake_cmd, drive_cmd, self.model,
                                        self.road.surface_at(s.x), self.dt)
        self.time += self.dt
        return self.state, self.outputs

    def _constants(self) -> tuple[np.ndarray, np.ndarray | None]:
        """The kernel's constants of (model, dt) and, on a one-surface road, the
        surface's friction constants (None on a road of several), held between steps."""
        road, model, dt = self.road, self.model, self.dt
        fast = self._fast
        if fast is None or fast[0] is not model or fast[1] != dt or fast[2] is not road:
            uniform = isinstance(road, Road) and len(road.segments) == 1
            fc = friction_constants(road.segments[0][1]) if uniform else None
            fast = self._fast = [model, dt, road, wheel_constants(model, dt), fc]
        return fast[3], fast[4]

    def advance(self, n: int, brake_cmd: float, drive_cmd: float = 0.0,
                rows: list[Any] | None = None, *, out: np.ndarray | None = None
                ) -> tuple[WheelState, WheelOutputs]:
        """``n`` physics steps with the commands held (the kernel
        :func:`tire_env.core.wheel.advance`; on a road of several surfaces one step at a
        time, the surface looked up under the wheel before each). With ``rows`` each step
        appends (time, angle, ω, a, a_x, wheel torque, v, Fz) after it; ``out`` (a C
        float64 array (n, 8)) receives them instead."""
        if n < 1:
            raise ValueError(f"n must be >= 1 steps, got {n!r}")
        v0 = self.state.v
        if type(v0) is not float and np.ndim(v0) != 0:  # a batch of arrays: step by step
            if out is not None:
                raise ValueError("out: the rows of a world of arrays go to rows (a list)")
            for _ in range(n):
                self.step(brake_cmd, drive_cmd)
                if rows is not None:
                    s, o = self.state, self.outputs
                    rows.append((self.time, s.angle, s.omega, o.half_length, s.ax,
                                 o.wheel_torque, s.v, o.fz))
            return self.state, self.outputs
        c, fc = self._constants()
        rec = out if out is not None else (
            np.empty((n, len(RECORD_FIELDS))) if rows is not None else _NO_ROWS)
        b, d = float(brake_cmd), float(drive_cmd)
        s = tuple(map(float, self.state))
        if fc is not None:
            r = kw.advance_one(*s, b, d, -1.0, n, self.time, c, fc, rec)
        else:
            for k in range(n):
                fck = _friction_vector(self.road.surface_at(s[5]))
                r = kw.advance_one(*s, b, d, -1.0, 1, self.time, c, fck,
                                   _NO_ROWS if rec is _NO_ROWS else rec[k:k + 1])
                s, self.time = r[:8], r[15]
        self.state, self.outputs = _state(r[:8]), _outputs(r[8:15])
        self.time = r[15]
        if rows is not None and out is None:
            rows.extend(rec.tolist())
        return self.state, self.outputs

    def snapshot(self) -> dict[str, Any]:
        """Plain-data copy of the world's mutable state (for pickling and tests)."""
        return {"time": self.time, "state": tuple(self.state), "outputs": tuple(self.outputs)}


_NO_ROWS = np.zeros((0, len(RECORD_FIELDS)))
_state = WheelState._make
_outputs = WheelOutputs._make
