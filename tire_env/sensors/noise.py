"""Standard normals of one generator, drawn ahead in blocks.

A sensor that needs a few normals every control step pays numpy's per-call overhead
(~1–2 µs) for each draw. :class:`NormalBlocks` draws a block at once and hands out
slices: ``Generator.standard_normal`` gives the same numbers however the draws are cut
(PCG64's ziggurat keeps no state between calls beyond the bit generator), so a sensor
that takes *all* its normals from one :class:`NormalBlocks` draws exactly what it drew
one call at a time. It pickles with its buffer and position, so a restored sensor
continues with the same numbers.
"""

from __future__ import annotations

import numpy as np

BLOCK = 640
"""Normals drawn per refill (64 control steps of 10 samples)."""


class NormalBlocks:
    """The standard normals of ``rng`` in order, drawn ``block`` at a time.

    Args:
        rng: the generator; nothing else may draw from it (that would reorder the numbers).
        block: normals per refill (at least what one :meth:`take` asks for is drawn).
    """

    def __init__(self, rng: np.random.Generator, block: int = BLOCK) -> None:
        self.rng = rng
        self.block = int(block)
        self._buf = np.empty(0)
        self._pos = 0

    def take(self, count: int) -> np.ndarray:
        """The next ``count`` normals (a read-only view into the block)."""
        pos, buf = self._pos, self._buf
        end = pos + count
        if end > len(buf):
            rest = buf[pos:]
            buf = np.concatenate((rest, self.rng.standard_normal(max(self.block,
                                                                     count - len(rest)))))
            buf.flags.writeable = False
            self._buf, pos, end = buf, 0, count
        self._pos = end
        return buf[pos:end]

    def __getstate__(self) -> dict:
        # only what is still to come: the block pickles small however far it is used
        return {"rng": self.rng, "block": self.block, "buf": self._buf[self._pos:].copy()}

    def __setstate__(self, state: dict) -> None:
        self.rng, self.block = state["rng"], state["block"]
        self._buf, self._pos = state["buf"], 0
        self._buf.flags.writeable = False
