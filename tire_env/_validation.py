"""Boundary checks shared by the parameter dataclasses and the public functions.

Every check raises :class:`ValueError` (or :class:`TypeError` for a value of the wrong
kind) whose message names the parameter, the value it got and what is allowed, so a user
can act on it without reading a traceback from deep inside numpy.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from numbers import Real
from typing import Any

import numpy as np

INF = math.inf


def bounded(default: Any, low: float = -INF, high: float = INF, *, low_open: bool = False,
            high_open: bool = False, doc: str = "") -> Any:
    """A dataclass field carrying its allowed range, checked by :func:`validate_fields`.

    Args:
        default: default value.
        low: lower bound of the allowed range.
        high: upper bound of the allowed range.
        low_open: exclude ``low`` itself (e.g. a mass must be > 0).
        high_open: exclude ``high`` itself.
        doc: unit and meaning, shown in error messages.
    """
    return dataclasses.field(
        default=default,
        metadata={"range": (low, high, low_open, high_open), "doc": doc},
    )


def describe_range(low: float, high: float, low_open: bool, high_open: bool) -> str:
    """Human-readable interval, e.g. ``(0, inf)`` or ``[0, 1]``."""
    left = "(" if low_open or low == -INF else "["
    right = ")" if high_open or high == INF else "]"
    return f"{left}{low:g}, {high:g}{right}"


def check_real(name: str, value: Any, low: float = -INF, high: float = INF, *,
               low_open: bool = False, high_open: bool = False) -> float:
    """Return ``value`` as a float after checking it is a finite real number in range.

    Raises:
        TypeError: ``value`` is not a real number.
        ValueError: ``value`` is NaN, infinite or outside the range.
    """
    if isinstance(value, bool) or not isinstance(value, Real | np.floating | np.integer):
        raise TypeError(f"{name} must be a real number, got {value!r} ({type(value).__name__})")
    x = float(value)
    allowed = describe_range(low, high, low_open, high_open)
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {x!r}; allowed range {allowed}")
    if x < low or x > high or (low_open and x == low) or (high_open and x == high):
        raise ValueError(f"{name}={x!r} is out of range; allowed range {allowed}")
    return x


def validate_fields(obj: Any) -> None:
    """Check every field of a dataclass that was declared with :func:`bounded`."""
    cls = type(obj).__name__
    for f in dataclasses.fields(obj):
        rng = f.metadata.get("range")
        if rng is None:
            continue
        low, high, low_open, high_open = rng
        value = check_real(f"{cls}.{f.name}", getattr(obj, f.name), low, high,
                           low_open=low_open, high_open=high_open)
        object.__setattr__(obj, f.name, value)


def check_choice(name: str, value: Any, choices: Iterable[str]) -> str:
    """Check ``value`` is one of ``choices`` (strings); the message lists them."""
    options = sorted(choices)
    if not isinstance(value, str) or value not in options:
        raise ValueError(f"{name}={value!r} is not valid; choose one of {options}")
    return value
