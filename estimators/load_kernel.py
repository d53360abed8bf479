"""The normal load of each wheel from its revolutions, written once as compiled kernels.

After a control step's samples have completed revolutions (the tracker of
:mod:`estimators.tracker_kernel`), :func:`use_revolutions` decides for each which wheel
state it changes, in the order they completed: a revolution lost to missing or clipped
samples makes the load stale; a valid one whose wheel speed was steady enough (or, with
the patch-crossing speed, braked within the transient limit; an accelerating one beyond
the steady limit is not used) counts, sets the contact length and is handed to the load
network. The network's loads (numpy, batched) come back to :func:`apply_loads`: each
good one enters the wheel's window of the last ``load_window`` loads, whose trimmed mean
(without the lowest and the highest; the median of three) is the load, referred through
the load transfer to the deceleration its revolution went with. Plain scalar per-wheel
code compiled by numba (:mod:`estimators._jit`); the pipeline for one wheel and the
batched one run the same. The plain Python forms they replaced are the tests' reference
(``tests/pipeline_reference.py``).
"""

from __future__ import annotations

import math

import numpy as np

from estimators._jit import njit

# the constants vector (constants())
C_MAX_CHANGE, C_MAX_TRANSIENT, C_PATCH_SPEED, C_GAIN = range(4)


def constants(max_speed_change: float, max_transient_change: float, patch_speed: bool,
              load_transfer_gain: float) -> np.ndarray:
    """The kernels' constants as one float vector."""
    return np.array([max_speed_change, max_transient_change, 1.0 if patch_speed else 0.0,
                     load_transfer_gain])


@njit
def use_revolutions(env: np.ndarray, code: np.ndarray, noise: np.ndarray,
                    length: np.ndarray, stats: np.ndarray, lost: np.ndarray,
                    c: np.ndarray, load_stale: np.ndarray, tire_noisy: np.ndarray,
                    revolutions: np.ndarray, contact_length: np.ndarray,
                    load_speed_change: np.ndarray, use: np.ndarray) -> None:
    """Which of the revolutions just completed count (``use[m]``), in their order, with
    what they change of their wheel (``env[m]``): the staleness of its load, its sensor's
    noise flag, its revolution count, contact length and speed change.

    ``code`` is each revolution's reason code (0: valid) and ``lost`` the codes of a
    revolution lost to missing or clipped samples; ``stats`` the tracker's speed
    statistics of its window (sum, count, min, max, first, last).

    The speed change (max − min)/mean says how transient a revolution was: eq. (1) with
    the revolution's mean speed assumes a wheel turning steadily (the paper's trailer
    runs at constant speed); with the speed of the patch crossing (``patch_speed``) a
    braked revolution measures its patch too. An accelerating one beyond the steady limit
    stays unused: the first turn of the robot's spin-up from rest (its speed loop's α
    decaying within the turn, which the first-harmonic baseline does not follow) read
    +24 %.
    """
    for m in range(env.shape[0]):
        i = env[m]
        use[m] = False
        if code[m] != 0:
            for q in range(lost.shape[0]):
                if code[m] == lost[q]:
                    load_stale[i] = True  # lost to missing or clipped samples
            continue
        # (max − min)/mean of the window's wheel speed, and whether it fell over it
        count = stats[m, 1]
        mean = stats[m, 0] / count if count > 0 else math.nan
        change = (stats[m, 3] - stats[m, 2]) / mean if count > 0 and mean > 0.0 \
            else math.inf
        steady = change <= c[C_MAX_CHANGE]
        if not steady and c[C_PATCH_SPEED] != 0.0:
            steady = stats[m, 5] < stats[m, 4] and change <= c[C_MAX_TRANSIENT]
        if not steady:
            continue
        load_speed_change[i] = change
        load_stale[i] = False
        # the repeat test needs a noisy sensor (a noiseless one repeats its peaks)
        tire_noisy[i] = noise[m] > 0.1
        revolutions[i] += 1
        contact_length[i] = length[m]
        use[m] = True


@njit
def trimmed_mean(values: np.ndarray, scratch: np.ndarray) -> float:
    """Mean of ``values`` without the lowest and the highest (all of them for one or two):
    the median of three or four. Summed in ascending order, one after the other."""
    n = values.shape[0]
    for j in range(n):
        scratch[j] = values[j]
    v = scratch[:n]
    v.sort()
    lo, hi = (0, n) if n <= 2 else (1, n - 1)
    total = 0.0 + v[lo]
    for j in range(lo + 1, hi):
        total = total + v[j]
    return total / (hi - lo)


@njit
def apply_loads(env: np.ndarray, load_new: np.ndarray, good: np.ndarray,
                t_start: np.ndarray, t_end: np.ndarray, a_step: np.ndarray,
                a_hist: np.ndarray, a_n: np.ndarray, c: np.ndarray, loads: np.ndarray,
                loads_n: np.ndarray, load: np.ndarray, load_valid: np.ndarray,
                a_ref: np.ndarray, last_rev: np.ndarray) -> None:
    """The network's loads of the revolutions used (in their order; ``good[m]``: finite,
    positive and inside the trained range) into each wheel's window and its trimmed mean.

    With a load transfer gain g each load is referred to the static load (load + g·a_ref,
    a_ref the mean chassis deceleration of the revolution's steps, from the ring
    ``a_hist`` (N, L, 2) of (step end, step mean a_x) with ``a_n`` entries so far; the
    last step's ``a_step`` if none fell in it) and the window's mean brought back to that
    a_ref. ``last_rev[i]`` gets (t_start, t_end, load) of the wheel's last load."""
    gain = c[C_GAIN]
    width = loads.shape[1]
    scratch = np.empty(width)
    hist = a_hist.shape[1]
    for m in range(env.shape[0]):
        if not good[m]:
            continue
        i = env[m]
        ld = load_new[m]
        load_valid[i] = True
        last_rev[i, 0] = t_start[m]
        last_rev[i, 1] = t_end[m]
        last_rev[i, 2] = ld
        if gain != 0.0:  # the deceleration the revolution's load goes with
            total, count = 0.0, 0
            for q in range(min(a_n[i], hist)):
                p = (a_n[i] - min(a_n[i], hist) + q) % hist  # oldest first
                if t_start[m] <= a_hist[i, p, 0] <= t_end[m]:
                    total += a_hist[i, p, 1]
                    count += 1
            a_ref[i] = total / count if count else a_step[i]
        loads[i, loads_n[i] % width] = ld + gain * a_ref[i]
        loads_n[i] += 1
        k = min(loads_n[i], width)
        load[i] = trimmed_mean(loads[i, :k], scratch) - gain * a_ref[i]
