"""The paper's robot braking experiment (Figs. 12–14), emulated.

The ``robot`` preset (29.5 kg, m_b = 29.5/4 kg, 0.254 m wheels) starts from rest, its
motor brings the wheel to 95 ± 5 rpm at once, holds it for 2 s, then the brake is
applied gradually until the robot stops (the paper: "The brake is then applied
gradually until the robot comes to a complete stop"). The measurements are the wheel
speed (encoder) and the chassis acceleration, the input the measured torque (motor
current × torque constant); the Kalman filter estimates speed, wheel speed and friction
force, the intelligent tire's load network the normal load, hence μ̂ (eq. 13) and the
slip (eq. 14), compared with the truth and with the surface's steady-state curve.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from tire_env.envs.sensing import Sensing
from tire_env.metrics import peak_at
from tire_env.params import get_vehicle
from tire_env.physics.tire import mu_slip_curve
from tire_env.physics.world import QuasiStaticWorld
from tire_env.surfaces import get_surface

TARGET_RPM = 95.0
HOLD_TIME = 2.0
SPEED_KP = 0.3  # [N m / (rad/s)] the wheel-speed loop (stable: K·Δt/J < 1)
BRAKE_RAMP = 100.0  # [N m/s] "applied gradually": past the dry peak in ~0.12 s
MU_JERK_PSD = 5.0e3
"""The filter's PSD of d²μ/dt² for this manoeuvre [1/s³]: a tenth of the default
(estimators.kalman.MU_JERK_PSD, tuned on a car's ABS cycling), for μ here only moves
as the brake ramps in gradually. Chosen as a Kalman filter's process noise is: the mean
NIS of the run inside its 95 % χ² band (measured, seed 0, "paper" sensor: wet 2.00,
dry 1.92, snow 2.16 — with the default 1.74, 1.66, 1.87, below the band: the filter
expected more motion of μ than there was while the motor held the speed)."""


def run(surface: str = "wet_asphalt", seed: int = 0, *, control_rate_hz: float = 100.0,
        t_max: float = 12.0, sensor_realism: str = "paper") -> dict[str, np.ndarray]:
    """Run the manoeuvre; returns per-control-step traces of truth and estimates (the
    in-tire sensor's error sources: ``sensor_realism``, tire_env.sensors.realism)."""
    robot = get_vehicle("robot")
    surf = get_surface(surface)
    world = QuasiStaticWorld(robot, surf, dt=1e-3)
    sub = int(round(1000.0 / control_rate_hz))
    sensing = Sensing(robot, physics_dt=1e-3, sensor_rate_hz=1000.0, samples_per_step=sub,
                      noise=1.0, gnss=False, estimate=True, track_nis=True,
                      realism=sensor_realism, mu_jerk_psd=MU_JERK_PSD)
    rng = np.random.default_rng(seed)
    rpm = TARGET_RPM + float(rng.uniform(-5.0, 5.0))  # the paper: 95 ± 5 rpm
    w_target = rpm * 2.0 * math.pi / 60.0
    world.reset(0.0, omega=0.0)
    sensing.reset(rng, world, None)
    rows: list[tuple[float, ...]] = []
    t, brake_start, stopped_for = 0.0, None, 0.0
    dt_c = 1.0 / control_rate_hz
    while t < t_max:
        w = float(world.state.omega)
        if t < HOLD_TIME + 0.5:  # spin up "at once", then hold ~95 rpm
            drive, brake = SPEED_KP * (w_target - w), 0.0
            phase = 0
        else:
            brake_start = t if brake_start is None else brake_start
            drive, brake = 0.0, BRAKE_RAMP * (t - brake_start)
            phase = 1
        sensing.begin_step()
        for _ in range(sub):
            world.step(brake, drive)
            sensing.record(world)
        t += dt_c
        est = sensing.end_step()
        s, o = world.state, world.outputs
        rows.append((t, phase, float(s.v), est["speed"], float(s.omega), est["wheel_speed"],
                     float(o.fx), est["friction_force"], float(o.fz), est["normal_load"],
                     float(o.mu), est["mu"], float(o.slip), est["slip"], est["nis"],
                     float(o.wheel_torque), est["torque"]))
        if phase == 1 and float(s.v) <= 0.0:
            stopped_for += dt_c
            if stopped_for > 0.3:
                break
    keys = ("t", "phase", "speed", "speed_est", "omega", "omega_est", "fx", "fx_est", "fz",
            "fz_est", "mu", "mu_est", "slip", "slip_est", "nis", "torque", "torque_est")
    out = {k: np.array(c) for k, c in zip(keys, zip(*rows, strict=True), strict=True)}
    out["surface"] = np.array(surface)
    out["rpm"] = np.array(rpm)
    return out


def figures(tr: dict[str, np.ndarray]) -> dict[str, float]:
    """The figures of the experiment (see :func:`reproduce`)."""
    robot = get_vehicle("robot")
    surf = get_surface(str(tr["surface"]))
    moving = tr["speed"] > 0.05
    vmax = float(np.max(tr["speed"]))
    spd_rmse = float(np.sqrt(np.mean((tr["speed_est"] - tr["speed"])[moving] ** 2)))
    re = robot.rolling_radius
    w_rmse = float(np.sqrt(np.mean((re * (tr["omega_est"] - tr["omega"]))[moving] ** 2)))
    f_rmse = float(np.sqrt(np.mean((tr["fx_est"] - tr["fx"])[moving] ** 2)))
    f_peak = float(np.max(np.abs(tr["fx"])))
    settled = (tr["t"] > 0.5) & moving
    load_err = float(100 * np.mean(np.abs(tr["fz_est"][settled] / tr["fz"][settled] - 1)))
    # the saturated part of the braking: slip past the true curve's peak
    brake = (tr["phase"] == 1) & moving
    mu_pk, k_pk = peak_at(surf, robot, float(np.median(tr["speed"][brake])),
                          robot.normal_load)
    sat = brake & (tr["slip_est"] < k_pk)
    mu_sat_est = mu_sat_true = rel = math.nan
    if np.any(sat):
        curve = np.array([float(mu_slip_curve(surf, max(k, -1.0), normal_load=fz, speed=v,
                                              tire=robot.tire))
                          for k, fz, v in zip(tr["slip_est"][sat], tr["fz"][sat],
                                              tr["speed"][sat], strict=True)])
        mu_sat_est = float(np.median(np.abs(tr["mu_est"][sat])))
        mu_sat_true = float(np.median(np.abs(curve)))
        rel = abs(mu_sat_est / mu_sat_true - 1.0)
    nis = tr["nis"][(tr["t"] > 0.5) & moving]
    return {
        "speed_rmse_mps": spd_rmse, "speed_rmse_pct": 100 * spd_rmse / vmax,
        "wheel_speed_rmse": w_rmse, "friction_force_rmse_n": f_rmse,
        "friction_force_rmse_pct": 100 * f_rmse / f_peak,
        "normal_load_error_pct": load_err, "mu_saturation_estimated": mu_sat_est,
        "mu_saturation_true": mu_sat_true, "mu_saturation_error_pct": 100 * rel,
        "mu_peak_true": mu_pk, "nis_mean": float(np.mean(nis)), "nis_samples": float(len(nis)),
        "max_speed_mps": vmax, "rpm": float(tr["rpm"]),
    }


def plots(tr: dict[str, np.ndarray], out_dir: str | Path, *, fmt: str = "png",
          dpi: int | None = None) -> list[Path]:
    """Fig. 12 (R·ω measured vs estimated), Fig. 13 (speed), each with its residual
    panel, and Fig. 14 (μ̂ vs κ̂ over the true curve)."""
    from tire_env import _plotting

    dpi = dpi or _plotting.DEFAULT_DPI
    robot = get_vehicle("robot")
    out = Path(out_dir)
    re = robot.rolling_radius
    surface = str(tr["surface"])
    paths = []
    for name, (a, b, la, lb, yl, title) in {
        "fig12_wheel_speed": (re * tr["omega"], re * tr["omega_est"], "measured R·ω",
                              "estimated R·ω̂", "wheel speed R·ω [m/s]",
                              f"Fig. 12: wheel speed, robot on {surface}"),
        "fig13_speed": (tr["speed"], tr["speed_est"], "true v", "estimated v̂",
                        "longitudinal speed [m/s]",
                        f"Fig. 13: vehicle speed, robot on {surface}"),
    }.items():
        fig = _plotting.estimate_figure(tr["t"], a, b, title=title, ylabel=yl, true_label=la,
                                        est_label=lb)
        paths.append(_plotting.save(fig, out / name, fmt, dpi))
    surf = get_surface(surface)
    brake = (tr["phase"] == 1) & (tr["speed"] > 0.05)
    plt = _plotting.pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(-tr["slip_est"][brake], -tr["mu_est"][brake], ".", ms=3, label="estimated (κ̂, μ̂)")
    k = np.linspace(0, 1, 201)
    v_med = float(np.median(tr["speed"][brake])) if np.any(brake) else 1.0
    ax.plot(k, -mu_slip_curve(surf, -k, normal_load=robot.normal_load, speed=v_med,
                              tire=robot.tire), "k-",
            label=f"true curve ({surf.name}, {v_med:.2f} m/s, Fz {robot.normal_load:.0f} N)")
    ax.set(xlabel="brake slip −κ [-]", ylabel="−μ [-]", xlim=(0, 1),
           title=f"Fig. 14: estimated friction against slip, robot on {surface}")
    ax.legend()
    paths.append(_plotting.save(fig, out / "fig14_mu_slip", fmt, dpi))
    return paths


def reproduce(surface: str = "wet_asphalt", seed: int = 0, json_path: str | None = None,
              plots_dir: str | None = None, *, fmt: str = "png",
              dpi: int | None = None) -> dict[str, Any]:
    """Run, compute the figures, optionally write JSON and plots (as ``fmt``)."""
    tr = run(surface, seed)
    figs = {"surface": surface, "seed": seed, **figures(tr)}
    if json_path:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(json.dumps(figs, indent=2))
    if plots_dir:
        figs["plots"] = [str(p) for p in plots(tr, plots_dir, fmt=fmt, dpi=dpi)]
    return figs
