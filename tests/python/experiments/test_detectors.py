"""Detectors on synthetic records whose growth, decay or cycle is known exactly."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hapticrig.experiments.detectors import (
    detect_envelope_growth,
    detect_sustained_oscillation,
    dominant_frequency,
    half_cycle_peaks,
)

T = 1e-3
DELTA = 52.5e-6


def _quantize(x: np.ndarray, delta: float = DELTA) -> np.ndarray:
    return delta * np.floor(x / delta + 0.5)


def _ring(sigma: float, f: float = 2.2, A: float = 0.07, dur: float = 20.0):
    t = np.arange(0.0, dur, T)
    return t, A * np.exp(sigma * t) * np.sin(2 * math.pi * f * t)


def test_half_cycle_peaks_of_a_pure_sine_are_its_amplitude() -> None:
    # A sine of amplitude 1 sampled at 1 kHz: every full half-cycle peaks at 1
    # to within the sampling phase error 1 - cos(pi f T).
    t = np.arange(0.0, 2.0, T)
    times, peaks = half_cycle_peaks(t, np.sin(2 * math.pi * 5 * t), hysteresis=0.01)
    assert peaks.size == 20
    assert np.all(np.abs(peaks - 1.0) < 1 - math.cos(math.pi * 5 * T) + 1e-12)
    assert np.allclose(np.diff(times), 0.1, atol=2 * T)


def test_growth_detector_resolves_a_tenth_of_a_percent_per_period_through_quantization() -> None:
    # Envelope e^{sigma t}: growth per 2-period window is e^{2 sigma P}. With the
    # 52.5 um encoder on a 70 mm oscillation, +-1 count per peak must not hide
    # a growth of 1e-3 per window, nor invent one when sigma = 0.
    f = 2.2
    P = 1 / f
    for sigma, expect in ((1e-3 / (2 * P), True), (0.0, False), (-1e-3 / (2 * P), False)):
        t, x = _ring(sigma, f)
        g = detect_envelope_growth(
            t,
            _quantize(x),
            period_s=P,
            skip_s=P,
            window_periods=2,
            margin=1e-4,
            floor_m=20 * DELTA,
            hysteresis_m=2 * DELTA,
        )
        assert g.growing is expect
        assert g.growth_per_window == pytest.approx(math.exp(2 * sigma * P), abs=2e-4)
        assert g.period_s == pytest.approx(P, rel=1e-2)


def test_decay_into_stiction_is_not_growth() -> None:
    # A friction-damped oscillation loses 4c/k of amplitude per cycle and stops
    # dead; the last windows hold a constant offset below the floor.
    t = np.arange(0.0, 10.0, T)
    A = np.maximum(0.02 - 0.004 * t, 0.0)
    x = A * np.cos(2 * math.pi * 2 * t) + 1e-4 * (A == 0)
    g = detect_envelope_growth(
        t,
        _quantize(x),
        period_s=0.5,
        window_periods=2,
        floor_m=20 * DELTA,
        hysteresis_m=2 * DELTA,
    )
    assert not g.growing
    assert g.growth_per_window == 0.0


def test_a_bounded_quantization_cycle_of_a_few_counts_is_not_growth() -> None:
    t = np.arange(0.0, 10.0, T)
    x = 3 * DELTA * np.sin(2 * math.pi * 20 * t)
    g = detect_envelope_growth(
        t,
        _quantize(x),
        period_s=0.05,
        window_periods=3,
        floor_m=20 * DELTA,
        hysteresis_m=2 * DELTA,
    )
    assert not g.growing


def test_overflowed_record_is_growth_and_short_record_is_an_error() -> None:
    t = np.arange(0.0, 1.0, T)
    x = np.sin(t)
    x[-1] = np.inf
    assert detect_envelope_growth(t, x, period_s=0.1).growing
    with pytest.raises(ValueError, match="fewer than two windows"):
        detect_envelope_growth(t, np.sin(t), period_s=0.4, window_periods=2)
    with pytest.raises(ValueError, match="period_s must be positive"):
        detect_envelope_growth(t, np.sin(t), period_s=0.0)


def test_nyquist_alternation_is_a_half_count_cycle_at_half_the_sample_rate() -> None:
    # x_hat switching between two readings every sample: the z = -1 orbit.
    t = np.arange(0.0, 3.0, T)
    x_hat = DELTA * (np.arange(t.size) % 2)
    r = detect_sustained_oscillation(t, x_hat, delta_m=DELTA, skip_s=1.0)
    assert r.limit_cycle
    assert r.amplitude_counts == 0.5
    assert r.frequency_hz == pytest.approx(500.0)


def test_a_square_cycle_reports_its_fundamental_and_span() -> None:
    # Period-8 square wave between -2 and +2 counts: 125 Hz, amplitude 2 counts.
    t = np.arange(0.0, 3.0, T)
    x_hat = DELTA * np.where((np.arange(t.size) // 4) % 2 == 0, 2.0, -2.0)
    r = detect_sustained_oscillation(t, x_hat, delta_m=DELTA, skip_s=0.5)
    assert r.limit_cycle
    assert r.amplitude_counts == 2.0
    assert r.frequency_hz == pytest.approx(125.0, rel=1e-3)


def test_rest_and_decay_are_not_limit_cycles() -> None:
    t = np.arange(0.0, 3.0, T)
    still = np.full(t.size, 3 * DELTA)
    r = detect_sustained_oscillation(t, still, delta_m=DELTA, skip_s=1.0)
    assert not r.limit_cycle and "at rest" in r.reason
    decaying = _quantize(40 * DELTA * np.exp(-2 * t) * np.sin(2 * math.pi * 30 * t))
    r = detect_sustained_oscillation(t, decaying, delta_m=DELTA, skip_s=0.5)
    assert not r.limit_cycle and "decaying" in r.reason
    with pytest.raises(ValueError, match="delta_m must be positive"):
        detect_sustained_oscillation(t, still, delta_m=0.0, skip_s=1.0)


def test_dominant_frequency_interpolates_between_bins() -> None:
    y = np.sin(2 * math.pi * 37.3 * np.arange(0.0, 1.0, T))
    assert dominant_frequency(y, T) == pytest.approx(37.3, rel=2e-3)
    assert math.isnan(dominant_frequency(np.ones(100), T))
