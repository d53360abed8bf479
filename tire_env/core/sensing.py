"""One control step of a wheel's sensors, written once as a compiled kernel for one wheel
or N: the in-tire accelerometer, the encoder, the chassis accelerometer and the torque
sensor.

:func:`sense_rows` is what both envs run every control step: the single env for its one
wheel (:class:`tire_env.envs.sensing.Sensing`), the vector env for slices of its N
(:class:`tire_env.envs.vector_sensors._VectorSensors`, on its threads). Each part is the
kernel of its sensor, called here in turn so that a step is one call:

* the in-tire accelerometer: :func:`tire_env.core.accelerometer.samples`;
* the encoder: :func:`encoder_row` (the read angle, its count, and the M/T speed of
  :func:`tire_env.core.encoder.mt_speed_row`, its history back-filled on an episode's first
  step as :func:`tire_env.sensors.encoder.back_fill` does);
* the chassis accelerometer and the torque sensor, zero-order held at the output samples:
  the readings of :mod:`tire_env.core.readings`.

The normals come from per-wheel buffers drawn ahead by numpy generators outside the kernel
(each wheel's read position advanced here), so the draws are numpy's, in the same order
as the sensor objects of :mod:`tire_env.sensors` draw them.
"""

from __future__ import annotations

import math

import numpy as np

from tire_env.core import accelerometer as _accel
from tire_env.core._jit import njit
from tire_env.core.encoder import mt_speed_row, read_angles
from tire_env.core.readings import saturate_quantise


@njit
def back_fill_row(t0: float, a0: float, om0: float, rate: float, res: float,
                  hist_c: np.ndarray, hist_e: np.ndarray) -> tuple[float, float]:
    """One wheel's encoder history before its first sample (time ``t0``, read angle
    ``a0``) as if it had turned at ``om0``: the counts and latched edge times of the
    ``w = len(hist_c)`` samples before it into ``hist_c``/``hist_e``; returns the angle and
    time of the sample just before it (:func:`tire_env.sensors.encoder.back_fill`, the
    same operations on one wheel)."""
    w = hist_c.shape[0]
    inv = 1.0 / res
    still = abs(om0) < 1e-9
    past = a0
    back = 0.0
    for j in range(w):
        back = (j - w) / rate
        past = a0 + om0 * back
        pc = math.floor(past * inv)
        pb = (pc if om0 >= 0.0 else pc + 1.0) * res
        hist_c[j] = pc
        hist_e[j] = t0 + back - (0.0 if still else (past - pb) / om0)
    return past, t0 + back


@njit
def encoder_row(t: np.ndarray, true_angle: np.ndarray, true_omega0: float, first: bool,
                eccentricity: float, phase: float, res: float, timer: float, rate: float,
                hist_c: np.ndarray, hist_e: np.ndarray, last: np.ndarray,
                read_angle: np.ndarray, counts: np.ndarray, angle: np.ndarray,
                omega: np.ndarray) -> None:
    """One wheel's encoder reading of its true angles (n,) at times ``t`` (n,): the angle
    the code wheel shows, its count (as a float) and quantised angle
    (:func:`tire_env.core.encoder.read_angles`), and the M/T speed (``omega``).

    ``hist_c``/``hist_e`` (w,) are the counts and edge times of the last w samples and
    ``last`` (2,) the read angle and time of the sample before these, all advanced in
    place; on the ``first`` read they are back-filled (:func:`back_fill_row`) from the
    first sample at the true speed ``true_omega0``.
    """
    n = t.shape[0]
    if n == 0:
        return
    read_angles(true_angle, eccentricity, phase, res, read_angle, counts, angle)
    if first:
        last[0], last[1] = back_fill_row(t[0], read_angle[0], true_omega0, rate, res,
                                         hist_c, hist_e)
    mt_speed_row(t, read_angle, counts, last[1], last[0], hist_c, hist_e, res, timer, omega)
    last[0] = read_angle[n - 1]
    last[1] = t[n - 1]


