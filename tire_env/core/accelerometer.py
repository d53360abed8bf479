"""The in-tire accelerometer's circumferential axis over one control step, written once as
a compiled scalar kernel for one wheel or N (the model and its sources are in
:mod:`tire_env.sensors.intelligent_tire`, :mod:`tire_env.sensors.accelerometer` and
:mod:`tire_env.sensors.realism`).

For each wheel, :func:`wheel_samples` takes the physics states the step recorded and does,
sample by sample, what the sensor does:

1. the states at the internal clock's samples (the step's interpolation matrices, cubic
   Hermite angle, linear speed, α the step's difference quotient);
2. the patch the sensor sees (pressure and bending: a·f + l_b, per wheel), the forward
   shift of its centre, the sample-time jitter and the mounting angle;
3. the specific force on the liner (:func:`tire_env.core.liner.liner_point`), with the
   radial axis leaking in through the tilt;
4. the first-order anti-alias lag read at the output samples (its matrices), the output
   noise (an AR(1) at the output rate), the in-patch vibration (a unit AR(1) gated to the
   patch and scaled by speed and texture), and the ADC (saturation, quantisation).

:func:`samples` loops it over the rows of a batch (the native vector env; the single env
is the same with one row). The noise comes in as standard normals drawn by the envs'
numpy generators (a buffer per stream and each wheel's read position, advanced here), so
the kernel holds no state and draws nothing. The sensor constants are one float64 vector,
:data:`SENSOR_FIELDS` (:func:`sensor_constants`).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from tire_env.core._jit import njit
from tire_env.core.liner import half_angle, liner_point

SENSOR_FIELDS = (
    "liner_radius", "tire_radius", "edge_length", "mounting_angle", "normal_force",
    "along_force", "tilted",
    "realistic", "shift_on", "shift_scale", "shift_speed", "jitter_std", "noise_on",
    "noise_sigma", "noise_rho", "noise_first", "vibration_on", "vibration_rho",
    "vibration_rms", "vibration_speed", "vibration_exponent", "adc_on", "adc_gain",
    "adc_lsb", "adc_low", "adc_high", "full_scale")
"""The sensor constants vector (flags are 1.0 or 0.0). ``normal_force`` and
``along_force`` are the specific force of gravity and the hub normal to the road and the
part along it that is not the hub's recorded acceleration (g·cos β and g·sin β on a
grade β)."""

(LINER, TIRE_R, EDGE, MOUNT, FZ, FX0, TILTED, REAL, SHIFT_ON, SHIFT_SCALE, SHIFT_SPEED,
 JITTER, NOISE_ON, NOISE_SIGMA, NOISE_RHO, NOISE_FIRST, VIB_ON, VIB_RHO, VIB_RMS, VIB_SPEED,
 VIB_EXP, ADC_ON, ADC_GAIN, ADC_LSB, ADC_LOW, ADC_HIGH, FULL_SCALE) = range(27)

assert len(SENSOR_FIELDS) == FULL_SCALE + 1

WHEEL_FIELDS = ("filter", "noise", "noise_fresh", "vibration", "vibration_fresh",
                "patch_factor", "bending", "tilt_cos", "tilt_sin", "texture", "first")
"""Per-wheel rows of the (fields, N) array the kernel reads and updates: the lag's state
and the two AR(1)s' (with their "no sample yet" flags), which it writes; the patch factor
and bending length of the step (:func:`tire_env.sensors.realism.sensed_scale`), the tilt's
cosine and sine, the texture factor and "first step of the episode" (1.0 or 0.0), which
it reads."""
(W_FILTER, W_NOISE, W_NOISE_FRESH, W_VIB, W_VIB_FRESH, W_FACTOR, W_BEND, W_TCOS, W_TSIN,
 W_TEXTURE, W_FIRST) = range(11)


def sensor_constants(tire: Any, spec: Any, realism: Any, edge_length: float,
                     sigma_int: float, noise: Any, vibration_pole: float,
                     vibration_rms: float, shift_speed: float, vibration_speed: float,
                     adc: tuple[float, float, float, float] | None, normal_force: float,
                     along_force: float = 0.0) -> np.ndarray:
    """The :data:`SENSOR_FIELDS` vector of a sensor: its tire, specification, error
    sources (a :class:`~tire_env.sensors.realism.SensorRealism`), edge length, the white
    noise σ on the internal grid and the output noise it gives (an
    :class:`~tire_env.sensors.accelerometer.OutputNoise`), the vibration's AR(1) factor
    and RMS at the reference speed, the ADC's constants (or None) and the road-frame
    gravity (:meth:`tire_env.sensors.intelligent_tire.IntelligentTire.kernel_constants`
    builds it). ``noise_first`` is 1 here: the caller sets it once the first output
    sample's lag is known (``OutputNoise.first_scale``)."""
    real = not realism.ideal
    s_out = noise.sigma_out
    c = np.zeros(len(SENSOR_FIELDS))
    c[LINER] = tire.liner_radius
    c[TIRE_R] = tire.radius
    c[EDGE] = edge_length
    c[MOUNT] = spec.mounting_angle
    c[FZ] = normal_force
    c[FX0] = along_force
    c[TILTED] = float(real and realism.tilt_std > 0.0)
    c[REAL] = float(real)
    c[SHIFT_ON] = float(real and bool(realism.bending_length)
                        and realism.pressure_shift)
    c[SHIFT_SCALE] = tire.rolling_resistance * tire.radius
    c[SHIFT_SPEED] = shift_speed
    c[JITTER] = realism.jitter_std if real else 0.0
    c[NOISE_ON] = float(sigma_int > 0.0)  # (its normals are drawn even where σ_out underflows)
    c[NOISE_SIGMA] = s_out
    c[NOISE_RHO] = noise.rho
    c[NOISE_FIRST] = 1.0
    c[VIB_ON] = float(real and bool(realism.vibration_density))
    c[VIB_RHO] = vibration_pole
    c[VIB_RMS] = vibration_rms
    c[VIB_SPEED] = vibration_speed
    c[VIB_EXP] = realism.vibration_exponent
    c[ADC_ON] = float(adc is not None)
    if adc is not None:
        c[ADC_GAIN], c[ADC_LSB], c[ADC_LOW], c[ADC_HIGH] = adc
    c[FULL_SCALE] = spec.full_scale
    return c


