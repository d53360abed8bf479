"""Independent references for the figures users read: the reward identity, the oracle
against a sweep of constant slip targets, a quarter car's load over bumps and rough roads
driven through the env, and a pinned trajectory digest across processes.

Each reference is computed here, not by the code under test:

* **Reward identity.** The ABS reward (``ABSEnv`` docstring) sums, on a uniform road, to
  ``(T*(v₀) − T*(v_end))/T*(v₀) − d/d* − λ·t_lock/T*``: the first term is the Riemann sum of
  ``Δv/a_max`` against ``T* = ∫ dv/a_max``, down to the speed ``v_end ≤ stop_speed`` the
  episode ends at, ``t_lock`` the time with κ < −0.9 above the stop speed.  The test
  rebuilds the right-hand side from the trajectory and the episode metrics.
* **The oracle.** ``pid_slip`` on the true states, held at constant slip targets over a
  fine grid that brackets the curve's peak, gives the best constant-slip stop; the oracle
  (which tracks the speed-dependent peak) must come within 0.01 of it in efficiency.
* **Bumps and rough roads.** The linear quarter car of the front corner — sprung mass
  ``m·b/L − m_u`` of the half car (exact for the half car's default dynamic index 1,
  where front and rear decouple), the suspension spring and damper, the tire's radial
  stiffness ``k_z(v)`` and damping — integrated here with RK4 at 0.1 ms over the road
  height under the wheel, gives the dynamic load ``k_t(r − z_u) + c_t(ṙ − ż_u)``.  The env's
  multibody world (a pymunk half car) must give the same load change, measured against a
  flat run with the same actions.
* **Trajectory digest.** ``scripts/trajectory_digest.py`` hashes rounded trajectories of a
  few configurations; the digests are pinned in ``tests/data/trajectory_digests.json`` and
  recomputed here in this process and in fresh processes with other hash seeds.  After a
  deliberate change of the physics, re-pin with
  ``PYTHONPATH=. python scripts/trajectory_digest.py --write`` and say why in the commit.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import tire_env  # noqa: F401  (registers the ids)
from agents.classical import make_controller
from tire_env.envs.abs_env import LOCK_SLIP
from tire_env.metrics import ideal_stop, peak_at
from tire_env.params import get_vehicle
from tire_env.physics.road_profile import Bump, RoadProfile, RoughRoad

ROOT = Path(__file__).resolve().parents[1]
ABS = "tire_env/ABS-v0"
UNIFORM = ("dry_asphalt", "wet_asphalt", "dry_concrete", "cobblestone_dry",
           "cobblestone_wet", "snow", "ice")


def _stop(env: gym.Env, ctrl, *, seed: int = 0, options=None):
    """One episode; returns (return, infos)."""
    obs, info = env.reset(seed=seed, options=options)
    ctrl.reset()
    total, infos = 0.0, [info]
    while True:
        obs, r, term, trunc, info = env.step(ctrl.act(obs, info))
        total += r
        infos.append(info)
        if term or trunc:
            return total, infos


# ---- the reward identity ---------------------------------------------------------------------
REWARD_TOL = {"cobblestone_dry": 1e-3}
"""|return − identity| allowed (5e-4 where not listed): the Riemann sum of Δv/a_max(v at the
step's start) against the trapezoid integral of the ideal-time table, so it grows with how
fast the peak moves with speed; measured 5.4e-4 on dry cobblestone (its peak falls from
1.24 at rest to 0.98 at 100 km/h), ≤ 2.4e-4 on asphalt and concrete, ≤ 1e-5 on snow,
1e-15 on ice (a speed-independent peak)."""


def _reward_identity(surface: str, controller: str, kmh: float, lock_penalty: float = 0.1
                     ) -> tuple[float, float]:
    env = gym.make(ABS, surface=surface, observation="both", initial_speed=kmh / 3.6,
                   lock_penalty=lock_penalty)
    ret, infos = _stop(env, make_controller(controller, env))
    base = env.unwrapped
    m = infos[-1]["episode_metrics"]
    dt = base.control_dt
    t_lock = dt * sum(i["true"]["slip"] < LOCK_SLIP and i["true"]["speed"] > base.stop_speed
                      for i in infos[1:])
    v_end = infos[-1]["true"]["speed"]
    t_rest = ideal_stop(v_end, surface, base.vehicle)[1]  # ideal time from v_end to rest
    d, d_star, t_star = m["stopping_distance"], m["ideal_distance"], m["ideal_time"]
    # the distance d and the ideal stop are independent of the reward's bookkeeping
    assert d == pytest.approx(infos[-1]["distance"])
    identity = (t_star - t_rest) / t_star - d / d_star - lock_penalty * t_lock / t_star
    return ret, identity


@pytest.mark.parametrize("surface, controller, kmh, lock_penalty", [
    ("dry_asphalt", "full_brake", 50.0, 0.1),      # locked most of the stop
    ("wet_asphalt", "rule_based", 50.0, 0.5),      # short locks, a heavy penalty
    ("cobblestone_wet", "pid_slip", 50.0, 0.1),
    ("dry_concrete", "oracle", 30.0, 0.1),
    ("snow", "adaptive_slip", 30.0, 0.1),
])
def test_the_return_is_one_minus_d_over_d_star_minus_the_lock_penalty(
        surface: str, controller: str, kmh: float, lock_penalty: float) -> None:
    ret, identity = _reward_identity(surface, controller, kmh, lock_penalty)
    assert ret == pytest.approx(identity, abs=REWARD_TOL.get(surface, 5e-4))


@pytest.mark.slow
@pytest.mark.parametrize("surface", UNIFORM)
@pytest.mark.parametrize("controller", ["full_brake", "rule_based", "pid_slip",
                                        "adaptive_slip", "oracle"])
@pytest.mark.parametrize("kmh", [50.0, 100.0])
def test_the_reward_identity_on_every_surface_controller_and_speed(
        surface: str, controller: str, kmh: float) -> None:
    ret, identity = _reward_identity(surface, controller, kmh)
    assert ret == pytest.approx(identity, abs=REWARD_TOL.get(surface, 5e-4))


# ---- the oracle against the best constant slip -------------------------------------------------
ORACLE_MARGIN = 0.01
"""The oracle's efficiency may fall this far below the best constant-slip stop."""


def _efficiency(env: gym.Env, ctrl, kmh: float) -> float:
    _, infos = _stop(env, ctrl, options={"initial_speed": kmh / 3.6})
    assert "episode_metrics" in infos[-1], "the stop was truncated"
    return infos[-1]["episode_metrics"]["efficiency"]


def _slip_grid(surface: str, kmh: float, points: int, low: float, high: float) -> np.ndarray:
    """Slip targets spaced geometrically from ``low`` to ``high`` times the range of the
    curve's peak slip between rest and v₀ (a bracket; the sweep must find its best inside)."""
    from tire_env.surfaces import SURFACES

    peaks = [abs(peak_at(SURFACES[surface], "passenger_car", v)[1])
             for v in np.linspace(0.0, kmh / 3.6, 8)]
    return -np.geomspace(low * min(peaks), high * max(peaks), points)


def _oracle_against_sweep(surface: str, kmh: float, points: int, low: float, high: float
                          ) -> None:
    env = gym.make(ABS, surface=surface, observation="true")
    oracle = _efficiency(env, make_controller("oracle", env), kmh)
    targets = _slip_grid(surface, kmh, points, low, high)
    effs = [_efficiency(env, make_controller("pid_slip", env, target=float(k)), kmh)
            for k in targets]
    j = int(np.argmax(effs))
    assert 0 < j < len(targets) - 1, f"the best constant slip {targets[j]:.3f} is at the " \
                                     f"edge of the sweep {targets[0]:.3f}..{targets[-1]:.3f}"
    assert oracle >= effs[j] - ORACLE_MARGIN, \
        f"oracle {oracle:.4f} vs constant slip {targets[j]:.3f}: {effs[j]:.4f}"
    assert oracle <= 1.0 and max(effs) <= 1.0


@pytest.mark.parametrize("surface", ["dry_asphalt", "cobblestone_dry"])
def test_the_oracle_is_within_0_01_of_the_best_constant_slip(surface: str) -> None:
    _oracle_against_sweep(surface, 50.0, points=7, low=0.6, high=1.6)


@pytest.mark.slow
@pytest.mark.parametrize("surface", UNIFORM)
@pytest.mark.parametrize("kmh", [30.0, 50.0, 100.0])
def test_the_oracle_against_a_fine_sweep_on_every_surface_and_speed(surface: str, kmh: float
                                                                    ) -> None:
    _oracle_against_sweep(surface, kmh, points=21, low=0.4, high=2.2)


# ---- bumps and rough roads through the env -----------------------------------------------------
def quarter_car_load(vehicle: str, t: np.ndarray, x: np.ndarray, height, slope,
                     dt: float = 2.5e-4) -> np.ndarray:
    """Dynamic tire load [N] of the linear quarter car of the front corner, from rest at
    its static equilibrium, driven by the road height under the wheel at x(t)
    (``height``/``slope`` of the road profile), at the env's times ``t``; classical RK4
    (the highest frequency here, ~270 rad/s of road input, is ω·dt = 0.07)."""
    p = get_vehicle(vehicle)
    su = p.suspension
    m_half = p.total_mass / (p.wheels // 2)
    m_s = m_half * (p.wheelbase - p.cg_to_front) / p.wheelbase - su.unsprung_mass
    m_u, k_s, c_s, c_t = su.unsprung_mass, su.stiffness, su.damping, su.tire_damping
    n = int(round(t[-1] / dt))
    th = np.arange(2 * n + 1) * (dt / 2)  # steps and half steps
    speed = np.gradient(x, t)
    xh, vh = np.interp(th, t, x), np.interp(th, t, speed)
    k_t = np.array([p.tire.vertical_stiffness_at(float(v)) for v in vh])
    r, rdot = height(xh), vh * slope(xh)
    tire_in = k_t * r + c_t * rdot  # the road's push on the hub

    def f(i: int, zs: float, vs: float, zu: float, vu: float) -> tuple[float, ...]:
        fs = k_s * (zs - zu) + c_s * (vs - vu)
        return vs, -fs / m_s, vu, (fs + tire_in[i] - k_t[i] * zu - c_t * vu) / m_u

    y = (0.0, 0.0, 0.0, 0.0)
    load = np.zeros(n + 1)
    h = 0.5 * dt
    for k in range(n):
        i = 2 * k
        k1 = f(i, *y)
        k2 = f(i + 1, *(a + h * b for a, b in zip(y, k1, strict=True)))
        k3 = f(i + 1, *(a + h * b for a, b in zip(y, k2, strict=True)))
        k4 = f(i + 2, *(a + dt * b for a, b in zip(y, k3, strict=True)))
        y = tuple(a + dt / 6.0 * (b + 2.0 * c + 2.0 * d + e)
                  for a, b, c, d, e in zip(y, k1, k2, k3, k4, strict=True))
        load[k + 1] = tire_in[i + 2] - k_t[i + 2] * y[2] - c_t * y[3]
    return np.interp(t, th[::2], load)


def _coast(profile: RoadProfile | None, speed: float, seconds: float):
    """(t, Fz, x) of the front wheel, brake released, sampled every physics step."""
    env = gym.make(ABS, world="multibody", road_profile=profile, observation="true",
                   control_rate_hz=1000.0, initial_speed=speed)
    _, info = env.reset(seed=0)
    rows = [(0.0, info["true"]["normal_load"], info["distance"])]
    release = np.array([-1.0], dtype=np.float32)
    for _ in range(int(round(seconds * 1000))):
        _, _, term, trunc, info = env.step(release)
        rows.append((info["time"], info["true"]["normal_load"], info["distance"]))
        assert not (term or trunc)
    return tuple(np.array(c) for c in zip(*rows, strict=True))


@pytest.mark.parametrize("speed, height, length", [
    (15.0, 0.02, 1.0),   # 67 ms: about the wheel-hop period
    (10.0, 0.03, 2.0),   # a long, slow bump: the body follows (sees the damper)
    (27.78, 0.03, 0.5),  # short and fast: the tire takes it (peak 2x the static load)
])
def test_the_load_over_a_cosine_bump_follows_the_linear_quarter_car(
        speed: float, height: float, length: float) -> None:
    bump = Bump(position=5.0, height=height, length=length)
    profile = RoadProfile(bumps=(bump,))
    seconds = (bump.end + 1.0) / speed
    t, fz, x = _coast(profile, speed, seconds)
    _, fz_flat, _ = _coast(None, speed, seconds)
    change = fz - fz_flat
    before = x < bump.position - 0.05
    assert np.all(change[before] == 0.0)  # nothing moves the load before the bump
    ref = quarter_car_load("passenger_car", t, x, profile.height, profile.slope)
    i, j = int(np.argmax(change)), int(np.argmax(ref))
    # measured: env/linear peak 1.004-1.033, the same millisecond
    assert change[i] == pytest.approx(ref[j], rel=0.06)
    assert abs(t[i] - t[j]) <= 2e-3
    assert ref[j] > 0.3 * fz_flat[0]  # the bump is no small disturbance


def test_the_load_on_a_rough_road_follows_the_linear_quarter_car() -> None:
    rough = RoughRoad.iso8608("C", np.random.default_rng(1), start=1.0, length=12.0)
    profile = RoadProfile(rough=(rough,))
    seconds = 14.0 / 15.0
    t, fz, x = _coast(profile, 15.0, seconds)
    _, fz_flat, _ = _coast(None, 15.0, seconds)
    change = fz - fz_flat
    ref = quarter_car_load("passenger_car", t, x, profile.height, profile.slope)
    # measured: RMS ratio 1.017, correlation 0.9993 (classes A-C, 30 m at 15 m/s)
    assert np.std(change) == pytest.approx(np.std(ref), rel=0.04)
    assert np.corrcoef(change, ref)[0, 1] > 0.995


# ---- the pinned trajectory digest --------------------------------------------------------------
DIGESTS = ROOT / "tests" / "data" / "trajectory_digests.json"
SCRIPT = ROOT / "scripts" / "trajectory_digest.py"


def _digest_module():
    import importlib.util

    spec = importlib.util.spec_from_file_location("trajectory_digest", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_trajectories_match_their_pinned_digests_in_this_process() -> None:
    pinned = json.loads(DIGESTS.read_text())
    mod = _digest_module()
    assert sorted(pinned) == sorted(mod.CASES)
    for name in mod.CASES:
        assert mod.digest(name) == pinned[name], (
            f"trajectory {name!r} changed; if the physics changed on purpose, re-pin with "
            f"`PYTHONPATH=. python scripts/trajectory_digest.py --write`")


@pytest.mark.parametrize("hash_seed", ["12345"])
def test_trajectories_match_their_pinned_digests_in_a_fresh_process(hash_seed: str) -> None:
    env = dict(os.environ, PYTHONHASHSEED=hash_seed,
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    out = subprocess.run([sys.executable, str(SCRIPT)], capture_output=True, text=True,
                         env=env, cwd=ROOT, timeout=300, check=True)
    assert json.loads(out.stdout) == json.loads(DIGESTS.read_text())
