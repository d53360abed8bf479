"""A direct tire-pressure monitoring sensor (TPMS): the inflation pressure as a car's
valve-stem sensor reports it.

Most cars have one (required on new cars in the US since the 2008 model year, FMVSS 138,
and in the EU since 2014, UN R64/R141). The sensor measures every few seconds and sends
a radio frame about once a minute while driving; the pressure in the frame is one byte:

- **resolution** :data:`RESOLUTION`: 2.5 kPa per count (the Continental/VDO frames of
  Hyundai and Kia; 2.45 kPa in the Huf/Schrader frames of BMW and Audi: the frame
  layouts of the open-source ``rtl_433`` receiver's decoders);
- **accuracy** :data:`ACCURACY`: ±1.5 psi ≈ ±10 kPa over the sensor's temperature range
  (the specification of sensors built on Infineon's SP40 TPMS chip), taken here as 3 σ of a
  fixed offset of each sensor: the error that stays the same from run to run of one
  sensor (calibration, mounting), while the reading still follows the pressure's own
  drift with the gas temperature.

The pressure is the load network's optional third input (:mod:`tire_env.calibration`,
``tire-env reproduce trailer --tpms``): the same load gives another contact length at
another pressure, and the set pressure and the gas temperature drift from run to run
(:mod:`tire_env.sensors.realism`), which the two-input network cannot tell from a load
change.
"""

from __future__ import annotations

from typing import Any

import numpy as np

RESOLUTION = 2500.0
"""Pressure per count of the sensor's radio frame [Pa] (module docstring)."""
ACCURACY = 10e3
"""The sensor's specified accuracy, ± [Pa]: 3 σ of its fixed offset (module docstring)."""


def draw_offset(rng: np.random.Generator, accuracy: float = ACCURACY) -> float:
    """One sensor's fixed offset [Pa]: normal with σ = ``accuracy``/3."""
    return float(rng.normal(0.0, accuracy / 3.0))


def read_pressure(pressure: Any, offset: float = 0.0, resolution: float = RESOLUTION) -> Any:
    """What the sensor reports for the gauge ``pressure`` [Pa]: with its ``offset``, rounded
    to the frame's ``resolution`` (half a count up)."""
    if not resolution > 0.0:
        raise ValueError(f"resolution={resolution!r} must be positive")
    return np.floor((np.asarray(pressure, dtype=float) + offset) / resolution + 0.5) * resolution