def wheel_state(n: int) -> np.ndarray:
    """The (:data:`WHEEL_FIELDS`, n) state of n wheels before their first step: no
    output sample yet, the patch as the tire model's, no tilt, unit texture."""
    st = np.zeros((len(WHEEL_FIELDS), n))
    st[[W_NOISE_FRESH, W_VIB_FRESH, W_FACTOR, W_TCOS, W_TEXTURE]] = 1.0
    return st


@njit(inline=True)
def adc(y: float, c: np.ndarray) -> float:
    """The ADC's reading of y: quantisation to the LSB and saturation (or saturation at
    the full scale without an ADC); :func:`tire_env.sensors.accelerometer.adc_read`."""
    if c[ADC_ON] > 0.0:
        q = np.rint(y * c[ADC_GAIN]) * c[ADC_LSB]
        q = q if q > c[ADC_LOW] else c[ADC_LOW]
        return q if q < c[ADC_HIGH] else c[ADC_HIGH]
    fs = c[FULL_SCALE]
    q = y if y > -fs else -fs
    return q if q < fs else fs


@njit(inline=True)
def _dot(a: np.ndarray, b: np.ndarray, n: int) -> float:
    """Σ_k a[k]·b[k] over k < n."""
    acc = 0.0
    for k in range(n):
        acc += a[k] * b[k]
    return acc


