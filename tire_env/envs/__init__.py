"""The Gymnasium environments (the API only; physics lives in tire_env.physics)."""

from tire_env.envs.abs_env import ABSEnv
from tire_env.envs.traction_env import TractionEnv

__all__ = ["ABSEnv", "TractionEnv"]
