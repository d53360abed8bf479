"""Hypothesis settings profiles (select with ``HYPOTHESIS_PROFILE``; default "ci").

* ``ci``: 300 examples per property test, no deadline (an env step costs ~1 ms, a
  multibody reset more; timing is not what the properties are about), derandomized so
  a CI run is repeatable (the same 300 examples every time, no example database).
* ``soak``: 3000 random examples per property test (new ones every run), for long runs
  beside ``scripts/soak.py``.
* ``dev``: 30 examples, for a quick local loop.
"""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

_COMMON = {"deadline": None, "suppress_health_check": [HealthCheck.too_slow],
           "print_blob": True}
settings.register_profile("ci", max_examples=300, derandomize=True, database=None,
                          **_COMMON)
settings.register_profile("soak", max_examples=3000, **_COMMON)
settings.register_profile("dev", max_examples=30, **_COMMON)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
