"""Lazy matplotlib import with a clear message naming the ``[render]`` extra."""

from __future__ import annotations

from typing import Any


def pyplot() -> Any:
    """matplotlib.pyplot on the non-interactive Agg backend."""
    try:
        import matplotlib
    except ImportError as err:  # pragma: no cover - depends on the install
        raise ImportError(
            "plots need matplotlib: pip install 'tire-env[render]'") from err
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