@njit
def wheel_samples(phi: np.ndarray, w: np.ndarray, hl: np.ndarray, hx: np.ndarray,
                  step: np.ndarray, weights: np.ndarray, lag: np.ndarray, reach: np.ndarray,
                  decay_out: np.ndarray, last_row: np.ndarray, a_n: float, first_out: int,
                  m: int, st: np.ndarray, i: int, c: np.ndarray, tn: np.ndarray, tp: int,
                  rs: np.ndarray, rp: int, circ: np.ndarray, gate: np.ndarray,
                  y_out: np.ndarray, ang_out: np.ndarray, om_out: np.ndarray,
                  len_out: np.ndarray, r: int) -> tuple[int, int]:
    """One wheel's step: the states (k+1,) at the physics steps (angle φ, speed ω,
    half-length a, hub acceleration), the step's sample pattern (:func:`pattern`: each
    internal sample's physics step and interpolation weights, the lag's rows and the
    internal samples that reach each output), wheel ``i``'s state column of ``st``
    (:data:`WHEEL_FIELDS`), the constants ``c``; normals from ``tn`` (output noise) at
    ``tp`` and ``rs`` (jitter, then vibration) at ``rp``. ``circ`` (n_int,) and ``gate``
    (n_out,) are scratch. Writes row ``r`` of the outputs (n_out,): the ADC reading, and
    the true angle, speed and contact length at the output samples. Returns the new read
    positions."""
    n_int = circ.shape[0]
    n_out = y_out.shape[1]
    real = c[REAL] > 0.0
    liner = c[LINER]
    tire_r = c[TIRE_R]
    eps_max = 0.5 * c[EDGE] / liner
    tilted = c[TILTED] > 0.0
    factor, bend = st[W_FACTOR, i], st[W_BEND, i]
    jit = c[JITTER]
    o = 0
    for s in range(n_int):
        # the states at the sample, from the physics steps j and j + 1 around it
        j = step[s]
        wt = weights[s]
        p0, p1, w0, w1 = phi[j], phi[j + 1], w[j], w[j + 1]
        ang = (p0 * wt[0] + p1 * wt[1]) + (w0 * wt[2] + w1 * wt[3])
        om = w0 * wt[4] + w1 * wt[5]
        alpha = w0 * wt[6] + w1 * wt[7]
        a_true = hl[j] * wt[4] + hl[j + 1] * wt[5]
        fx = (hx[j] * wt[4] + hx[j + 1] * wt[5]) + c[FX0]
        a_s = a_true
        psi = ang
        if real:  # the patch and the angle the sensor sees (realism.sensed_patch)
            a_s = a_true * factor + bend
            if c[SHIFT_ON] > 0.0:
                v = abs(om) * tire_r / c[SHIFT_SPEED]
                psi = psi + c[SHIFT_SCALE] * (1.0 + v * v) / liner
            if jit:
                psi = psi + om * (jit * rs[rp])
                rp += 1
        psi = psi + c[MOUNT]
        rad, cf = liner_point(psi, om, alpha, a_s, fx, c[FZ], liner, tire_r, eps_max, tilted)
        if tilted:  # the radial axis leaks in
            cf = st[W_TCOS, i] * cf + st[W_TSIN, i] * rad
        circ[s] = cf
        if o < n_out and s == first_out + m * o:
            ang_out[r, o] = ang
            om_out[r, o] = om
            len_out[r, o] = 2.0 * a_true
            # within the patch the sensor sees (realism.in_patch)
            gate[o] = 1.0 if math.cos(psi) > math.cos(half_angle(a_s, tire_r)) else 0.0
            o += 1
    # the lag, read at the output samples, and its state after the step
    y0 = circ[0] if st[W_FIRST, i] > 0.0 else st[W_FILTER, i]
    st[W_FILTER, i] = y0 * a_n + _dot(circ, last_row, n_int)
    noise_on = c[NOISE_ON] > 0.0
    e = 0.0 if st[W_NOISE_FRESH, i] > 0.0 else st[W_NOISE, i]
    vib_on = real and c[VIB_ON] > 0.0
    rho_v = c[VIB_RHO]
    sq = math.sqrt(1.0 - rho_v * rho_v)
    ve = st[W_VIB, i]
    for o in range(n_out):
        y = _dot(circ, lag[o], reach[o]) + y0 * decay_out[o]
        if noise_on:  # the output noise, an AR(1) at the output rate
            z = tn[tp] * c[NOISE_SIGMA]
            tp += 1
            if o == 0 and st[W_NOISE_FRESH, i] > 0.0:
                z = z * c[NOISE_FIRST]
            e = c[NOISE_RHO] * e + z
            y = y + e
        if vib_on:  # the in-patch vibration, a unit AR(1) (realism.vibration_rms)
            z = rs[rp]
            rp += 1
            ve = z if o == 0 and st[W_VIB_FRESH, i] > 0.0 else rho_v * ve + sq * z
            rms = c[VIB_RMS] * (abs(om_out[r, o] * tire_r) / c[VIB_SPEED]) ** c[VIB_EXP] \
                * st[W_TEXTURE, i]
            y = y + gate[o] * rms * ve
        y_out[r, o] = adc(y, c)
    if n_out:
        if noise_on:
            st[W_NOISE, i] = e
            st[W_NOISE_FRESH, i] = 0.0
        if vib_on:
            st[W_VIB, i] = ve
            st[W_VIB_FRESH, i] = 0.0
    return tp, rp


