"""The μ–slip table of the surface catalogue against its reference curves (the speed-extended
Burckhardt curves at 10, 20 and 30 m/s), and its plot."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tire_env.params import get_vehicle
from tire_env.physics.tire import mu_slip_curve
from tire_env.surfaces import SURFACES, Surface, get_surface

CALIBRATION_SPEED = 20.0
"""Speed of the catalogue's main calibration point [m/s] (passenger car, static load)."""

TABLE_SPEEDS = (10.0, 20.0, 30.0)
"""Speeds of the curves table [m/s]: the calibration speed and one either side."""

BRAKE_SLIP = np.linspace(0.0, 1.0, 401)


def calibration_figures(surface: str | Surface, speed: float = CALIBRATION_SPEED
                        ) -> dict[str, float | str]:
    """Peak μ, slip at the peak, locked-wheel μ and RMS error against the reference.

    Braking side, passenger car at its static load and ``speed`` [m/s]; slips are brake
    slips s = −κ; the reference is the speed-extended Burckhardt curve at that speed
    (:class:`~tire_env.surfaces.Burckhardt`). Without a reference the ``ref_*`` figures
    are NaN.
    """
    surf = get_surface(surface)
    car = get_vehicle("passenger_car")
    mu = -mu_slip_curve(surf, -BRAKE_SLIP, normal_load=car.normal_load, speed=speed,
                        tire=car.tire)
    i = int(np.argmax(mu))
    row: dict[str, float | str] = {
        "surface": surf.name, "speed": float(speed), "peak_mu": float(mu[i]),
        "peak_slip": float(BRAKE_SLIP[i]), "lock_mu": float(mu[-1]),
    }
    ref = surf.reference
    if ref is None:
        row.update(ref_peak_mu=float("nan"), ref_peak_slip=float("nan"),
                   ref_lock_mu=float("nan"), rms_pct_of_peak=float("nan"))
        return row
    mu_ref = ref.mu(BRAKE_SLIP, speed)
    s_pk, mu_pk = ref.peak(speed)
    row.update(ref_peak_mu=mu_pk, ref_peak_slip=s_pk, ref_lock_mu=float(mu_ref[-1]),
               rms_pct_of_peak=float(100 * np.sqrt(np.mean((mu - mu_ref) ** 2)) / mu_pk))
    return row


def calibration_table(speeds: tuple[float, ...] = TABLE_SPEEDS) -> list[dict[str, float | str]]:
    """:func:`calibration_figures` of every catalogue surface at each speed."""
    return [calibration_figures(name, v) for name in SURFACES for v in speeds]


def format_table(rows: list[dict[str, float | str]]) -> str:
    """Fixed-width text table (also pasteable as Markdown); the model's figure first and
    the reference's in parentheses, the last column the deviations from the tolerances'
    point of view (peak μ %, peak slip, locked μ %)."""
    head = ("| surface | v [m/s] | peak μ (ref) | peak slip (ref) | locked μ (ref) | "
            "RMS % of peak | Δpeak % / Δslip / Δlocked % |\n"
            "|---|---|---|---|---|---|---|")
    lines = [head]
    for r in rows:
        d_pk = 100 * (r["peak_mu"] / r["ref_peak_mu"] - 1)
        d_sl = r["peak_slip"] - r["ref_peak_slip"]
        d_lk = 100 * (r["lock_mu"] / r["ref_lock_mu"] - 1)
        lines.append(
            f"| {r['surface']} | {r['speed']:g} | {r['peak_mu']:.3f} ({r['ref_peak_mu']:.3f}) | "
            f"{r['peak_slip']:.3f} ({r['ref_peak_slip']:.3f}) | "
            f"{r['lock_mu']:.3f} ({r['ref_lock_mu']:.3f}) | {r['rms_pct_of_peak']:.2f} | "
            f"{d_pk:+.1f} / {d_sl:+.3f} / {d_lk:+.1f} |")
    return "\n".join(lines)


def plot_curves(path: str | Path, *, fmt: str | None = None, dpi: int | None = None) -> Path:
    """A figure of every catalogue curve (solid) over its Burckhardt reference (dashed);
    the format from ``fmt`` or the path's ending (PNG if neither)."""
    from tire_env import _plotting

    car = get_vehicle("passenger_car")
    curves = [{"label": name, "slip": BRAKE_SLIP,
               "mu": -mu_slip_curve(surf, -BRAKE_SLIP, normal_load=car.normal_load,
                                    speed=CALIBRATION_SPEED, tire=car.tire),
               "ref_mu": None if surf.reference is None else surf.reference.mu(BRAKE_SLIP, CALIBRATION_SPEED)}
              for name, surf in SURFACES.items()]
    fig = _plotting.curves_figure(
        curves, title=f"Brush tire (solid) vs Burckhardt (dashed), passenger car, "
                      f"{CALIBRATION_SPEED:g} m/s")
    return _plotting.save(fig, path, fmt, dpi or _plotting.DEFAULT_DPI)
