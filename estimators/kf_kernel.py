"""The Kalman filter's predict–update step, written once as a compiled scalar kernel.

One step of the filter of :mod:`estimators.kalman` (the paper's eqs. 6–7): prediction
x = F x + B u, P = F P Fᵀ + Q, then the correction with the measurement rows present, in
Joseph form as filterpy 2.0 (P = (I − K H) P (I − K H)ᵀ + K R Kᵀ). The state has 4
entries, the measurements 3 (a_x, ω, GNSS speed) with a diagonal R; a missing row is
dropped exactly by zeroing its H row and innovation and giving it a unit S entry, which
makes its gain column zero (the same numbers as filtering on the present rows alone, to
round-off). The 3×3 innovation covariance is inverted in closed form.

:func:`kf_step` advances one filter; :func:`kf_step_batch` N filters (rows of the state
and covariance arrays, each with its own or a shared model). filterpy's
``KalmanFilter`` on the same matrices is the reference the tests hold both to.
"""

from __future__ import annotations

import math

import numpy as np

from estimators._jit import njit


@njit
def kf_step(x: np.ndarray, P: np.ndarray, F: np.ndarray, B: np.ndarray, u: np.ndarray,
            Q: np.ndarray, H: np.ndarray, r: np.ndarray, z: np.ndarray,
            used: np.ndarray) -> float:
    """Predict with input ``u`` and update with the rows ``used`` of ``z`` (measurement
    minus its known offset), in place on ``x`` (4,) and ``P`` (4, 4).

    Returns the update's normalised innovation squared yᵀ S⁻¹ y (0 without a row), or −1
    when the result is not finite: then ``x`` and ``P`` are left as they were.
    """
    n, m, p = 4, 3, u.shape[0]
    # prediction
    xp = np.empty(n)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += F[i, j] * x[j]
        for j in range(p):
            acc += B[i, j] * u[j]
        xp[i] = acc
    FP = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc += F[i, k] * P[k, j]
            FP[i, j] = acc
    Pp = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc += FP[i, k] * F[j, k]
            Pp[i, j] = acc + Q[i, j]
    eps = 0.0
    if used[0] or used[1] or used[2]:
        Hm = np.zeros((m, n))
        y = np.zeros(m)
        for a in range(m):
            if used[a]:
                acc = 0.0
                for j in range(n):
                    Hm[a, j] = H[a, j]
                    acc += H[a, j] * xp[j]
                y[a] = z[a] - acc
        # S = H P Hᵀ + R (a unit entry for a missing row)
        PHT = np.empty((n, m))
        for i in range(n):
            for a in range(m):
                acc = 0.0
                for j in range(n):
                    acc += Pp[i, j] * Hm[a, j]
                PHT[i, a] = acc
        S = np.empty((m, m))
        for a in range(m):
            for b in range(m):
                acc = 0.0
                for j in range(n):
                    acc += Hm[a, j] * PHT[j, b]
                S[a, b] = acc
            S[a, a] += r[a] if used[a] else 1.0
        SI = _inv3(S)
        K = np.empty((n, m))
        for i in range(n):
            for a in range(m):
                acc = 0.0
                for b in range(m):
                    acc += PHT[i, b] * SI[b, a]
                K[i, a] = acc
        for i in range(n):
            acc = 0.0
            for a in range(m):
                acc += K[i, a] * y[a]
            xp[i] += acc
        # Joseph form: (I − K H) P (I − K H)ᵀ + K R Kᵀ
        IKH = np.empty((n, n))
        for i in range(n):
            for j in range(n):
                acc = 0.0
                for a in range(m):
                    acc += K[i, a] * Hm[a, j]
                IKH[i, j] = (1.0 if i == j else 0.0) - acc
        T = np.empty((n, n))
        for i in range(n):
            for j in range(n):
                acc = 0.0
                for k in range(n):
                    acc += IKH[i, k] * Pp[k, j]
                T[i, j] = acc
        for i in range(n):
            for j in range(n):
                acc = 0.0
                for k in range(n):
                    acc += T[i, k] * IKH[j, k]
                krk = 0.0
                for a in range(m):
                    if used[a]:
                        krk += K[i, a] * r[a] * K[j, a]
                FP[i, j] = acc + krk
        for i in range(n):
            for j in range(n):
                Pp[i, j] = FP[i, j]
        for a in range(m):
            acc = 0.0
            for b in range(m):
                acc += SI[a, b] * y[b]
            eps += y[a] * acc
    total = 0.0
    for i in range(n):
        total += xp[i]
        for j in range(n):
            total += Pp[i, j]
    if not math.isfinite(total):  # NaN/inf anywhere (or absurd size): reject
        return -1.0
    for i in range(n):
        x[i] = xp[i]
        for j in range(n):
            P[i, j] = Pp[i, j]
    return eps