@njit
def samples(rows: np.ndarray, rec: np.ndarray, step: np.ndarray, weights: np.ndarray,
            lag: np.ndarray, reach: np.ndarray, decay_out: np.ndarray, last_row: np.ndarray,
            a_n: float,
            first_out: int, m: int, st: np.ndarray, c: np.ndarray, tn: np.ndarray,
            tn_ptr: np.ndarray, rs: np.ndarray, rs_ptr: np.ndarray, y_out: np.ndarray,
            ang_out: np.ndarray, om_out: np.ndarray, len_out: np.ndarray) -> None:
    """:func:`wheel_samples` for the wheels ``rows`` (R,) of a batch: ``rec`` (4, N, k+1)
    holds each wheel's recorded angle, ω, half-length and hub acceleration; ``st``
    (:data:`WHEEL_FIELDS`, N); ``tn`` and ``rs`` (N, capacity) the normals with each
    wheel's read position in ``tn_ptr``/``rs_ptr`` (advanced). Writes rows 0..R−1 of the
    outputs (R, n_out)."""
    circ = np.empty(step.shape[0])
    gate = np.empty(y_out.shape[1])
    for r in range(rows.shape[0]):
        i = rows[r]
        tp, rp = wheel_samples(rec[0, i], rec[1, i], rec[2, i], rec[3, i], step, weights,
                               lag, reach, decay_out, last_row, a_n, first_out,
                               m, st, i, c, tn[i], tn_ptr[i], rs[i], rs_ptr[i], circ, gate,
                               y_out, ang_out, om_out, len_out, r)
        tn_ptr[i] = tp
        rs_ptr[i] = rp


class Pattern(NamedTuple):
    """A step's sample pattern in the form :func:`wheel_samples` reads."""

    step: np.ndarray
    """(n_int,) the physics step j each internal sample lies in (states j and j + 1)"""
    weights: np.ndarray
    """(n_int, 8) the weights of states j and j + 1: Hermite from φ, Hermite from ω,
    linear, difference quotient"""
    lag: np.ndarray
    """(n_out, n_int) the lag's weights of the internal samples at each output sample"""
    reach: np.ndarray
    """(n_out,) the internal samples that reach each output sample"""


def pattern(h_phi: np.ndarray, h_w: np.ndarray, lin: np.ndarray, dif: np.ndarray,
            mat_t: np.ndarray) -> Pattern:
    """The :class:`Pattern` of a step's interpolation matrices ((k+1, n_int), each sample
    from two neighbouring states) and its lag matrix ((n_int, n_out))."""
    mats = (h_phi, h_w, lin, dif)
    nz = np.logical_or.reduce([m_ != 0.0 for m_ in mats])
    k1, n_int = nz.shape
    rows = np.arange(k1)[:, None]
    lo = np.where(nz, rows, k1).min(axis=0)
    hi = np.where(nz, rows + 1, 0).max(axis=0)
    if np.any(hi - lo > 2):  # pragma: no cover - the interpolants are local
        raise ValueError("a sample's interpolation spans more than two physics states")
    j = np.minimum(np.where(hi > lo, lo, 0), k1 - 2).astype(np.int64)
    cols = np.arange(n_int)
    weights = np.stack([m_[j + t, cols] for m_ in mats for t in (0, 1)], axis=1)
    lag = np.ascontiguousarray(mat_t.T)
    reach = np.where(lag != 0.0, np.arange(n_int)[None, :] + 1, 0).max(axis=1, initial=0)
    return Pattern(j, np.ascontiguousarray(weights), lag, reach.astype(np.int64))


@njit
def input_stats(t: np.ndarray, phi: np.ndarray, w: np.ndarray, hl: np.ndarray
                ) -> tuple[float, float, float, float, float]:
    """The sensor's input checks in one pass over the state times ``t`` and the flat
    angle, speed and half-length arrays: (Σ φ + Σ ω + Σ a — finite when every value is,
    bar an overflow —, Σ t, the smallest and the largest step t[j+1] − t[j] (NaN when
    one is), the smallest half-length)."""
    states = 0.0
    for j in range(phi.shape[0]):
        states += phi[j]
    for j in range(w.shape[0]):
        states += w[j]
    low = math.inf
    for j in range(hl.shape[0]):
        states += hl[j]
        low = min(low, hl[j])
    total = 0.0
    lo, hi = math.inf, -math.inf
    for j in range(t.shape[0]):
        total += t[j]
        if j:
            d = t[j] - t[j - 1]
            if math.isnan(d):
                lo = hi = math.nan
            elif not math.isnan(lo):
                lo = min(lo, d)
                hi = max(hi, d)
    return states, total, lo, hi, low
