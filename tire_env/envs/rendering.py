"""Side view of the wheel, its μ–slip operating point and traces of the stop (pygame).

The frame has three panels: the wheel on the road with its force arrows (the road's
friction force F_x and normal force F_z at the contact patch, to scale against F_z) and
the actuator bars (brake torque on ABS-v0, drive torque on Traction-v0, both with their
values); the μ–slip curve of the surface under the wheel at the current speed and load
with the true (red) and estimated (blue) operating points, the peak slip κ* as a line
and numbered axes scaled to that surface; and the last :data:`TRACE_LEN` control steps
of speed and slip, true and estimated, on numbered axes.

The traces are sampled at every control step (:class:`Traces`, fed by the env whenever a
``render_mode`` is set), not only when :meth:`render` is called. ``human`` mode runs at
real time: the env's ``metadata["render_fps"]`` is its control rate and the window's
clock ticks at it.

pygame is imported lazily, with its audio driver set to ``dummy`` first and only its
display (``human``) and font modules initialised, so no audio device is opened and
``rgb_array`` needs no display. Without pygame a
:class:`gymnasium.error.DependencyNotInstalled` names the ``[render]`` extra.
"""

from __future__ import annotations

import math
import os
from collections import deque
from typing import Any

import numpy as np
from gymnasium.error import DependencyNotInstalled

from tire_env.physics.tire import mu_slip_curve

WIDTH, HEIGHT = 800, 480
TRACE_LEN = 300
"""Control steps kept in the trace panel (3 s at the default 100 Hz)."""
_SURFACE_COLOURS = {
    "dry_asphalt": (70, 70, 75), "wet_asphalt": (45, 55, 80), "dry_concrete": (150, 150, 140),
    "cobblestone_dry": (120, 100, 80), "cobblestone_wet": (85, 75, 70),
    "snow": (230, 235, 245), "ice": (170, 210, 235),
}
TRUE_COLOUR = (220, 40, 40)
EST_COLOUR = (40, 80, 220)
INK = (20, 20, 20)

EXAGGERATION = 3.0
"""The pitch is drawn this many times larger (a 1 g dive is ~50 mrad); the suspension
travel (a few cm) to scale."""

TRACE_KEYS = ("t", "v", "v_est", "slip", "slip_est", "mu", "mu_est")


def chassis_geometry(env: Any) -> tuple[float, float]:
    """(pitch [rad], front suspension compression [m]) as drawn: the multibody world's,
    the pitch times :data:`EXAGGERATION`; zeros for the quasi-static world (no chassis)."""
    chassis = getattr(env.world, "chassis", None)
    if chassis is None:
        return 0.0, 0.0
    return EXAGGERATION * float(chassis.pitch), float(chassis.suspension_front)


class Traces:
    """The last :data:`TRACE_LEN` control steps of :data:`TRACE_KEYS` (no pygame needed);
    the env records one row per reset and per step while a ``render_mode`` is set."""

    def __init__(self, maxlen: int = TRACE_LEN):
        self.data: dict[str, deque] = {k: deque(maxlen=maxlen) for k in TRACE_KEYS}

    def clear(self) -> None:
        for d in self.data.values():
            d.clear()

    def record(self, info: dict[str, Any]) -> None:
        t, e = info["true"], info["estimated"]
        for key, value in (("t", info["time"]), ("v", t["speed"]), ("v_est", e["speed"]),
                           ("slip", t["slip"]), ("slip_est", e["slip"]), ("mu", t["mu"]),
                           ("mu_est", e["mu"])):
            self.data[key].append(float(value))

    def __len__(self) -> int:
        return len(self.data["t"])

    def array(self, key: str) -> np.ndarray:
        return np.asarray(self.data[key], dtype=float)


def _pygame() -> Any:
    # before pygame is imported: no audio device, no banner
    os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
    except ImportError as err:  # pragma: no cover - depends on the install
        raise DependencyNotInstalled(
            "rendering needs pygame: pip install 'tire-env[render]'") from err
    return pygame


