"""Kalman filter for vehicle speed and tire friction force (the paper's eqs. 2–12).

Khaleghian, Ghasemalizadeh and Taheri (Tire Sci. Technol. 44(4), 2016) estimate the body
speed, the wheel speed and the longitudinal tire force of one wheel with a linear Kalman
filter on a single-wheel model whose force follows a random walk in its rate
(eqs. 8–11), measured by a chassis accelerometer and a wheel encoder (eq. 12).

Model (continuous time, this project's signs, docs/environments.md "Units and signs")::

    x = [v, ω, Fx, Ḟx]          v [m/s], ω [rad/s], Fx [N], Ḟx [N/s]
    v̇   = (Fx − F_res) / m        F_res: known resistive force on the body [N]
    ω̇   = (τ − T_res − R·Fx) / J  T_res: known resistive torque on the wheel [N m]
    Ḟx  = Ḟx
    F̈x  = w_j                     white jerk noise, PSD ``jerk_psd`` [N^2/s^3]
    z   = [a_x, ω, v_gnss] = H x + offset + noise,  a_x = (Fx − F_res)/m

plus small white model-error accelerations on v̇ and ω̇.

Vehicle form (``KalmanParams.accel_input``). The paper's a_x row holds on its quarter-car
trailer, where this wheel's force alone moves the body. On a vehicle whose other wheels
brake too (the multibody half car, any car) the chassis accelerometer measures the whole
vehicle's deceleration, ΣFx/M, not this wheel's Fx/m: read as a measurement of Fx it
pulls F̂x to m·a_x (≈60 % of the front wheel's force under braking) and, through the
ω row, drags v̂ down with it. In the vehicle form a_x is instead the known input of the
kinematic speed equation, and Fx is observed through the wheel's torque balance alone::

    v̇ = a_x + w_a                 w_a: accelerometer white noise, PSD σ_a²·dt
    ω̇ = (τ − T_res − R·Fx) / J,   z = [ω, v_gnss]

(the body's drag is in a_x already, so F_res does not enter). The input rides in the
same argument as the a_x measurement does in the paper's form; the a_x row is never
used. v stays unobservable without GNSS: v̂ = v₀ + ∫a_x.

The continuous matrix ``A`` is
nilpotent (A³ = 0), so the zero-order-hold discretization is exact in closed form:
``F = I + A dt + A² dt²/2``; ``A·B = 0`` so ``B_d = B dt``; ``Q_d = ∫₀^dt e^{As} Q_c e^{Aᵀs} ds``
is a polynomial in dt (see :func:`discretize`, checked against Van Loan's method in the
tests).

The filter's step is written once, as the compiled kernel of :mod:`estimators.kf_kernel`
(predict, then the Joseph-form update of filterpy 2.0 on the rows present), on the
matrices of :func:`discretize` and :func:`measurement_model`:

* :class:`NumpyKF` — one filter, sample by sample (:func:`~estimators.kf_kernel.kf_step`).
* :class:`BatchKF` — N filters, per-env parameters and per-env missing measurements
  (:func:`~estimators.kf_kernel.kf_step_batch`).
* :class:`SteadyStateKF` — the constant-gain form of the same filter; advances a window
  of k samples in one matrix product (for speed).

filterpy's ``KalmanFilter`` configured on the same matrices is the tests' reference
(tests/filterpy_reference.py); the package does not import it.

Observability (read this before trusting v̂): with z = [a_x, ω] alone the body speed v
is *not* observable. It enters neither the measurements nor the dynamics of the other
states, so the filter can only integrate a_x from the initial value v₀: v̂ is as good as
v₀ (free rolling, v₀ = R·ω₀, see :func:`initial_state`) and drifts with the
accelerometer bias, the error in F_res and any mismatch between the wheel's force and
the body's (grade, aero, load transfer, a wrong m). Its variance P[0, 0] grows without
bound. GNSS speed samples (third measurement, H row [1, 0, 0, 0]) make v observable.
Slip κ̂ = (R ω̂ − v̂)/max(v̂, v_ε) inherits the v̂ error divided by v.

This module works on arrays of samples and never imports ``tire_env``: it runs on logged
data of a real tire as well.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from typing import Any, Literal, NamedTuple

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from estimators.kf_kernel import kf_step, kf_step_batch

__all__ = [
    "GRAVITY",
    "MU_JERK_PSD",
    "BatchKF",
    "BatchKFStep",
    "ContinuousModel",
    "KFStep",
    "MEASUREMENT_NAMES",
    "STATE_NAMES",
    "KalmanParams",
    "NumpyKF",
    "SteadyStateGain",
    "SteadyStateKF",
    "WindowResult",
    "accel_input_column",
    "continuous_model",
    "discretize",
    "discretize_van_loan",
    "encoder_omega_noise_std",
    "initial_covariance",
    "initial_state",
    "mean_nis_band",
    "measurement_model",
    "nis",
    "process_offset",
    "steady_state_gain",
]

FloatArray = NDArray[np.float64]

_add_reduce = np.add.reduce  # np.sum's kernel without its dispatch

GRAVITY = 9.80665
"""Standard gravity [m/s^2], used only to scale default noises with the wheel load."""

MU_JERK_PSD = 5.0e4
"""Default PSD of d²μ/dt² [1/s^3]; ``jerk_psd = (m g)² · MU_JERK_PSD`` unless given.

