"""The μ–slip table of the surface catalogue against its reference curves, and its plot."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tire_env.params import get_vehicle
from tire_env.physics.tire import mu_slip_curve
from tire_env.surfaces import SURFACES, Surface, get_surface

CALIBRATION_SPEED = 20.0
"""Speed of the catalogue calibration [m/s] (passenger car, static load)."""

BRAKE_SLIP = np.linspace(0.0, 1.0, 401)


def calibration_figures(surface: str | Surface) -> dict[str, float | str]:
    """Peak μ, slip at the peak, locked-wheel μ and RMS error against the reference.

    Braking side, passenger car at its static load and :data:`CALIBRATION_SPEED`; slips
    are brake slips s = −κ. Without a reference the ``ref_*`` figures are NaN.
    """
    surf = get_surface(surface)
    car = get_vehicle("passenger_car")
    mu = -mu_slip_curve(surf, -BRAKE_SLIP, normal_load=car.normal_load,
                        speed=CALIBRATION_SPEED, tire=car.tire)
    i = int(np.argmax(mu))
    row: dict[str, float | str] = {
        "surface": surf.name, "peak_mu": float(mu[i]), "peak_slip": float(BRAKE_SLIP[i]),
        "lock_mu": float(mu[-1]),
    }
    ref = surf.reference
    if ref is None:
        row.update(ref_peak_mu=float("nan"), ref_peak_slip=float("nan"),
                   ref_lock_mu=float("nan"), rms_pct_of_peak=float("nan"))
        return row
    mu_ref = ref.mu(BRAKE_SLIP)
    s_pk, mu_pk = ref.peak()
    row.update(ref_peak_mu=mu_pk, ref_peak_slip=s_pk, ref_lock_mu=float(mu_ref[-1]),
               rms_pct_of_peak=float(100 * np.sqrt(np.mean((mu - mu_ref) ** 2)) / mu_pk))
    return row


def calibration_table() -> list[dict[str, float | str]]:
    """:func:`calibration_figures` of every catalogue surface."""
    return [calibration_figures(name) for name in SURFACES]


def format_table(rows: list[dict[str, float | str]]) -> str:
    """Fixed-width text table (also pasteable as Markdown)."""
    head = ("| surface | peak μ (ref) | peak slip (ref) | locked μ (ref) | RMS % of peak |\n"
            "|---|---|---|---|---|")
    lines = [head]
    for r in rows:
        lines.append(
            f"| {r['surface']} | {r['peak_mu']:.3f} ({r['ref_peak_mu']:.3f}) | "
            f"{r['peak_slip']:.3f} ({r['ref_peak_slip']:.3f}) | "
            f"{r['lock_mu']:.3f} ({r['ref_lock_mu']:.3f}) | {r['rms_pct_of_peak']:.2f} |")
    return "\n".join(lines)


def plot_curves(path: str | Path, *, fmt: str | None = None, dpi: int | None = None) -> Path:
    """A figure of every catalogue curve (solid) over its Burckhardt reference (dashed);
    the format from ``fmt`` or the path's ending (PNG if neither)."""
    from tire_env import _plotting

    car = get_vehicle("passenger_car")
    curves = [{"label": name, "slip": BRAKE_SLIP,
               "mu": -mu_slip_curve(surf, -BRAKE_SLIP, normal_load=car.normal_load,
                                    speed=CALIBRATION_SPEED, tire=car.tire),
               "ref_mu": None if surf.reference is None else surf.reference.mu(BRAKE_SLIP)}
              for name, surf in SURFACES.items()]
    fig = _plotting.curves_figure(
        curves, title=f"Brush tire (solid) vs Burckhardt (dashed), passenger car, "
                      f"{CALIBRATION_SPEED:g} m/s")
    return _plotting.save(fig, path, fmt, dpi or _plotting.DEFAULT_DPI)
