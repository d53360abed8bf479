"""Fit each catalogue surface's brush-tire friction parameters to Burckhardt's curve.

The fit is made for the passenger car's tire at its static load and 20 m/s, over brake
slip 0…1. The objective is the RMS error over the whole curve plus the errors of the
peak μ, of the slip at the peak and of the locked-wheel μ, each scaled by its tolerance
(3 %, 0.03, 5 %), with a steep penalty once any of them nears its tolerance. It prints
the tuples of ``tire_env/surfaces.py`` (μ_s, μ_k0, μ_∞, v_St, stiffness factor) and the
figures of each fit. Run: ``python scripts/fit_surfaces.py`` (uses scipy, ~15 s).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import differential_evolution

from tire_env.curves import calibration_figures
from tire_env.surfaces import BURCKHARDT, Surface

# Fitted variables: μ_s, μ_k0/μ_s, μ_∞/μ_k0, v_St [m/s], stiffness factor.
BOUNDS = [(0.01, 3.0), (0.3, 1.0), (0.2, 1.0), (0.5, 100.0), (0.05, 5.0)]


def unpack(p: np.ndarray) -> tuple[float, ...]:
    return float(p[0]), float(p[0] * p[1]), float(p[0] * p[1] * p[2]), float(p[3]), float(p[4])


def figures(name: str, params: tuple[float, ...]) -> dict[str, float | str]:
    """Peak, peak slip, locked μ and RMS error of a parameter set against the reference."""
    return calibration_figures(Surface(name, *params, reference=BURCKHARDT[name]))


def fit(name: str) -> tuple[tuple[float, ...], dict[str, float]]:
    def objective(p: np.ndarray) -> float:
        f = figures(name, unpack(p))
        e_pk = abs(f["peak_mu"] / f["ref_peak_mu"] - 1) / 0.03
        e_sp = abs(f["peak_slip"] - f["ref_peak_slip"]) / 0.03 if name != "ice" else 0.0
        e_lk = abs(f["lock_mu"] / f["ref_lock_mu"] - 1) / 0.05
        e_rms = f["rms_pct_of_peak"] / 3.0
        errs = (e_pk, e_sp, e_lk, e_rms)
        return e_rms**2 + 0.5 * (e_pk**2 + e_lk**2 + e_sp**2) + 100 * sum(
            max(0.0, e - 0.9) ** 2 for e in errs)

    res = differential_evolution(objective, BOUNDS, seed=1, tol=1e-8, maxiter=300)
    params = unpack(res.x)
    return params, figures(name, params)


def main() -> None:
    for name in BURCKHARDT:
        params, f = fit(name)
        print(f'    "{name}": ({", ".join(f"{v:.4g}" for v in params)}),')
        print("    # " + ", ".join(f"{k}={v:.3f}" for k, v in f.items() if k != "surface"))


if __name__ == "__main__":
    main()
