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
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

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


if TYPE_CHECKING:  # what __getattr__ below gives, for type checkers and linters
    from estimators.kalman_filters import BatchKF, NumpyKF
    from estimators.kalman_steady import (
        SteadyStateGain,
        SteadyStateKF,
        WindowResult,
        steady_state_gain,
    )

_FILTERS = frozenset({"BatchKF", "NumpyKF", "SteadyStateGain", "SteadyStateKF", "WindowResult",
                      "steady_state_gain"})


def __getattr__(name: str) -> Any:
    """The filters live in :mod:`estimators.kalman_filters` and
    :mod:`estimators.kalman_steady` (they build on this model); ``estimators.kalman.NumpyKF``
    and the others are found there when first asked for."""
    if name in _FILTERS:
        from estimators import kalman_filters, kalman_steady

        return getattr(kalman_filters if name in ("BatchKF", "NumpyKF") else kalman_steady,
                       name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
