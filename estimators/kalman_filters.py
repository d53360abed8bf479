"""The Kalman filters of :mod:`estimators.kalman` on its model: :class:`NumpyKF` (one
filter, sample by sample) and :class:`BatchKF` (N filters); the constant-gain form
:class:`SteadyStateKF` (a window of samples in one product) is in
:mod:`estimators.kalman_steady`. All are importable from :mod:`estimators.kalman`, whose
docstring gives the model."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from estimators.kalman import (
    N_STATE,
    BatchKFStep,
    FloatArray,
    KalmanParams,
    KFStep,
    _augmented_B,
    _batch_input,
    _initial,
    _scalar_input,
    _state_input,
    measurement_model,
)
from estimators.kf_kernel import kf_step, kf_step_batch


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


_STEADY = frozenset({"SteadyStateGain", "SteadyStateKF", "WindowResult", "steady_state_gain"})


def __getattr__(name: str) -> Any:
    """The constant-gain form lives in :mod:`estimators.kalman_steady` (it builds on the
    helpers here); its names are found there when first asked for."""
    if name in _STEADY:
        from estimators import kalman_steady

        return getattr(kalman_steady, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
