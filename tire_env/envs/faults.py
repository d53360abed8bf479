"""Sensor faults, injected between the sensors and the estimators (the ``faults=`` keyword).

A :class:`Fault` says what goes wrong, on which sensor, from when and for how long; the
:class:`FaultInjector` applies a schedule of them to the samples of every control step
before the :class:`~estimators.pipeline.EstimatorPipeline` sees them, so the estimators
meet the fault as they would on a real car (they are told nothing; what they detect is
in ``info["estimated"]["faults"]`` and the ``valid_*`` flags). ``info["faults"]`` holds
the kinds injected at the end of the step (the truth, for scoring).

Kinds (``Fault.kind``) and what each does to the samples while it is active:

============== ===================================================================
dropout        samples lost (NaN) on ``sensor`` (tire_accel, chassis_accel, encoder,
               torque): all of them (``probability`` 1) or each with ``probability``
saturation     ``sensor`` (tire_accel or chassis_accel) clipped at ±``limit`` [m/s^2]
               (a low range: 10 g in the tire, 0.4 g on the chassis by default)
encoder_stuck  encoder angle and speed frozen at their last values
missing_counts the encoder misses ``counts`` counts at random instants, ``rate`` times a
               second: the angle falls behind (and the M/T speed of that sample dips);
               the index pulse restores the count when the fault clears
bias_step      ``bias`` [m/s^2] added to the chassis accelerometer (clipped at its range)
gnss_outage    no GNSS fixes (needs ``gnss=True``; refused without it)
delay          the samples of ``sensor`` (tire_accel, chassis_accel, encoder, torque or
               all) arrive ``delay`` samples late: each active sample reports the one
               ``delay`` samples earlier (held from before the fault where needed); when
               the fault clears the stream jumps back to the present
============== ===================================================================

``start`` and ``duration`` [s] are episode time (``duration=math.inf``: to the end of the
episode). ``faults="random"`` draws one to three faults per episode (kinds, times and
parameters) from the env's generators. All randomness of the faults (random dropouts,
missing-count instants, the random draw) comes from a generator spawned from the env's
``np_random`` at reset, drawn after the sensors' own, so the sensor noise of an episode
with faults is the noise of the same episode without them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from estimators.pipeline import StepSamples
from tire_env._validation import check_choice, check_real

FAULT_KINDS = ("dropout", "saturation", "encoder_stuck", "missing_counts", "bias_step",
               "gnss_outage", "delay")
"""The kinds of fault :class:`Fault` accepts."""
SENSORS = ("tire_accel", "chassis_accel", "encoder", "torque")
"""Sensors a dropout or a delay can hit."""
PRESETS = ("random",)
"""String values of ``faults=``."""

# kind -> {parameter: default}; a parameter not listed does not apply to the kind
_PARAMS: dict[str, dict[str, Any]] = {
    "dropout": {"sensor": "tire_accel", "probability": 1.0},
    "saturation": {"sensor": "tire_accel", "limit": None},
    "encoder_stuck": {},
    "missing_counts": {"counts": 64, "rate": 20.0},
    "bias_step": {"bias": 0.5},
    "gnss_outage": {},
    "delay": {"sensor": "encoder", "delay": 10},
}
_SENSORS_OF = {"dropout": SENSORS, "saturation": ("tire_accel", "chassis_accel"),
               "delay": SENSORS + ("all",)}
SATURATION_LIMIT = {"tire_accel": 5 * 9.81, "chassis_accel": 0.4 * 9.81}
"""Default clip level of a saturation fault by sensor [m/s^2]: a range set too low. The
in-tire level is below the car tire's circumferential edge peaks at braking speeds (on
the MF-Swift footprint ≈ 8–9 g at 85 km/h, ≈ 4 g at 50 km/h), the chassis level below a
dry-road stop's deceleration."""
MAX_DELAY = 1000
"""Largest delay [samples]."""


