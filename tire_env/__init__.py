"""tire-env: ABS and traction control environments on an intelligent tire.

``import tire_env`` registers ``tire_env/ABS-v0`` and ``tire_env/Traction-v0`` with
Gymnasium (idempotently), so ``gym.make("tire_env/ABS-v0")`` and
``gym.register_envs(tire_env)`` work. Nothing heavy is imported here.
"""

from __future__ import annotations

import gymnasium as gym

__version__ = "0.1.0"

REGISTERED_STEPS = {"tire_env/ABS-v0": None, "tire_env/Traction-v0": None}
"""Registered ``max_episode_steps`` of each id: none. Each task truncates itself, so the
last step's ``info["episode_metrics"]`` is there when it does: a stop at its own time
limit, scaled from the stop's physical bound (:data:`tire_env.envs.abs_env.
STOP_TIME_FACTOR`), so a real stop is never cut at a fixed 60 s; a launch after
:data:`tire_env.envs.traction_env.LAUNCH_TIME_LIMIT` (60 s)."""

ENV_IDS = ("tire_env/ABS-v0", "tire_env/Traction-v0")


def register_envs() -> None:
    """Register the env ids with Gymnasium; calling it again changes nothing."""
    specs = {
        "tire_env/ABS-v0": "tire_env.envs.abs_env:ABSEnv",
        "tire_env/Traction-v0": "tire_env.envs.traction_env:TractionEnv",
    }
    vector = {
        "tire_env/ABS-v0": "tire_env.envs.vector:ABSVectorEnv",
        "tire_env/Traction-v0": "tire_env.envs.vector:TractionVectorEnv",
    }
    for env_id, entry in specs.items():
        if env_id in gym.registry:
            continue
        gym.register(id=env_id, entry_point=entry, max_episode_steps=REGISTERED_STEPS[env_id],
                     vector_entry_point=vector[env_id])


register_envs()
