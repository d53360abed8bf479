"""The wrapper every ``gym.make`` of a tire-env id carries (registered with the ids).

:class:`EpisodeMetricsOnTruncation` sits outside the time limit (Gymnasium applies a
spec's ``additional_wrappers`` after its ``TimeLimit``), so when the limit cuts an
episode — the registered ``max_episode_steps`` or the one given to ``gym.make`` — the
last step's ``info["episode_metrics"]`` holds the metrics of the episode so far, as a
terminated episode's does. The env itself only knows termination.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym


class EpisodeMetricsOnTruncation(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Adds ``info["episode_metrics"]`` on a truncated step that lacks it."""

    def __init__(self, env: gym.Env):
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if truncated and "episode_metrics" not in info:
            info["episode_metrics"] = self.env.unwrapped._episode_metrics()
        return obs, reward, terminated, truncated, info