@njit
def _inv3(S: np.ndarray) -> np.ndarray:
    """Inverse of a 3×3 matrix by its adjugate and determinant."""
    cof = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            r0, r1 = (i + 1) % 3, (i + 2) % 3
            c0, c1 = (j + 1) % 3, (j + 2) % 3
            cof[j, i] = S[r0, c0] * S[r1, c1] - S[r0, c1] * S[r1, c0]
    det = S[0, 0] * cof[0, 0] + S[0, 1] * cof[1, 0] + S[0, 2] * cof[2, 0]
    for i in range(3):
        for j in range(3):
            cof[i, j] /= det
    return cof


@njit
def kf_step_batch(x: np.ndarray, P: np.ndarray, F: np.ndarray, B: np.ndarray, Q: np.ndarray,
                  H: np.ndarray, r: np.ndarray, u: np.ndarray, z: np.ndarray,
                  used: np.ndarray, eps: np.ndarray) -> None:
    """:func:`kf_step` for N filters: ``x`` (N, 4), ``P`` (N, 4, 4), ``u`` (N, p), ``z``
    and ``used`` (N, 3); the model ``F``, ``B``, ``Q``, ``H``, ``r`` with a leading axis of
    N (per filter) or 1 (shared). ``eps`` (N,) receives each NIS, −1 for a rejected step."""
    shared = F.shape[0] == 1
    for i in range(x.shape[0]):
        k = 0 if shared else i
        eps[i] = kf_step(x[i], P[i], F[k], B[k], u[i], Q[k], H[k], r[k], z[i], used[i])


@njit
def kf_window(rows: np.ndarray, tau: np.ndarray, accel: np.ndarray, omega: np.ndarray,
              gnss: np.ndarray, x: np.ndarray, P: np.ndarray, last_torque: np.ndarray,
              last_accel: np.ndarray, v_hist: np.ndarray, v_pos: np.ndarray, F: np.ndarray,
              B: np.ndarray, Q: np.ndarray, H: np.ndarray, r: np.ndarray, offset: np.ndarray,
              accel_input: bool, valid: np.ndarray, nis: np.ndarray) -> None:
    """The full filter over a control step's samples (R, k) of ``rows``, sample by sample
    (what ``kalman_filters.NumpyKF.step`` does for one, per wheel).

    Per sample: the torque τ held over the interval (a missing one holds the last good
    one; in the vehicle form a missing a_x input too), the rows of z present (a_x, ω, and
    GNSS where ``gnss`` is finite), :func:`kf_step`; a rejected step (a non-finite result)
    leaves the state and forgets the sample's inputs. A GNSS fix arrives late by the
    length of ``v_hist`` (the filter's speeds of the last samples, a ring at ``v_pos``):
    z(t − L) ≈ v(t) − (v̂(t) − v̂(t − L)) moves it to now. Writes ``valid[r]`` (every
    sample's inputs finite and its step accepted) and ``nis[r]`` (the mean NIS of the
    updates with a row).
    """
    r_n, k = tau.shape
    lat = v_hist.shape[1]
    u = np.empty(B.shape[1])
    z = np.empty(3)
    used = np.zeros(3, dtype=np.bool_)
    for q in range(r_n):
        i = rows[q]
        ok_all = True
        nis_sum, nis_n = 0.0, 0
        xi, Pi = x[i], P[i]
        for j in range(k):
            g = math.nan
            gj = gnss[q, j]
            if math.isfinite(gj):
                g = gj + (xi[0] - v_hist[i, v_pos[i]])
            t_j = tau[q, j]
            torque_valid = math.isfinite(t_j)
            torque_before = last_torque[i]
            if torque_valid:
                last_torque[i] = t_j
            a, w = accel[q, j], omega[q, j]
            ok_a, ok_w, ok_g = math.isfinite(a), math.isfinite(w), math.isfinite(g)
            good = torque_valid and ok_a and ok_w and (ok_g or math.isnan(g))
            accel_before = last_accel[i]
            u[0] = last_torque[i]
            u[1] = 1.0
            if accel_input:  # a_x is an input: a missing sample holds the last good one
                if ok_a:
                    last_accel[i] = a
                u[2] = last_accel[i]
                used[0] = False
                z[0] = 0.0
            else:
                used[0] = ok_a
                z[0] = a - offset[0]
            used[1] = ok_w
            used[2] = ok_g
            z[1] = w - offset[1]
            z[2] = g - offset[2]
            eps = kf_step(xi, Pi, F, B, u, Q, H, r, z, used)
            if eps < 0.0:  # NaN/inf anywhere (or absurd size): rejected, the state held
                last_torque[i] = torque_before
                last_accel[i] = accel_before
                good = False
            elif (used[0] or used[1] or used[2]) and math.isfinite(eps):
                nis_sum += eps
                nis_n += 1
            ok_all = ok_all and good
            v_hist[i, v_pos[i]] = xi[0]
            v_pos[i] = (v_pos[i] + 1) % lat
        valid[q] = ok_all
        nis[q] = nis_sum / max(nis_n, 1)
