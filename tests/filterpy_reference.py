"""filterpy's KalmanFilter on the model of estimators.kalman: the reference the package's
compiled filter (estimators/kf_kernel.py: NumpyKF, BatchKF, the batched pipeline's full
filter) is tested against (tests/test_kalman.py, tests/test_vector.py,
tests/test_multibody_estimates.py). Nothing in the package imports filterpy."""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import KalmanFilter
from numpy.typing import ArrayLike

from estimators.kalman import (
    N_STATE,
    FloatArray,
    KalmanParams,
    KFStep,
    _augmented_B,
    _initial,
    measurement_model,
    nis,
)
from estimators.kalman_filters import _FilterBase


def make_filterpy_filter(
    params: KalmanParams,
    v0: float | None,
    omega0: float,
    *,
    torque0: float = 0.0,
    P0: ArrayLike | None = None,
    gnss: bool = True,
) -> KalmanFilter:
    """A ``filterpy.kalman.KalmanFilter`` configured on this model (the reference form).

    filterpy has no affine terms, so: the input is ``u = [[τ], [1]]`` with
    ``kf.B = [B | c]`` (c from :func:`process_offset`; the vehicle form appends a_x to u
    and its column to B), and the measurement offset of
    :func:`measurement_model` must be subtracted from z before ``kf.update`` (as
    :class:`SpeedFrictionKF` does).

    Args:
        params: Filter parameters.
        v0: Initial speed [m/s]; ``None`` means free rolling R·ω₀.
        omega0: Initial wheel speed [rad/s].
        torque0: Initial net torque [N m] (sets Fx₀ by the torque balance).
        P0: Initial covariance (4, 4); default :func:`initial_covariance`.
        gnss: Configure H, R with the GNSS row (dim_z = 3) or without (dim_z = 2).

    Returns:
        The configured filter.
    """
    x0, P = _initial(params, v0, omega0, torque0, P0)
    H, R, _ = measurement_model(params, gnss)
    kf = KalmanFilter(dim_x=N_STATE, dim_z=H.shape[0], dim_u=3 if params.accel_input else 2)
    kf.F, kf.B, kf.Q = _augmented_B(params)
    kf.H, kf.R = H, R
    kf.x = x0[:, None].copy()
    kf.P = P.copy()
    return kf


class SpeedFrictionKF(_FilterBase):
    """The reference filter: filterpy's ``KalmanFilter`` on the model of this module.

    ``step`` predicts with the torque, then updates with the measurements present
    (None or NaN entries are skipped; with none, it only predicts). See the module
    docstring for the observability of v without GNSS.

    Args:
        params: Filter parameters.
        v0: Initial speed [m/s]; ``None`` means free rolling R·ω₀ (:func:`initial_state`).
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
        self.kf = make_filterpy_filter(params, v0, omega0, torque0=torque0, P0=P0, gnss=True)

    @property
    def x(self) -> FloatArray:
        """Current state estimate (4,)."""
        return self.kf.x[:, 0].copy()

    @property
    def P(self) -> FloatArray:
        """Current covariance (4, 4)."""
        return np.array(self.kf.P, dtype=float)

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
        rows, H, R, used = self._subsets[bits]
        kf = self.kf
        x_prev, P_prev = kf.x.copy(), kf.P.copy()
        kf.predict(u=u[:, None])
        if rows.size:
            kf.update(z[rows][:, None], R=R, H=H)
            eps = float(nis(kf.y, kf.S))
        else:
            kf.update(None)
            eps = 0.0
        if not math.isfinite(kf.x.sum() + kf.P.sum()):  # NaN/inf (or absurd size): reject
            kf.x, kf.P = x_prev, P_prev
            self._reject()
            valid, used, rows, eps = False, np.zeros(3, dtype=bool), rows[:0], 0.0
        return KFStep(kf.x[:, 0].copy(), eps, int(rows.size), used, valid, torque_valid)