Tuned on the synthetic ABS stop of ``tests/test_kalman.py`` (car corner, 25 → 3 m/s on
μ = 0.9; clipped linear tire with a 0.15 m relaxation length; 20 ms brake lag; build/dump
cycles at ≈19 Hz; default sensor noises at 1 kHz) so that the mean NIS lies in its 95 %
chi-square band (2.01–2.03 for 2 measurements, band [1.93, 2.07]). The right value depends
on how violently the force moves: on the same rule, relaxation 0.1 m gives mean NIS 2.3,
0.3 m gives 1.7, μ = 0.5 gives 1.6 (a conservative filter). The force RMSE is flat near
this value (16–18 N for 2e4–1e5), because a_x measures Fx to m·σ_a ≈ 19 N per sample.
"""

N_STATE = 4
"""Length of the state [v, ω, Fx, Ḟx]."""

STATE_NAMES = ("v", "omega", "fx", "fx_rate")
"""Names of the state components, in order."""
MEASUREMENT_NAMES = ("accel", "omega", "gnss_speed")
"""Names of the measurement rows, in order (the ``used`` flags follow it)."""


def encoder_omega_noise_std(counts_per_rev: int, dt: float) -> float:
    """Std of ω from an incremental encoder differentiated over one sample [rad/s].

    Angle quantization q = 2π/N is uniform (variance q²/12) and independent at the two
    ends of the difference, so σ_ω = √(2/12)·q/dt. This is the mean over speeds: at a
    fixed fractional count increment δ per sample the variance is δ(1 − δ)q², and the
    errors of successive samples are negatively correlated; the filter treats them as
    white.

    Args:
        counts_per_rev: Encoder counts per revolution N (after any quadrature decoding).
        dt: Sample interval [s].

    Returns:
        σ_ω [rad/s].
    """
    if counts_per_rev < 1:
        raise ValueError(f"counts_per_rev={counts_per_rev!r} must be >= 1")
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt={dt!r} must be finite and > 0 [s]")
    return math.sqrt(2.0 / 12.0) * 2.0 * math.pi / (counts_per_rev * dt)


def _check_real(name: str, value: object, *, low: float, low_open: bool) -> None:
    """Raise ValueError naming ``name`` unless ``value`` is a finite real in range."""
    allowed = f"{'>' if low_open else '>='} {low:g}" if math.isfinite(low) else "finite"
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name}={value!r} must be a real number {allowed}")
    v = float(value)
    if not math.isfinite(v) or v < low or (low_open and v == low):
        raise ValueError(f"{name}={value!r} is out of range: must be finite and {allowed}")


_OMEGA_NOISE_STD = encoder_omega_noise_std(16384, 1e-3)


@dataclass(frozen=True)
class KalmanParams:
    """Parameters of the speed / friction-force Kalman filter.

    Noise defaults derive from sensor models (override them with the noise of your
    sensors; the env's pipeline passes the simulated sensors' values):

    * ``accel_noise_std`` 0.05 m/s²: a MEMS chassis accelerometer of ≈230 µg/√Hz read
      over the 500 Hz Nyquist band of 1 kHz sampling (0.05 / (g √500)).
    * ``omega_noise_std`` ≈0.157 rad/s: a 14-bit (16384-count) encoder differentiated at
      1 kHz, :func:`encoder_omega_noise_std` (16384, 1e-3) — the paper's "accurate encoder".
    * ``gnss_noise_std`` 0.05 m/s: a GNSS Doppler speed (VBOX-class receivers: 0.03 m/s).
    * ``jerk_psd``: ``(m g)² · MU_JERK_PSD`` if not given, i.e. a μ whose second
      derivative is white with PSD 5e4 s⁻³ (tuned on ABS-like braking, see MU_JERK_PSD).
    * ``v_model_psd`` 1e-4 m²/s³: unmodelled body accelerations (grade, aero, pitch),
      ≈0.01 m/s² RMS per √Hz.
    * ``omega_model_psd`` 1e-2 rad²/s³: unmodelled wheel torque; for a torque sensor with
      white noise σ_τ at step dt use σ_τ²·dt/J² (σ_τ ≈ 3.8 N m for J = 1.2 at 1 kHz).

    Measurement noise R = diag(accel_noise_std², omega_noise_std², gnss_noise_std²);
    continuous process noise Q_c = diag(v_model_psd, omega_model_psd, 0, jerk_psd).

    Attributes:
        mass: The wheel's share of the vehicle mass, the paper's m_b [kg].
        radius: Effective rolling radius R_w [m].
        inertia: Spin inertia J_w of the wheel [kg m^2].
        dt: Sensor sample interval [s]; inputs are held constant over it.
        resistive_force: Known resistive force on the body F_res (e.g. aero drag);
            positive opposes forward motion [N]. Rolling resistance is not one: it is a
            moment on the wheel (``resistive_torque``).
        resistive_torque: Known resistive torque on the wheel T_res, positive opposes
            forward rolling [N m], e.g. the rolling-resistance moment f_r·Fz·R (the
            estimator pipeline passes the rolling-dependent one as part of the ω row's
            torque input, τ − M_rr, per sample).
        accel_noise_std: Chassis accelerometer white noise [m/s^2].
        omega_noise_std: Wheel speed white noise [rad/s].
        gnss_noise_std: GNSS speed white noise [m/s].
        jerk_psd: PSD of d²Fx/dt² [N^2/s^3]; ``None`` means (mass·g)²·MU_JERK_PSD and is
            resolved on construction (the attribute is then always a float).
        v_model_psd: PSD of the white model-error acceleration on v̇ [m^2/s^3].
        omega_model_psd: PSD of the white model-error acceleration on ω̇ [rad^2/s^3].
        omega_lag: The wheel-speed sample is ω at t − omega_lag [s] (an encoder's M/T
            speed over one sample is the mean over it: lag ≈ dt/2). The ω row of H then
            carries R·lag/J on Fx, and the caller adds lag·τ/J to each ω sample.
        accel_input: The vehicle form (module docstring): a_x drives v̇ as a known input
            (the vehicle's acceleration, to which other wheels contribute) instead of
            measuring this wheel's Fx/m; ``resistive_force`` is then not used.
    """

    mass: float
    radius: float
    inertia: float
    dt: float = 1e-3
    resistive_force: float = 0.0
    resistive_torque: float = 0.0
    accel_noise_std: float = 0.05
    omega_noise_std: float = _OMEGA_NOISE_STD
    gnss_noise_std: float = 0.05
    jerk_psd: float | None = None
    v_model_psd: float = 1e-4
    omega_model_psd: float = 1e-2
    omega_lag: float = 0.0
    accel_input: bool = False

    def __post_init__(self) -> None:
        positive = ("mass", "radius", "inertia", "dt",
                    "accel_noise_std", "omega_noise_std", "gnss_noise_std")
        non_negative = ("v_model_psd", "omega_model_psd", "omega_lag")
        finite = ("resistive_force", "resistive_torque")
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "jerk_psd":
                if value is not None:
                    _check_real("jerk_psd", value, low=0.0, low_open=True)
            elif f.name in positive:
                _check_real(f.name, value, low=0.0, low_open=True)
            elif f.name in non_negative:
                _check_real(f.name, value, low=0.0, low_open=False)
            elif f.name in finite:
                _check_real(f.name, value, low=-math.inf, low_open=False)
            elif f.name == "accel_input" and not isinstance(value, bool):
                raise ValueError(f"accel_input={value!r} must be True or False")
        if self.jerk_psd is None:
            object.__setattr__(self, "jerk_psd", (self.mass * GRAVITY) ** 2 * MU_JERK_PSD)

    @property
    def q_jerk(self) -> float:
        """Resolved ``jerk_psd`` [N^2/s^3]."""
        assert self.jerk_psd is not None  # resolved in __post_init__
        return float(self.jerk_psd)


# --------------------------------------------------------------------------- model


class ContinuousModel(NamedTuple):
    """ẋ = A x + B τ + c + w,  E[w wᵀ] = Q_c δ(t)."""

    A: FloatArray  # (4, 4)
    B: FloatArray  # (4, 1), input τ [N m]
    c: FloatArray  # (4,), known constant drift from F_res and T_res
    Qc: FloatArray  # (4, 4), spectral density of w


def continuous_model(params: KalmanParams) -> ContinuousModel:
    """Continuous-time matrices of the single-wheel model, in this project's signs.

    Args:
        params: Filter parameters.

    Returns:
        ``ContinuousModel(A, B, c, Qc)``.
    """
    m, r, j = params.mass, params.radius, params.inertia
    # Sign map to the paper — the one place it is done. The paper's braking force is
    # F_x(paper) = −Fx (ours: on the vehicle, positive forward, Fx < 0 when braking).
    #   eq. (8)  u̇ = −F_x/m_b              →  v̇ = +Fx/m               A[0, 2] = +1/m
    #   eq. (12) H row (0, 0, −1/m_b, 0)     →  a_x = +Fx/m             H[0, 2] = +1/m
    #   eq. (9)  ω̇ = −R_w F_x/J_w + τ/J_w    →  mapped literally this is ω̇ = (τ + R Fx)/J,
    #     i.e. the contact force would slow the body and the wheel together. The free body
    #     (the paper's Fig. 10, acceleration mode, where F_x is forward) and docs/physics.md
    #     give J ω̇ = τ − R Fx for both modes; we use that:     A[1, 2] = −R/J
    #   eqs. (10)–(11) random walk: d(Fx)/dt = Ḟx, d(Ḟx)/dt = w_j    A[2, 3] = 1
    #   eq. (12) B = (0, 1/J_w, 0, 0)ᵀ, τ = τ_drive − τ_brake: unchanged.
    A = np.zeros((N_STATE, N_STATE))
    A[1, 2] = -r / j
    A[2, 3] = 1.0
    B = np.zeros((N_STATE, 1))
    B[1, 0] = 1.0 / j
    if params.accel_input:
        # vehicle form: v̇ = a_x (an input, see accel_input_column), its white noise held
        # over a sample integrates to σ_a² dt² per sample, i.e. PSD σ_a²·dt
        c = np.array([0.0, -params.resistive_torque / j, 0.0, 0.0])
        q_v = params.v_model_psd + params.accel_noise_std**2 * params.dt
    else:
        A[0, 2] = 1.0 / m
        c = np.array([-params.resistive_force / m, -params.resistive_torque / j, 0.0, 0.0])
        q_v = params.v_model_psd
    Qc = np.diag([q_v, params.omega_model_psd, 0.0, params.q_jerk])
    return ContinuousModel(A, B, c, Qc)


def accel_input_column(params: KalmanParams) -> FloatArray:
    """Discrete input column (4,) of a_x in the vehicle form, ``[dt, 0, 0, 0]``
    (A times it is 0, so the zero-order hold is exact); zeros in the paper's form."""
    return np.array([params.dt if params.accel_input else 0.0, 0.0, 0.0, 0.0])


def discretize(params: KalmanParams) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Exact zero-order-hold discretization (F, B, Q) of :func:`continuous_model`.

    A is nilpotent (A³ = 0), so ``F = e^{A dt} = I + A dt + A² dt²/2`` exactly; the input
    columns of B lie in the null space of A (A·B = 0), so ``B_d = ∫₀^dt e^{As} B ds = B dt``;
    and with e^{As} = I + A s + A² s²/2 the process noise integral is the polynomial::

        Q = ∫₀^dt e^{As} Q_c e^{Aᵀs} ds
          = Q_c dt + (A Q_c + Q_c Aᵀ) dt²/2 + (A Q_c Aᵀ + (A² Q_c + Q_c A²ᵀ)/2) dt³/3
            + (A Q_c A²ᵀ + A² Q_c Aᵀ) dt⁴/8 + A² Q_c A²ᵀ dt⁵/20

    (tested equal to :func:`discretize_van_loan`). The known drift is in
    :func:`process_offset`: x_k = F x_{k−1} + B τ_k + c + w_k, where τ_k is the torque held
    over (t_{k−1}, t_k].

    Args:
        params: Filter parameters.

    Returns:
        F (4, 4), B (4, 1), Q (4, 4).
    """
    A, B, _, Qc = continuous_model(params)
    dt = params.dt
    A2 = A @ A
    F = np.eye(N_STATE) + A * dt + A2 * (dt * dt / 2.0)
    AQ = A @ Qc
    A2Q = A2 @ Qc
    Q = (Qc * dt
         + (AQ + AQ.T) * (dt**2 / 2.0)
         + (AQ @ A.T + (A2Q + A2Q.T) / 2.0) * (dt**3 / 3.0)
         + (AQ @ A2.T + A2Q @ A.T) * (dt**4 / 8.0)
         + (A2Q @ A2.T) * (dt**5 / 20.0))
    return F, B * dt, (Q + Q.T) / 2.0


def discretize_van_loan(params: KalmanParams) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(F, B, Q) by matrix exponentials (Van Loan 1978), the numerical cross-check.

    Args:
        params: Filter parameters.

    Returns:
        F (4, 4), B (4, 1), Q (4, 4).
    """
    A, B, _, Qc = continuous_model(params)
    n, dt = N_STATE, params.dt
    # Van Loan: expm([[−A, Qc], [0, Aᵀ]] dt) = [[·, F⁻¹ Q], [0, Fᵀ]]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = Qc
    M[n:, n:] = A.T
    E = scipy.linalg.expm(M * dt)
    F = E[n:, n:].T
    Q = F @ E[:n, n:]
    # B_d from expm([[A, B], [0, 0]] dt) = [[F, B_d], [0, I]]
    MB = np.zeros((n + 1, n + 1))
    MB[:n, :n] = A
    MB[:n, n:] = B
    Bd = scipy.linalg.expm(MB * dt)[:n, n:]
    return F, Bd, (Q + Q.T) / 2.0


def process_offset(params: KalmanParams) -> FloatArray:
    """Known per-step drift c (4,) of the discrete model from F_res and T_res.

    A·c_cont = 0, so ``c = ∫₀^dt e^{As} c_cont ds = c_cont dt`` exactly.
    """
    return continuous_model(params).c * params.dt


def measurement_model(
    params: KalmanParams, gnss: bool
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Measurement matrices: z = H x + offset + v, v ~ N(0, R).

    Rows: chassis acceleration a_x = (Fx − F_res)/m (eq. 12, our sign), wheel speed ω,
    and, if ``gnss``, GNSS speed v.

    Args:
        params: Filter parameters.
        gnss: Include the GNSS speed row.

    Returns:
        H (m, 4), R (m, m), offset (m,), with m = 3 if ``gnss`` else 2.
    """
    # A wheel speed read ``omega_lag`` late: ω(t − L) ≈ ω − L·ω̇ = ω + (R L/J)·Fx
    # − L(τ − T_res)/J; the caller adds L·τ/J to its ω sample, the rest is H and offset.
    lag_j = params.omega_lag / params.inertia
    # the vehicle form's a_x is an input, not a measurement: its row is zero and unused
    h_a = 0.0 if params.accel_input else 1.0 / params.mass
    H = np.array([[0.0, 0.0, h_a, 0.0],
                  [0.0, 1.0, params.radius * lag_j, 0.0],
                  [1.0, 0.0, 0.0, 0.0]])
    stds = np.array([params.accel_noise_std, params.omega_noise_std, params.gnss_noise_std])
    offset = np.array([0.0 if params.accel_input else -params.resistive_force / params.mass,
                       lag_j * params.resistive_torque, 0.0])
    m = 3 if gnss else 2
    return H[:m].copy(), np.diag(stds[:m] ** 2), offset[:m].copy()


def initial_state(
    omega0: float, radius: float, torque0: float = 0.0, *, resistive_torque: float = 0.0
) -> FloatArray:
    """Initial state from free rolling: v₀ = R ω₀, ω₀, Fx₀ from the torque balance, Ḟx₀ = 0.

    The torque balance of a wheel not accelerating (ω̇ = 0) gives Fx₀ = (τ₀ − T_res)/R;
    with τ₀ = 0 and no resistive torque this is Fx₀ = 0.

    Args:
        omega0: Measured wheel speed [rad/s].
        radius: Effective rolling radius [m].
        torque0: Net wheel torque at the start [N m].
        resistive_torque: Known resistive torque on the wheel [N m].

    Returns:
        x₀ (4,).
    """
    _check_real("omega0", omega0, low=-math.inf, low_open=False)
    _check_real("radius", radius, low=0.0, low_open=True)
    _check_real("torque0", torque0, low=-math.inf, low_open=False)
    return np.array([radius * omega0, omega0, (torque0 - resistive_torque) / radius, 0.0])


def initial_covariance(
    params: KalmanParams,
    v0: float,
    *,
    speed_rel_std: float = 0.02,
    speed_abs_std: float = 0.1,
    mu_std: float = 0.2,
    force_rise_time: float = 0.1,
) -> FloatArray:
    """Diagonal initial covariance P₀ for :func:`initial_state`.

    * σ_v = hypot(speed_rel_std·v₀, speed_abs_std): free-rolling slip and rolling-radius
      error (≈2 %) plus an absolute floor. Without GNSS the speed error never drops below
      it (v is unobservable).
    * σ_ω = omega_noise_std (ω₀ is one encoder sample).
    * σ_F = mu_std·m·g: the initial friction is unknown to Δμ ≈ 0.2.
    * σ_Ḟ = σ_F / force_rise_time.

    Args:
        params: Filter parameters.
        v0: Initial speed [m/s].
        speed_rel_std: Relative std of v₀.
        speed_abs_std: Absolute floor of the std of v₀ [m/s].
        mu_std: Std of the initial friction coefficient.
        force_rise_time: Time over which the force may swing by σ_F [s].

    Returns:
        P₀ (4, 4).
    """
    sigma_f = mu_std * params.mass * GRAVITY
    return np.diag([
        math.hypot(speed_rel_std * v0, speed_abs_std) ** 2,
        params.omega_noise_std**2,
        sigma_f**2,
        (sigma_f / force_rise_time) ** 2,
    ])


# --------------------------------------------------------------------------- helpers


def nis(innovation: ArrayLike, S: ArrayLike) -> FloatArray | float:
    """Normalized innovation squared ε = yᵀ S⁻¹ y; broadcasts over leading axes.

    Args:
        innovation: y (..., m); m = 0 gives 0.
        S: Innovation covariance (..., m, m).

    Returns:
        ε (...), a float for a single innovation.
    """
    y = np.asarray(innovation, dtype=float)
    S_ = np.asarray(S, dtype=float)
    if y.ndim == 2 and y.shape[-1] == 1 and S_.ndim == 2:  # filterpy column vector
        y = y[:, 0]
    if y.shape[-1] == 0:
        out = np.zeros(y.shape[:-1])
    else:
        out = np.sum(y * np.linalg.solve(S_, y[..., None])[..., 0], axis=-1)
    return float(out) if out.ndim == 0 else out


def mean_nis_band(n_samples: int, dof: int = 2, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided band for the mean of n independent NIS samples of ``dof`` measurements.

    n·mean(ε) ~ χ²(n·dof), so the band is ``chi2.ppf([α/2, 1 − α/2], n·dof) / n``.
    """
    from scipy.stats import chi2

    alpha = 1.0 - confidence
    lo, hi = chi2.ppf([alpha / 2.0, 1.0 - alpha / 2.0], n_samples * dof) / n_samples
    return float(lo), float(hi)


# --------------------------------------------------------------------------- input checks


def _scalar_input(name: str, value: object) -> float:
    """A scalar sample as float; None → NaN; a non-scalar raises ValueError naming it."""
    if value is None:
        return math.nan
    if isinstance(value, float):
        return value
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}={value!r} must be a real scalar") from None
    if arr.ndim != 0:
        raise ValueError(f"{name} must be a scalar sample, got shape {arr.shape}")
    return float(arr)


def _batch_input(name: str, value: object, n: int) -> FloatArray:
    """A (n,) float array; None → all NaN; other shapes raise ValueError naming it."""
    if value is None:
        return np.full(n, np.nan)
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real array of shape ({n},)") from None
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {arr.shape}")
    return arr


def _state_input(name: str, value: ArrayLike, shape: tuple[int, ...]) -> FloatArray:
    arr = np.array(value, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite, got {arr!r}")
    return arr


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class KFStep:
    """Result of one filter step.

    Attributes:
        x: Posterior state [v, ω, Fx, Ḟx] (4,).
        nis: Normalized innovation squared of this update (0 if nothing was measured).
        dof: Number of measurements used (degrees of freedom of ``nis``).
        used: Which of (accel, omega, gnss_speed) updated the state (3,) bool.
        valid: False if any given input was non-finite (it was skipped or, for the
            torque, replaced by the last good one) or the update was rejected.
            ``None`` inputs and a NaN GNSS sample mean "no sample", not invalid.
        torque_valid: False if the torque was non-finite and the last good one was used.
    """

    x: FloatArray
    nis: float
    dof: int
    used: NDArray[np.bool_]
    valid: bool
    torque_valid: bool

    @property
    def v(self) -> float:
        """Estimated body speed [m/s]."""
        return float(self.x[0])

    @property
    def omega(self) -> float:
        """Estimated wheel speed [rad/s]."""
        return float(self.x[1])

    @property
    def fx(self) -> float:
        """Estimated longitudinal force on the vehicle [N]."""
        return float(self.x[2])

    @property
    def fx_rate(self) -> float:
        """Estimated force rate [N/s]."""
        return float(self.x[3])


@dataclass(frozen=True)
class BatchKFStep:
    """Result of one batched step; fields as :class:`KFStep` with a leading axis N."""

    x: FloatArray  # (N, 4)
    nis: FloatArray  # (N,)
    dof: NDArray[np.int_]  # (N,)
    used: NDArray[np.bool_]  # (N, 3)
    valid: NDArray[np.bool_]  # (N,)
    torque_valid: NDArray[np.bool_]  # (N,)


# --------------------------------------------------------------------------- the filter


def _initial(
    params: KalmanParams, v0: float | None, omega0: float, torque0: float, P0: ArrayLike | None
) -> tuple[FloatArray, FloatArray]:
    x0 = initial_state(omega0, params.radius, torque0, resistive_torque=params.resistive_torque)
    if v0 is not None:
        _check_real("v0", v0, low=-math.inf, low_open=False)
        x0[0] = float(v0)
    P = initial_covariance(params, float(x0[0])) if P0 is None else _state_input(
        "P0", P0, (N_STATE, N_STATE))
    return x0, P


def _augmented_B(params: KalmanParams) -> tuple[FloatArray, FloatArray, FloatArray]:
    """F, [B | c], Q: the known drift c rides on a constant second input u₂ = 1; the
    vehicle form appends the a_x column, u₃ = a_x."""
    F, B, Q = discretize(params)
    cols = [B, process_offset(params)[:, None]]
    if params.accel_input:
        cols.append(accel_input_column(params)[:, None])
    return F, np.hstack(cols), Q


class _FilterBase:
    """Shared input handling of the single-env forms."""

    params: KalmanParams
    _last_torque: float

    def __init__(self, params: KalmanParams, torque0: float) -> None:
        self.params = params
        self._F, self._B, self._Q = _augmented_B(params)
        H, R, self._offset = measurement_model(params, gnss=True)
        self._H, self._R = H, R
        # (rows, H[rows], R[rows, rows], used) for each of the 8 patterns of present rows
        self._subsets = []
        for bits in range(8):
            rows = np.array([i for i in range(3) if bits >> i & 1], dtype=np.intp)
            self._subsets.append((rows, H[rows], R[np.ix_(rows, rows)],
                                  np.array([bits >> i & 1 for i in range(3)], dtype=bool)))
        self._last_torque = float(torque0)
        self._torque_before = self._last_torque
        self._last_accel = self._accel_before = 0.0

    def _reject(self) -> None:
        """Forget the torque (and a_x input) of a step whose result was rejected."""
        self._last_torque = self._torque_before
        self._last_accel = self._accel_before

    def _inputs(
        self, torque: object, accel: object, omega: object, gnss_speed: object
    ) -> tuple[FloatArray, FloatArray, int, bool, bool]:
        """u (2,) (vehicle form: (3,)), z − offset (3,), present-row bit pattern, valid,
        torque_valid."""
        tau = _scalar_input("torque", torque)
        a = _scalar_input("accel", accel)
        w = _scalar_input("omega", omega)
        g = _scalar_input("gnss_speed", gnss_speed)
        torque_valid = math.isfinite(tau)
        self._torque_before = self._last_torque
        if torque_valid:
            self._last_torque = tau
        ok_a, ok_w, ok_g = math.isfinite(a), math.isfinite(w), math.isfinite(g)
        # None, and a NaN GNSS sample, mean "no sample"; any other non-finite value is invalid
        valid = (torque_valid and (ok_a or accel is None) and (ok_w or omega is None)
                 and (ok_g or math.isnan(g)))
        o = self._offset
        if self.params.accel_input:
            # a_x is an input: a missing sample holds the last good one, like the torque
            self._accel_before = self._last_accel
            if ok_a:
                self._last_accel = a
            bits = ok_w << 1 | ok_g << 2
            z = np.array([0.0, w - o[1], g - o[2]])
            return (np.array([self._last_torque, 1.0, self._last_accel]), z, bits, valid,
                    torque_valid)
        bits = ok_a | ok_w << 1 | ok_g << 2
        z = np.array([a - o[0], w - o[1], g - o[2]])
        return np.array([self._last_torque, 1.0]), z, bits, valid, torque_valid




class NumpyKF(_FilterBase):
    """The speed and friction filter, one wheel, sample by sample (the compiled kernel
    :func:`~estimators.kf_kernel.kf_step`; the name is historical).

    ``step`` predicts with the torque, then updates with the measurements present
    (None or NaN entries are skipped; with none, it only predicts). Agrees with filterpy
    to round-off (tested to 1e-9 over long runs with dropouts and GNSS samples). See the
    module docstring for the observability of v without GNSS.

    Args:
        params: Filter parameters.
        v0: Initial speed [m/s]; ``None`` means free rolling R·ω₀.
        omega0: Initial wheel speed [rad/s].
        torque0: Initial net torque [N m]; also the fallback for a NaN first torque.
        P0: Initial covariance (4, 4); default :func:`initial_covariance`.
    """

    def __init__(
        self,
        params: KalmanParams,
        v0: float | None,
        omega0: float,
        *,
        torque0: float = 0.0,
        P0: ArrayLike | None = None,
    ) -> None:
        super().__init__(params, torque0)
        self._r = np.ascontiguousarray(np.diag(self._R))
        x, P = _initial(params, v0, omega0, torque0, P0)
        self._x, self._P = np.ascontiguousarray(x), np.ascontiguousarray(P)

    @property
    def x(self) -> FloatArray:
        """Current state estimate (4,); assignable (e.g. a known input applied outside)."""
        return self._x.copy()

    @x.setter
    def x(self, value: ArrayLike) -> None:
        self._x = np.ascontiguousarray(_state_input("x", value, (N_STATE,)))

    @property
    def P(self) -> FloatArray:
        """Current covariance (4, 4)."""
        return self._P.copy()

    def step(
        self,
        torque: float | None,
        accel: float | None,
        omega: float | None,
        gnss_speed: float | None = None,
    ) -> KFStep:
        """Advance one sample: predict with τ over the interval, update with z at its end.

        Args:
            torque: Net wheel torque τ held over the interval [N m].
            accel: Chassis longitudinal acceleration a_x [m/s^2].
            omega: Wheel speed ω [rad/s].
            gnss_speed: GNSS speed [m/s], or None/NaN when there is no sample.

        Returns:
            The posterior and the update's NIS and flags.
        """
        u, z, bits, valid, torque_valid = self._inputs(torque, accel, omega, gnss_speed)
        rows, _, _, used = self._subsets[bits]
        eps = kf_step(self._x, self._P, self._F, self._B, u, self._Q, self._H, self._r, z,
                      used)
        if eps < 0.0:  # NaN/inf anywhere (or absurd size): rejected, the state held
            self._reject()
            valid, used, rows, eps = False, np.zeros(3, dtype=bool), rows[:0], 0.0
        return KFStep(self._x.copy(), float(eps), int(rows.size), used, valid, torque_valid)


# --------------------------------------------------------------------------- batched


def _as_param_list(params: KalmanParams | Sequence[KalmanParams]) -> list[KalmanParams] | None:
    """None for one shared KalmanParams, else the per-env list (validated)."""
    if isinstance(params, KalmanParams):
        return None
    plist = list(params)
    if not plist:
        raise ValueError("params must be a KalmanParams or a non-empty sequence of them")
    for i, p in enumerate(plist):
        if not isinstance(p, KalmanParams):
            raise ValueError(f"params[{i}]={p!r} is not a KalmanParams")
    return plist


def _stack_per_env(
    plist: list[KalmanParams], build: Callable[[KalmanParams], Sequence[FloatArray]]
) -> list[FloatArray]:
    """Stack the arrays ``build(p)`` over envs, computing each distinct params once."""
    cache: dict[KalmanParams, tuple[FloatArray, ...]] = {}
    rows = [cache.setdefault(p, tuple(build(p))) for p in plist]
    return [np.stack(col) for col in zip(*rows, strict=True)]


def _batch_model(params: KalmanParams) -> tuple[FloatArray, ...]:
    F, B, Q = _augmented_B(params)
    H, R, offset = measurement_model(params, gnss=True)
    return F, B, Q, H, np.diag(R).copy(), offset


class BatchKF:
    """N independent filters advanced together (x (N, 4), P (N, 4, 4)).

    The same kernel as :class:`NumpyKF` for each env
    (:func:`~estimators.kf_kernel.kf_step_batch`). Parameters are shared (one
    :class:`KalmanParams`) or per env (a sequence of N). Missing measurements are per env:
    a NaN entry skips that row for that env only.

    Args:
        params: One KalmanParams for all envs, or a sequence of N.
        v0: Initial speeds (N,), or None for free rolling R·ω₀.
        omega0: Initial wheel speeds (N,).
        torque0: Initial net torques, scalar or (N,).
        P0: Initial covariance (4, 4) or (N, 4, 4); default :func:`initial_covariance`.
    """

    def __init__(
        self,
        params: KalmanParams | Sequence[KalmanParams],
        v0: ArrayLike | None,
        omega0: ArrayLike,
        *,
        torque0: ArrayLike = 0.0,
        P0: ArrayLike | None = None,
    ) -> None:
        omega = np.atleast_1d(np.asarray(omega0, dtype=float))
        if omega.ndim != 1 or omega.size == 0:
            raise ValueError(f"omega0 must be a non-empty 1-D array, got shape {omega.shape}")
        self.n = n = omega.size
        plist = _as_param_list(params)
        if plist is not None and len(plist) != n:
            raise ValueError(f"params has {len(plist)} entries but omega0 has {n}")
        self._plist = plist
        if any(p.accel_input for p in (plist or [params])):  # type: ignore[union-attr]
            raise ValueError("BatchKF runs the paper's form only (accel_input=False); use "
                             "NumpyKF or SteadyStateKF for the vehicle form")
        if plist is None:
            assert isinstance(params, KalmanParams)
            self._shared = params
            self._F, self._B, self._Q, self._H, self._r, self._offset = _batch_model(params)
        else:
            self._shared = plist[0]
            (self._F, self._B, self._Q, self._H, self._r,
             self._offset) = _stack_per_env(plist, _batch_model)
        self._last_torque = np.zeros(n)
        self._x = np.zeros((n, N_STATE))
        self._P = np.zeros((n, N_STATE, N_STATE))
        self.reset(np.ones(n, dtype=bool), v0, omega, torque0=torque0, P0=P0)

    @property
    def x(self) -> FloatArray:
        """States (N, 4) (a copy)."""
        return self._x.copy()

    @property
    def P(self) -> FloatArray:
        """Covariances (N, 4, 4) (a copy)."""
        return self._P.copy()

    def reset(
        self,
        index: ArrayLike,
        v0: ArrayLike | None,
        omega0: ArrayLike,
        *,
        torque0: ArrayLike = 0.0,
        P0: ArrayLike | None = None,
    ) -> None:
        """Re-initialise the envs selected by ``index`` (bool mask (N,) or integer indices).

        Args:
            index: Which envs to reset.
            v0: Their initial speeds, or None for free rolling.
            omega0: Their initial wheel speeds.
            torque0: Their initial torques.
            P0: Their initial covariance(s); default :func:`initial_covariance`.
        """
        idx = np.arange(self.n)[np.asarray(index)]
        k = idx.size
        omega = np.broadcast_to(np.asarray(omega0, dtype=float), (k,))
        tau = np.broadcast_to(np.asarray(torque0, dtype=float), (k,))
        v = None if v0 is None else np.broadcast_to(np.asarray(v0, dtype=float), (k,))
        P0_ = None if P0 is None else np.broadcast_to(np.asarray(P0, dtype=float),
                                                      (k, N_STATE, N_STATE))
        for j, i in enumerate(idx):
            p = self._shared if self._plist is None else self._plist[i]
            x0, P = _initial(p, None if v is None else float(v[j]), float(omega[j]),
                             float(tau[j]), None if P0_ is None else P0_[j])
            self._x[i], self._P[i] = x0, P
            self._last_torque[i] = tau[j]

    def step(
        self,
        torques: ArrayLike,
        accels: ArrayLike,
        omegas: ArrayLike,
        gnss_speeds: ArrayLike | None = None,
    ) -> BatchKFStep:
        """Advance all envs one sample.

        Args:
            torques: Net wheel torques (N,) [N m]; NaN → the env's last good torque.
            accels: Chassis accelerations (N,) [m/s^2]; NaN skips the row for that env.
            omegas: Wheel speeds (N,) [rad/s]; NaN skips.
            gnss_speeds: GNSS speeds (N,) [m/s] with NaN where there is no sample, or None.

        Returns:
            Posterior states and per-env NIS and flags.
        """
        n = self.n
        tau = _batch_input("torques", torques, n)
        z = np.stack([_batch_input("accels", accels, n), _batch_input("omegas", omegas, n),
                      _batch_input("gnss_speeds", gnss_speeds, n)], axis=-1)
        torque_valid = np.isfinite(tau)
        torque_before = self._last_torque
        self._last_torque = np.where(torque_valid, tau, self._last_torque)
        used = np.isfinite(z)
        invalid_given = ~used & ~np.isnan(z)  # ±inf anywhere
        invalid_given[:, :2] |= np.isnan(z[:, :2])  # NaN accel / omega is invalid
        valid = torque_valid & ~invalid_given.any(axis=-1)

        u = np.stack([self._last_torque, np.ones(n)], axis=-1)
        z_eff = np.where(used, np.where(used, z, 0.0) - self._offset, 0.0)
        eps = np.empty(n)
        kf_step_batch(self._x, self._P, *self._kernel_model(), u, z_eff, used, eps)
        good = eps >= 0.0
        if not good.all():  # some env is non-finite: the kernel kept its old state
            self._last_torque[~good] = torque_before[~good]
            valid = valid & good
            used = used & good[:, None]
            eps = np.where(good, eps, 0.0)
        return BatchKFStep(self._x.copy(), eps, used.sum(axis=-1), used, valid, torque_valid)

    def _kernel_model(self) -> tuple[FloatArray, ...]:
        """F, B, Q, H, r with a leading axis of N (per-env) or 1 (shared) for the kernel."""
        arrays = (self._F, self._B, self._Q, self._H, self._r)
        if self._plist is None:
            return tuple(np.ascontiguousarray(a[None]) for a in arrays)
        return arrays


# --------------------------------------------------------------------------- steady state


class SteadyStateGain(NamedTuple):
    """Steady-state gain of the [a_x, ω] filter (vehicle form: [ω])."""

    K: FloatArray  # (4, 2); vehicle form (4, 1)
    S: FloatArray  # (2, 2) innovation covariance; vehicle form (1, 1)
    iterations: int  # Riccati iterations used (0 for the DARE solution)


def steady_state_gain(
    params: KalmanParams,
    method: Literal["dare", "iterate"] = "dare",
    *,
    tol: float = 1e-14,
    max_iter: int = 1_000_000,
) -> SteadyStateGain:
    """Constant gain K of the filter with measurements [a_x, ω] (no GNSS); in the vehicle
    form (``accel_input``) with ω alone (v is then decoupled: K_v = 0).

    v is unobservable (module docstring), so the full 4-state DARE has no stabilizing
    solution and P[0, 0] grows forever — but K does converge, because K depends on P only
    through P H' and H has no v column. ``"dare"`` solves the DARE of the observable
    subsystem o = [ω, Fx, Ḟx] (scipy.linalg.solve_discrete_are), then the fixed point of
    the v–o cross-covariance p (1 × 3) of the prior: with F = [[1, f], [0, F_o]] and
    Q = [[·, q], [·, Q_o]], one step of the recursion gives
    ``p = (p (I − K_o H_o)ᵀ + f P_o⁺) F_oᵀ + q``, linear in p, solved directly; then
    ``K_v = p H_oᵀ S⁻¹``. ``"iterate"`` runs the Riccati recursion (Joseph form) from
    :func:`initial_covariance` until K changes by less than ``tol`` relative.

    Args:
        params: Filter parameters.
        method: ``"dare"`` or ``"iterate"``.
        tol: Relative convergence tolerance on K (``"iterate"``).
        max_iter: Iteration limit (``"iterate"``).

    Returns:
        ``SteadyStateGain(K, S, iterations)``.
    """
    F, _, Q = discretize(params)
    H, R, _ = _steady_measurements(params)
    nz = H.shape[0]
    if method == "iterate":
        P = np.ascontiguousarray(initial_covariance(params, 0.0))
        K_old = np.zeros((N_STATE, nz))
        # the filter's own step (the kernel) propagates P; x stays 0 without inputs
        H3, R3, _ = measurement_model(params, gnss=True)
        r3 = np.ascontiguousarray(np.diag(R3))
        used = np.array([not params.accel_input, True, False])
        x0, b0, u0, z0 = np.zeros(N_STATE), np.zeros((N_STATE, 1)), np.zeros(1), np.zeros(3)
        for it in range(1, max_iter + 1):
            Pp = F @ P @ F.T + Q
            S = H @ Pp @ H.T + R
            K = Pp @ H.T @ np.linalg.inv(S)
            kf_step(x0, P, F, b0, u0, Q, H3, r3, z0, used)
            if np.max(np.abs(K - K_old) / np.maximum(np.abs(K), 1e-300)) < tol:
                return SteadyStateGain(K, S, it)
            K_old = K
        raise RuntimeError(f"Riccati recursion did not converge in max_iter={max_iter} steps")
    if method != "dare":
        raise ValueError(f"method={method!r} must be 'dare' or 'iterate'")
    Fo, Ho, Qo = F[1:, 1:], H[:, 1:], Q[1:, 1:]
    Po = scipy.linalg.solve_discrete_are(Fo.T, Ho.T, Qo, R)  # prior covariance of o
    S = Ho @ Po @ Ho.T + R
    Ko = Po @ Ho.T @ np.linalg.inv(S)
    I_KH = np.eye(3) - Ko @ Ho
    Po_post = I_KH @ Po
    f, q = F[0, 1:], Q[0, 1:]
    # p (I − M) = f P_o⁺ F_oᵀ + q,  M = (I − K_o H_o)ᵀ F_oᵀ
    M = I_KH.T @ Fo.T
    p = np.linalg.solve((np.eye(3) - M).T, f @ Po_post @ Fo.T + q)
    Kv = p @ Ho.T @ np.linalg.inv(S)
    return SteadyStateGain(np.vstack([Kv, Ko]), (S + S.T) / 2.0, 0)


def _steady_measurements(params: KalmanParams) -> tuple[FloatArray, FloatArray, FloatArray]:
    """H, R, offset of the steady-state filter: [a_x, ω], or [ω] in the vehicle form."""
    H, R, offset = measurement_model(params, gnss=False)
    if params.accel_input:
        return H[1:], R[1:, 1:], offset[1:]
    return H, R, offset


class WindowResult(NamedTuple):
    """Result of :meth:`SteadyStateKF.run_window` (leading axis N if batched).

    Attributes:
        x: State after the last sample (4,) or (N, 4).
        states: Posterior after each sample (k, 4) or (N, k, 4), if requested.
        nis: NIS of each sample (k,) or (N, k), if requested.
        valid: Per-sample flag (k,) or (N, k): False where an input was non-finite.
        last_torque: Last good torque () or (N,), to pass as ``prev_torque`` next time.
    """

    x: FloatArray
    states: FloatArray | None
    nis: FloatArray | None
    valid: NDArray[np.bool_]
    last_torque: FloatArray


def _steady_model(params: KalmanParams, method: Literal["dare", "iterate"]) -> tuple[
        FloatArray, ...]:
    F, B, Q = discretize(params)
    H, _, offset = _steady_measurements(params)
    K, S, _ = steady_state_gain(params, method)
    Linv = np.linalg.inv(np.linalg.cholesky(S))
    return (F, B[:, 0], process_offset(params), H, offset, K, S, Linv,
            accel_input_column(params))


class SteadyStateKF:
    """Constant-gain filter with [a_x, ω]: k samples in one matrix-vector product.

    The model is linear time-invariant, so once P has converged (from
    :func:`initial_covariance` with the default noises, K is within 1e-6 of its limit
    after ≈300 samples and 1e-12 after ≈700, i.e. 0.7 s at 1 kHz) the filter is the linear
    recursion::

        x⁻_j = F x_{j−1} + B τ_j + c,   y_j = z_j − offset − H x⁻_j,   x_j = x⁻_j + K y_j
        ⇒ x_j = Ā x_{j−1} + B̄ τ_j + K z_j + d,   Ā = (I − K H) F,  B̄ = (I − K H) B,
          d = (I − K H) c − K offset

    and x_k = Ā^k x_0 + Σ_j Ā^{k−j} (B̄ τ_j + K z_j + d) = W_k [x_0; τ_1..k; a_1..k; ω_1..k]
    + g_k with W_k of size 4 × (4 + 3k), precomputed per window length k (cached).
    There is no GNSS row (its samples are sparse, so its gain is not stationary): use
    :class:`NumpyKF` / :class:`BatchKF` for GNSS aiding. Windows with a non-finite input
    take the per-sample path (:meth:`run_samples`), where a missing measurement zeroes its
    gain column — an approximation of the optimal filter, which would re-weigh the other
    row; torque NaN holds the last good torque. Ā has the eigenvalue 1 of the unobservable
    v: an error in v̂ is carried, not corrected. Used from the first sample instead of the
    full filter (test braking run): same force RMSE from the start, the force differs by
    < 0.01 N after 0.3 s, and v̂ by a constant ≈2 mm/s picked up in the first 20 ms.

    The vehicle form (``accel_input``) has the same window interface: a_x enters as the
    input x⁻ += b_a·a_x and the gain has the ω column only.

    Args:
        params: One KalmanParams, or a sequence of N (per-env gains; batch inputs only).
        method: How to compute K, see :func:`steady_state_gain`.
    """

    def __init__(
        self,
        params: KalmanParams | Sequence[KalmanParams],
        *,
        method: Literal["dare", "iterate"] = "dare",
    ) -> None:
        plist = _as_param_list(params)
        self.n: int | None = None if plist is None else len(plist)
        if plist is None:
            assert isinstance(params, KalmanParams)
            mats = _steady_model(params, method)
            self.vehicle_form = params.accel_input
        else:
            forms = {p.accel_input for p in plist}
            if len(forms) > 1:
                raise ValueError("params mix the paper's form and the vehicle form "
                                 "(accel_input); their gains differ in shape")
            self.vehicle_form = forms.pop()
            mats = _stack_per_env(plist, lambda p: _steady_model(p, method))
        (self._F, self._B, self._c, self._H, self._offset, self._K, self._S,
         self._Linv, self._b_a) = mats
        self._nz = 1 if self.vehicle_form else 2
        self._final: dict[int, tuple[FloatArray, FloatArray]] = {}
        self._all: dict[int, tuple[FloatArray, FloatArray, FloatArray, FloatArray]] = {}

    @property
    def K(self) -> FloatArray:
        """Steady-state gain (4, 2) or (N, 4, 2)."""
        return self._K.copy()

    @property
    def S(self) -> FloatArray:
        """Steady-state innovation covariance (2, 2) or (N, 2, 2)."""
        return self._S.copy()

    # -- precomputation

    def _build(self, k: int, keep_all: bool) -> None:
        F, B, c, H, o, K, Linv = (self._F, self._B, self._c, self._H, self._offset, self._K,
                                  self._Linv)
        vehicle, b_a = self.vehicle_form, self._b_a
        lead = F.shape[:-2]
        C = N_STATE + 3 * k
        M = np.zeros(lead + (N_STATE, C))
        M[..., :, :N_STATE] = np.eye(N_STATE)
        g = np.zeros(lead + (N_STATE,))
        Ms, gs, Ys, gys = [], [], [], []
        for i in range(k):
            # x⁻ = F x + B τ + c
            Mp = F @ M
            Mp[..., :, N_STATE + i] += B
            if vehicle:  # x⁻ += b_a a_x (the vehicle form's input)
                Mp[..., :, N_STATE + k + i] += b_a
            gp = (F @ g[..., None])[..., 0] + c
            # y = z − offset − H x⁻
            Y = -(H @ Mp)
            if vehicle:
                Y[..., 0, N_STATE + 2 * k + i] += 1.0
            else:
                Y[..., 0, N_STATE + k + i] += 1.0
                Y[..., 1, N_STATE + 2 * k + i] += 1.0
            gy = -o - (H @ gp[..., None])[..., 0]
            # x = x⁻ + K y
            M = Mp + K @ Y
            g = gp + (K @ gy[..., None])[..., 0]
            if keep_all:
                Ms.append(M)
                gs.append(g)
                Ys.append(Linv @ Y)
                gys.append((Linv @ gy[..., None])[..., 0])
        self._final[k] = (M, g)
        if keep_all:
            self._all[k] = (np.stack(Ms, axis=-3), np.stack(gs, axis=-2),
                            np.stack(Ys, axis=-3), np.stack(gys, axis=-2))

    def window_matrix(self, k: int) -> tuple[FloatArray, FloatArray]:
        """(W_k, g_k): x_k = W_k [x_0; τ_1..k; a_1..k; ω_1..k] + g_k (cached per k).

        Args:
            k: Window length (>= 1).

        Returns:
            W_k (4, 4 + 3k) (or (N, 4, 4 + 3k)), g_k (4,) (or (N, 4)).
        """
        if k < 1:
            raise ValueError(f"window length k={k} must be >= 1")
        if k not in self._final:
            self._build(k, keep_all=False)
        return self._final[k]

    # -- input handling

    def _inputs(
        self, x: ArrayLike, torques: ArrayLike, accels: ArrayLike, omegas: ArrayLike,
    ) -> tuple[bool, FloatArray, FloatArray, FloatArray, FloatArray]:
        """Validated (single, x (n, 4), τ (n, k), a (n, k), ω (n, k)); ValueError names the input."""
        x_ = np.asarray(x, dtype=float)
        single = x_.ndim == 1
        if x_.ndim not in (1, 2) or x_.shape[-1] != N_STATE:
            raise ValueError(f"x must have shape (4,) or (N, 4), got {x_.shape}")
        n = 1 if single else x_.shape[0]
        if self.n is not None and (single or n != self.n):
            raise ValueError(f"x must have shape ({self.n}, 4) for per-env params, "
                             f"got {x_.shape}")
        arrays = []
        for name, value in (("torques", torques), ("accels", accels), ("omegas", omegas)):
            a = np.asarray(value, dtype=float)
            if a.ndim != (1 if single else 2) or (not single and a.shape[0] != n):
                shape = "(k,)" if single else f"({n}, k)"
                raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
            if a.shape[-1] == 0:
                raise ValueError(f"{name} is empty: a window needs at least one sample")
            arrays.append(a.reshape(n, -1))
        T, A, W = arrays
        if not T.shape[1] == A.shape[1] == W.shape[1]:
            raise ValueError("torques, accels and omegas must have the same length, got "
                             f"{T.shape[1]}, {A.shape[1]}, {W.shape[1]}")
        return single, x_.reshape(n, N_STATE), T, A, W

    @staticmethod
    def _prev(prev_torque: ArrayLike, n: int) -> FloatArray:
        prev = np.broadcast_to(np.asarray(prev_torque, dtype=float), (n,)).copy()
        prev[~np.isfinite(prev)] = 0.0
        return prev

    # -- the two paths

    def run_window(
        self,
        x: ArrayLike,
        torques: ArrayLike,
        accels: ArrayLike,
        omegas: ArrayLike,
        *,
        prev_torque: ArrayLike = 0.0,
        return_states: bool = False,
        return_nis: bool = False,
    ) -> WindowResult:
        """Advance k samples at once: x_k = W_k [x_0; τ; a; ω] + g_k.

        Single (x (4,), inputs (k,)) or batched (x (N, 4), inputs (N, k)). Envs whose window
        holds a non-finite input take :meth:`run_samples`; the result is never NaN.

        Args:
            x: State before the window.
            torques: Net wheel torques τ_j held over each sample interval [N m].
            accels: Chassis accelerations a_x at the end of each interval [m/s^2].
            omegas: Wheel speeds at the end of each interval [rad/s].
            prev_torque: Torque used if the first torque is non-finite [N m].
            return_states: Also return the state after every sample.
            return_nis: Also return the NIS of every sample.

        Returns:
            The :class:`WindowResult`.
        """
        if not (return_states or return_nis) and self.n is None:
            fast = self._window_one(x, torques, accels, omegas)
            if fast is not None:
                return fast
        single, x0, T, A, W = self._inputs(x, torques, accels, omegas)
        n, k = T.shape
        X = np.concatenate((x0, T, A, W), axis=1)
        clean = bool(np.isfinite(X).all())
        if clean:
            bad = None
            finite = np.ones((n, k), dtype=bool)
        else:
            if not np.isfinite(x0).all():
                raise ValueError("x must be finite")
            finite = np.isfinite(T) & np.isfinite(A) & np.isfinite(W)
            bad = ~finite.all(axis=1)
            X[bad] = 0.0
        Wk, gk = self._final[k] if k in self._final else self.window_matrix(k)
        if Wk.ndim == 2:
            x_new = X @ Wk.T + gk
        else:
            x_new = (Wk @ X[..., None])[..., 0] + gk
        states = eps = None
        if return_states or return_nis:
            if k not in self._all:
                self._build(k, keep_all=True)
            Ms, gs, Ys, gys = self._all[k]
            nz = self._nz
            if Ms.ndim == 3:
                states = (X @ Ms.reshape(k * N_STATE, -1).T).reshape(n, k, N_STATE) + gs
                e = (X @ Ys.reshape(nz * k, -1).T).reshape(n, k, nz) + gys
            else:
                states = np.einsum("nkic,nc->nki", Ms, X) + gs
                e = np.einsum("nkic,nc->nki", Ys, X) + gys
            eps = np.sum(e * e, axis=-1)
        last = T[:, -1].copy()
        if bad is not None and bad.any():
            rows = np.flatnonzero(bad)
            sl = self._samples(False, x0[rows], T[rows], A[rows], W[rows],
                               self._prev(prev_torque, n)[rows], rows)
            x_new[rows] = sl.x
            if states is not None and sl.states is not None:
                states[rows] = sl.states
            if eps is not None and sl.nis is not None:
                eps[rows] = sl.nis
            last[rows] = sl.last_torque
        return self._finish(single, x0, x_new, states, eps, finite, last,
                            return_states, return_nis)

    def _window_one(self, x: ArrayLike, torques: Any, accels: Any, omegas: Any
                    ) -> WindowResult | None:
        """:meth:`run_window` of one filter on finite float64 inputs of one length (what
        the single env feeds it every control step) without the validation and the batch
        bookkeeping: the same matrix product on the same (1, 4 + 3k) row, so the same
        numbers. None for anything else (the general path then takes it)."""
        arrays = (x, torques, accels, omegas)
        if not all(type(a) is np.ndarray and a.ndim == 1 and a.dtype == np.float64
                   for a in arrays):
            return None
        k = torques.shape[0]
        if x.shape[0] != N_STATE or k == 0 or accels.shape[0] != k or omegas.shape[0] != k:
            return None
        X = np.concatenate(arrays)
        if not math.isfinite(float(_add_reduce(X))):  # a NaN or inf anywhere (or overflow)
            return None
        Wk, gk = self._final[k] if k in self._final else self.window_matrix(k)
        if Wk.ndim != 2:
            return None
        x_new = (X[None, :] @ Wk.T + gk)[0]
        if not math.isfinite(float(_add_reduce(x_new))):
            return None  # overflow from absurd finite inputs: the general path holds x
        return WindowResult(x_new, None, None, np.ones(k, dtype=bool), torques[k - 1])

    def run_samples(
        self,
        x: ArrayLike,
        torques: ArrayLike,
        accels: ArrayLike,
        omegas: ArrayLike,
        *,
        prev_torque: ArrayLike = 0.0,
    ) -> WindowResult:
        """The same steady-state filter, sample by sample (the reference for run_window).

        Handles non-finite inputs: a missing a_x or ω zeroes its gain column and its NIS
        term; a non-finite torque is replaced by the last good one (in the vehicle form
        a missing a_x input too, the window's first good one before any). Returns states
        and NIS of every sample.

        Args:
            x: State before the window (4,) or (N, 4).
            torques: (k,) or (N, k) [N m].
            accels: (k,) or (N, k) [m/s^2].
            omegas: (k,) or (N, k) [rad/s].
            prev_torque: Torque used if the first torque is non-finite [N m].

        Returns:
            The :class:`WindowResult` with states and NIS.
        """
        single, x0, T, A, W = self._inputs(x, torques, accels, omegas)
        if not np.isfinite(x0).all():
            raise ValueError("x must be finite")
        return self._samples(single, x0, T, A, W, self._prev(prev_torque, T.shape[0]),
                             slice(None))

    def _samples(
        self, single: bool, x0: FloatArray, T: FloatArray, A: FloatArray, W: FloatArray,
        last: FloatArray, sel: slice | NDArray[np.intp],
    ) -> WindowResult:
        """Per-sample recursion on validated (n, ·) inputs; ``sel`` picks per-env matrices."""
        n, k = T.shape
        batch = self._F.ndim == 3

        def pick(a: FloatArray) -> FloatArray:
            return a[sel] if batch else a

        F, B, c, H, o, K, S = (pick(a) for a in (self._F, self._B, self._c, self._H,
                                                   self._offset, self._K, self._S))
        xs = np.empty((n, k, N_STATE))
        eps = np.empty((n, k))
        finite = np.isfinite(T) & np.isfinite(A) & np.isfinite(W)
        xj = x0
        vehicle = self.vehicle_form
        eye2 = np.eye(self._nz)
        if vehicle:
            b_a = pick(self._b_a)
            ok = np.isfinite(A)
            a_last = np.where(ok.any(axis=1), A[np.arange(n), np.argmax(ok, axis=1)], 0.0)
        for j in range(k):
            last = np.where(np.isfinite(T[:, j]), T[:, j], last)
            # x⁻ = F x + B τ + c
            xp = (F @ xj[..., None])[..., 0] + B * last[:, None] + c
            if vehicle:
                a_last = np.where(np.isfinite(A[:, j]), A[:, j], a_last)
                xp = xp + b_a * a_last[:, None]
                z = W[:, j, None]
            else:
                z = np.stack([A[:, j], W[:, j]], axis=-1)
            mask = np.isfinite(z)
            # y = z − offset − H x⁻ (0 where missing)
            y = np.where(mask, np.where(mask, z, 0.0) - o - (H @ xp[..., None])[..., 0], 0.0)
            # x = x⁻ + K y
            xj = xp + (K @ y[..., None])[..., 0]
            both = mask[:, :, None] & mask[:, None, :]
            eps[:, j] = nis(y, np.where(both, S, eye2))
            xs[:, j] = xj
        return self._finish(single, x0, xj, xs, eps, finite, last, True, True)

    @staticmethod
    def _finish(
        single: bool, x0: FloatArray, x_new: FloatArray, states: FloatArray | None,
        eps: FloatArray | None, finite: NDArray[np.bool_], last: FloatArray,
        return_states: bool, return_nis: bool,
    ) -> WindowResult:
        if not np.isfinite(x_new).all():  # overflow from absurd finite inputs: keep the old state
            good = np.isfinite(x_new).all(axis=-1)
            x_new = np.where(good[:, None], x_new, x0)
            finite = finite & good[:, None]
            if states is not None:
                states = np.where(good[:, None, None] & np.isfinite(states), states,
                                  x0[:, None, :])
            if eps is not None:
                eps = np.where(good[:, None] & np.isfinite(eps), eps, 0.0)
        states = states if return_states else None
        eps = eps if return_nis else None
        last = np.asarray(last, dtype=float)
        if single:
            return WindowResult(x_new[0], None if states is None else states[0],
                                None if eps is None else eps[0], finite[0], last[0])
        return WindowResult(x_new, states, eps, finite, last)