def nice_ticks(low: float, high: float, count: int = 5) -> list[float]:
    """Round tick values (1, 2 or 5 × 10^k apart) covering [low, high]."""
    span = max(high - low, 1e-12)
    raw = span / max(count - 1, 1)
    mag = 10.0 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1.0, 2.0, 5.0, 10.0) if m * mag >= raw)
    first = math.ceil(low / step - 1e-9) * step
    ticks = []
    x = first
    while x <= high + 1e-9 * span:
        ticks.append(round(x, 12))
        x += step
    return ticks


def _fmt(x: float) -> str:
    return f"{x:.3g}" if x != 0 else "0"


class Renderer:
    """Draws one env; holds the pygame surface, the curve cache and the window if human."""

    def __init__(self, env: Any, *, human: bool):
        if not human:
            os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        self.pg = _pygame()
        self.env = env
        self.human = human
        self.pg.font.init()
        self.font = self.pg.font.Font(None, 18)
        self.small = self.pg.font.Font(None, 15)
        if human:
            self.pg.display.init()
            self.window = self.pg.display.set_mode((WIDTH, HEIGHT))
            self.pg.display.set_caption(f"tire-env {type(env).__name__}")
            self.clock = self.pg.time.Clock()
        else:
            self.window, self.clock = None, None
        self.canvas = self.pg.Surface((WIDTH, HEIGHT))
        self._curve_key: tuple | None = None
        self._curve: np.ndarray | None = None
        self.mu_axis = (0.0, 1.0)
        """The μ axis of the last frame (1.2 × the larger of the curve's peak and the
        operating points)."""

    def close(self) -> None:
        if self.window is not None:
            self.pg.display.quit()
        self.window = None

    def _text(self, s: str, pos: tuple[float, float], colour=INK, *, small: bool = False,
              anchor: str = "topleft") -> None:
        img = (self.small if small else self.font).render(s, True, colour)
        rect = img.get_rect(**{anchor: (int(pos[0]), int(pos[1]))})
        self.canvas.blit(img, rect)

    def draw(self) -> np.ndarray | None:
        pg, env = self.pg, self.env
        info = env._info()
        traces = env._traces
        if len(traces) == 0:
            traces.record(info)
        t, e = info["true"], info["estimated"]
        c = self.canvas
        c.fill((250, 250, 250))
        self._draw_wheel(t, info)
        self._draw_curve(t, e)
        self._draw_traces(traces, t["slip_peak"])
        self._text(f"t = {info['time']:.2f} s   x = {t['distance']:.1f} m   "
                   f"v = {t['speed'] * 3.6:.1f} km/h   surface: {t['surface']}", (10, 8))
        if self.human:
            assert self.window is not None and self.clock is not None
            self.window.blit(c, (0, 0))
            pg.event.pump()
            pg.display.flip()
            self.clock.tick(env.metadata["render_fps"])
            return None
        return np.transpose(np.array(pg.surfarray.pixels3d(c)), (1, 0, 2)).copy()

    # ---- wheel, forces and actuator bars --------------------------------------------------
    def _arrow(self, start: tuple[float, float], vec: tuple[float, float], colour: tuple,
               label: str) -> None:
        pg, c = self.pg, self.canvas
        end = (start[0] + vec[0], start[1] + vec[1])
        length = math.hypot(*vec)
        if length < 2.0:
            return
        pg.draw.line(c, colour, start, end, 4)
        ux, uy = vec[0] / length, vec[1] / length
        head = 10.0
        left = (end[0] - head * ux + 0.5 * head * uy, end[1] - head * uy - 0.5 * head * ux)
        right = (end[0] - head * ux - 0.5 * head * uy, end[1] - head * uy + 0.5 * head * ux)
        pg.draw.polygon(c, colour, [end, left, right])
        if label:
            self._text(label, (end[0] + 6 * ux, end[1] + 6 * uy - 6), colour, small=True)

    def _bar(self, y: int, label: str, value: float, full: float, unit: str,
             colour: tuple) -> None:
        pg, c = self.pg, self.canvas
        frac = min(max(value / full, 0.0), 1.0) if full > 0 else 0.0
        pg.draw.rect(c, (225, 225, 225), (20, y, 360, 12))
        pg.draw.rect(c, colour, (20, y, int(360 * frac), 12))
        pg.draw.rect(c, (120, 120, 120), (20, y, 360, 12), 1)
        self._text(f"{label} {value:,.0f} / {full:,.0f} {unit}", (20, y - 15), small=True)

    def _draw_wheel(self, t: dict[str, float], info: dict[str, Any]) -> None:
        pg, c, env = self.pg, self.canvas, self.env
        road_y, cx = 300, 200
        scale = 120.0 / env.vehicle.tire.radius * 0.8
        r = env.vehicle.tire.radius * scale
        colour = _SURFACE_COLOURS.get(t["surface"], (90, 90, 90))
        pg.draw.rect(c, colour, (0, road_y, 400, 30))
        # chassis: pitch and suspension travel of the multibody world, exaggerated
        pitch, travel = chassis_geometry(env)
        drop = travel * scale  # compression lowers the body toward the hub [px]
        body = [(-150, -r - 90), (150, -r - 90), (150, -r - 40), (-150, -r - 40)]
        pts = [(cx + x * math.cos(pitch) - y * math.sin(pitch),
                road_y - r + drop + x * math.sin(pitch) + y * math.cos(pitch) + r)
               for x, y in body]
        pg.draw.polygon(c, (120, 140, 170), pts)
        hub = (cx, int(road_y - r))
        top = road_y - r + drop - 90 * math.cos(pitch)  # strut top, in the body above the hub
        pg.draw.circle(c, (30, 30, 30), hub, int(r))
        pg.draw.circle(c, (160, 160, 160), hub, int(0.55 * r))
        ang = float(env.world.state.angle)
        for k in range(5):
            a = ang + 2 * math.pi * k / 5
            pg.draw.line(c, (90, 90, 90), hub,
                         (hub[0] + 0.55 * r * math.sin(a), hub[1] + 0.55 * r * math.cos(a)), 3)
        # the suspension spring, over the rim: from the strut top to the hub
        coils = [(cx + (12 if k % 2 else -12) * (0 < k < 9), top + (hub[1] - top) * k / 9)
                 for k in range(10)]
        pg.draw.lines(c, (230, 190, 40), False, coils, 3)
        half = 0.5 * t["contact_length"] * scale
        pg.draw.line(c, (220, 60, 40), (cx - half, road_y), (cx + half, road_y), 5)
        # forces on the tire at the contact patch: F_z up, F_x along the road (the vehicle
        # moves to the right), 100 px = the static load
        px_per_n = 100.0 / max(env.vehicle.normal_load, 1.0)
        fz, fx = t["normal_load"], t["friction_force"]
        self._arrow((cx + 1.15 * r, road_y), (0.0, -fz * px_per_n), (40, 140, 60), "")
        self._arrow((cx, road_y + 15), (fx * px_per_n, 0.0), (200, 90, 20), "")
        self._text(f"Fz {fz:,.0f} N", (cx + 1.15 * r + 6, road_y - 14), (40, 140, 60),
                   small=True)
        self._text(f"Fx {fx:,.0f} N (road on tire)   contact length "
                   f"{t['contact_length'] * 1e3:.0f} mm", (10, road_y + 36), (200, 90, 20),
                   small=True)
        v = env.vehicle
        if env.task == "abs":
            self._bar(400, "brake torque", info["brake_torque"], v.brake.max_torque, "N m",
                      (200, 40, 40))
        else:
            self._bar(400, "drive torque", info["drive_torque"], v.motor.max_torque, "N m",
                      (40, 150, 60))
            self._bar(445, "brake torque", info["brake_torque"], v.brake.max_torque, "N m",
                      (200, 40, 40))

    # ---- μ–slip panel ----------------------------------------------------------------------
    def _axes(self, rect: tuple[int, int, int, int], xlim: tuple[float, float],
              ylim: tuple[float, float], xlabel: str, ylabel: str) -> Any:
        """Draw a panel with numbered ticks; returns the data→pixel mapping."""
        pg, c = self.pg, self.canvas
        x0, y0, w, h = rect
        pg.draw.rect(c, (238, 238, 238), rect)
        pg.draw.rect(c, (120, 120, 120), rect, 1)

        def to_px(x: float, y: float) -> tuple[float, float]:
            fx = (x - xlim[0]) / (xlim[1] - xlim[0])
            fy = (y - ylim[0]) / (ylim[1] - ylim[0])
            return x0 + w * min(max(fx, 0.0), 1.0), y0 + h - h * min(max(fy, 0.0), 1.0)

        for tx in nice_ticks(*xlim):
            px, _ = to_px(tx, ylim[0])
            pg.draw.line(c, (210, 210, 210), (px, y0), (px, y0 + h))
            self._text(_fmt(tx), (px, y0 + h + 2), small=True, anchor="midtop")
        for ty in nice_ticks(*ylim):
            _, py = to_px(xlim[0], ty)
            pg.draw.line(c, (210, 210, 210), (x0, py), (x0 + w, py))
            self._text(_fmt(ty), (x0 - 3, py), small=True, anchor="midright")
        self._text(xlabel, (x0 + w, y0 + h + 14), small=True, anchor="topright")
        self._text(ylabel, (x0, y0 - 2), small=True, anchor="bottomleft")
        return to_px

    def _draw_curve(self, t: dict[str, float], e: dict[str, float]) -> None:
        pg, c, env = self.pg, self.canvas, self.env
        surf = env.world.surface
        braking = env.task == "abs"
        key = (surf, round(t["speed"], 0), round(t["normal_load"], -1), braking)
        k = np.linspace(0.0, 1.0, 201)
        if key != self._curve_key:
            self._curve = np.abs(mu_slip_curve(surf, -k if braking else k,
                                               normal_load=max(t["normal_load"], 1.0),
                                               speed=max(t["speed"], 0.0),
                                               tire=env.vehicle.tire))
            self._curve_key = key
        assert self._curve is not None
        mu_top = 1.2 * max(float(np.max(self._curve)), abs(t["mu"]), abs(e["mu"]), 0.05)
        self.mu_axis = (0.0, mu_top)
        to_px = self._axes((450, 45, 320, 165), (0.0, 1.0), (0.0, mu_top),
                           "brake slip |κ|" if braking else "drive slip κ", "|μ|")
        pg.draw.lines(c, (40, 40, 40), False,
                      [to_px(ki, mi) for ki, mi in zip(k, self._curve, strict=True)], 2)
        k_star = abs(t["slip_peak"])
        top, bottom = to_px(k_star, mu_top), to_px(k_star, 0.0)
        pg.draw.line(c, (120, 120, 120), top, bottom, 1)
        self._text(f"κ* {k_star:.3f}", (top[0] + 3, top[1] + 2), small=True)
        for slip, mu, col in ((t["slip"], t["mu"], TRUE_COLOUR), (e["slip"], e["mu"], EST_COLOUR)):
            px, py = to_px(min(abs(slip), 1.0), abs(mu))
            pg.draw.circle(c, col, (int(px), int(py)), 6)
        self._text(f"true κ {t['slip']:+.3f}  μ {t['mu']:+.3f}", (450, 232), TRUE_COLOUR,
                   small=True)
        self._text(f"estimated κ {e['slip']:+.3f}  μ {e['mu']:+.3f}", (610, 232), EST_COLOUR,
                   small=True)

    # ---- traces ----------------------------------------------------------------------------
    def _draw_traces(self, traces: Traces, k_star: float) -> None:
        pg, c = self.pg, self.canvas
        n = len(traces)
        ts = traces.array("t")
        window = TRACE_LEN * self.env.control_dt
        t_end = max(float(ts[-1]) if n else 0.0, window)
        xlim = (t_end - window, t_end)
        v_top = 1.1 * max(float(np.max(traces.array("v"))) if n else 1.0, 1.0)
        slips = np.abs(traces.array("slip")) if n else np.zeros(1)
        k_top = min(1.05, max(1.2 * float(np.max(slips)), 1.5 * abs(k_star), 0.02))
        panels = ((270, (0.0, v_top), "v [m/s]", ("v", "v_est")),
                  (375, (0.0, k_top), "|κ| [-]", ("slip", "slip_est")))
        for y, ylim, label, keys in panels:
            to_px = self._axes((450, y, 320, 70), xlim, ylim, "t [s]", label)
            if n < 2:
                continue
            for key, col, width in zip(keys, (TRUE_COLOUR, EST_COLOUR), (4, 1), strict=True):
                vals = np.abs(traces.array(key))
                pg.draw.lines(c, col, False,
                              [to_px(float(x), float(v)) for x, v in zip(ts, vals, strict=True)],
                              width)
        self._text("true (red), estimated (blue)", (770, 256), small=True, anchor="topright")

