"""Samples of an intelligent tire as CSV, and the estimator run on them.

The format is one header line and one row per sample, comma separated::

    t,circumferential,encoder_angle,speed[,radial,lateral,...]

with ``t`` [s] strictly increasing (a lost sample is simply absent, or its
acceleration empty/NaN), ``circumferential`` acceleration [m/s^2] positive in the
sensor's direction of motion, ``encoder_angle`` [rad] unwrapped (increasing while the
wheel rolls forward) and ``speed`` [m/s] the vehicle's (GNSS/VBOX, held between fixes).
Other columns are kept but not used. Lines starting with ``#`` are comments. The same
code runs on emulated and on logged data; this module never imports ``tire_env``.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from estimators.contact_patch import PatchConfig, estimate_contact_patch
from estimators.load_net import LoadNetwork

REQUIRED = ("t", "circumferential", "encoder_angle", "speed")
"""Columns the estimator needs."""


def write_samples_csv(path: str | Path, t: Any, circumferential: Any, encoder_angle: Any,
                      speed: Any, **extra: Any) -> Path:
    """Write samples in the format above (extra columns by keyword, e.g. ``radial=``)."""
    cols = {"t": t, "circumferential": circumferential, "encoder_angle": encoder_angle,
            "speed": speed, **extra}
    arrs = {k: np.asarray(v, dtype=float).ravel() for k, v in cols.items()}
    n = len(arrs["t"])
    for k, a in arrs.items():
        if len(a) != n:
            raise ValueError(f"{k} has {len(a)} values but t has {n}")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with p.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(list(arrs))
        for row in zip(*arrs.values(), strict=True):
            w.writerow([repr(float(v)) if math.isfinite(v) else "" for v in row])
    return p


def _rows(reader: Any, p: Path) -> Any:
    """(data row number + 1, fields) of ``reader``; a csv.Error (a field over 131 072
    characters, a NUL byte) becomes a ValueError naming the row."""
    k = 1
    while True:
        k += 1
        try:
            row = next(reader)
        except StopIteration:
            return
        except csv.Error as err:
            raise ValueError(f"samples file {str(p)!r}, data row {k - 1}: {err}") from None
        yield k, row


def read_samples_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read a samples CSV into arrays by column name (empty cells become NaN).

    Raises:
        ValueError: missing file, missing required columns (named), ragged or
            non-numeric rows (the line is named).
    """
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"samples file {str(p)!r} does not exist")
    # utf-8-sig: a spreadsheet's byte-order mark is not part of the first column's name
    with p.open(newline="", encoding="utf-8-sig", errors="replace") as fh:
        lines = (line for line in fh if line.strip() and not line.lstrip().startswith("#"))
        reader = csv.reader(lines)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise ValueError(f"samples file {str(p)!r} is empty") from None
        except csv.Error as err:  # e.g. a field over the csv module's size limit
            raise ValueError(f"samples file {str(p)!r}, header: {err}") from None
        missing = [c for c in REQUIRED if c not in header]
        if missing:
            raise ValueError(f"samples file {str(p)!r} lacks the columns {missing} (it has "
                             f"{header})")
        rows: list[list[float]] = []
        for k, row in _rows(reader, p):
            if len(row) != len(header):
                raise ValueError(f"samples file {str(p)!r}, data row {k - 1}: {len(row)} fields, "
                                 f"header has {len(header)}")
            try:
                rows.append([float(v) if v.strip() else math.nan for v in row])
            except ValueError:
                raise ValueError(f"samples file {str(p)!r}, data row {k - 1}: not a number in "
                                 f"{row}") from None
    data = np.array(rows, dtype=float).reshape(-1, len(header))
    return {name: data[:, i] for i, name in enumerate(header)}


def estimate_from_csv(path: str | Path, *, sample_rate_hz: float | None = None,
                      network: LoadNetwork | None = None, patch_angle: float | None = None,
                      full_scale: float | None = None, config: PatchConfig | None = None,
                      radial_axis: bool = False) -> dict[str, Any]:
    """Length parameter (and load, with a network) of every revolution in a CSV.

    Args:
        path: the samples (format above).
        sample_rate_hz: nominal rate [Hz]; default the median spacing of ``t``.
        network: a load network; its sample rate must match the data's.
        patch_angle: encoder angle of the contact centre [rad] (default: located).
        full_scale: the sensor's saturation level [m/s^2], to flag clipped peaks.
        config: estimator settings.
        radial_axis: read the file's ``radial`` column too and remove the axis tilt's
            share of it (:func:`~estimators.contact_patch.axis_tilt`).

    Returns:
        ``{"sample_rate_hz", "patch_angle", "revolutions": [...]}``, one dictionary per
        revolution (the :class:`~estimators.contact_patch.RevolutionEstimate` fields, plus
        ``load`` and ``load_in_range`` when a network is given: None for invalid ones).
    """
    d = read_samples_csv(path)
    t = d["t"]
    if len(t) < 2:
        raise ValueError(f"samples file {str(path)!r} has fewer than 2 samples")
    if sample_rate_hz is None:
        dt = np.diff(t)
        if not np.all(np.isfinite(dt)) or float(np.median(dt)) <= 0.0:
            raise ValueError("t must be finite and strictly increasing")
        sample_rate_hz = 1.0 / float(np.median(dt))
    if network is not None:
        network.check_compatible(sample_rate_hz=sample_rate_hz)
    if radial_axis and "radial" not in d:
        raise ValueError(f"radial_axis=True needs a 'radial' column; samples file "
                         f"{str(path)!r} has {sorted(d)}")
    est = estimate_contact_patch(t, d["circumferential"], d["encoder_angle"], d["speed"],
                                 sample_rate_hz=sample_rate_hz, patch_angle=patch_angle,
                                 full_scale=full_scale, config=config,
                                 radial=d["radial"] if radial_axis else None)
    rows = []
    reasons = est.reasons
    for k in range(len(est)):
        row: dict[str, Any] = {
            "revolution": int(est.revolution[k]), "t_start": float(est.t_start[k]),
            "t_end": float(est.t_end[k]), "t_entry": float(est.t_entry[k]),
            "t_exit": float(est.t_exit[k]), "length": float(est.length[k]),
            "length_unrefined": float(est.length_unrefined[k]), "speed": float(est.speed[k]),
            "valid": bool(est.valid[k]), "reason": reasons[k]}
        if network is not None:
            if est.valid[k]:
                load, ok = network.predict_one(float(est.length[k]), float(est.speed[k]))
                row["load"], row["load_in_range"] = float(load), bool(ok)
            else:
                row["load"], row["load_in_range"] = None, None
        rows.append(row)
    return {"sample_rate_hz": float(sample_rate_hz), "patch_angle": float(est.patch_angle),
            "revolutions": rows}
