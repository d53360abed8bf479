"""The one compilation switch of the compiled kernels: :func:`njit`.

Every kernel (the simulator's ``tire_env.core``, the Kalman filter's
:mod:`estimators.kf_kernel`) is plain scalar Python compiled by numba with
``njit(cache=True, nogil=True)`` (no ``fastmath``: the kernels keep IEEE semantics, so a
compiled and an uncompiled run give the same floats up to the libm of the platform).
Compiled code is cached next to the sources (``__pycache__``), so only the first import on
a machine pays the compilation (docs/benchmarks.md gives the cold and warm times).

Where numba is not installed, or with ``NUMBA_DISABLE_JIT=1`` (numba's own switch), the
same functions run as ordinary Python: slowly, with the same results.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

try:  # pragma: no cover - exercised by the environment, not by a branch of the tests
    import numba as _numba
except ImportError:  # pragma: no cover
    _numba = None

JIT = _numba is not None and not _numba.config.DISABLE_JIT
"""True when the kernels are compiled (numba importable and not disabled)."""


def njit(fn: Callable[..., Any] | None = None, *, inline: bool = False) -> Any:
    """Compile ``fn`` with ``numba.njit(cache=True, nogil=True)``, or return it unchanged
    where numba is missing (numba itself honours ``NUMBA_DISABLE_JIT``). ``inline=True``
    (as ``@njit(inline=True)``) has numba inline the function into its compiled callers:
    for the small per-sample helpers that a kernel calls in its innermost loop, where a
    call costs more than the arithmetic."""
    if fn is None:
        return lambda f: njit(f, inline=inline)
    if _numba is None:  # pragma: no cover
        return fn
    return _numba.njit(cache=True, nogil=True, inline="always" if inline else "never")(fn)
