"""The "slip" action mode: the agent sets the target of a slip loop, not the torque.

A production ABS is two loops: a wheel-slip controller that turns a target slip into a
brake-pressure command at the control rate, and a supervisor that decides which slip to
hold (Savaresi & Tanelli 2010, *Active Braking Control Systems Design for Vehicles*,
ch. 4 and 6). In this mode the learned policy is the supervisor: its action a ∈ [−1, 1]
sets the slip target on a log scale,

    |κ*| = κ_lo · (κ_hi/κ_lo)^((a + 1)/2),   κ_lo, κ_hi = :data:`SLIP_RANGE`,

negative while braking and positive under drive. The inner loop is the PI slip loop of
:class:`agents.classical.PIDSlip` (on the estimated slip, with the feed-forward
R·|μ̂|·F̂z, gains scheduled with speed, conditional integration) at the oracle's gains
(:data:`LOOP_GAINS`), and, braking, the oracle's lead on the brake's lag
(:func:`agents.classical.brake_lead`) from the *measured* hub torque — what the car
knows of its brake — where the oracle reads the true one. A stop starts with the
pressure build of a production ABS (:class:`SlipLoop`, ``build``): the full brake until
the estimated slip first reaches half the target. The log scale gives equal
resolution in relative slip: the catalogue's peaks lie between |κ| ≈ 0.01 (ice) and
0.2 (dry asphalt, ``tire-env curves``).

The loop was chosen by its ceiling (``python scripts/slip_loop_ceiling.py``): given the
true peak slip as its target on the held-out scenarios (estimated observations,
hydraulic brake, the pressure build), ``pid_slip``'s own gains (4, 40) without a lead
reach 0.878 on dry asphalt from 50 km/h and 0.915 from 100 (mean 0.944 over the 14
scenarios); the oracle's gains with the lead reach 0.946 and 0.969 (mean 0.978; the
oracle itself 0.952, 0.974 and 0.981).

Why: on the torque action the best command spans ~25× from ice to dry asphalt and a
policy must find it anew on each surface (and on each side of a μ-jump); the slip at
the friction peak spans ~15× but the loop holds any slip on any surface, so the policy
only learns where the peak is from what the estimates show. Measured (seed 0, the
default training, estimated observations): 0.934 held-out mean efficiency after 100 k
steps and 0.971 at the shipped checkpoint (351 232 steps), where the torque-action
policies of the same training plateau at 0.92–0.95 (``scripts/train_ppo.py
--action-mode slip``; docs/controllers-and-rl.md).

:class:`SlipAction` is the training wrapper; :class:`SlipLoop` is the same loop for a
loaded policy (:class:`agents.rl.Policy` runs it when the policy's metadata says
``"action_mode": "slip"``). A stock ``PPO.load(zip).predict(obs)`` gives the slip
action, not the env action: the loop must run beside it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from agents.classical import PIDSlip, brake_lead

BUILD_UNTIL = 0.5
"""The share of the slip target at which a stop's brake-pressure build ends and the slip
loop takes over (:class:`SlipLoop`): until the estimated slip first reaches it, the loop
commands the full brake and the modulator builds at its rate limit. (On the policy
shipped before the build, 0.5 and 0.8 gave every scenario of the default suite within
0.004 of each other, dry → ice from 50 km/h 0.911 and 0.910.)"""
LOOP_GAINS = (1.0, 10.0)
"""(K_p, K_i) of the inner loop: the oracle's (:class:`agents.classical.Oracle`)."""
SLIP_RANGE = (0.005, 0.30)
"""|κ*| at a = −1 and at a = +1: below ice's peak (|κ| ≈ 0.01) and beyond dry asphalt's
(≈ 0.2), so every surface's peak lies inside with room for the exploration noise."""


def slip_target(action: Any, task: str) -> float:
    """The slip target κ* of a policy action (clipped to [−1, 1]; its first element):
    negative for ``task="abs"``, positive for ``"traction"``."""
    a = float(np.asarray(action, dtype=np.float64).reshape(-1)[0])
    if not math.isfinite(a):
        raise ValueError(f"action must be finite, got {a!r}")
    a = min(max(a, -1.0), 1.0)
    lo, hi = SLIP_RANGE
    mag = lo * (hi / lo) ** (0.5 * (a + 1.0))
    return -mag if task == "abs" else mag


