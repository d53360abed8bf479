"""Tests of estimators/kalman.py: exact discretization, the five filter forms agreeing,
filter consistency on a synthetic braking truth, robustness and input validation.

The truth is generated here (no tire_env): a single wheel with a clipped linear tire
(Fx = C·κ clipped to ±μFz) relaxing with a relaxation length, a brake actuator with a
first-order lag and a rate limit, and a Bosch-style build/dump ABS rule, integrated with
RK4 at 5 kHz and sampled at 1 kHz with the filter's default sensor noises.
"""

from __future__ import annotations

import math
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from filterpy_reference import SpeedFrictionKF, make_filterpy_filter
from numpy.typing import NDArray

from estimators.kalman import (
    GRAVITY,
    BatchKF,
    KalmanParams,
    NumpyKF,
    SteadyStateKF,
    continuous_model,
    discretize,
    discretize_van_loan,
    encoder_omega_noise_std,
    initial_covariance,
    initial_state,
    mean_nis_band,
    measurement_model,
    nis,
    process_offset,
    steady_state_gain,
)

FloatArray = NDArray[np.float64]

# the passenger-car corner of the project's presets: m = 1500/4 kg, R = 0.31 m, J = 1.2
CAR = dict(mass=375.0, radius=0.31, inertia=1.2)
ROBOT = dict(mass=29.5 / 4, radius=0.127, inertia=0.01)
F_RES = 0.012 * CAR["mass"] * GRAVITY  # rolling-resistance drag f_r·Fz [N]


def car_params(**kw: float) -> KalmanParams:
    return KalmanParams(**{**CAR, "resistive_force": F_RES, **kw})


def assert_close_scaled(actual: FloatArray, desired: FloatArray, rtol: float) -> None:
    """|a − d| <= rtol·(|d| + scale of that state over the run), per state component."""
    actual, desired = np.asarray(actual), np.asarray(desired)
    assert actual.shape == desired.shape, (actual.shape, desired.shape)
    scale = np.max(np.abs(desired).reshape(-1, desired.shape[-1]), axis=0)
    err = np.abs(actual - desired) / (np.abs(desired) + scale)
    assert np.all(err <= rtol), f"max scaled error {err.max():.3g} > {rtol:g}"


# --------------------------------------------------------------------------- synthetic truth


def simulate_abs_stop(
    v0: float = 25.0, mu: float = 0.9, relax: float = 0.15, dt: float = 1e-3,
    substeps: int = 5, v_stop: float = 3.0,
) -> FloatArray:
    """ABS stop of the car corner; rows (τ over the interval, v, ω, Fx) at each sample end.

    Body m v̇ = Fx − F_res and wheel J ω̇ = τ − R Fx (the filter's own model); the tire
    force relaxes to the clipped linear force, dFx/dt = (v/σ)(C κ − Fx) with
    C = 20 Fz; the brake follows its command with a 20 ms lag and a 3e4 N m/s rate limit
    (the project's passenger-car brake) and the torque is held over each 1 ms sample;
    the rule dumps (300 N m) below κ = −0.10 and builds (2500 N m) above κ = −0.03.
    """
    m, r, j = CAR["mass"], CAR["radius"], CAR["inertia"]
    fz = m * GRAVITY
    c_k = 20.0 * fz
    t_lag, rate_max = 0.02, 3.0e4

    def deriv(v: float, w: float, f: float, tau: float) -> tuple[float, float, float]:
        kappa = (r * w - v) / max(v, 0.5)
        f_ss = min(max(c_k * kappa, -mu * fz), mu * fz)
        return (f - F_RES) / m, (tau - r * f) / j, max(v, 0.5) / relax * (f_ss - f)

    v, w, f = v0, v0 / r, 0.0
    h = dt / substeps
    brake = cmd = t = 0.0
    dumping = False
    rows = []
    while v > v_stop:
        kappa = (r * w - v) / v
        if t >= 0.2:
            if not dumping and kappa < -0.10:
                dumping = True
            elif dumping and kappa > -0.03:
                dumping = False
            cmd = 300.0 if dumping else 2500.0
        brake = max(brake + min(max((cmd - brake) / t_lag, -rate_max), rate_max) * dt, 0.0)
        tau = -brake
        for _ in range(substeps):  # RK4
            k1 = deriv(v, w, f, tau)
            k2 = deriv(v + h / 2 * k1[0], w + h / 2 * k1[1], f + h / 2 * k1[2], tau)
            k3 = deriv(v + h / 2 * k2[0], w + h / 2 * k2[1], f + h / 2 * k2[2], tau)
            k4 = deriv(v + h * k3[0], w + h * k3[1], f + h * k3[2], tau)
            v += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            w += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
            f += h / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
        t += dt
        rows.append((tau, v, w, f))
    return np.array(rows)


