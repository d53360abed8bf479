"""The constant-gain form of the Kalman filter of :mod:`estimators.kalman`:
:class:`SteadyStateKF` (a window of samples in one product, with the gain of
:func:`steady_state_gain`). Importable from :mod:`estimators.kalman` and
:mod:`estimators.kalman_filters` too."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Literal, NamedTuple

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from estimators.kalman import (
    N_STATE,
    FloatArray,
    KalmanParams,
    _add_reduce,
    accel_input_column,
    discretize,
    initial_covariance,
    measurement_model,
    nis,
    process_offset,
)
from estimators.kalman_filters import _as_param_list, _stack_per_env
from estimators.kf_kernel import kf_step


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

    def innovation_rows(self, k: int) -> tuple[FloatArray, FloatArray]:
        """(Y_k, h_k): the whitened innovation of sample j of a window,
        L⁻¹ y_j = Y_k,j · X + h_k,j with X = (x_0, τ_1..k, a_1..k, ω_1..k) as in
        :meth:`window_matrix`, whose squared norm is that sample's NIS (cached per k; one
        filter's: (k, nz, 4 + 3k), (k, nz))."""
        if k < 1:
            raise ValueError(f"window length k={k} must be >= 1")
        if k not in self._all:
            self._build(k, keep_all=True)
        _, _, Ys, gys = self._all[k]
        return np.ascontiguousarray(Ys), np.ascontiguousarray(gys)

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