class SlipLoop:
    """The inner loop of the slip mode: the PI slip loop with the target set per step
    (and the lead on the brake's lag while braking).

    Args:
        env: the env the actions are for (wrapped or not; continuous actions).
        fields: the layout of the observations :meth:`action` gets (default: the env's);
            a policy that feeds its network another layout (:meth:`agents.rl.Policy.bind`)
            passes its own, so the loop reads the same values the network does.
        gains: (K_p, K_i) of the PI (the mode's: :data:`LOOP_GAINS`).
        lead: lead the brake's lag while braking (the mode's: True).
        build: while braking, start the stop with the pressure build (the mode's: True):
            the full brake until the estimated slip first reaches :data:`BUILD_UNTIL` of
            the target, as under the driver's full pedal before a production ABS engages
            at incipient lock (Savaresi & Tanelli 2010, ch. 1; Bosch, *Automotive
            Handbook*, 9th ed., "Antilock braking system"). The PI slip loop runs
            throughout (its integrator with it), and its command replaces the full brake
            from then on. Why: the loop's feed-forward is the friction force the wheel
            makes now, ~0 at the onset, so without the build the brake rises at about
            half the modulator's rate over the first ~50 ms (dry asphalt from 50 km/h,
            the policy shipped before: 137, 312, 542 N·m after 10, 20, 30 ms, against 250, 500,
            750 N·m at the rate limit), and a μ-jump early in the stop starts from a higher
            speed (measured in docs/controllers-and-rl.md, "The slip action mode").
    """

    def __init__(self, env: gym.Env, fields: Sequence[str] | None = None, *,
                 gains: tuple[float, float] = LOOP_GAINS, lead: bool = True,
                 build: bool = True):
        base = env.unwrapped
        if base.action_type != "continuous":
            raise ValueError(f"the slip action mode needs action_type='continuous'; the env "
                             f"has {base.action_type!r}")
        if getattr(base, "action_scale", "linear") != "linear":
            raise ValueError("the slip action mode needs the env's linear action scale "
                             f"(action_scale='linear'), got {base.action_scale!r}")
        kp, ki = gains
        self.pid = PIDSlip(env, kp=kp, ki=ki)
        if fields is not None:
            self.pid.fields = {n: i for i, n in enumerate(fields)}
        self.task = self.pid.task
        braking = self.task == "abs"
        self._lag = base.vehicle.brake.time_constant if lead and braking else 0.0
        self._build = build and braking
        self._building = self._build
        # the brake torque the lead starts from: the hub torque sensor ("torque", −τ/τ_max
        # while braking) with estimated observations, the brake itself ("brake") with true
        fields = self.pid.fields
        self._torque_field = "torque" if "torque" in fields else "brake"
        self._torque_sign = -1.0 if self._torque_field == "torque" else 1.0
        if self._lag > 0.0 and self._torque_field not in fields:
            raise ValueError(f"the slip action mode's lead needs the observation field "
                             f"'torque' or 'brake'; this env observes {sorted(fields)}")

    def reset(self) -> None:
        """Start of an episode: the integrator and the derivative's memory are cleared, and
        the stop starts with the pressure build."""
        self.pid.reset()
        self._building = self._build

    def action(self, obs: np.ndarray, policy_action: Any) -> np.ndarray:
        """The env action (linear scale, shape (1,)) that the loop commands on ``obs``
        toward the target of ``policy_action``."""
        return self.command(obs, slip_target(policy_action, self.task))

    def command(self, obs: np.ndarray, target: float) -> np.ndarray:
        """The env action that the loop commands on ``obs`` toward the slip ``target``."""
        p = self.pid
        slip = p.slip(obs)
        u = p.control(slip, target, p.feedforward(obs), p.speed(obs))
        if self._building:
            if abs(slip) < BUILD_UNTIL * abs(target):
                return p.encode(1.0)
            self._building = False
        if self._lag > 0.0:
            now = self._torque_sign * p.field(obs, self._torque_field)
            u = brake_lead(u, max(now, 0.0), p.dt, self._lag)
        return p.encode(u)


class SlipAction(gym.Wrapper):
    """Training wrapper of the slip mode: the agent's action is the slip target
    (:func:`slip_target`), :class:`SlipLoop` turns it into the env's torque action on the
    latest observation."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.loop = SlipLoop(env)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self._obs: np.ndarray | None = None

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self.loop.reset()
        self._obs = obs
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        out = self.env.step(self.loop.action(self._obs, action))
        self._obs = out[0]
        return out
