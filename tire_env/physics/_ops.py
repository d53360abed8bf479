"""The few elementwise operations the physics needs, for arrays and for plain floats.

The dynamics are written once, against this small namespace, so one function serves a
batch of wheels (numpy arrays with a leading batch axis) and one wheel (Python floats).
The float path exists for speed: a single env steps ten physics steps per control step
and numpy's per-call overhead on 0-d arrays would dominate. Tests hold both paths equal.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


class _ArrayOps:
    exp = staticmethod(np.exp)
    sqrt = staticmethod(np.sqrt)
    minimum = staticmethod(np.minimum)
    maximum = staticmethod(np.maximum)
    where = staticmethod(np.where)
    copysign = staticmethod(np.copysign)

    @staticmethod
    def clip(x: Any, low: Any, high: Any) -> Any:
        return np.minimum(np.maximum(x, low), high)


def _min(a: float, b: float) -> float:
    return a if a < b else b


def _max(a: float, b: float) -> float:
    return a if a > b else b


def _where(cond: bool, a: float, b: float) -> float:
    return a if cond else b


def _clip(x: float, low: float, high: float) -> float:
    return low if x < low else (high if x > high else x)


class _FloatOps:
    exp = staticmethod(math.exp)
    sqrt = staticmethod(math.sqrt)
    minimum = staticmethod(_min)
    maximum = staticmethod(_max)
    where = staticmethod(_where)
    copysign = staticmethod(math.copysign)
    clip = staticmethod(_clip)


ARRAY = _ArrayOps()
FLOAT = _FloatOps()


def ops_for(x: Any) -> _ArrayOps | _FloatOps:
    """The array namespace for numpy arrays, the float one for Python/numpy scalars."""
    if type(x) is float:
        return FLOAT
    return ARRAY if isinstance(x, np.ndarray) and x.ndim > 0 else FLOAT
