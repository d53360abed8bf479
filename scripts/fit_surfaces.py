"""Fit each catalogue surface's brush-tire friction to the speed-extended Burckhardt curve.

The reference is μ(s, v) = (c1(1 − e^{−c2 s}) − c3 s)·e^{−c4 s v} (Kiencke & Nielsen
2005, §7.1; c1–c3 of their Table 7.1, c4 = ``SPEED_DECAY`` of ``tire_env.surfaces``).
The model is the brush tire of ``tire_env.physics.tire`` with the passenger car's own
tire (tread stiffness, contact length, load sensitivity: not fitted here, the same on
every surface) at its static load; only the surface's friction is fitted: μ_s, μ_k0,
μ_∞ and v_St of the sliding-speed law μ_k(v_s) = μ_∞ + (μ_k0 − μ_∞)e^{−v_s/v_St}.

The fit spans 5–30 m/s. Its objective holds, each scaled by its tolerance: at 20 m/s the
peak μ (3 %), the slip at the peak (0.03) and the locked μ (5 %); at 10 and 30 m/s the
locked μ (8 %) and, more loosely, the peak; with a lower weight the RMS error over the
curves at 5, 10, …, 30 m/s (3 % of the peak); and for dry asphalt the locked μ at 3 m/s inside the drag-factor
band [0.7, 1.0]. A steep penalty starts once any held figure nears its tolerance. It
prints the tuples of ``tire_env/surfaces.py`` (μ_s, μ_k0, μ_∞, v_St) and the figures of
each fit. Run: ``python scripts/fit_surfaces.py [surface ...]`` (scipy, ~1 min a surface).
"""

from __future__ import annotations

import sys

import numpy as np
from scipy.optimize import differential_evolution

from tire_env.curves import BRAKE_SLIP, calibration_figures
from tire_env.params import get_vehicle
from tire_env.physics.tire import (
    brush_mu,
    contact_half_length,
    friction_load_factor,
    slip_stiffness,
)
from tire_env.surfaces import BURCKHARDT, Surface

FIT_SPEEDS = np.array([5.0, 10.0, 15.0, 20.0, 25.0, 30.0])
# Where the tire's own slip stiffness puts the peak far earlier than the reference (a hard
# surface cannot soften the tread), the peak slip is fitted loosely, so that the
# other figures are met rather than all missed.
LOOSE_PEAK_SLIP = ("cobblestone_dry", "cobblestone_wet")
HELD = {20.0: ("peak", "slip", "lock"), 10.0: ("lock",), 30.0: ("lock",)}
# Fitted variables: μ_s, μ_k0/μ_s, μ_∞/μ_k0, v_St [m/s].
BOUNDS = [(0.01, 3.0), (0.3, 1.0), (0.0, 1.0), (0.5, 500.0)]
CAR = get_vehicle("passenger_car")


def unpack(p: np.ndarray) -> tuple[float, ...]:
    return float(p[0]), float(p[0] * p[1]), float(p[0] * p[1] * p[2]), float(p[3])


def _curves(surface: Surface, speeds: np.ndarray) -> np.ndarray:
    """|μ| of the model on the (speed, brake slip) grid, braking."""
    fz, tire = CAR.normal_load, CAR.tire
    kappa = -np.broadcast_to(BRAKE_SLIP, (len(speeds), len(BRAKE_SLIP)))
    mu = np.empty(kappa.shape)
    for i, v in enumerate(speeds):
        a = contact_half_length(fz, float(v), tire)
        cx = slip_stiffness(a, fz, tire)
        mu[i] = -brush_mu(kappa[i], np.full(len(BRAKE_SLIP), fz), cx, BRAKE_SLIP * v, surface,
                          friction_load_factor(fz, tire))
    return mu


def objective_terms(name: str, params: tuple[float, ...]) -> dict[str, float]:
    """Each fitted figure's error divided by its tolerance (|·| ≤ 1 holds it)."""
    ref = BURCKHARDT[name]
    surf = Surface(name, *params, reference=ref)
    mu = _curves(surf, FIT_SPEEDS)
    out: dict[str, float] = {}
    rms = []
    for i, v in enumerate(FIT_SPEEDS):
        m_ref = ref.mu(BRAKE_SLIP, float(v))
        j, jr = int(np.argmax(mu[i])), int(np.argmax(m_ref))
        pk, pk_ref = mu[i, j], m_ref[jr]
        rms.append(np.sqrt(np.mean((mu[i] - m_ref) ** 2)) / pk_ref)
        held = HELD.get(float(v), ())
        if "peak" in held:
            out["peak20"] = (pk / pk_ref - 1) / 0.03
        elif float(v) in HELD:
            out[f"peak{v:g}"] = 0.5 * (pk / pk_ref - 1) / 0.03  # loosely
        if "slip" in held and name != "ice":
            out["slip20"] = (BRAKE_SLIP[j] - BRAKE_SLIP[jr]) / 0.03
            if name in LOOSE_PEAK_SLIP:
                out["slip20"] *= 0.1
        if "lock" in held:
            out[f"lock{v:g}"] = (mu[i, -1] / m_ref[-1] - 1) / (0.05 if v == 20.0 else 0.08)
    out["rms"] = 100 * float(np.sqrt(np.mean(np.square(rms)))) / 3.0
    if name == "dry_asphalt":
        lock3 = float(_curves(surf, np.array([3.0]))[0, -1])
        out["lock3"] = max(0.0, lock3 - 0.98, 0.72 - lock3) / 0.02
    return out


def fit(name: str) -> tuple[tuple[float, ...], dict[str, float]]:
    def objective(p: np.ndarray) -> float:
        e = objective_terms(name, unpack(p))
        held = [abs(x) for k, x in e.items() if k != "rms"]
        return 0.3 * e["rms"] ** 2 + 0.5 * sum(x * x for x in held) + 100 * sum(
            max(0.0, x - 0.9) ** 2 for x in held)

    res = differential_evolution(objective, BOUNDS, seed=1, tol=1e-8, maxiter=200,
                                 polish=True)
    params = unpack(res.x)
    return params, objective_terms(name, params)


def main(names: list[str]) -> None:
    for name in names or list(BURCKHARDT):
        params, terms = fit(name)
        print(f'    "{name}": ({", ".join(f"{v:.4g}" for v in params)}),')
        print("    # error/tolerance: " + ", ".join(f"{k}={v:+.2f}" for k, v in terms.items()))
        for v in (10.0, 20.0, 30.0):
            f = calibration_figures(Surface(name, *params, reference=BURCKHARDT[name]), v)
            print(f"    # {v:g} m/s: " + ", ".join(
                f"{k}={x:.3f}" for k, x in f.items() if k not in ("surface", "speed")))
        sys.stdout.flush()


if __name__ == "__main__":
    main(sys.argv[1:])
