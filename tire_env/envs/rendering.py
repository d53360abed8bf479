"""Side view of the wheel, its μ–slip operating point and short traces (pygame).

pygame is imported lazily; without it a :class:`gymnasium.error.DependencyNotInstalled`
names the ``[render]`` extra. ``rgb_array`` draws offscreen; ``human`` opens a window.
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
_SURFACE_COLOURS = {
    "dry_asphalt": (70, 70, 75), "wet_asphalt": (45, 55, 80), "dry_concrete": (150, 150, 140),
    "cobblestone_dry": (120, 100, 80), "cobblestone_wet": (85, 75, 70),
    "snow": (230, 235, 245), "ice": (170, 210, 235),
}


EXAGGERATION = 3.0
"""The pitch is drawn this many times larger (a 1 g dive is ~50 mrad); the suspension
travel (a few cm) to scale."""


def chassis_geometry(env: Any) -> tuple[float, float]:
    """(pitch [rad], front suspension compression [m]) as drawn: the multibody world's,
    the pitch times :data:`EXAGGERATION`; zeros for the quasi-static world (no chassis)."""
    chassis = getattr(env.world, "chassis", None)
    if chassis is None:
        return 0.0, 0.0
    return EXAGGERATION * float(chassis.pitch), float(chassis.suspension_front)


def _pygame() -> Any:
    try:
        import pygame
    except ImportError as err:  # pragma: no cover - depends on the install
        raise DependencyNotInstalled(
            "rendering needs pygame: pip install 'tire-env[render]'") from err
    return pygame


class Renderer:
    """Draws one env; holds the pygame surface, the traces and the window if human."""

    def __init__(self, env: Any, *, human: bool):
        self.pg = _pygame()
        self.env = env
        self.human = human
        if not human:
            os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        self.pg.init()
        self.font = self.pg.font.Font(None, 18)
        self.window = self.pg.display.set_mode((WIDTH, HEIGHT)) if human else None
        self.clock = self.pg.time.Clock() if human else None
        self.canvas = self.pg.Surface((WIDTH, HEIGHT))
        self.traces: dict[str, deque] = {k: deque(maxlen=TRACE_LEN) for k in (
            "v", "v_est", "slip", "slip_est")}
        self._curve_key: tuple | None = None
        self._curve: np.ndarray | None = None

    def close(self) -> None:
        if self.window is not None:
            self.pg.display.quit()
        self.window = None

    def _text(self, s: str, pos: tuple[int, int], colour=(20, 20, 20)) -> None:
        self.canvas.blit(self.font.render(s, True, colour), pos)

    def draw(self) -> np.ndarray | None:
        pg, env = self.pg, self.env
        info = env._info()
        t, e = info["true"], info["estimated"]
        self.traces["v"].append(t["speed"])
        self.traces["v_est"].append(e["speed"])
        self.traces["slip"].append(t["slip"])
        self.traces["slip_est"].append(e["slip"])
        c = self.canvas
        c.fill((250, 250, 250))
        self._draw_wheel(t, info)
        self._draw_curve(t, e)
        self._draw_traces()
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
        brake = info["brake_torque"] / env.vehicle.brake.max_torque
        pg.draw.rect(c, (200, 40, 40), (20, 440, int(360 * min(brake, 1.0)), 12))
        self._text("brake", (20, 424))

    def _draw_curve(self, t: dict[str, float], e: dict[str, float]) -> None:
        pg, c, env = self.pg, self.canvas, self.env
        x0, y0, w, h = 440, 40, 340, 200
        surf = env.world.surface
        braking = env.task == "abs"
        key = (surf, round(t["speed"], 0), braking)
        k = np.linspace(0.0, 1.0, 101)
        if key != self._curve_key:
            self._curve = np.abs(mu_slip_curve(surf, -k if braking else k,
                                               normal_load=max(t["normal_load"], 1.0),
                                               speed=max(t["speed"], 0.0),
                                               tire=env.vehicle.tire))
            self._curve_key = key
        assert self._curve is not None
        mu_max = 1.4
        pg.draw.rect(c, (235, 235, 235), (x0, y0, w, h))
        pts = [(x0 + w * ki, y0 + h - h * mi / mu_max) for ki, mi in zip(k, self._curve,
                                                                          strict=True)]
        pg.draw.lines(c, (40, 40, 40), False, pts, 2)
        for slip, mu, col in ((t["slip"], t["mu"], (220, 40, 40)),
                              (e["slip"], e["mu"], (40, 80, 220))):
            s_ = min(max(abs(slip), 0.0), 1.0)
            m_ = min(abs(mu), mu_max)
            pg.draw.circle(c, col, (int(x0 + w * s_), int(y0 + h - h * m_ / mu_max)), 6)
        self._text("|μ| vs |slip|: true (red), estimated (blue)", (x0, y0 - 16))

    def _draw_traces(self) -> None:
        pg, c = self.pg, self.canvas
        x0, y0, w, h = 440, 280, 340, 170
        pg.draw.rect(c, (235, 235, 235), (x0, y0, w, h))
        vmax = max(max(self.traces["v"], default=1.0), 1.0)
        n = len(self.traces["v"])
        if n < 2:
            return
        xs = [x0 + w * i / (TRACE_LEN - 1) for i in range(n)]
        for key, col, scale, off in (("v", (220, 40, 40), vmax, 0.0),
                                     ("v_est", (40, 80, 220), vmax, 0.0),
                                     ("slip", (200, 120, 0), 1.0, 1.0),
                                     ("slip_est", (0, 150, 120), 1.0, 1.0)):
            vals = np.clip(np.asarray(self.traces[key]) / scale + off, 0.0, 1.0)
            pg.draw.lines(c, col, False,
                          [(x, y0 + h - h * v) for x, v in zip(xs, vals, strict=True)], 2)
        self._text("speed (red true, blue est.), slip+1 (orange true, green est.)",
                   (x0, y0 - 16))
