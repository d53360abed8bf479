"""The contact-patch estimator: eq. (1) per revolution, refinement, validity flags."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from estimators.contact_patch import (
    REASONS,
    ContactPatchTracker,
    PatchConfig,
    RevolutionEstimate,
    estimate_contact_patch,
    locate_patch,
)
from estimators.csv_io import estimate_from_csv, read_samples_csv, write_samples_csv
from tire_env.calibration import CampaignSettings, TestCondition, simulate_run
from tire_env.params import get_vehicle
from tire_env.physics.tire import contact_half_length, effective_radius
from tire_env.sensors import AccelerometerSpec, IntelligentTire

ROOT = Path(__file__).resolve().parents[1]
TRAILER = get_vehicle("trailer")
MPH = 0.44704
QUICK = CampaignSettings(revolutions=20, settle_revolutions=1)


def _record(speed=11.2, load=3000.0, *, fs=1000.0, revolutions=20, seed=0, spec=None,
            vehicle=TRAILER, mounting=0.7, realism="ideal"):
    """A trailer run; the kinematic ("ideal") sensor unless told: these tests hold the
    estimator to the geometry it measures (the "paper" sensor's errors are
    tests/test_realism.py's and tests/test_calibration.py's)."""
    st = CampaignSettings(revolutions=revolutions, settle_revolutions=1)
    rec = simulate_run(vehicle, TestCondition(load, speed), 1, sample_rate_hz=fs,
                       rng=np.random.default_rng(seed), settings=st, spec=spec,
                       mounting_angle=mounting, keep_samples=True, realism=realism)
    smp, v_meas, est = rec.samples
    return rec, smp, v_meas, est


def _finite(est) -> bool:
    fields = ("t_start", "t_end", "t_entry", "t_exit", "length", "length_unrefined", "speed",
              "entry_height", "exit_height", "noise_rms")
    return all(np.all(np.isfinite(getattr(est, f))) for f in fields)


def test_estimators_never_import_tire_env():
    code = ("import sys, estimators.contact_patch, estimators.load_net, estimators.csv_io; "
            "bad = [m for m in sys.modules if m.split('.')[0] == 'tire_env']; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


@pytest.mark.parametrize("speed,load", [(15 * MPH, 2000.0), (35 * MPH, 4000.0),
                                        (35 * MPH, 2000.0), (25 * MPH, 3000.0)])
def test_length_parameter_tracks_the_contact_length(speed, load):
    # On the MF-Swift contact patch (≈ 40 % shorter than the rigid chord of before) the
    # edge peaks at 15 mph and 2 kN are ~8 noise RMS, above the detector's 5: every
    # revolution is found. With ~7 samples a patch at 35 mph the centroid length is
    # 0.5–1.2 % short (measured).
    rec, smp, _, est = _record(speed, load)
    low = speed < 20 * MPH and load < 2500.0
    assert est.valid.all()
    true = rec.true_length.mean()
    got = rec.length[rec.valid]
    # (t_exit − t_entry)·V = 2θ·R_e ≈ 2a: the peaks sit on the patch edges
    assert np.mean(got) == pytest.approx(true, rel=0.015)
    assert np.std(got) / np.mean(got) < (0.02 if low else 0.012)
    assert _finite(est)


def test_sub_sample_refinement_beats_the_peak_samples():
    """At 1 kHz and 56 km/h a sample is 16 mm of a ~180 mm patch."""
    rec, *_ = _record(35 * MPH, 3000.0)
    refined = np.std(rec.length) / np.mean(rec.length)
    raw = np.std(rec.length_unrefined) / np.mean(rec.length_unrefined)
    assert raw > 0.02
    assert refined < raw / 5.0


@pytest.mark.parametrize("refinement", ["centroid", "parabolic"])
def test_each_refinement_beats_the_peak_samples(refinement):
    """Both sub-sample refinements, against the raw peak samples of the same record
    (measured at 56 km/h on the MF-Swift patch, ~7 samples long at 1 kHz: 0.9 % and 1.3 %
    scatter against 5.0 %, means 0.6 % and 0.5 % short)."""
    rec, smp, v, est = _record(35 * MPH, 3000.0)
    out = {r: estimate_contact_patch(smp.t, smp.circumferential, smp.encoder_angle, v,
                                     sample_rate_hz=1000.0, patch_angle=est.patch_angle,
                                     config=PatchConfig(refinement=r))
           for r in (refinement, "none")}
    got, raw = (out[r].length[out[r].valid] for r in (refinement, "none"))
    assert len(got) >= 20 and len(raw) == len(got)
    assert np.std(got) / np.mean(got) < np.std(raw) / np.mean(raw) / 3.5
    assert np.mean(got) == pytest.approx(rec.true_length.mean(), rel=0.01)


@pytest.mark.parametrize("speed", [15 * MPH, 25 * MPH, 35 * MPH])
def test_length_parameter_grows_with_load_at_every_speed(speed):
    means = [np.mean(_record(speed, f, revolutions=10)[0].length)
             for f in (2000.0, 2500.0, 3000.0, 3500.0, 4000.0)]
    assert np.all(np.diff(means) > 0.0)


def test_low_speed_gravity_is_handled():
    """At 3 m/s on a car tire gravity frozen over the patch is as large as the peaks."""
    car = get_vehicle("passenger_car")
    rec, *_ = _record(3.0, 3700.0, vehicle=car, revolutions=12)
    assert rec.valid.mean() > 0.6  # 0.67 measured on the MF-Swift patch (weaker peaks)
    assert np.mean(rec.length[rec.valid]) == pytest.approx(rec.true_length.mean(), rel=0.02)
    # the first harmonic alone leaves the ramp: the length comes out short or invalid
    smp, v, _ = rec.samples
    plain = estimate_contact_patch(smp.t, smp.circumferential, smp.encoder_angle, v,
                                   sample_rate_hz=1000.0,
                                   config=PatchConfig(gravity_iterations=0))
    bias = abs(np.mean(plain.length[plain.valid]) / rec.true_length.mean() - 1.0) \
        if plain.valid.any() else 1.0
    assert bias > 0.02


def test_locates_the_contact_patch_from_the_data():
    _, smp, _, est = _record(25 * MPH, 3000.0, mounting=0.7)
    expected = math.remainder(-0.7, 2 * math.pi) % (2 * math.pi)
    assert abs(math.remainder(est.patch_angle - expected, 2 * math.pi)) < 0.05
    with pytest.raises(ValueError, match="less than one revolution"):
        locate_patch(smp.t[:50], smp.circumferential[:50], smp.encoder_angle[:50])


@pytest.mark.parametrize("chunk", [10, 37])
def test_streaming_tracker_equals_the_batch_function(chunk):
    _, smp, v, est = _record(25 * MPH, 3000.0)
    tracker = ContactPatchTracker(1000.0, patch_angle=est.patch_angle)
    got: list[RevolutionEstimate] = []
    for k in range(0, len(smp.t), chunk):
        sl = slice(k, k + chunk)
        got += tracker.push(smp.t[sl], smp.circumferential[sl], smp.encoder_angle[sl], v[sl])
    by_rev = {e.revolution: e for e in got}
    for k in range(len(est)):
        e = by_rev[int(est.revolution[k])]
        assert e.valid == est.valid[k]
        assert e.length == pytest.approx(est.length[k], rel=1e-12)


@pytest.mark.parametrize("chunk", [10, 333, 2500])
def test_tracker_locates_the_patch_by_itself(chunk):
    """...and reports what the plain reference tracker reports, whatever the chunks."""
    from tracker_reference import ReferenceTracker

    _, smp, v, est = _record(25 * MPH, 3000.0)
    tracker = ContactPatchTracker(1000.0)
    ref = ReferenceTracker(1000.0)
    got, want = [], []
    for k in range(0, len(smp.t), chunk):
        sl = slice(k, k + chunk)
        got += tracker.push(smp.t[sl], smp.circumferential[sl], smp.encoder_angle[sl], v[sl])
        want += ref.push(smp.t[sl], smp.circumferential[sl], smp.encoder_angle[sl], v[sl])
    assert tracker.patch_angle is not None
    assert len(got) >= len(est) - 1
    assert all(e.valid for e in got)
    assert tracker.patch_angle == ref.patch_angle
    assert got == want


# --- bad input: flagged, or a ValueError naming the input; never NaN --------------------


def test_nan_samples_flag_their_revolution_only():
    _, smp, v, est = _record()
    circ = smp.circumferential.copy()
    k = len(est) // 2
    inside = np.flatnonzero((smp.t >= est.t_start[k]) & (smp.t <= est.t_end[k]))
    circ[inside[len(inside) // 3]] = np.nan
    out = estimate_contact_patch(smp.t, circ, smp.encoder_angle, v, sample_rate_hz=1000.0,
                                 patch_angle=est.patch_angle)
    bad = out.revolution == est.revolution[k]
    assert not out.valid[bad].any()
    assert out.reasons[int(np.flatnonzero(bad)[0])] == "non-finite samples"
    assert out.valid[~bad].all()
    assert _finite(out)
    assert np.all(out.length[~out.valid] == 0.0)


def test_dropped_samples_flag_their_revolution():
    _, smp, v, est = _record()
    k = len(est) // 2
    inside = np.flatnonzero((smp.t >= est.t_start[k]) & (smp.t <= est.t_end[k]))
    keep = np.ones(len(smp.t), dtype=bool)
    keep[inside[40:43]] = False
    out = estimate_contact_patch(smp.t[keep], smp.circumferential[keep],
                                 smp.encoder_angle[keep], v[keep], sample_rate_hz=1000.0,
                                 patch_angle=est.patch_angle)
    bad = out.revolution == est.revolution[k]
    assert out.reasons[int(np.flatnonzero(bad)[0])] == "missing samples"
    assert out.valid[~bad].all()


def test_stuck_encoder_is_flagged():
    _, smp, v, est = _record(revolutions=40)
    enc = smp.encoder_angle.copy()
    k0 = int(np.searchsorted(smp.t, est.t_start[5]))
    # the encoder freezes for 2 s, then carries on
    stuck = (smp.t >= smp.t[k0]) & (smp.t < smp.t[k0] + 2.0)
    after = smp.t >= smp.t[k0] + 2.0
    enc[stuck] = enc[k0]
    enc[after] -= enc[np.flatnonzero(after)[0]] - enc[k0]
    out = estimate_contact_patch(smp.t, smp.circumferential, enc, v, sample_rate_hz=1000.0,
                                 patch_angle=est.patch_angle, max_revolution_time=1.0)
    assert REASONS[5] in out.reasons
    assert _finite(out)
    tracker = ContactPatchTracker(1000.0, patch_angle=est.patch_angle, max_revolution_time=1.0)
    got = []
    for k in range(0, len(smp.t), 10):
        sl = slice(k, k + 10)
        got += tracker.push(smp.t[sl], smp.circumferential[sl], enc[sl], v[sl])
    assert any(e.reason == REASONS[5] for e in got)
    assert any(e.valid for e in got)


def test_wrong_sample_rate_is_a_value_error():
    _, smp, v, _ = _record()
    for wrong in (2000.0, 500.0):
        with pytest.raises(ValueError, match="sample_rate_hz"):
            estimate_contact_patch(smp.t, smp.circumferential, smp.encoder_angle, v,
                                   sample_rate_hz=wrong)
        with pytest.raises(ValueError, match="sample_rate_hz"):
            ContactPatchTracker(wrong).push(smp.t[:100], smp.circumferential[:100],
                                            smp.encoder_angle[:100], v[:100])
    with pytest.raises(ValueError, match="sample_rate_hz"):
        ContactPatchTracker(0.0)


def test_zero_speed_is_flagged():
    _, smp, v, est = _record()
    out = estimate_contact_patch(smp.t, smp.circumferential, smp.encoder_angle,
                                 np.zeros_like(v), sample_rate_hz=1000.0,
                                 patch_angle=est.patch_angle)
    assert len(out) > 0
    assert not out.valid.any()
    assert set(out.reasons) == {"speed below minimum"}
    assert _finite(out)


def test_revolution_longer_than_the_buffer_is_flagged():
    _, smp, v, est = _record(6.7, 3000.0)  # ~0.3 s per revolution
    tracker = ContactPatchTracker(1000.0, patch_angle=est.patch_angle, max_revolution_time=0.1)
    got = []
    for k in range(0, len(smp.t), 10):
        sl = slice(k, k + 10)
        got += tracker.push(smp.t[sl], smp.circumferential[sl], smp.encoder_angle[sl], v[sl])
    assert got and all(e.reason == REASONS[5] for e in got)
    assert all(e.length == 0.0 for e in got)


def test_saturated_peaks_are_flagged():
    spec = AccelerometerSpec(range_g=3.0)  # circumferential peaks above it at 35 mph
    rec, smp, v, est = _record(35 * MPH, 4000.0, spec=spec, revolutions=6)
    assert set(rec.reason) == {"saturated near a peak"}


def test_pure_noise_has_no_clear_pair_of_peaks():
    rng = np.random.default_rng(0)
    t = np.arange(3000) / 1000.0
    enc = 30.0 * t
    out = estimate_contact_patch(t, rng.standard_normal(3000), enc, np.full(3000, 10.0),
                                 sample_rate_hz=1000.0, patch_angle=0.0)
    assert len(out) > 5
    assert not out.valid.any()
    assert set(out.reasons) == {"no clear pair of peaks"}


def test_malformed_arrays_name_the_input():
    t = np.arange(100) / 1000.0
    with pytest.raises(ValueError, match="speed"):
        estimate_contact_patch(t, t, t, t[:-1], sample_rate_hz=1000.0, patch_angle=0.0)
    with pytest.raises(ValueError, match="t must be strictly increasing"):
        estimate_contact_patch(t[::-1], t, t, t, sample_rate_hz=1000.0, patch_angle=0.0)
    bad_t = t.copy()
    bad_t[5] = np.nan
    with pytest.raises(ValueError, match="t must be finite"):
        estimate_contact_patch(bad_t, t, t, t, sample_rate_hz=1000.0, patch_angle=0.0)
    with pytest.raises(ValueError, match="patch_angle"):
        estimate_contact_patch(t, t, t, t, sample_rate_hz=1000.0, patch_angle=float("nan"))
    with pytest.raises(ValueError, match="circumferential"):
        estimate_contact_patch(t, np.zeros((2, 50)), t, t, sample_rate_hz=1000.0)
    tracker = ContactPatchTracker(1000.0, patch_angle=0.0)
    tracker.push(t, t, t, t)
    with pytest.raises(ValueError, match="t must continue"):
        tracker.push(t, t, t, t)


def test_bad_settings_name_the_field():
    with pytest.raises(ValueError, match="refinement"):
        PatchConfig(refinement="spline")
    with pytest.raises(ValueError, match="threshold"):
        PatchConfig(threshold=1.5)
    with pytest.raises(ValueError, match="entry_sign"):
        PatchConfig(entry_sign=2)
    with pytest.raises(ValueError, match="baseline_angle"):
        PatchConfig(search_angle=1.0, baseline_angle=0.9)


def test_sensor_mounted_the_other_way_round():
    _, smp, v, est = _record(25 * MPH, 3000.0)
    flipped = estimate_contact_patch(smp.t, -smp.circumferential, smp.encoder_angle, v,
                                     sample_rate_hz=1000.0, patch_angle=est.patch_angle,
                                     config=PatchConfig(entry_sign=1))
    assert flipped.valid.all()
    assert np.allclose(flipped.length, est.length, rtol=0.02)


def test_csv_round_trip_gives_the_same_estimates(tmp_path):
    _, smp, v, est = _record(25 * MPH, 3000.0, revolutions=8)
    path = write_samples_csv(tmp_path / "run.csv", smp.t, smp.circumferential,
                             smp.encoder_angle, v, radial=smp.radial)
    data = read_samples_csv(path)
    assert set(data) >= {"t", "circumferential", "encoder_angle", "speed", "radial"}
    res = estimate_from_csv(path)
    assert res["sample_rate_hz"] == pytest.approx(1000.0, rel=1e-6)
    lengths = [r["length"] for r in res["revolutions"]]
    assert np.allclose(lengths, est.length, rtol=1e-9)
    # with the radial column read: the same as the record estimate with the radial axis
    with_radial = estimate_contact_patch(smp.t, smp.circumferential, smp.encoder_angle, v,
                                         sample_rate_hz=1000.0, radial=smp.radial)
    res = estimate_from_csv(path, radial_axis=True)
    assert np.allclose([r["length"] for r in res["revolutions"]], with_radial.length,
                       rtol=1e-9)
    bad = tmp_path / "bad.csv"
    bad.write_text("t,circumferential,speed\n0,1,2\n")
    with pytest.raises(ValueError, match="encoder_angle"):
        read_samples_csv(bad)
    plain = write_samples_csv(tmp_path / "plain.csv", smp.t, smp.circumferential,
                              smp.encoder_angle, v)
    with pytest.raises(ValueError, match="radial"):
        estimate_from_csv(plain, radial_axis=True)
    with pytest.raises(ValueError, match="radial must have the shape"):
        estimate_contact_patch(smp.t, smp.circumferential, smp.encoder_angle, v,
                               sample_rate_hz=1000.0, radial=smp.radial[:-1])


def test_steady_braking_uses_the_speed_at_the_patch():
    """A window centred on the patch averages a steady deceleration to the speed there."""
    dt = 1e-3
    t = np.arange(0.0, 3.0, dt)
    v = 15.0 - 3.0 * t
    fz = np.full_like(t, 3000.0)
    a = contact_half_length(fz, v, TRAILER.tire)
    w = v / effective_radius(fz, v, TRAILER.tire)
    ang = np.concatenate(([0.0], np.cumsum(0.5 * dt * (w[1:] + w[:-1]))))
    smp = IntelligentTire(TRAILER, rng=0).step(t, ang, w, a)
    out = estimate_contact_patch(smp.t, smp.circumferential, smp.encoder_angle,
                                 np.interp(smp.t, t, v), sample_rate_hz=1000.0)
    mid = 0.5 * (out.t_entry + out.t_exit)
    ok = out.valid
    assert ok.sum() > 10
    assert np.allclose(out.speed[ok], 15.0 - 3.0 * mid[ok], atol=0.02)
    true = np.interp(mid[ok], smp.t, smp.true_contact_length)
    assert np.allclose(out.length[ok], true, rtol=0.02)


def test_a_revolution_that_races_through_the_patch_does_not_break_the_smoothing():
    # Found by scripts/soak.py (random brake actions): a wheel nearly locked for most of a
    # revolution, then spinning through the patch, gives a long revolution (2600 samples,
    # smoothing box 27) with only 20 samples near the patch; the box used to be longer
    # than that slice and np.convolve(mode="same") returned the box's length (IndexError).
    from estimators.contact_patch import estimate_revolution

    rng = np.random.default_rng(1)
    slow = np.linspace(-math.pi, -0.8, 2000, endpoint=False)
    fast = np.linspace(-0.8, 0.8, 20, endpoint=False)
    rest = np.linspace(0.8, math.pi, 600, endpoint=False)
    psi = np.concatenate([slow, fast, rest])
    t = np.arange(len(psi)) / 1000.0
    x = 50.0 * np.exp(-((psi + 0.1) / 0.05) ** 2) - 50.0 * np.exp(-((psi - 0.1) / 0.05) ** 2)
    x += rng.normal(0.0, 1.0, len(psi))
    est = estimate_revolution(t, x, psi, np.full(len(psi), 5.0), sample_rate_hz=1000.0)
    assert isinstance(est, RevolutionEstimate)
    assert all(math.isfinite(float(v)) for v in est if isinstance(v, float))


# --- the compiled kernel against its numpy reference ---------------------------------------

_KERNEL_CONFIGS = [
    PatchConfig(),
    PatchConfig(patch_speed=True),
    PatchConfig(refinement="parabolic"),
    PatchConfig(refinement="none", patch_level=False),
    PatchConfig(entry_sign=0),
    PatchConfig(gravity_iterations=0, smoothing=0.03),
    PatchConfig(gravity_iterations=3, edge_half_width=0.02, threshold=0.5),
]


def test_the_compiled_revolution_kernel_equals_its_numpy_reference() -> None:
    """estimate_revolution (estimators/patch_kernel.py, compiled) against the numpy
    implementation it replaced (tests/patch_reference.py), to round-off, on recorded
    windows of every kind (valid, too few samples, slow, clipped, no peaks) under several
    settings."""
    from patch_reference import estimate_revolution as reference
    from patch_windows import recorded_windows

    import estimators.contact_patch as cp

    cases = [c[:2] for c in recorded_windows()]
    assert len(cases) > 60
    (t, x, psi, v), kw = next(c for c in cases if len(c[0][0]) > 100)
    bad_x = x.copy()
    bad_x[5] = np.nan
    swapped = psi.copy()
    swapped[[40, 41]] = swapped[[41, 40]]  # an encoder glitch: angles out of order
    gap = np.r_[0:50, 70:len(t)]
    cases += [((t[:10], x[:10], psi[:10], v[:10]), kw),  # too few samples
              ((t, x, psi, v * 1e-3), kw),  # below the minimum speed
              ((t, bad_x, psi, v), kw),  # non-finite
              ((t[gap], x[gap], psi[gap], v[gap]), kw),  # missing samples
              ((t, x, swapped, v), kw),
              ((t, np.zeros_like(x), psi, v), kw)]  # a singular baseline fit or no peaks
    reasons = set()
    for cfg in _KERNEL_CONFIGS:
        for args, kw in cases:
            kw = dict(kw, config=cfg)
            got = cp.estimate_revolution(*args, **kw)
            want = reference(*args, **kw)
            reasons.add(want.reason)
            assert got.reason == want.reason, (cfg, want)
            assert (got.revolution, got.n_samples, got.valid) == (
                want.revolution, want.n_samples, want.valid)
            for f in ("t_start", "t_end", "t_entry", "t_exit", "length", "length_unrefined",
                      "speed", "entry_height", "exit_height", "gravity_step", "lobe_width"):
                assert getattr(got, f) == pytest.approx(getattr(want, f), rel=1e-9,
                                                        abs=1e-12), (f, cfg)
            assert got.noise_rms == pytest.approx(want.noise_rms, rel=1e-8, abs=1e-12)
    assert set(REASONS) - {REASONS[5]} <= reasons, reasons  # all a window can give


def test_the_tracker_pool_grows_keeping_its_samples() -> None:
    """The revolution tracker's sample pool grows in place (no second copy held beside it)
    and keeps every buffered value; with another reference to it, it is copied instead."""
    from estimators import tracker_kernel as tk

    ts = tk.TrackerState(3, 1000.0, 10.0, 100.0, np.zeros(1), chunks_per_row=1)
    ts.data[:] = np.arange(ts.data.size, dtype=float).reshape(ts.data.shape)
    for k, view in ((40, None), (200, ts.data[:1])):
        ref, cap = ts.data.copy(), ts.data.shape[0]
        ts._reserve(np.arange(3), k * tk.CHUNK)
        assert ts.data.shape[0] > cap and int(ts.n_free[0]) >= 3 * k
        assert np.array_equal(ts.data[:cap], ref) and not ts.data[cap:].any()
        if view is not None:  # the copy: the old pool, and the view of it, untouched
            assert np.array_equal(view, ref[:1])


def _message(fn, *args) -> str | None:
    try:
        fn(*args)
    except ValueError as e:
        return str(e)
    return None


@pytest.mark.parametrize("case", ["clean", "drift", "two_rates", "slow_rate", "short_gap",
                                  "jitter", "repeat", "nan", "backwards", "big_chunks"])
def test_the_compiled_time_checks_equal_their_python_reference(case: str) -> None:
    """Chunk after chunk, continuing after each error: the same error, with the same
    message, at the same chunk as the plain Python checks of the reference tracker (its
    samples never dropped here: a still wheel, fewer samples than its buffer holds)."""
    from tracker_reference import ReferenceTracker

    fs = 1000.0
    rng = np.random.default_rng(7)
    t = np.arange(1, 2001) / fs
    size = 10
    if case == "drift":  # every 50th spacing 3 % long: the median on the rate
        d = np.full(2000, 1.0 / fs)
        d[::50] *= 1.03
        t = np.cumsum(d)
    elif case == "two_rates":  # 3 in 5 spacings 5 % long: the smallest on the rate, the
        # largest and the median not
        t = np.cumsum(np.tile([1.0, 1.05, 1.05, 1.0, 1.05], 400) / fs)
    elif case == "slow_rate":
        t = np.arange(1, 2001) / (0.96 * fs)
    elif case == "short_gap":
        t[305:] -= 0.5 / fs
    elif case == "jitter":
        t = t + rng.normal(0.0, 0.004 / fs, t.size)
    elif case == "repeat":
        t[417:] -= 1.0 / fs
    elif case == "nan":
        t[733] = np.nan
    elif case == "backwards":
        t[1000:] -= 0.1
    elif case == "big_chunks":  # from sample 1200 on, 10 % slow: the median says so
        size = 300
        t[1200:] = t[1199] + np.arange(1, 801) / (0.9 * fs)
    tracker = ContactPatchTracker(fs, patch_angle=0.0)
    ref = ReferenceTracker(fs, patch_angle=0.0)
    seen = []
    for k in range(0, t.size, size):
        tt = np.ascontiguousarray(t[k:k + size])
        still = np.zeros(tt.size)
        got = _message(tracker.accept_times, tt)
        want = _message(ref.push, tt, still, still, still)
        assert got == want, (k, got, want)
        seen.append(got)
    assert (case in ("clean", "drift", "jitter")) == all(m is None for m in seen), seen
