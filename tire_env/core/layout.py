"""The constants vectors the kernels read, and where each value sits in them.

A wheel's constants are one float64 vector (one row per wheel for a batch): first the
tire's (:data:`TIRE_FIELDS`, built by :func:`tire_constants` from a
:class:`~tire_env.params.TireParams`), then the wheel's and actuators' of one physics step
(:data:`WHEEL_FIELDS`, built by :func:`tire_env.physics.wheel.wheel_constants` from a
:class:`~tire_env.physics.wheel.WheelModel` and dt). A surface's friction is a second
vector (:data:`FRICTION_FIELDS`, :func:`friction_constants`). Kernels index them with the
module-level integers below, which numba compiles in as constants.

The state of a wheel is a vector of :data:`STATE_FIELDS` (the order of
:class:`~tire_env.physics.wheel.WheelState`), the outputs of its last step one of
:data:`OUTPUT_FIELDS` (the order of :class:`~tire_env.physics.wheel.WheelOutputs`); a batch
of N wheels holds them as (fields, N) arrays, one row per field (struct of arrays).
"""

from __future__ import annotations

from typing import Any

import numpy as np

TIRE_FIELDS = ("stiffness", "speed_stiffening", "d_max", "radius", "q_lin", "q_sqrt",
               "two_cp", "carcass", "rolling_resistance", "fz_nominal", "p_dx2", "p_kx3")
WHEEL_FIELDS = TIRE_FIELDS + (
    "normal_load", "load_transfer_gain", "brake_max", "brake_lag", "brake_rate",
    "brake_dump", "motor_max", "motor_power", "motor_lag", "drag_coef", "mass", "inertia",
    "damping", "dt", "half_dt")
FRICTION_FIELDS = ("mu_static", "three_mu_static", "mu_sliding", "mu_kinetic_excess",
                   "stribeck_speed")
STATE_FIELDS = ("v", "omega", "u", "brake", "drive", "x", "ax", "angle")
OUTPUT_FIELDS = ("fz", "fx", "mu", "slip", "half_length", "wheel_torque", "rolling_radius")
RECORD_FIELDS = ("time", "angle", "omega", "half_length", "ax", "wheel_torque", "v", "fz")
"""What a recorded physics step holds (what the single env's sensing reads)."""

# tire
STIFFNESS, STIFFENING, D_MAX, RADIUS, Q_LIN, Q_SQRT, TWO_CP, CARCASS, F_R, FZ_NOM, P_DX2, \
    P_KX3 = range(12)
# wheel and actuators (brake_lag, motor_lag: 1 − exp(−dt/T), or −1 without a lag;
# brake_rate, brake_dump: the rate limits times dt)
FZ0, LOAD_GAIN, BRAKE_MAX, BRAKE_LAG, BRAKE_RATE, BRAKE_DUMP, MOTOR_MAX, MOTOR_POWER, \
    MOTOR_LAG, DRAG, MASS, INERTIA, DAMPING, DT, HALF_DT = range(12, 27)
# friction
MU_S, THREE_MU_S, MU_INF, MU_DK, V_ST = range(5)
# state and outputs
V, OMEGA, U, BRAKE, DRIVE, X, AX, ANGLE = range(8)
FZ, FX, MU, SLIP, HALF, TORQUE, R_E = range(7)

assert len(TIRE_FIELDS) == P_KX3 + 1 and len(WHEEL_FIELDS) == HALF_DT + 1


def tire_constants(tire: Any) -> np.ndarray:
    """The :data:`TIRE_FIELDS` vector of a :class:`~tire_env.params.TireParams`."""
    return np.array([
        tire.pressure_stiffness, tire.speed_stiffening, 0.9 * tire.radius, tire.radius,
        tire.contact_length_linear, tire.contact_length_sqrt, 2.0 * tire.tread_stiffness,
        tire.carcass_stiffness, tire.rolling_resistance, tire.nominal_load,
        tire.friction_load_sensitivity, tire.stiffness_load_exponent], dtype=np.float64)


def friction_constants(f: Any) -> np.ndarray:
    """The :data:`FRICTION_FIELDS` of a surface (a :class:`~tire_env.surfaces.Surface`):
    one vector, or one row per wheel when its fields are arrays."""
    mu_s = np.asarray(f.mu_static, dtype=np.float64)
    cols = (mu_s, 3.0 * mu_s, np.asarray(f.mu_sliding, dtype=np.float64),
            np.asarray(f.mu_kinetic, dtype=np.float64) - np.asarray(f.mu_sliding, dtype=np.float64),
            np.asarray(f.stribeck_speed, dtype=np.float64))
    return np.ascontiguousarray(np.stack(np.broadcast_arrays(*cols), axis=-1))
