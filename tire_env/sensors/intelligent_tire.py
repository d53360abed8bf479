"""The in-tire accelerometer of the intelligent tire, emulated on the deformed contour.

Kinematics (docs/intelligent-tire.md). The sensor sits on the inner liner and turns with the wheel.
Its angular position from the contact centre is ψ = φ + ψ₀ (wheel angle φ, what the
encoder reads, plus the mounting angle ψ₀), positive in the direction of rotation, so
the sensor enters the contact patch at ψ = −θ and leaves it at ψ = +θ. The patch
half-angle θ = asin(a/R) comes from the contact half-length ``a`` of the tire model
(``physics.tire.contact_half_length``): the liner section under a tread element
enters and leaves the patch together with that element, so the patch subtends the same
angle 2θ at the liner; there the flat chord is a·R_l/R long on each side.

The material point is described by its speed and its orientation along the contour,
both as functions of ψ (so the wheel's ω and α enter analytically):

* speed factor s(ψ) = |dp/dψ|: R_l on the circle; a_l/θ = R_l·sin θ/θ on the chord,
  the speed at which the point crosses the chord in the time the wheel turns through
  2θ. (R_l·sin θ/θ ≈ R_l(1 − δ/3R): the tread in the patch moves at the vehicle speed
  ω·R_e with R_e ≈ R − δ/3, Pacejka 2012 §7.2.2, so this is the physical speed deficit.)
* bending rate b(ψ) = −dγ/dψ of the tangent direction γ: 1 on the circle, 0 on the
  chord, and at each edge a bump of area θ, the kink between the circle's tangent and
  the flat that the carcass smooths over the edge zone.

Both change over an edge zone of half-width ε around ψ = ±θ with the quintic
smootherstep S(u) = 6u⁵ − 15u⁴ + 10u³, so the accelerations are continuous. With
ψ̇ = ω, ψ̈ = α, the acceleration of the point in the sensor's own axes is

    circumferential  a_t = ω²·ds/dψ + α·s        (speed change along the contour)
    radial (inward)  a_n = ω²·s·b                (s²ω²·curvature)

so the radial signal is ω²R_l outside the patch, 0 on the flat, with edge peaks, and
the circumferential signal has a negative lobe at the entry (the point slows down)
and a positive one at the exit, each centred on its edge. The accelerometer measures
the specific force: these plus the hub acceleration minus gravity, projected on the
sensor axes that follow the contour (gravity turns at ω; a road grade β tilts it).

The emulator then adds the sensor: white noise of a given density, a first-order
bandwidth (continuous, integrated on an internal grid ``oversampling`` times finer than
the output so that the sampled signal aliases as a real one does), range saturation
and ADC quantization, on a sample clock that is independent of the physics step.

The noise is white on the internal grid (σ² = ρ²·f_int/2). Two ways of drawing it give
the same process (``noise_draw``): ``"grid"`` (the default, the reference) draws it on
the internal grid and filters it with the signal; ``"output"`` uses that the filter is
linear, so signal and noise pass it separately, and that the lag makes the noise, read
every m-th internal sample, an exact AR(1) process at the output rate:
e_k = a^m·e_{k−1} + σ_m·n_k with σ_m² = (1 − a)²σ²(1 − a^{2m})/(1 − a²) (the m
innovations between two outputs), the first output from the filter's start value
(a^{2L}σ² + σ_L² for its lag L). That is the same distribution, aliasing included, from
one normal per output sample and axis instead of m; the envs draw so (the circumferential
axis from its own generator, radial and lateral sample-major from another), and then
simulate the circumferential axis only (``axes="circumferential"``; the vector env does
it for all its wheels at once).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from tire_env.core import accelerometer as _kernel
from tire_env.params import TireParams, VehicleParams, get_vehicle
from tire_env.sensors.accelerometer import (
    MAX_SAMPLE_RATE,
    MIN_SAMPLE_RATE,
    AccelerometerSpec,
    OutputNoise,
    SampleClock,
    TireSamples,
    adc_read,
    ar1,
    ar_matrices,
    default_accelerometer,
    unit_ar1,
)
from tire_env.sensors.contour import (
    _interp_index,
    _lin_i,
    _lin_m,
    _liner,
    liner_acceleration,
    patch_half_angle,
)
from tire_env.sensors.encoder import Encoder
from tire_env.sensors.noise import NormalBlocks
from tire_env.sensors.realism import (
    SHIFT_SPEED,
    VIBRATION_SPEED,
    SensorRealism,
    draw_constants,
    get_realism,
    in_patch,
    patch_of,
    sensed_patch,
    sensed_scale,
    tire_vibration_factor,
    vibration_pole,
    vibration_rms,
)

__all__ = [  # with the acquisition chain's names (tire_env.sensors.accelerometer)
    "EDGE_FRACTION", "MAX_SAMPLE_RATE", "MIN_SAMPLE_RATE", "AccelerometerSpec",
    "IntelligentTire", "OutputNoise", "SampleClock", "TireSamples", "adc_read", "ar1",
    "ar_matrices", "default_accelerometer", "liner_acceleration", "patch_half_angle",
    "unit_ar1",
]

EDGE_FRACTION = 0.15
"""Default edge zone length as a fraction of the liner radius [-]."""

_SMALL_N = 512  # up to this many internal samples the filter is one matrix product
_AR_MATRIX_N = 64  # up to this many output samples the output noise is one matrix product
_NOISE_BLOCK = 640  # output-rate normals per axis drawn at once (64 steps of 10 samples)


_NONE = np.empty(0)  # no normals for the accelerometer kernel
_ROW0 = np.zeros(1, dtype=np.int64)  # the one wheel of the accelerometer kernel


_new = tuple.__new__


class IntelligentTire:
    """The in-tire accelerometer and the wheel encoder on one acquisition clock.

    Call :meth:`step` with the physics states of an interval (any number K ≥ 1 of
    physics steps, states at their K+1 boundary times); it returns the samples whose
    clock times fall in the interval, with the sensor's filter state carried over to
    the next call. The physics states can have a leading batch axis (N wheels on the
    same clock): the sensor then keeps N filter states.

    Args:
        vehicle: preset name, :class:`VehicleParams` or the :class:`TireParams` itself.
        spec: accelerometer (default :func:`default_accelerometer` of the vehicle).
        encoder: wheel encoder (default 2048 counts per revolution at the same rate).
        rng: generator for the noise and the dropouts (or an int seed).
        clock_offset: time of sample 0 [s].
        noise_draw: ``"grid"`` or ``"output"``: how the noise is drawn (module docstring;
            the same process, different numbers for one seed).
        realism: the error sources (:mod:`tire_env.sensors.realism`): a preset name
            (``"paper"``, ``"ideal"``), a :class:`~tire_env.sensors.realism.SensorRealism`
            or None (ideal, the default of this class; the envs and the campaign default to
            ``"paper"``). Their run constants are drawn from the generator (a child spawned
            after the noise's), again at :meth:`reset` with a new generator.
        installation: (tilt [rad], encoder phase [rad]) to use instead
            of drawing them (the same installed sensor in several runs).
        axes: ``"all"`` or ``"circumferential"``: the latter emulates only the
            circumferential axis (what the estimators use); ``radial`` and ``lateral`` of
            the samples are then None. Its numbers are those of ``"all"`` (its noise has
            its own generator), so it needs ``noise_draw="output"``.
    """

    def __init__(self, vehicle: str | VehicleParams | TireParams = "passenger_car",
                 spec: AccelerometerSpec | None = None, *, encoder: Encoder | None = None,
                 rng: np.random.Generator | int = 0, clock_offset: float = 0.0,
                 noise_draw: str = "grid", axes: str = "all",
                 realism: str | SensorRealism | None = None,
                 installation: tuple[float, float] | None = None) -> None:
        self.realism = get_realism(realism)
        self._installation = installation
        if noise_draw not in ("grid", "output"):
            raise ValueError(f"noise_draw={noise_draw!r} is not valid; choose 'grid' or "
                             f"'output'")
        if axes not in ("all", "circumferential"):
            raise ValueError(f"axes={axes!r} is not valid; choose 'all' or 'circumferential'")
        if axes == "circumferential" and noise_draw != "output":
            raise ValueError("axes='circumferential' needs noise_draw='output': the grid draw "
                             "takes the three axes' noise from one stream")
        self.noise_draw = noise_draw
        self.axes = axes
        self.tire = vehicle if isinstance(vehicle, TireParams) else get_vehicle(vehicle).tire
        self.spec = default_accelerometer(self.tire) if spec is None else spec
        if not isinstance(self.spec, AccelerometerSpec):
            raise TypeError(f"spec must be an AccelerometerSpec, got {type(self.spec).__name__}")
        fs = self.spec.sample_rate_hz
        self.encoder = Encoder(sample_rate_hz=fs) if encoder is None else encoder
        if abs(self.encoder.sample_rate_hz - fs) > 1e-9 * fs:
            raise ValueError(f"encoder.sample_rate_hz={self.encoder.sample_rate_hz!r} must equal "
                             f"spec.sample_rate_hz={fs!r}: both are read on one clock")
        self._patch = patch_of(self.tire)
        self._set_rng(rng)
        self._m = self.spec.internal_steps
        self.clock = SampleClock(fs * self._m, offset=clock_offset)
        self._edge = self.spec.edge_length or EDGE_FRACTION * self.tire.liner_radius
        self._a = math.exp(-2.0 * math.pi * self.spec.bandwidth / (fs * self._m))
        # white noise of one-sided density ρ on the internal grid: σ² = ρ²·f_int/2
        self._sigma_int = self.spec.noise_density * math.sqrt(0.5 * fs * self._m)
        self._ar = OutputNoise.of(self._a, self._m, self._sigma_int)
        self._y: np.ndarray | None = None  # filter state of the signal, shape (..., 3)
        self._e: np.ndarray | None = None  # noise at the last output sample, (..., 3)
        self._j0 = 0  # internal index of the filter's start
        self._ar_mats: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._mats: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._imats: dict[tuple[int, ...], Any] = {}
        self._patterns: dict[tuple[int, ...], tuple] = {}  # for _step_one
        self._consts: tuple[float, Any, Any] = (math.nan, 0.0, 0.0)  # grade, g sin, g cos
        self._kc: np.ndarray | None = None  # the accelerometer kernel's constants (_step_kernel)
        self._kc_key: tuple[float, float] | None = None
        self._kst_tilt: Any = None  # the error sources whose tilt the kernel state holds
        self._krec: np.ndarray | None = None
        lsb = self.spec.lsb
        fsc = self.spec.full_scale
        self._adc = (1.0 / lsb, lsb, -fsc, fsc - lsb) if self.spec.adc_bits else None

    @property
    def sample_rate_hz(self) -> float:
        """Output sample rate [Hz]."""
        return self.spec.sample_rate_hz

    @property
    def edge_length(self) -> float:
        """Edge zone length in use [m]."""
        return self._edge

    def reset(self, rng: np.random.Generator | int | None = None) -> None:
        """Clear the filter state, the clock and the encoder; optionally a new generator."""
        self._y = None
        self._e = None
        self._vib_e = None
        self.clock.reset()
        self.encoder.reset()
        if rng is not None:
            self._set_rng(rng)

    def _set_rng(self, rng: np.random.Generator | int) -> None:
        self.rng = _as_generator(rng)
        # noise (radial and lateral with noise_draw="output"), dropouts, circumferential
        # noise with noise_draw="output"
        self._noise_rng, self._drop_rng, self._circ_rng = self.rng.spawn(3)
        # noise_draw="output" takes all its normals through these, in blocks
        self._noise_blocks = NormalBlocks(self._noise_rng, 2 * _NOISE_BLOCK)
        self._circ_blocks = NormalBlocks(self._circ_rng, _NOISE_BLOCK)
        # the error sources (realism.py): the run's constants and the per-sample stream
        # from a fourth child, spawned only when they are on (the ideal sensor draws
        # exactly what it drew before)
        self._rc = None
        self._vib_e: Any = None  # vibration AR(1) state at the last output sample
        self._vib_mats: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        if not self.realism.ideal:
            const_rng, stream_rng = self.rng.spawn(1)[0].spawn(2)
            self._rc = draw_constants(self.realism, const_rng)
            if self._installation is not None:  # one tire's sensor, several runs
                tilt, phase = (float(v) for v in self._installation)
                self._rc = self._rc._replace(tilt=tilt, encoder_phase=phase)
            self._real_blocks = NormalBlocks(stream_rng, _NOISE_BLOCK)
            self.encoder.set_eccentricity(self.realism.eccentricity, self._rc.encoder_phase)

    def _output_noise(self, batch: tuple[int, ...], out_first: int, n_out: int
                      ) -> np.ndarray:
        """The band-limited noise at the next ``n_out`` output samples (..., 3, n_out), the
        first at internal index ``out_first`` (module docstring: AR(1) at the output rate).
        With ``axes="circumferential"`` the radial and lateral rows are zero (not drawn)."""
        size = math.prod(batch) * n_out
        zc = self._circ_blocks.take(size).reshape(batch + (n_out,))
        rho, s_out = self._ar.rho, self._ar.sigma_out
        if self.axes == "all":
            zo = self._noise_blocks.take(2 * size).reshape(batch + (n_out, 2))
            z = np.empty(batch + (3, n_out))
            z[..., 0, :] = zo[..., 0]
            z[..., 2, :] = zo[..., 1]
        else:
            # three rows all the same: the products below take the same path (BLAS gemm
            # for three rows, gemv for one), so the circumferential row keeps its numbers
            z = np.zeros(batch + (3, n_out))
        z[..., 1, :] = zc
        z *= s_out
        if self._e is None:
            if s_out > 0.0:  # (noise off: all zero already)
                z[..., 0] *= self._ar.first_scale(out_first - self._j0)
            e_prev = np.zeros(batch + (3,))
        else:
            e_prev = self._e
        e = ar1(z, e_prev, rho, self._ar_mats)
        self._e = e[..., -1].copy()
        return e

    @property
    def constants(self) -> Any:
        """The run's drawn constants of the error sources (None for the ideal sensor)."""
        return self._rc

    def _contour(self, ang: Any, om: Any, alpha: Any, a_len: Any, fx: Any, fz: Any,
                 all_axes: bool, t: Any, batch: tuple[int, ...]
                 ) -> tuple[Any, Any, Any]:
        """:func:`_liner` with the error sources of the contour and the installation
        (realism.py): the peaks' lead/lag and the pressure drift on the half-length the
        sensor sees, the sample-time jitter on its angle, its radius and its tilt.
        Returns (radial or None, circumferential, in-patch gate of each sample)."""
        real, c = self.realism, self._rc
        a_s, shift = sensed_patch(real, c, self._patch, a_len, om, t)
        liner = self.tire.liner_radius
        psi = ang + shift / liner
        n_int = np.shape(ang)[-1]
        if real.jitter_std:
            z = self._real_blocks.take(math.prod(batch) * n_int).reshape(batch + (n_int,))
            psi = psi + om * (real.jitter_std * z)
        psi = psi + self.spec.mounting_angle
        tilt = c.tilt
        a_s = np.asarray(a_s, dtype=float)
        rad, circ = _liner(psi, om, alpha, a_s, liner, self.tire.radius, self._edge, fx, fz,
                           all_axes or tilt != 0.0)
        if tilt:
            ct, st = math.cos(tilt), math.sin(tilt)
            circ, rad = ct * circ + st * rad, (ct * rad - st * circ) if all_axes else None
        gate = in_patch(psi, patch_half_angle(a_s, self.tire.radius))
        return rad, circ, gate

    def _vibration(self, gate: Any, om: Any, batch: tuple[int, ...], n_out: int) -> Any:
        """The in-patch vibration at the output samples (realism.py), from the stream."""
        if not self.realism.vibration_density:
            return 0.0
        z = self._real_blocks.take(math.prod(batch) * n_out).reshape(batch + (n_out,))
        e = self._vibration_ar(z, self._vib_e)
        self._vib_e = e[..., -1].copy()
        rms = vibration_rms(self.realism, self.spec.bandwidth, om * self.tire.radius,
                            self.texture * tire_vibration_factor(self.tire.radius))
        return gate * rms * e

    def _vibration_ar(self, z: np.ndarray, e_prev: Any) -> np.ndarray:
        """The unit-variance AR(1) of the vibration band from the normals z (..., n)
        (realism.vibration_pole); the first sample (e_prev None) starts stationary."""
        rho = vibration_pole(self.spec.bandwidth, self.spec.sample_rate_hz)
        fresh = e_prev is None
        return unit_ar1(z, fresh, 0.0 if fresh else np.asarray(e_prev), rho, self._vib_mats)

    texture = 1.0
    """Texture factor of the surface under the wheel (realism.TEXTURE); the env sets it
    every control step."""

    def noise_free(self, t: np.ndarray, angle: Any, omega: Any, half_length: Any, *,
                   alpha: Any = None, hub_accel_x: Any = 0.0, hub_accel_z: Any = 0.0,
                   grade: Any = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """The specific force the sensor would see at wheel angles ``angle`` (no sensor
        effects): (radial, circumferential) [m/s^2]."""
        del t
        a = 0.0 if alpha is None else alpha
        return liner_acceleration(np.asarray(angle) + self.spec.mounting_angle, omega, a,
                                  half_length, self.tire.liner_radius,
                                  tire_radius=self.tire.radius, edge_length=self._edge,
                                  grade=grade, hub_accel_x=hub_accel_x, hub_accel_z=hub_accel_z,
                                  gravity=self.spec.gravity)

    def step(self, t: Any, angle: Any, omega: Any, half_length: Any, *,
             hub_accel_x: Any = 0.0, hub_accel_z: Any = 0.0, grade: Any = 0.0,
             normal_load: Any = None) -> TireSamples:
        """The samples of the interval (t[0], t[-1]] (the first call includes t[0]).

        Args:
            t: physics state times, shape (K+1,), strictly increasing [s].
            angle: wheel angle φ at those times, shape (..., K+1) [rad].
            omega: wheel speed ω at those times [rad/s].
            half_length: contact half-length a at those times [m] (from the tire model).
            hub_accel_x: hub acceleration along the road [m/s^2] (scalar or like ``angle``).
            hub_accel_z: hub acceleration normal to the road [m/s^2].
            grade: road grade β [rad] (scalar or one per wheel).
            normal_load: optional normal load [N], passed through for scoring.

        Within a physics step the angle is the cubic Hermite interpolant of (φ, ω) at its
        ends, ω is linear (α constant) and the other states are linear.
        """
        ts = np.asarray(t, dtype=float)
        if ts.ndim != 1 or len(ts) < 2:
            raise ValueError(f"t must be a 1-D array of at least 2 state times, got shape "
                             f"{ts.shape}")
        phi = np.asarray(angle, dtype=float)
        w = np.asarray(omega, dtype=float)
        hl = np.asarray(half_length, dtype=float)
        k1 = len(ts)
        if phi.shape[-1:] != ts.shape or w.shape != phi.shape or hl.shape[-1:] != ts.shape:
            raise ValueError(f"angle, omega and half_length must have shape (..., {k1}) like t, "
                             f"got {phi.shape}, {w.shape}, {hl.shape}")
        states, total, dmin, dmax, hl_min = _kernel.input_stats(
            ts, phi.reshape(-1), w.reshape(-1), hl.reshape(-1))
        if not math.isfinite(states):
            bad = [n for n, v in (("angle", phi), ("omega", w), ("half_length", hl))
                   if not np.all(np.isfinite(v))]
            raise ValueError(f"{', '.join(bad)} must be finite")
        if not (math.isfinite(total) and dmin > 0.0 and math.isfinite(dmax)):
            raise ValueError("t must be finite and strictly increasing")
        if hl_min < 0.0:
            raise ValueError("half_length must be >= 0")
        batch = phi.shape[:-1]
        m = self._m
        t0, t1 = float(ts[0]), float(ts[-1])
        if not batch and type(hub_accel_z) is float and type(grade) is float \
                and dmax - dmin <= 1e-9 * dmax:
            clock_next = self.clock._next
            first, last = self.clock._take_range(t0, t1)
            if 0 < last - first + 1 <= _SMALL_N:
                return self._step_one(ts, phi, w, hl, first, last, dmin, hub_accel_x,
                                      hub_accel_z, grade, normal_load)
            self.clock._next = clock_next  # not the single-wheel case: take it again below
        j = self.clock.take(t0, t1)
        n_int = len(j)
        if n_int == 0:
            empty = np.zeros(batch + (0,))
            return TireSamples(np.zeros(0), empty, empty, empty, empty, empty, empty, empty,
                               empty, None if normal_load is None else empty)
        first_out = int(-j[0] % m)
        out_j = j[first_out::m]
        n_out = len(out_j)
        t_out = self.clock.times(out_j)
        # angle: cubic Hermite in (φ, ω); ω linear (α constant); the rest linear
        if n_int <= _SMALL_N:
            (h_phi, h_w), lin, dif = self._interp(ts, j, dmin, dmax)
            ang = phi @ h_phi + w @ h_w
            om = w @ lin
            alpha = w @ dif
            a_len = hl @ lin

            def interp(y: Any) -> Any:
                return _lin_m(y, lin)
        else:
            i, f, h = _interp_index(ts, self.clock.times(j))
            f2 = f * f
            f3 = f2 * f
            p0, w0, w1 = phi[..., i], w[..., i], w[..., i + 1]
            ang = (p0 + (3.0 * f2 - 2.0 * f3) * (phi[..., i + 1] - p0)
                   + h * ((f3 - 2.0 * f2 + f) * w0 + (f3 - f2) * w1))
            om = w0 + f * (w1 - w0)
            alpha = (w1 - w0) / h
            a_len = hl[..., i] + f * (hl[..., i + 1] - hl[..., i])

            def interp(y: Any) -> Any:
                return _lin_i(y, i, f, k1)
        hx = interp(hub_accel_x)
        hz = interp(hub_accel_z)
        g = np.asarray(grade, dtype=float)
        if g.ndim:
            g = g[..., None]
        all_axes = self.axes == "all"
        if self._rc is None:
            rad, circ = liner_acceleration(ang + self.spec.mounting_angle, om, alpha, a_len,
                                           self.tire.liner_radius, tire_radius=self.tire.radius,
                                           edge_length=self._edge, grade=g, hub_accel_x=hx,
                                           hub_accel_z=hz, gravity=self.spec.gravity,
                                           radial=all_axes)
        else:
            fx = hx + self.spec.gravity * np.sin(g)
            fz = hz + self.spec.gravity * np.cos(g)
            rad, circ, gate = self._contour(ang, om, alpha, a_len, fx, fz, all_axes,
                                            self.clock.times(j), batch)
        grid = self.noise_draw == "grid"
        if self._sigma_int > 0.0 and grid:
            # drawn sample-major, so a run cut into intervals draws the same noise
            x = np.swapaxes(self._noise_rng.standard_normal(batch + (n_int, 3)), -1, -2)
            x = x * self._sigma_int
            x[..., 0, :] += rad
            x[..., 1, :] += circ
        else:
            x = np.zeros(batch + (3, n_int))
            if rad is not None:
                x[..., 0, :] = rad
            x[..., 1, :] = circ
        if self._y is None:
            self._j0 = int(j[0])
        y = self._filter(x, first_out, n_out)  # (..., 3, n_out)
        if self._sigma_int > 0.0 and not grid and n_out:
            y = y + self._output_noise(batch, int(out_j[0]), n_out)
        if self._rc is not None and n_out:
            y[..., 1, :] += self._vibration(gate[..., first_out::m], om[..., first_out::m],
                                            batch, n_out)
        y = adc_read(y, self._adc, self.spec.full_scale)
        if self.spec.dropout_probability > 0.0:
            lost = self._drop_rng.random(batch + (n_out,)) < self.spec.dropout_probability
            y = np.where(lost[..., None, :], np.nan, y)
        sel = slice(first_out, None, m)
        true_angle = ang[..., sel]
        true_omega = om[..., sel]
        enc = self.encoder.read(t_out, true_angle, true_omega=true_omega)
        load = None
        if normal_load is not None:
            load = interp(normal_load)
            load = (load if np.shape(load) == ang.shape else np.broadcast_to(load, ang.shape)
                    )[..., sel]
        length = 2.0 * a_len
        if length.shape != ang.shape:
            length = np.broadcast_to(length, ang.shape)
        length = length[..., sel]
        return TireSamples(
            t=t_out, radial=y[..., 0, :] if all_axes else None,
            circumferential=y[..., 1, :], lateral=y[..., 2, :] if all_axes else None,
            encoder_angle=enc.angle, encoder_omega=enc.omega, true_contact_length=length,
            true_angle=true_angle, true_omega=true_omega, true_normal_load=load)

    def _step_one(self, ts: np.ndarray, phi: np.ndarray, w: np.ndarray, hl: np.ndarray,
                  first: int, last: int, dmin: float, hub_accel_x: Any, hub_accel_z: float,
                  grade: float, normal_load: Any) -> TireSamples:
        """:meth:`step` for one wheel on equal physics steps with few samples (what a
        single env does every control step): the same operations on the same values as
        the general path, with everything that depends only on the sampling pattern
        (interpolation and filter matrices, sample selection) computed once per pattern."""
        clock = self.clock
        f_int = clock.rate_hz
        n_int = last - first + 1
        r0 = (clock.offset + first / f_int - float(ts[0])) / dmin
        key = (len(ts), n_int, round(r0 * 1e6), round(dmin * f_int * 1e6), (-first) % self._m)
        pat = self._patterns.get(key)
        if pat is None:
            pat = self._pattern(ts, first, last, dmin)
            if len(self._patterns) < 64:
                self._patterns[key] = pat
        h_phi, h_w, lin, dif, first_out, n_out, mat_t, decay_out, last_row, decay_n = pat[:10]
        m = self._m
        out_first = first + first_out
        t_out = clock.offset + np.arange(out_first, out_first + m * n_out, m,
                                         dtype=np.int64) / f_int
        if self.axes == "circumferential" and not self.spec.dropout_probability \
                and type(hub_accel_x) is np.ndarray and hub_accel_x.shape == ts.shape \
                and hub_accel_x.dtype == np.float64:
            return self._step_kernel(ts, phi, w, hl, hub_accel_x, hub_accel_z, grade, first,
                                     pat, t_out, normal_load)
        ang = phi @ h_phi + w @ h_w
        om = w @ lin
        alpha = w @ dif
        a_len = hl @ lin
        hx = hub_accel_x @ lin if type(hub_accel_x) is np.ndarray and hub_accel_x.shape == \
            ts.shape and hub_accel_x.dtype == np.float64 else _lin_m(hub_accel_x, lin)
        c = self._consts
        if c[0] != grade:
            c = self._consts = (grade, self.spec.gravity * np.sin(grade),
                                self.spec.gravity * np.cos(grade))
        tire = self.tire
        liner_radius = tire.liner_radius
        all_axes = self.axes == "all"
        if self._rc is None:
            rad, circ = _liner(ang + self.spec.mounting_angle, om, alpha, a_len, liner_radius,
                               tire.radius, self._edge, hx + c[1], hub_accel_z + c[2],
                               all_axes)
        else:
            rad, circ, gate = self._contour(ang, om, alpha, a_len, hx + c[1],
                                            hub_accel_z + c[2], all_axes, float(ts[0]), ())
        grid = self.noise_draw == "grid"
        if self._sigma_int > 0.0 and grid:
            x = np.swapaxes(self._noise_rng.standard_normal((n_int, 3)), -1, -2)
            x = x * self._sigma_int
            x[0] += rad
            x[1] += circ
        else:
            # (axes="circumferential": the radial row stays zero, the products keep three
            # rows so that the circumferential one keeps its numbers; _output_noise)
            x = np.zeros((3, n_int))
            if all_axes:
                x[0] = rad
            x[1] = circ
        # first-order lag, read at the output samples (see _filter)
        if self._y is None:
            self._y = x[..., 0].copy()
            self._j0 = first
        yf = self._y
        y = x @ mat_t + yf[..., None] * decay_out
        self._y = yf * decay_n + x @ last_row
        if self._sigma_int > 0.0 and not grid and n_out:
            y = y + self._output_noise((), out_first, n_out)
        if self._rc is not None and n_out:
            sel_out = slice(first_out, None, m)
            y[1] += self._vibration(gate[sel_out], om[sel_out], (), n_out)
        if not all_axes:
            y = y[1]  # the ADC and the dropouts act on each sample alone
        y = adc_read(y, self._adc, self.spec.full_scale)
        if self.spec.dropout_probability > 0.0:
            lost = self._drop_rng.random((n_out,)) < self.spec.dropout_probability
            y = np.where(lost[None, :] if all_axes else lost, np.nan, y)
        sel = slice(first_out, None, m)
        true_angle = ang[sel]
        true_omega = om[sel]
        enc = self.encoder.read(t_out, true_angle, true_omega=true_omega)
        load = _load_at(normal_load, ts, lin, sel)
        rows = (y[0], y[1], y[2]) if all_axes else (None, y, None)
        return _new(TireSamples, (t_out, *rows, enc.angle, enc.omega, 2.0 * a_len[sel],
                                  true_angle, true_omega, load))

    def _step_kernel(self, ts: np.ndarray, phi: np.ndarray, w: np.ndarray, hl: np.ndarray,
                     hx: np.ndarray, hub_accel_z: float, grade: float, first: int, pat: tuple,
                     t_out: np.ndarray, normal_load: Any) -> TireSamples:
        """:meth:`_step_one` on the circumferential axis: the compiled kernel
        :func:`tire_env.core.accelerometer.samples` for this one wheel (what the vector
        env runs for each of its N)."""
        lin, first_out, n_out, decay_out, last_row, decay_n, kp = (
            pat[2], pat[4], pat[5], pat[7], pat[8], pat[9], pat[10])
        n_int = kp.step.shape[0]
        c = self._kernel_constants(hub_accel_z, grade)
        st = self._kst
        fresh = self._y is None
        if fresh:
            self._j0 = first
        st[_kernel.W_FIRST, 0] = float(fresh)
        st[_kernel.W_FILTER, 0] = 0.0 if fresh else self._y[1]
        noise_fresh = self._e is None
        st[_kernel.W_NOISE_FRESH, 0] = float(noise_fresh)
        st[_kernel.W_NOISE, 0] = 0.0 if noise_fresh else self._e[1]
        if noise_fresh:
            c[_kernel.NOISE_FIRST] = self._ar.first_scale(first + first_out - self._j0)
        tn = self._circ_blocks.take(n_out) if self._sigma_int > 0.0 and n_out else _NONE
        rs = _NONE
        real = self.realism
        if self._rc is not None:
            f, lb = sensed_scale(real, self._rc, self._patch, float(ts[0]))
            st[_kernel.W_FACTOR, 0], st[_kernel.W_BEND, 0] = f, lb
            st[_kernel.W_VIB_FRESH, 0] = float(self._vib_e is None)
            st[_kernel.W_VIB, 0] = 0.0 if self._vib_e is None else self._vib_e
            st[_kernel.W_TEXTURE, 0] = self.texture * tire_vibration_factor(self.tire.radius)
            count = (n_int if real.jitter_std else 0) + (n_out if real.vibration_density else 0)
            if count:
                rs = self._real_blocks.take(count)
        rec = self._krec
        if rec is None or rec.shape[2] != len(ts):
            rec = self._krec = np.zeros((4, 1, len(ts)))
        rec[0, 0], rec[1, 0], rec[2, 0], rec[3, 0] = phi, w, hl, hx
        out = np.empty((4, 1, n_out))
        _kernel.samples(_ROW0, rec, kp.step, kp.weights, kp.lag, kp.reach, decay_out,
                        last_row, decay_n, first_out, self._m, st, c, tn.reshape(1, -1),
                        np.zeros(1, np.int64), rs.reshape(1, -1), np.zeros(1, np.int64),
                        out[0], out[1], out[2], out[3])
        self._y = _axes_state(self._y, st[_kernel.W_FILTER, 0])
        if self._sigma_int > 0.0 and n_out:
            self._e = _axes_state(self._e, st[_kernel.W_NOISE, 0])
        if self._rc is not None and real.vibration_density and n_out:
            self._vib_e = float(st[_kernel.W_VIB, 0])
        y, true_angle, true_omega, length = out[:, 0]
        enc = self.encoder.read(t_out, true_angle, true_omega=true_omega)
        load = _load_at(normal_load, ts, lin, slice(first_out, None, self._m))
        return _new(TireSamples, (t_out, None, y, None, enc.angle, enc.omega, length,
                                  true_angle, true_omega, load))

    def kernel_constants(self, normal_force: float, along_force: float = 0.0) -> np.ndarray:
        """This sensor's constants vector for the accelerometer kernel
        (:func:`tire_env.core.accelerometer.sensor_constants`), with the road-frame
        specific force of gravity and hub normal to the road and along it (besides the
        hub's recorded acceleration)."""
        spec, real = self.spec, self.realism
        return _kernel.sensor_constants(
            self.tire, spec, real, self._edge, self._sigma_int, self._ar,
            vibration_pole(spec.bandwidth, spec.sample_rate_hz),
            float(vibration_rms(real, spec.bandwidth, VIBRATION_SPEED, 1.0)), SHIFT_SPEED,
            VIBRATION_SPEED, self._adc, normal_force, along_force)

    def _kernel_constants(self, hub_accel_z: float, grade: float) -> np.ndarray:
        """:meth:`kernel_constants` of the grade and hub, built once for them; the one
        wheel's kernel state beside it."""
        key = (hub_accel_z, grade)
        if self._kc is None or self._kc_key != key:
            spec = self.spec
            self._kc = self.kernel_constants(float(hub_accel_z + spec.gravity * np.cos(grade)),
                                             float(spec.gravity * np.sin(grade)))
            self._kc_key = key
            self._kst = _kernel.wheel_state(1)
            self._kst_tilt = None
        if self._rc is not None and self._kst_tilt is not self._rc:  # (drawn at reset)
            self._kst[_kernel.W_TCOS, 0] = math.cos(self._rc.tilt)
            self._kst[_kernel.W_TSIN, 0] = math.sin(self._rc.tilt)
            self._kst_tilt = self._rc
        return self._kc

    def _pattern(self, ts: np.ndarray, first: int, last: int, dmin: float) -> tuple:
        j = np.arange(first, last + 1, dtype=np.int64)
        (h_phi, h_w), lin, dif = self._interp(ts, j, dmin, dmin)
        m = self._m
        first_out = int(-j[0] % m)
        n_out = len(j[first_out::m])
        n = len(j)
        a = self._a
        idx = first_out + m * np.arange(n_out)
        jj = np.arange(n)
        lag = idx[:, None] - jj[None, :]
        mat = np.where(lag >= 0, (1.0 - a) * a ** np.maximum(lag, 0), 0.0)
        decay_out = a ** (idx + 1.0)
        mat_t = mat.T.copy()
        return (h_phi, h_w, lin, dif, first_out, n_out, mat_t, decay_out,
                (1.0 - a) * a ** (n - 1.0 - jj), a**n,
                _kernel.pattern(h_phi, h_w, lin, dif, mat_t))

    def _interp(self, ts: np.ndarray, j: np.ndarray, dmin: float, dmax: float
                ) -> tuple[tuple[np.ndarray, np.ndarray], np.ndarray, np.ndarray]:
        """Matrices that map the K+1 state values to the internal samples: Hermite for the
        angle (from φ and from ω), linear, and the step's difference quotient (α).
        Equal physics steps repeat the same pattern, so those matrices are cached."""
        k1 = len(ts)
        f_int = self.clock.rate_hz
        uniform = dmax - dmin <= 1e-9 * dmax
        key = None
        if uniform:
            r0 = (self.clock.times(j[:1])[0] - ts[0]) / dmin
            key = (k1, len(j), round(r0 * 1e6), round(dmin * f_int * 1e6))
            hit = self._imats.get(key)
            if hit is not None:
                return hit
        i, f, h = _interp_index(ts, self.clock.times(j))
        f2, f3 = f * f, f * f * f
        cols = np.arange(len(j))
        shape = (k1, len(j))
        h_phi = np.zeros(shape)
        h_w = np.zeros(shape)
        lin = np.zeros(shape)
        dif = np.zeros(shape)
        h01 = 3.0 * f2 - 2.0 * f3
        h_phi[i, cols] = 1.0 - h01
        h_phi[i + 1, cols] = h01
        h_w[i, cols] = h * (f3 - 2.0 * f2 + f)
        h_w[i + 1, cols] = h * (f3 - f2)
        lin[i, cols] = 1.0 - f
        lin[i + 1, cols] = f
        dif[i, cols] = -1.0 / h
        dif[i + 1, cols] = 1.0 / h
        out = ((h_phi, h_w), lin, dif)
        if key is not None and len(self._imats) < 64:
            self._imats[key] = out
        return out

    # First-order lag y[j] = a·y[j−1] + (1−a)·x[j] on the internal grid, read at the
    # output samples (every m-th internal sample, the first at ``first``).
    def _filter(self, x: np.ndarray, first: int, n_out: int) -> np.ndarray:
        n = x.shape[-1]
        a = self._a
        if self._y is None:
            self._y = x[..., 0].copy()
        idx = first + self._m * np.arange(n_out)
        if n <= _SMALL_N:
            key = (n, first)
            mats = self._mats.get(key)
            if mats is None:
                jj = np.arange(n)
                lag = idx[:, None] - jj[None, :]
                mat = np.where(lag >= 0, (1.0 - a) * a ** np.maximum(lag, 0), 0.0)
                decay_out = a ** (idx + 1.0)
                mats = (mat.T.copy(), decay_out, (1.0 - a) * a ** (n - 1.0 - jj))
                if len(self._mats) < 64:
                    self._mats[key] = mats
            mat_t, decay_out, last_row = mats
            y = x @ mat_t + self._y[..., None] * decay_out
            self._y = self._y * a**n + x @ last_row
            return y
        from scipy.signal import lfilter

        full, _zf = lfilter([1.0 - a], [1.0, -a], x, axis=-1, zi=(a * self._y)[..., None])
        self._y = full[..., -1].copy()
        return full[..., idx]


def _axes_state(held: np.ndarray | None, circumferential: float) -> np.ndarray:
    """The three axes' filter (or noise) state with only the circumferential one run:
    (0, value, 0), written into the array held when it is one (its own: every path
    assigns a fresh array), else a new one."""
    if held is not None and held.shape == (3,):
        held[0], held[1], held[2] = 0.0, circumferential, 0.0
        return held
    return np.array([0.0, circumferential, 0.0])


def _load_at(normal_load: Any, ts: np.ndarray, lin: np.ndarray, sel: slice) -> Any:
    """The normal load (None, a scalar or one per state time ``ts``) at the output
    samples ``sel`` of a control step's internal samples (``lin``: the linear
    interpolation matrix); None stays None."""
    if normal_load is None:
        return None
    if type(normal_load) is np.ndarray and normal_load.shape == ts.shape \
            and normal_load.dtype == np.float64:
        return (normal_load @ lin)[sel]
    load = _lin_m(normal_load, lin)
    n_int = lin.shape[1]
    return (load if np.shape(load) == (n_int,) else np.broadcast_to(load, (n_int,)))[sel]


def _as_generator(rng: Any) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, int | np.integer) and not isinstance(rng, bool):
        return np.random.default_rng(int(rng))
    raise TypeError(f"rng must be a numpy Generator or an int seed, got {type(rng).__name__}")