def _check_int(name: str, value: Any, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise TypeError(f"{name} must be an integer, got {value!r} ({type(value).__name__})")
    if not low <= int(value) <= high:
        raise ValueError(f"{name}={value!r} is out of range; allowed an integer in "
                         f"[{low}, {high}]")
    return int(value)


@dataclass(frozen=True)
class Fault:
    """One sensor fault (see the module docstring for the kinds).

    Attributes:
        kind: one of :data:`FAULT_KINDS`.
        start: episode time at which it begins [s].
        duration: how long it lasts [s] (``math.inf``: to the end of the episode).
        sensor: dropout / saturation / delay: the sensor hit.
        probability: dropout: share of the samples lost, in (0, 1] [-].
        limit: saturation: clip level [m/s^2] (default :data:`SATURATION_LIMIT`).
        bias: bias_step: the added accelerometer bias [m/s^2], non-zero.
        delay: delay: how late the samples arrive [samples].
        counts: missing_counts: counts lost at each instant.
        rate: missing_counts: instants per second [Hz].

    A parameter that does not belong to the kind is an error (it would be ignored).
    """

    kind: str
    start: float = 0.0
    duration: float = math.inf
    sensor: str | None = None
    probability: float | None = None
    limit: float | None = None
    bias: float | None = None
    delay: int | None = None
    counts: int | None = None
    rate: float | None = None

    def __post_init__(self) -> None:
        kind = check_choice("Fault.kind", self.kind, FAULT_KINDS)
        object.__setattr__(self, "start", check_real("Fault.start", self.start, 0.0, 1e6))
        if isinstance(self.duration, float | int) and not isinstance(self.duration, bool) \
                and self.duration == math.inf:
            object.__setattr__(self, "duration", math.inf)
        else:
            object.__setattr__(self, "duration", check_real(
                "Fault.duration", self.duration, 0.0, 1e6, low_open=True))
        params = _PARAMS[kind]
        for f in fields(self)[3:]:
            value = getattr(self, f.name)
            if f.name not in params:
                if value is not None:
                    raise ValueError(f"Fault(kind={kind!r}): {f.name}={value!r} does not apply; "
                                     f"{kind} takes {sorted(params) or 'no parameters'}")
                continue
            if value is None:
                value = params[f.name]
            object.__setattr__(self, f.name, self._check(kind, f.name, value))
        if kind == "saturation" and self.limit is None:
            object.__setattr__(self, "limit", SATURATION_LIMIT[self.sensor])

    def _check(self, kind: str, name: str, value: Any) -> Any:
        label = f"Fault.{name}"
        if name == "sensor":
            return check_choice(label, value, _SENSORS_OF[kind])
        if name == "probability":
            return check_real(label, value, 0.0, 1.0, low_open=True)
        if name == "limit":
            return None if value is None else check_real(label, value, 0.0, 1e5, low_open=True)
        if name == "bias":
            b = check_real(label, value, -50.0, 50.0)
            if b == 0.0:
                raise ValueError(f"{label}=0.0 is not valid; a bias step must be non-zero, "
                                 "allowed [-50, 50] m/s^2 without 0")
            return b
        if name == "delay":
            return _check_int(label, value, 1, MAX_DELAY)
        if name == "counts":
            return _check_int(label, value, 1, 10**6)
        if name == "rate":
            return check_real(label, value, 0.0, 1e3, low_open=True)
        raise AssertionError(name)  # pragma: no cover

    @property
    def end(self) -> float:
        """Time at which the fault clears [s] (inf if it does not)."""
        return self.start + self.duration

    def active(self, t: float) -> bool:
        """Is the fault active at episode time ``t`` [s]?"""
        return self.start <= t < self.end


FaultSpec = tuple[Fault, ...] | str
"""A resolved ``faults=`` value: a schedule of faults, or a preset name."""

_FIELD_NAMES = tuple(f.name for f in fields(Fault))


def _as_fault(item: Any, where: str) -> Fault:
    if isinstance(item, Fault):
        return item
    if isinstance(item, Mapping):
        unknown = sorted(str(k) for k in item if k not in _FIELD_NAMES)
        if unknown:
            raise ValueError(f"{where}: unknown fault field(s) {unknown}; a fault takes "
                             f"{list(_FIELD_NAMES)}")
        if "kind" not in item:
            raise ValueError(f"{where}: a fault needs a 'kind', one of {list(FAULT_KINDS)}")
        try:
            return Fault(**dict(item))
        except (TypeError, ValueError) as err:
            raise type(err)(f"{where}: {err}") from None
    raise TypeError(f"{where} must be a Fault or a dict of its fields, got "
                    f"{type(item).__name__}")


def resolve_faults(value: Any) -> FaultSpec:
    """The ``faults=`` keyword → a tuple of :class:`Fault` or a preset name.

    Accepts None (no faults), a preset name (:data:`PRESETS`), one :class:`Fault` or dict,
    or a list/tuple of them. Raises ValueError/TypeError naming ``faults``.
    """
    if value is None:
        return ()
    if isinstance(value, str):
        return check_choice("faults", value, PRESETS)
    if isinstance(value, Fault | Mapping):
        return (_as_fault(value, "faults"),)
    if isinstance(value, list | tuple):
        return tuple(_as_fault(item, f"faults[{i}]") for i, item in enumerate(value))
    raise TypeError(f"faults must be None, {list(PRESETS)[0]!r}, a Fault, a dict or a list of "
                    f"them, got {type(value).__name__}")


def random_faults(rng: np.random.Generator, *, gnss: bool, horizon: float = 2.0,
                  max_faults: int = 3) -> tuple[Fault, ...]:
    """One to ``max_faults`` faults with kinds, times and parameters drawn from ``rng``.

    Each starts uniformly in [0.05, ``horizon``] s and lasts 0.05–1 s; a GNSS outage is
    drawn only when GNSS is in use.
    """
    kinds = [k for k in FAULT_KINDS if gnss or k != "gnss_outage"]
    out = []
    for _ in range(int(rng.integers(1, max_faults + 1))):
        kind = kinds[int(rng.integers(len(kinds)))]
        start = float(rng.uniform(0.05, horizon))
        duration = float(rng.uniform(0.05, 1.0))
        kw: dict[str, Any] = {}
        if kind == "dropout":
            kw["sensor"] = SENSORS[int(rng.integers(len(SENSORS)))]
            kw["probability"] = 1.0 if rng.random() < 0.5 else float(rng.uniform(0.05, 0.5))
        elif kind == "saturation":
            kw["sensor"] = ("tire_accel", "chassis_accel")[int(rng.integers(2))]
            kw["limit"] = SATURATION_LIMIT[kw["sensor"]] * float(rng.uniform(0.5, 2.0))
        elif kind == "missing_counts":
            kw["counts"] = int(rng.integers(16, 512))
            kw["rate"] = float(rng.uniform(5.0, 50.0))
        elif kind == "bias_step":
            kw["bias"] = float(rng.choice([-1.0, 1.0]) * rng.uniform(0.3, 3.0))
        elif kind == "delay":
            kw["sensor"] = (SENSORS + ("all",))[int(rng.integers(len(SENSORS) + 1))]
            kw["delay"] = int(rng.integers(1, 40))
        out.append(Fault(kind, start=start, duration=duration, **kw))
    return tuple(out)


# --- injection ---------------------------------------------------------------------------

# the StepSamples fields each sensor's samples live in
_STREAMS = {"tire_accel": ("circumferential",), "chassis_accel": ("accel",),
            "encoder": ("encoder_angle", "encoder_omega"), "torque": ("torque",)}
_STREAMS["all"] = sum((_STREAMS[s] for s in SENSORS), ())


class FaultInjector:
    """Applies a fault schedule to the samples of each control step.

    Args:
        spec: the resolved ``faults=`` value (:func:`resolve_faults`).
        sample_rate_hz: sensor sample rate [Hz].
        encoder_resolution: angle of one encoder count [rad].
        accel_range: the chassis accelerometer's full scale [m/s^2].
        gnss: whether a GNSS receiver is fitted (for the random draw).
    """

    def __init__(self, spec: FaultSpec, *, sample_rate_hz: float, encoder_resolution: float,
                 accel_range: float, gnss: bool) -> None:
        self.spec = spec
        self.fs = float(sample_rate_hz)
        self.res = float(encoder_resolution)
        self.accel_range = float(accel_range)
        self.gnss = bool(gnss)
        self.faults: tuple[Fault, ...] = spec if isinstance(spec, tuple) else ()
        self._rng = np.random.default_rng(0)
        self._prepare()

    def __bool__(self) -> bool:
        return bool(self.spec)

    def _prepare(self) -> None:
        self._delay_len = max((f.delay for f in self.faults if f.kind == "delay"), default=0)
        self._hist: dict[str, np.ndarray] = {}
        self._state: dict[int, Any] = {}  # per fault: frozen values / count offset
        self._prev: tuple[float, float] | None = None  # last delivered (angle, ω)

    def reset(self, rng: np.random.Generator) -> None:
        """New episode: the fault generator, the schedule (drawn for "random"), no state."""
        self._rng = rng
        if self.spec == "random":
            self.faults = random_faults(rng, gnss=self.gnss)
        self._prepare()

    def active_kinds(self, t: float) -> tuple[str, ...]:
        """Kinds of the faults active at time ``t`` (sorted, without repeats)."""
        return tuple(sorted({f.kind for f in self.faults if f.active(t)}))

    def apply(self, s: StepSamples) -> StepSamples:
        """The samples of one control step as the faulty sensors deliver them."""
        t = s.t
        t0, t1 = float(t[0]), float(t[-1])
        out: dict[str, np.ndarray] = {}

        def arr(name: str) -> np.ndarray:
            if name not in out:
                out[name] = np.array(getattr(s, name), dtype=float)
            return out[name]

        if self._delay_len:
            self._apply_delays(s, arr)
        for i, f in enumerate(self.faults):
            pending = i in self._state
            if f.kind == "delay" or (not pending and (t1 < f.start or t0 >= f.end)):
                continue
            on = (t >= f.start) & (t < f.end)
            kind = f.kind
            if kind == "dropout":
                lost = on if f.probability >= 1.0 else on & (self._rng.random(len(t))
                                                             < f.probability)
                for name in _STREAMS[f.sensor]:
                    arr(name)[lost] = np.nan
            elif kind == "saturation":
                name = _STREAMS[f.sensor][0]
                a = arr(name)
                a[on] = np.clip(a[on], -f.limit, f.limit)
            elif kind == "bias_step":
                a = arr("accel")
                a[on] = np.clip(a[on] + f.bias, -self.accel_range, self.accel_range)
            elif kind == "gnss_outage":
                if s.gnss is not None:
                    arr("gnss")[on] = np.nan
            elif kind == "encoder_stuck":
                self._stuck(i, on, arr)
            elif kind == "missing_counts":
                self._missing(i, f, on, arr)
        if self._faults_touch_encoder:
            ang, om = (out.get("encoder_angle", s.encoder_angle),
                       out.get("encoder_omega", s.encoder_omega))
            self._prev = (float(ang[-1]), float(om[-1]))
        return s._replace(**out) if out else s

    @property
    def _faults_touch_encoder(self) -> bool:
        return any(f.kind in ("encoder_stuck", "missing_counts") for f in self.faults)

    def _stuck(self, i: int, on: np.ndarray, arr: Any) -> None:
        ang, om = arr("encoder_angle"), arr("encoder_omega")
        if not on.any():  # cleared: the encoder reads the present again
            self._state.pop(i, None)
            return
        if i not in self._state:
            j0 = int(np.argmax(on))
            if j0 > 0:
                self._state[i] = (float(ang[j0 - 1]), float(om[j0 - 1]))
            elif self._prev is not None:
                self._state[i] = self._prev
            else:
                self._state[i] = (float(ang[0]), float(om[0]))
        a0, w0 = self._state[i]
        ang[on] = a0
        om[on] = w0
        if not on[-1]:
            self._state.pop(i, None)

    def _missing(self, i: int, f: Fault, on: np.ndarray, arr: Any) -> None:
        ang, om = arr("encoder_angle"), arr("encoder_omega")
        prev = float(self._state.get(i, 0.0))
        lost = np.zeros(len(on))
        n_on = int(on.sum())
        if n_on:
            events = self._rng.random(n_on) < f.rate / self.fs
            # the offset carries over within the fault; the index pulse clears it after
            lost[on] = np.cumsum(events) * (f.counts * self.res) + (prev if on[0] else 0.0)
        offset = np.where(on, lost, 0.0)
        step = np.diff(offset, prepend=prev)
        ang -= offset
        om -= step * self.fs  # the M/T speed of a sample counts the edges it saw
        if offset[-1] != 0.0:
            self._state[i] = float(offset[-1])
        else:
            self._state.pop(i, None)

    def _apply_delays(self, s: StepSamples, arr: Any) -> None:
        t = s.t
        k = len(t)
        h = self._delay_len
        delays = [f for f in self.faults if f.kind == "delay"]
        names = sorted({n for f in delays for n in _STREAMS[f.sensor]})
        for name in names:
            raw = np.asarray(getattr(s, name), dtype=float)
            hist = self._hist.get(name)
            if hist is None:  # before the first sample: hold it
                hist = np.full(h, raw[0])
            full = np.concatenate((hist, raw))
            for f in delays:
                if name not in _STREAMS[f.sensor]:
                    continue
                on = (t >= f.start) & (t < f.end)
                if on.any():
                    idx = np.arange(k) + h - f.delay
                    a = arr(name)
                    a[on] = full[idx][on]
            self._hist[name] = full[-h:]