@njit
def sense_rows(rows: np.ndarray, rec: np.ndarray, chassis_in: np.ndarray, step: np.ndarray,
               weights: np.ndarray,
               lag: np.ndarray, reach: np.ndarray, decay_out: np.ndarray,
               last_row: np.ndarray, a_n: float, first_out: int, m: int, st: np.ndarray,
               c: np.ndarray, tn: np.ndarray, tn_ptr: np.ndarray, rs: np.ndarray,
               rs_ptr: np.ndarray, t_out: np.ndarray, zoh: np.ndarray, first: np.ndarray,
               eccentricity: float, phase: np.ndarray, res: float, timer: float,
               enc_rate: float, hist_c: np.ndarray, hist_e: np.ndarray, enc_last: np.ndarray,
               bias: np.ndarray, an: np.ndarray, an_ptr: np.ndarray, accel_std: float,
               accel_range: float, accel_res: float, tq: np.ndarray, tq_ptr: np.ndarray,
               torque_error: float, torque_std: float, torque_range: float,
               torque_res: float, y: np.ndarray, true_angle: np.ndarray,
               true_omega: np.ndarray, length: np.ndarray, enc_angle: np.ndarray,
               enc_omega: np.ndarray, accel: np.ndarray, torque: np.ndarray) -> None:
    """The sensor readings of one control step of the wheels ``rows`` (R,) of a batch.

    ``rec`` (5, N, k+1) holds each wheel's recorded angle, ω, contact half-length, hub
    acceleration and wheel torque at the step's physics states, ``chassis_in`` (N, k+1)
    what the chassis accelerometer senses there (the hub's a_x on the single-wheel
    world, the tilted body's specific force on the half car); the pattern, filter and
    state arguments up to ``rs_ptr`` are :func:`tire_env.core.accelerometer.samples`'s.
    ``t_out`` (R, n) are the output sample times, ``zoh`` (n,) the physics state each
    one reads (zero-order hold), ``first`` (R,) whether it is the episode's first step
    (the encoder's history is back-filled). The encoder's state per wheel: ``phase`` (N,)
    the code wheel's eccentricity phase, ``hist_c``/``hist_e`` (N, w), ``enc_last`` (N, 2).
    The chassis accelerometer: ``bias`` (N,), normals ``an`` (N, capacity) read from
    ``an_ptr`` (N,) when σ > 0; the torque sensor likewise from ``tq``/``tq_ptr``.

    Writes rows 0..R−1 of the outputs (R, n): the in-tire accelerometer's ADC reading
    ``y``, the true angle, speed and contact length at the samples, the encoder's angle
    and speed, the chassis acceleration and the torque readings.
    """
    _accel.samples(rows, rec, step, weights, lag, reach, decay_out, last_row, a_n,
                   first_out, m, st, c, tn, tn_ptr, rs, rs_ptr, y, true_angle, true_omega,
                   length)
    n = y.shape[1]
    read_angle = np.empty(n)
    counts = np.empty(n)
    for r in range(rows.shape[0]):
        i = rows[r]
        if n:
            encoder_row(t_out[r], true_angle[r], true_omega[r, 0], first[r], eccentricity,
                        phase[i], res, timer, enc_rate, hist_c[i], hist_e[i], enc_last[i],
                        read_angle, counts, enc_angle[r], enc_omega[r])
        pa, pt = an_ptr[i], tq_ptr[i]
        gain = 1.0 + torque_error
        for j in range(n):
            v = chassis_in[i, zoh[j]] + bias[i] + 0.0  # (+ the injected bias: none here)
            if accel_std > 0.0:
                v = v + (0.0 + accel_std * an[i, pa + j])
            accel[r, j] = saturate_quantise(v, accel_range, accel_res)
            v = rec[4, i, zoh[j]] * gain
            if torque_std > 0.0:
                v = v + (0.0 + torque_std * tq[i, pt + j])
            torque[r, j] = saturate_quantise(v, torque_range, torque_res)
        if accel_std > 0.0:
            an_ptr[i] = pa + n
        if torque_std > 0.0:
            tq_ptr[i] = pt + n
