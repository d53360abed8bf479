"""argparse value types shared by the ``tire-env`` sub-commands."""

from __future__ import annotations

import argparse


def seed(text: str) -> int:
    """A seed: an integer in [0, 2^63) (what numpy's generators accept)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if not 0 <= value < 2**63:
        raise argparse.ArgumentTypeError(f"{text!r} is out of range; allowed 0 to 2^63-1")
    return value
