"""The core's compilation switch: :func:`estimators._jit.njit` (the estimators' kernels
and the simulator's are compiled the same way; ``estimators`` never imports ``tire_env``,
so the switch lives there)."""

from __future__ import annotations

from estimators._jit import JIT, njit

__all__ = ["JIT", "njit"]
