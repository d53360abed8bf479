"""Revolution windows as the streaming tracker (the plain reference one,
tests/tracker_reference.py) hands them to estimate_revolution, recorded
from emulated in-tire sensors: the cases the contact-patch kernel is held to
(tests/test_contact_patch.py) and the batched estimate is held to the single one
(tests/test_vector.py)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

RUNS = ((2.5, 1.0, 1.0, "ideal"), (8.0, 0.2, 1.0, "paper"), (30.0, 1.0, 1.0, "paper"),
        (90.0, 5.0, 0.02, "ideal"), (60.0, 1.0, 1.0, "paper"))
"""(wheel speed [rad/s], noise factor, range factor, sensor realism) of each run: a crawl,
a quiet sensor, a noisy clipping one at highway speed, the "paper" error sources."""


def recorded_windows(vehicles: tuple[str, ...] = ("passenger_car", "trailer", "robot"),
                     duration: float = 4.0, turns: int = 8, seed: int = 0
                     ) -> list[tuple[tuple[np.ndarray, ...], dict[str, Any], Any]]:
    """(the four sample arrays, the keywords, the estimate) of every window the tracker
    processed over :data:`RUNS` of each vehicle, each run min(duration, turns revolutions)
    long."""
    import tracker_reference as cp
    from tracker_reference import ReferenceTracker as ContactPatchTracker

    from tire_env.params import get_vehicle
    from tire_env.physics.tire import contact_half_length
    from tire_env.sensors.encoder import Encoder
    from tire_env.sensors.intelligent_tire import IntelligentTire, default_accelerometer

    cases: list = []
    orig = cp.estimate_revolution

    def spy(*args: Any, **kw: Any) -> Any:
        res = orig(*args, **kw)
        cases.append((tuple(np.array(a) for a in args[:4]), kw, res))
        return res

    cp.estimate_revolution = spy
    try:
        rng = np.random.default_rng(seed)
        for veh in vehicles:
            p = get_vehicle(veh)
            for omega, noise, rg, real in RUNS:
                spec = default_accelerometer(p)
                spec = spec.replace(noise_density=spec.noise_density * noise,
                                    range_g=spec.range_g * rg)
                tire = IntelligentTire(p, spec, encoder=Encoder(
                    16384, sample_rate_hz=1000.0, omega_window=1e-3),
                    rng=int(rng.integers(1 << 30)), realism=real)
                tracker = ContactPatchTracker(1000.0, patch_angle=0.0,
                                              full_scale=spec.full_scale)
                a = float(contact_half_length(p.normal_load, omega * p.rolling_radius, p.tire))
                t, ang = 0.0, 0.0
                while t < min(duration, turns * 2 * math.pi / omega):
                    ts = t + 1e-3 * np.arange(11)
                    ws = omega * (1.0 + 0.03 * np.sin(3.0 * ts))
                    angs = ang + np.concatenate([[0.0], np.cumsum(0.5e-3 * (ws[1:] + ws[:-1]))])
                    s = tire.step(ts, angs, ws, np.full(11, a))
                    tracker.push(s.t, s.circumferential, s.encoder_angle,
                                 p.rolling_radius * s.encoder_omega)
                    t, ang = ts[-1], angs[-1]
    finally:
        cp.estimate_revolution = orig
    return cases