def measure(truth: FloatArray, params: KalmanParams, seed: int) -> tuple[FloatArray, ...]:
    """Chassis accelerometer and encoder samples with the filter's noise; ω₀ sample."""
    rng = np.random.default_rng(seed)
    n = len(truth)
    accel = (truth[:, 3] - params.resistive_force) / params.mass
    accel = accel + rng.normal(0.0, params.accel_noise_std, n)
    omega = truth[:, 2] + rng.normal(0.0, params.omega_noise_std, n)
    omega0 = CAR["radius"] ** -1 * 25.0 + rng.normal(0.0, params.omega_noise_std)
    return accel, omega, np.array(omega0)


@pytest.fixture(scope="module")
def truth() -> FloatArray:
    return simulate_abs_stop()


def random_inputs(
    n: int, seed: int, *, dropout: float = 0.05, gnss_every: int = 100
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Torque, accel, omega, GNSS samples with NaN dropouts, a few NaN torques and
    GNSS at 1/gnss_every of the samples."""
    rng = np.random.default_rng(seed)
    tau = -800.0 + 300.0 * np.sin(np.arange(n) * 0.01) + rng.normal(0.0, 50.0, n)
    accel = -6.0 + rng.normal(0.0, 0.3, n)
    omega = 80.0 - 0.02 * np.arange(n) + rng.normal(0.0, 0.2, n)
    gnss = np.full(n, np.nan)
    gnss[::gnss_every] = 25.0 - 0.006 * np.arange(n)[::gnss_every] + rng.normal(0, 0.05)
    accel[rng.random(n) < dropout] = np.nan
    omega[rng.random(n) < dropout] = np.nan
    tau[rng.random(n) < dropout / 5] = np.nan
    return tau, accel, omega, gnss


# --------------------------------------------------------------------------- model


@pytest.mark.parametrize("kw", [CAR, ROBOT, {**CAR, "dt": 1e-2}, {**ROBOT, "dt": 2e-4}])
def test_discretization_is_exact(kw: dict[str, float]) -> None:
    p = KalmanParams(**kw, resistive_force=3.0, resistive_torque=0.5)
    A, B, c, _ = continuous_model(p)
    assert np.array_equal(np.linalg.matrix_power(A, 3), np.zeros((4, 4)))  # nilpotent
    assert np.array_equal(A @ B, np.zeros((4, 1))) and np.array_equal(A @ c, np.zeros(4))
    F, Bd, Q = discretize(p)
    F_vl, Bd_vl, Q_vl = discretize_van_loan(p)
    np.testing.assert_allclose(F, scipy.linalg.expm(A * p.dt), rtol=0, atol=1e-12)
    np.testing.assert_allclose(Bd, Bd_vl, rtol=1e-12, atol=0)
    # Q closed form vs Van Loan, relative to each entry's size
    np.testing.assert_allclose(Q, Q_vl, rtol=1e-10, atol=1e-10 * np.abs(Q_vl).max() * 1e-6)
    assert np.all(np.linalg.eigvalsh(Q) > 0)
    # the drift: expm([[A, c], [0, 0]] dt) carries ∫e^{As} c ds in its last column
    Mc = np.zeros((5, 5))
    Mc[:4, :4], Mc[:4, 4] = A, c
    np.testing.assert_allclose(process_offset(p), scipy.linalg.expm(Mc * p.dt)[:4, 4],
                               rtol=1e-12)


def test_jerk_block_of_q_is_the_textbook_integrated_random_walk() -> None:
    p = KalmanParams(**CAR, v_model_psd=0.0, omega_model_psd=0.0, jerk_psd=2.0e9)
    _, _, Q = discretize(p)
    q, dt = 2.0e9, p.dt
    np.testing.assert_allclose(Q[2:, 2:], q * np.array([[dt**3 / 3, dt**2 / 2],
                                                        [dt**2 / 2, dt]]), rtol=1e-14)
    # v picks up the force noise through 1/m: Q_vv = q dt⁵ / (20 m²)
    assert Q[0, 0] == pytest.approx(q * dt**5 / (20 * p.mass**2), rel=1e-12)


def test_signs_follow_the_project_convention_and_map_the_paper() -> None:
    p = KalmanParams(**CAR)
    A, B, _, _ = continuous_model(p)
    H, R, offset = measurement_model(p, gnss=True)
    m, r, j = CAR["mass"], CAR["radius"], CAR["inertia"]
    # paper eq. (12), F_x(paper) = −Fx: A column of F_x, B, H
    A_paper_col = np.array([-1 / m, -r / j, 0, 0])
    assert A[0, 2] == -A_paper_col[0]  # eq. (8) mapped: braking Fx < 0 decelerates the body
    assert A[1, 2] == A_paper_col[1]  # eq. (9) kept in its free-body sign: −R Fx / J
    assert B[1, 0] == 1 / j and H[0, 2] == 1 / m and H[0, 2] == -(-1 / m)
    # braking force (Fx < 0): body decelerates, wheel is spun up by the road
    dx = A @ np.array([0, 0, -3000.0, 0])
    assert dx[0] < 0 and dx[1] > 0
    assert np.array_equal(H[1:], [[0, 1, 0, 0], [1, 0, 0, 0]])
    np.testing.assert_allclose(np.diag(R), [p.accel_noise_std**2, p.omega_noise_std**2,
                                            p.gnss_noise_std**2])
    H2, R2, o2 = measurement_model(p, gnss=False)
    assert H2.shape == (2, 4) and R2.shape == (2, 2) and o2.shape == (2,)
    assert offset[0] == 0.0
    assert measurement_model(car_params(), False)[2][0] == pytest.approx(-F_RES / m)


def test_encoder_noise_formula_matches_a_quantized_encoder() -> None:
    # For a fixed fractional count increment δ per sample the differenced quantization
    # error has variance δ(1 − δ) q²; a braking wheel sweeps δ over [0, 1) many times,
    # and the mean of δ(1 − δ) is 1/6, the formula's 2 · q²/12.
    counts, dt = 16384, 1e-3
    t = np.arange(3001) * dt
    theta = 80.0 * t - 0.5 * 23.3 * t**2  # 80 → 10 rad/s in 3 s
    q = 2 * np.pi / counts
    err = np.diff(np.floor(theta / q) * q) / dt - np.diff(theta) / dt
    assert np.std(err) == pytest.approx(encoder_omega_noise_std(counts, dt), rel=0.02)
    assert KalmanParams(**CAR).omega_noise_std == encoder_omega_noise_std(16384, 1e-3)


def test_default_jerk_psd_scales_with_the_wheel_load() -> None:
    car, robot = KalmanParams(**CAR), KalmanParams(**ROBOT)
    assert car.q_jerk / robot.q_jerk == pytest.approx((CAR["mass"] / ROBOT["mass"]) ** 2)
    assert KalmanParams(**CAR, jerk_psd=123.0).q_jerk == 123.0


def test_initial_state_is_free_rolling() -> None:
    x0 = initial_state(80.0, 0.31, torque0=62.0)
    np.testing.assert_allclose(x0, [0.31 * 80.0, 80.0, 62.0 / 0.31, 0.0])
    assert initial_state(80.0, 0.31)[2] == 0.0
    P0 = initial_covariance(KalmanParams(**CAR), 25.0)
    assert P0[0, 0] == pytest.approx(math.hypot(0.02 * 25.0, 0.1) ** 2)
    assert np.count_nonzero(P0 - np.diag(np.diag(P0))) == 0
    kf = make_filterpy_filter(KalmanParams(**CAR), None, 80.0)
    np.testing.assert_allclose(kf.x[:, 0], [0.31 * 80.0, 80.0, 0.0, 0.0])


def test_nis_helpers() -> None:
    assert nis([1.0, 2.0], np.diag([1.0, 4.0])) == pytest.approx(2.0)
    assert nis(np.array([[1.0], [2.0]]), np.diag([1.0, 4.0])) == pytest.approx(2.0)
    batch = nis(np.ones((5, 2)), np.broadcast_to(np.eye(2), (5, 2, 2)))
    np.testing.assert_allclose(batch, 2.0)
    from scipy.stats import chi2

    lo, hi = mean_nis_band(1000, 2)
    assert (lo, hi) == pytest.approx(tuple(chi2.ppf([0.025, 0.975], 2000) / 1000))


def test_filters_pickle_and_resume_identically() -> None:
    p = car_params()
    filters = [NumpyKF(p, None, 80.0), SpeedFrictionKF(p, None, 80.0),
               BatchKF(p, None, np.full(2, 80.0))]
    for kf in filters:
        kf.step(*((-500.0, -2.0, 80.0) if not isinstance(kf, BatchKF) else
                  (np.full(2, -500.0), np.full(2, -2.0), np.full(2, 80.0))))
        twin = pickle.loads(pickle.dumps(kf))
        args = ((-600.0, -2.5, 79.9) if not isinstance(kf, BatchKF) else
                (np.full(2, -600.0), np.full(2, -2.5), np.full(2, 79.9)))
        np.testing.assert_array_equal(kf.step(*args).x, twin.step(*args).x)
    ss = SteadyStateKF(p)
    ss.window_matrix(10)
    ss2 = pickle.loads(pickle.dumps(ss))
    x0 = np.array([25.0, 80.0, 0.0, 0.0])
    np.testing.assert_array_equal(ss.run_window(x0, [1.0], [0.0], [80.0]).x,
                                  ss2.run_window(x0, [1.0], [0.0], [80.0]).x)


def test_estimators_do_not_import_tire_env() -> None:
    code = ("import sys, estimators.kalman; "
            "sys.exit(any(m.split('.')[0] == 'tire_env' for m in sys.modules))")
    root = Path(__file__).resolve().parents[1]
    assert subprocess.run([sys.executable, "-c", code], cwd=root).returncode == 0


# --------------------------------------------------------------------------- twins agree


def test_filterpy_and_numpy_agree_over_a_long_run() -> None:
    p = car_params()
    tau, accel, omega, gnss = random_inputs(5000, seed=1)
    ref = SpeedFrictionKF(p, None, 80.0, torque0=-500.0)
    twin = NumpyKF(p, None, 80.0, torque0=-500.0)
    xs_ref, xs_twin, nis_ref, nis_twin, dofs = [], [], [], [], []
    for k in range(len(tau)):
        a = ref.step(tau[k], accel[k], omega[k], gnss[k])
        b = twin.step(tau[k], accel[k], omega[k], gnss[k])
        assert (a.dof, a.valid, a.torque_valid) == (b.dof, b.valid, b.torque_valid)
        assert np.array_equal(a.used, b.used)
        dofs.append(a.dof)
        xs_ref.append(a.x)
        xs_twin.append(b.x)
        nis_ref.append(a.nis)
        nis_twin.append(b.nis)
    assert_close_scaled(np.array(xs_twin), np.array(xs_ref), 1e-9)
    np.testing.assert_allclose(twin.P, ref.P, rtol=1e-9, atol=1e-9 * np.abs(ref.P).max())
    np.testing.assert_allclose(nis_twin, nis_ref, rtol=1e-9, atol=1e-12)
    assert set(dofs) == {0, 1, 2, 3}  # the run mixed dropouts, predict-only and GNSS steps


def test_filterpy_nis_is_read_from_its_innovation() -> None:
    kf = SpeedFrictionKF(car_params(), None, 80.0)
    r = kf.step(-500.0, -2.0, 80.5, 24.9)
    y, S = kf.kf.y[:, 0], kf.kf.S
    assert r.dof == 3 and r.nis == pytest.approx(float(y @ np.linalg.inv(S) @ y), rel=1e-12)


@pytest.mark.parametrize("per_env", [False, True])
def test_batch_equals_independent_runs(per_env: bool) -> None:
    n_env, n = 5, 1500
    plist = [car_params(mass=300.0 + 40 * i, accel_noise_std=0.04 + 0.01 * i,
                        gnss_noise_std=0.1) for i in range(n_env)]
    params = plist if per_env else plist[0]
    singles = [NumpyKF(plist[i] if per_env else plist[0], 20.0 + i, 70.0 + i, torque0=-100.0)
               for i in range(n_env)]
    ref = SpeedFrictionKF(plist[-1] if per_env else plist[0], 20.0 + n_env - 1,
                          70.0 + n_env - 1, torque0=-100.0)
    batch = BatchKF(params, 20.0 + np.arange(n_env), 70.0 + np.arange(n_env), torque0=-100.0)
    inputs = [random_inputs(n, seed=10 + i, dropout=0.1, gnss_every=7 + i) for i in range(n_env)]
    T, A, W, G = (np.stack([inp[j] for inp in inputs], axis=1) for j in range(4))
    for k in range(n):
        rb = batch.step(T[k], A[k], W[k], G[k])
        for i, kf in enumerate(singles):
            rs = kf.step(T[k, i], A[k, i], W[k, i], G[k, i])
            assert (rb.dof[i], rb.valid[i], rb.torque_valid[i]) == (rs.dof, rs.valid,
                                                                     rs.torque_valid)
            assert_close_scaled(rb.x[i], rs.x, 1e-9)
            assert rb.nis[i] == pytest.approx(rs.nis, rel=1e-9, abs=1e-12)
        rr = ref.step(T[k, -1], A[k, -1], W[k, -1], G[k, -1])
        assert_close_scaled(rb.x[-1], rr.x, 1e-9)
    for i, kf in enumerate(singles):
        np.testing.assert_allclose(batch.P[i], kf.P, rtol=1e-9, atol=1e-9 * np.abs(kf.P).max())
    # per-env masks really differed during the run
    assert len({tuple(m) for m in (np.isfinite(A) & np.isfinite(W)).T}) > 1


def test_batch_reset_reinitialises_only_the_selected_envs() -> None:
    p = car_params()
    batch = BatchKF(p, None, np.full(3, 80.0))
    for _ in range(50):
        batch.step(np.full(3, -400.0), np.full(3, -3.0), np.full(3, 79.0))
    before = batch.x
    batch.reset(np.array([False, True, False]), [10.0], [30.0], torque0=31.0)
    after = batch.x
    np.testing.assert_array_equal(after[[0, 2]], before[[0, 2]])
    np.testing.assert_allclose(after[1], [10.0, 30.0, 31.0 / 0.31, 0.0])
    np.testing.assert_allclose(batch.P[1], initial_covariance(p, 10.0))


# --------------------------------------------------------------------------- steady state


@pytest.mark.parametrize("kw", [CAR, ROBOT])
def test_steady_state_gain_dare_equals_riccati_iteration(kw: dict[str, float]) -> None:
    p = KalmanParams(**kw)
    dare = steady_state_gain(p, "dare")
    it = steady_state_gain(p, "iterate")
    assert 100 < it.iterations < 20_000
    np.testing.assert_allclose(dare.K, it.K, rtol=1e-10)
    np.testing.assert_allclose(dare.S, it.S, rtol=1e-10)
    # the constant-gain filter is stable: spectral radius of (I − K H) F below 1
    F, _, _ = discretize(p)
    H, _, _ = measurement_model(p, gnss=False)
    rho = max(abs(np.linalg.eigvals((np.eye(4) - dare.K @ H) @ F)))
    assert rho <= 1.0 + 1e-12  # v is a marginal (unobservable) mode: exactly 1


def test_steady_state_equals_full_filter_once_converged(truth: FloatArray) -> None:
    p = car_params()
    accel, omega, omega0 = measure(truth, p, seed=5)
    tau = truth[:, 0]
    full = NumpyKF(p, None, float(omega0))
    F, _, Q = discretize(p)
    H, R, _ = measurement_model(p, gnss=False)
    K_ss = steady_state_gain(p).K
    burn = 1500
    for k in range(burn):
        full.step(tau[k], accel[k], omega[k])
    P_prior = F @ full.P @ F.T + Q
    K_full = P_prior @ H.T @ np.linalg.inv(H @ P_prior @ H.T + R)
    assert np.max(np.abs(K_full - K_ss) / np.abs(K_ss)) < 1e-11  # converged
    ss = SteadyStateKF(p)
    x = full.x
    xs_full, xs_ss, nis_full, nis_ss = [], [], [], []
    win = 10
    for k0 in range(burn, len(tau) - win, win):
        sl = slice(k0, k0 + win)
        res = ss.run_window(x, tau[sl], accel[sl], omega[sl], return_states=True,
                            return_nis=True)
        x = res.x
        xs_ss.append(res.states)
        nis_ss.append(res.nis)
        for k in range(k0, k0 + win):
            r = full.step(tau[k], accel[k], omega[k])
            xs_full.append(r.x)
            nis_full.append(r.nis)
    assert_close_scaled(np.concatenate(xs_ss), np.array(xs_full), 1e-9)
    np.testing.assert_allclose(np.concatenate(nis_ss), nis_full, rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("k", [1, 7, 10, 32])
def test_window_equals_per_sample_recursion(k: int) -> None:
    p = car_params()
    ss = SteadyStateKF(p)
    rng = np.random.default_rng(k)
    x0 = np.array([25.0, 80.0, -2500.0, 1.0e4])
    T = -900.0 + rng.normal(0, 100, k)
    A = -6.0 + rng.normal(0, 0.1, k)
    W = 80.0 + rng.normal(0, 0.2, k)
    win = ss.run_window(x0, T, A, W, return_states=True, return_nis=True)
    ref = ss.run_samples(x0, T, A, W)
    assert_close_scaled(win.states, ref.states, 1e-12)
    assert_close_scaled(win.x, ref.x, 1e-12)
    np.testing.assert_allclose(win.nis, ref.nis, rtol=1e-10, atol=1e-12)
    # the hand-rolled recursion x_j = Ā x_{j−1} + B̄ τ_j + K (z_j − o) + (I − K H) c
    F, B, _ = discretize(p)
    H, _, o = measurement_model(p, gnss=False)
    K = ss.K
    I_KH = np.eye(4) - K @ H
    x = x0
    for j in range(k):
        x = I_KH @ (F @ x + B[:, 0] * T[j] + process_offset(p)) + K @ (np.array([A[j], W[j]]) - o)
    assert_close_scaled(win.x, x, 1e-12)
    W_k, g_k = ss.window_matrix(k)
    assert W_k.shape == (4, 4 + 3 * k) and ss.window_matrix(k)[0] is W_k  # cached


@pytest.mark.parametrize("per_env", [False, True])
def test_batched_window_equals_single_windows(per_env: bool) -> None:
    plist = [car_params(mass=350.0 + 25 * i) for i in range(4)]
    ss_batch = SteadyStateKF(plist if per_env else plist[0])
    rng = np.random.default_rng(3)
    k = 10
    X0 = np.column_stack([20 + rng.random(4), 65 + rng.random(4), -2000 * rng.random(4),
                          np.zeros(4)])
    T, A, W = (-800 + rng.normal(0, 50, (4, k)), -5 + rng.normal(0, 0.1, (4, k)),
               65 + rng.normal(0, 0.2, (4, k)))
    res = ss_batch.run_window(X0, T, A, W, return_states=True, return_nis=True)
    for i in range(4):
        single = SteadyStateKF(plist[i] if per_env else plist[0])
        r = single.run_window(X0[i], T[i], A[i], W[i], return_states=True, return_nis=True)
        assert_close_scaled(res.x[i], r.x, 1e-12)
        assert_close_scaled(res.states[i], r.states, 1e-12)
        np.testing.assert_allclose(res.nis[i], r.nis, rtol=1e-10)


def test_single_window_fast_path_equals_the_batched_window() -> None:
    # One filter on finite float64 windows takes the unvalidated path: bit-identical
    # to the same window as a batch of one, and a non-finite input still goes the
    # per-sample way (valid flags, last good torque).
    ss = SteadyStateKF(car_params())
    rng = np.random.default_rng(8)
    x0 = np.array([25.0, 80.0, -2500.0, 1.0e4])
    for k in (1, 10, 13):
        T, A, W = (-900 + rng.normal(0, 50, k), -6 + rng.normal(0, 0.1, k),
                   80 + rng.normal(0, 0.2, k))
        one, batch = ss.run_window(x0, T, A, W), ss.run_window(x0[None], T[None], A[None],
                                                               W[None])
        assert np.array_equal(one.x, batch.x[0]) and one.x.shape == (4,)
        assert one.valid.tolist() == [True] * k and one.last_torque == T[-1]
        assert one.states is None and one.nis is None
    A[2] = np.nan
    res = ss.run_window(x0, T, A, W)
    assert res.valid.tolist()[:4] == [True, True, False, True]
    assert_close_scaled(res.x, ss.run_samples(x0, T, A, W).x, 1e-12)


def test_window_with_missing_samples_falls_back_per_sample() -> None:
    p = car_params()
    ss = SteadyStateKF(p)
    rng = np.random.default_rng(4)
    k = 10
    X0 = np.tile([25.0, 80.0, -2500.0, 0.0], (3, 1))
    T, A, W = (-900 + rng.normal(0, 50, (3, k)), -6 + rng.normal(0, 0.1, (3, k)),
               80 + rng.normal(0, 0.2, (3, k)))
    clean = ss.run_window(X0, T, A, W)
    A[1, 3], W[1, 4], T[1, 0], T[1, 6] = np.nan, np.inf, np.nan, np.nan
    res = ss.run_window(X0, T, A, W, prev_torque=[0.0, -850.0, 0.0], return_nis=True)
    np.testing.assert_array_equal(res.x[[0, 2]], clean.x[[0, 2]])
    assert np.isfinite(res.x).all() and np.isfinite(res.nis).all()
    assert res.valid[1].tolist() == [False, True, True, False, False, True, False,
                                     True, True, True]
    assert res.valid[[0, 2]].all()
    # torque NaN → last good torque; missing row → its gain column is zero
    T_filled = T[1].copy()
    T_filled[0], T_filled[6] = -850.0, T_filled[5]
    ref = ss.run_samples(X0[1], T_filled, A[1], W[1])
    assert_close_scaled(res.x[1], ref.x, 1e-12)
    assert res.last_torque[1] == T[1, -1]


# --------------------------------------------------------------------------- synthetic truth


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_braking_truth_rmse_and_nis_consistency(truth: FloatArray, seed: int) -> None:
    """ABS stop 25 → 3 m/s, 3332 samples. Measured (seeds 0–2): force RMSE 16.7–17.1 N
    (0.5 % of μFz), ω RMSE 0.028 rad/s, speed RMSE 0.006–0.08 m/s (the free-rolling v₀ from
    one encoder sample, R σ_ω = 0.05 m/s), mean NIS 2.01–2.03 in the band [1.933, 2.068]."""
    p = car_params()
    accel, omega, omega0 = measure(truth, p, seed)
    kf = NumpyKF(p, None, float(omega0))
    res = [kf.step(truth[k, 0], accel[k], omega[k]) for k in range(len(truth))]
    xs = np.array([r.x for r in res])
    eps = np.array([r.nis for r in res])
    rmse = np.sqrt(np.mean((xs[:, :3] - truth[:, 1:]) ** 2, axis=0))
    assert rmse[0] < 0.2  # speed [m/s]
    assert rmse[1] < 0.05  # wheel speed [rad/s] (raw encoder noise: 0.157)
    assert rmse[2] < 25.0  # force [N]; μFz = 3310 N
    assert np.max(np.abs(xs[:, 2] - truth[:, 3])) < 150.0
    lo, hi = mean_nis_band(len(eps), dof=2)
    assert lo < eps.mean() < hi, (eps.mean(), lo, hi)
    # the fast path from the same start: same accuracy
    ss = SteadyStateKF(p)
    k = 10
    n = len(truth) // k * k
    x = initial_state(float(omega0), p.radius)
    states = []
    for k0 in range(0, n, k):
        sl = slice(k0, k0 + k)
        r = ss.run_window(x, truth[sl, 0], accel[sl], omega[sl], return_states=True)
        x = r.x
        states.append(r.states)
    f_rmse_ss = np.sqrt(np.mean((np.concatenate(states)[:, 2] - truth[:n, 3]) ** 2))
    assert f_rmse_ss == pytest.approx(rmse[2], rel=0.05)


def test_gnss_makes_speed_observable(truth: FloatArray) -> None:
    p = car_params()
    accel, omega, omega0 = measure(truth, p, seed=7)
    rng = np.random.default_rng(8)
    gnss = np.full(len(truth), np.nan)
    gnss[::100] = truth[::100, 1] + rng.normal(0, p.gnss_noise_std, len(gnss[::100]))
    v_wrong = truth[0, 1] + 1.0  # a 1 m/s error in the initial speed
    blind = NumpyKF(p, v_wrong, float(omega0))
    aided = NumpyKF(p, v_wrong, float(omega0))
    err_blind, err_aided = [], []
    for k in range(len(truth)):
        err_blind.append(blind.step(truth[k, 0], accel[k], omega[k]).v - truth[k, 1])
        err_aided.append(aided.step(truth[k, 0], accel[k], omega[k], gnss[k]).v - truth[k, 1])
    # without GNSS the 1 m/s stays (v is unobservable) and its variance only grows
    assert 0.9 < err_blind[-1] < 1.1
    assert blind.P[0, 0] > initial_covariance(p, v_wrong)[0, 0]
    # with 10 Hz GNSS it is gone after one second
    assert np.sqrt(np.mean(np.square(err_aided[1000:]))) < 0.03
    assert aided.P[0, 0] < 0.03**2


# --------------------------------------------------------------------------- robustness


@pytest.mark.parametrize("cls", [NumpyKF, SpeedFrictionKF])
def test_nan_inputs_are_skipped_and_flagged(cls: type[NumpyKF] | type[SpeedFrictionKF]) -> None:
    p = car_params()
    kf, ref = cls(p, None, 80.0), cls(p, None, 80.0)
    kf.step(-700.0, -3.0, 80.0)
    ref.step(-700.0, -3.0, 80.0)
    r = kf.step(np.nan, -3.1, 79.9)  # torque NaN → last good torque, flagged
    r_ref = ref.step(-700.0, -3.1, 79.9)
    assert not r.torque_valid and not r.valid and r.dof == 2
    np.testing.assert_array_equal(r.x, r_ref.x)
    r = kf.step(-700.0, np.inf, 79.8)  # inf accel → skipped, flagged invalid
    assert r.used.tolist() == [False, True, False] and not r.valid and r.dof == 1
    r = kf.step(-700.0, -3.0, 79.7, None)  # no GNSS sample: normal
    assert r.valid and r.dof == 2
    r = kf.step(-700.0, -3.0, 79.6, np.nan)  # NaN GNSS also means "no sample"
    assert r.valid and r.dof == 2
    x_before = kf.x
    r = kf.step(-700.0, None, None)  # nothing measured: predict only
    assert r.dof == 0 and r.nis == 0.0 and r.valid
    F, B, _ = discretize(p)
    np.testing.assert_allclose(r.x, F @ x_before + B[:, 0] * -700.0 + process_offset(p))
    with np.errstate(over="ignore", invalid="ignore"):  # absurd: never a NaN estimate
        r = kf.step(1e308, 1e308, -1e308, 1e308)
    assert np.isfinite(r.x).all() and np.isfinite(kf.P).all() and not r.valid
    assert np.isfinite(kf.step(-700.0, -3.0, 79.5).x).all()


def test_batch_nan_inputs_are_per_env() -> None:
    batch = BatchKF(car_params(), None, np.full(3, 80.0), torque0=-700.0)
    r = batch.step([np.nan, -700.0, -700.0], [-3.0, np.nan, -3.0], [80.0, 80.0, np.inf],
                   [np.nan, 25.0, np.nan])
    assert r.torque_valid.tolist() == [False, True, True]
    assert r.valid.tolist() == [False, False, False]
    assert r.dof.tolist() == [2, 2, 1]
    assert r.used.tolist() == [[True, True, False], [False, True, True], [True, False, False]]
    with np.errstate(over="ignore", invalid="ignore"):
        r = batch.step(np.full(3, 1e308), np.full(3, 1e308), np.full(3, 1e308))
    assert np.isfinite(r.x).all() and not r.valid.any()


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(("field", "value"), [
    ("mass", 0.0), ("mass", -1.0), ("radius", 0.0), ("inertia", -1.0), ("dt", 0.0),
    ("dt", math.nan), ("accel_noise_std", -0.1), ("omega_noise_std", math.nan),
    ("gnss_noise_std", math.inf), ("jerk_psd", -1.0), ("v_model_psd", -1e-3),
    ("resistive_force", math.nan), ("mass", "heavy"),
])
def test_bad_params_raise_naming_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field) as exc:
        KalmanParams(**{**CAR, field: value})  # type: ignore[arg-type]
    assert repr(value) in str(exc.value)


def test_bad_inputs_raise_naming_the_input() -> None:
    p = car_params()
    kf = NumpyKF(p, None, 80.0)
    with pytest.raises(ValueError, match="accel"):
        kf.step(-1.0, [1.0, 2.0], 80.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="omega"):
        SpeedFrictionKF(p, None, 80.0).step(-1.0, 0.0, np.ones(3))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="P0"):
        NumpyKF(p, None, 80.0, P0=np.eye(3))
    with pytest.raises(ValueError, match="omega0"):
        NumpyKF(p, None, math.nan)
    batch = BatchKF(p, None, np.full(3, 80.0))
    with pytest.raises(ValueError, match="accels"):
        batch.step(np.zeros(3), np.zeros(4), np.zeros(3))
    with pytest.raises(ValueError, match="params"):
        BatchKF([p, p], None, np.full(3, 80.0))
    ss = SteadyStateKF(p)
    x0 = np.array([25.0, 80.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="torques is empty"):
        ss.run_window(x0, [], [], [])
    with pytest.raises(ValueError, match="same length"):
        ss.run_window(x0, [1.0, 2.0], [1.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="omegas"):
        ss.run_window(np.zeros((2, 4)), np.zeros((2, 3)), np.zeros((2, 3)), np.zeros(3))
    with pytest.raises(ValueError, match="x must"):
        ss.run_window(np.zeros(3), [1.0], [1.0], [1.0])
    with pytest.raises(ValueError, match="x must be finite"):
        ss.run_window(np.full(4, np.nan), [1.0], [1.0], [1.0])
    with pytest.raises(ValueError, match="k=0"):
        ss.window_matrix(0)
    with pytest.raises(ValueError, match="method"):
        steady_state_gain(p, "magic")  # type: ignore[arg-type]
