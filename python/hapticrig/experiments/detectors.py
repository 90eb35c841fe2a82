"""Detectors that turn a recorded trajectory into a verdict.

Every detector reads only what a real device reports: the quantized
position ``x_hat`` at the sample times ``t`` (and, where stated, the commanded
actuator force). Nothing here looks at the simulator's true position, so the
same verdicts apply unchanged to a recording from ``hid://``.

Two questions are asked of a trajectory:

* **Is the oscillation growing?** (uncoupled stability, Section VI-A) --
  :func:`detect_envelope_growth`. The record after a transient is cut into
  consecutive windows of ``window_periods`` oscillation periods; the peak
  ``|x_hat - centre|`` of each window is the envelope sample; a least-squares
  line through ``ln(peak)`` against window index gives the growth factor per
  window ``g``. The oscillation is *growing* iff ``g > 1 + margin`` and the
  last window still oscillates above the amplitude floor. Using every window
  (rather than one ratio of two windows) averages out the +-1 count error of
  each quantized peak; the floor makes decay into stiction or into a bounded
  quantization cycle of a few counts a "not growing" verdict.
* **Is there a sustained bounded oscillation?** (limit cycles, Section VI-B)
  -- :func:`detect_sustained_oscillation`. After the transient, the record
  must keep moving: at least ``min_reversals`` reversals of ``x_hat`` in each
  half of the analysis window, the same peak-to-peak span in both halves
  (within ``span_tolerance_counts``), and a span no larger than
  ``max_span_counts``. Amplitude is half the peak-to-peak span of ``x_hat``
  in counts; the frequency is the peak of the Hann-windowed spectrum of
  ``x_hat`` (refined by parabolic interpolation), which is the fundamental of
  the square-ish quantized waveform.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "EnvelopeGrowth",
    "SustainedOscillation",
    "detect_envelope_growth",
    "detect_sustained_oscillation",
    "dominant_frequency",
    "half_cycle_peaks",
]


class EnvelopeGrowth(NamedTuple):
    """Verdict of :func:`detect_envelope_growth`.

    Attributes
    ----------
    growing : bool
        True iff the envelope grows by more than ``1 + margin`` per window.
    growth_per_window : float
        Fitted envelope growth factor per window (1 = constant amplitude;
        0 when the record has decayed below the floor).
    window_s : float
        Window length used [s].
    period_s : float
        Oscillation period used [s] (measured from half-cycles when possible).
    window_peaks_m : numpy.ndarray
        Peak ``|x_hat - centre|`` of each analysed window [m].
    final_peak_m : float
        Peak of the last window [m].
    """

    growing: bool
    growth_per_window: float
    window_s: float
    period_s: float
    window_peaks_m: NDArray[np.float64]
    final_peak_m: float


class SustainedOscillation(NamedTuple):
    """Verdict of :func:`detect_sustained_oscillation`.

    Attributes
    ----------
    limit_cycle : bool
        True iff a sustained, bounded, non-growing oscillation was found.
    amplitude_counts : float
        Half the peak-to-peak span of ``x_hat`` over the analysis window,
        in quantization intervals (counts). 0 when the device is at rest.
    frequency_hz : float
        Dominant frequency of ``x_hat`` over the analysis window [Hz]
        (NaN when at rest).
    reversals : int
        Number of reversals of ``x_hat`` in the analysis window.
    reason : str
        One line saying why the verdict was reached.
    """

    limit_cycle: bool
    amplitude_counts: float
    frequency_hz: float
    reversals: int
    reason: str


def half_cycle_peaks(
    t: ArrayLike, y: ArrayLike, *, centre: float = 0.0, hysteresis: float = 0.0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Peak ``|y - centre|`` of each half-cycle of an oscillation.

    A half-cycle is a maximal run of samples on one side of ``centre``; a
    sample within ``hysteresis`` of the centre belongs to the run it
    continues, so quantization chatter at the centre does not split runs.

    Parameters
    ----------
    t : array_like
        Sample times [s].
    y : array_like
        Signal [m] (any unit; ``centre`` and ``hysteresis`` share it).
    centre : float
        Level about which the signal oscillates.
    hysteresis : float
        Half-width of the dead band about ``centre``, >= 0.

    Returns
    -------
    peak_times_s, peaks : numpy.ndarray
        Time of each half-cycle's peak and the peak ``|y - centre|``. The
        runs before the first and after the last centre crossing are
        included (they may be partial half-cycles).
    """
    t = np.asarray(t, dtype=float)
    s = np.asarray(y, dtype=float) - centre
    if t.shape != s.shape:
        raise ValueError(f"t and y must have the same shape, got {t.shape} and {s.shape}")
    if hysteresis < 0:
        raise ValueError(f"hysteresis must be >= 0, got {hysteresis}")
    above = s > hysteresis
    nz = np.flatnonzero(above | (s < -hysteresis))  # the samples outside the dead band
    if nz.size == 0:
        return np.empty(0), np.empty(0)
    # The side, carried through the dead band (samples before the first
    # decided one take its side), changes at a decided sample on the other
    # side from the decided one before it: there a run starts.
    up = above[nz]
    starts = np.concatenate(([0], nz[1:][up[1:] != up[:-1]]))
    mag = np.abs(s)
    peaks = np.maximum.reduceat(mag, starts)
    # time of the (first) peak inside each run: the first sample at or after each
    # run's start that equals its run's maximum lies inside that run
    lengths = np.diff(np.concatenate((starts, [s.size])))
    at_peak = np.flatnonzero(mag == np.repeat(peaks, lengths))
    times = t[at_peak[np.searchsorted(at_peak, starts)]]
    return times, peaks


def _measured_period(
    t: NDArray[np.float64], s: NDArray[np.float64], hysteresis: float
) -> float | None:
    times, _ = half_cycle_peaks(t, s, hysteresis=hysteresis)
    if times.size < 4:
        return None
    half = np.diff(times[1:-1]) if times.size > 4 else np.diff(times)
    if half.size == 0:
        return None
    return float(2.0 * np.median(half))


def detect_envelope_growth(
    t: ArrayLike,
    x_hat: ArrayLike,
    *,
    period_s: float,
    skip_s: float = 0.0,
    window_periods: float = 3.0,
    margin: float = 1e-4,
    floor_m: float = 0.0,
    centre_m: float = 0.0,
    hysteresis_m: float = 0.0,
) -> EnvelopeGrowth:
    """Is the oscillation in ``x_hat`` growing?

    Parameters
    ----------
    t : array_like
        Sample times [s], increasing.
    x_hat : array_like
        Quantized position [m].
    period_s : float
        Expected oscillation period [s]; replaced by the period measured from
        the half-cycles of the record when at least four are present.
    skip_s : float
        Transient to discard before analysing [s].
    window_periods : float
        Window length in oscillation periods (>= 1).
    margin : float
        Growth per window that counts as growing is ``> 1 + margin``.
    floor_m : float
        Amplitude floor [m]: a last window with peak below it means the
        oscillation has died (stuck or a bounded quantization cycle).
    centre_m : float
        Rest position the oscillation is about [m].
    hysteresis_m : float
        Dead band for half-cycle detection [m] (e.g. 2 counts).

    Returns
    -------
    EnvelopeGrowth
    """
    if period_s <= 0 or not math.isfinite(period_s):
        raise ValueError(f"period_s must be positive and finite, got {period_s}")
    if window_periods < 1:
        raise ValueError(f"window_periods must be >= 1, got {window_periods}")
    t = np.asarray(t, dtype=float)
    x = np.asarray(x_hat, dtype=float) - centre_m
    # the samples at or after t[0] + skip_s (t is increasing: a slice)
    start = int(np.searchsorted(t, t[0] + skip_s, side="left"))
    t, x = t[start:], x[start:]
    if not np.isfinite(x).all():
        # A blow-up that overflowed is growth by definition.
        return EnvelopeGrowth(True, math.inf, math.nan, period_s, np.empty(0), math.inf)
    measured = _measured_period(t, x, hysteresis_m)
    if measured is not None and measured > 2 * (t[1] - t[0]):
        period_s = measured
    window_s = window_periods * period_s
    n_windows = int((t[-1] - t[0]) // window_s) if t.size > 1 else 0
    if n_windows < 2:
        raise ValueError(
            f"record after the {skip_s} s transient spans {t[-1] - t[0]:.3g} s, fewer than two "
            f"windows of {window_s:.3g} s; simulate longer or use fewer window_periods"
        )
    edges = t[0] + window_s * np.arange(n_windows + 1)
    # Window i holds the samples with edges[i] <= t < edges[i + 1]: with t
    # increasing, the slice bounds[i]:bounds[i + 1]; its peak |x| (0 when empty).
    bounds = np.searchsorted(t, edges, side="left")
    peaks = np.zeros(n_windows)
    filled = bounds[1:] > bounds[:-1]
    if filled.any():
        peaks[filled] = np.maximum.reduceat(np.abs(x[: bounds[-1]]), bounds[:-1][filled])
    final = float(peaks[-1])
    if final <= floor_m or final == 0.0:
        return EnvelopeGrowth(False, 0.0, window_s, period_s, peaks, final)
    alive = peaks > max(floor_m, 0.0)
    # fit only the windows from the first one still alive after any dead one
    dead = np.flatnonzero(~alive)
    first = int(dead[-1]) + 1 if dead.size else 0
    k = np.arange(first, n_windows, dtype=float)
    logp = np.log(peaks[first:])
    if k.size < 2:
        g = 1.0
    else:
        slope = np.polyfit(k, logp, 1)[0]
        g = float(np.exp(slope))
    return EnvelopeGrowth(bool(g > 1.0 + margin), g, window_s, period_s, peaks, final)


@functools.lru_cache(maxsize=16)
def _hann(size: int) -> NDArray[np.float64]:
    """``np.hanning(size)``, read-only, once per length (a search's trials share it)."""
    w = np.hanning(size)
    w.setflags(write=False)
    return w


def dominant_frequency(y: ArrayLike, period_s: float) -> float:
    """Frequency [Hz] of the largest spectral peak of ``y`` (mean removed).

    An odd-length record loses its first sample (so half the sample rate is
    a bin), a Hann window is applied and the peak bin is refined by parabolic
    interpolation of the log magnitude. Returns NaN for a constant signal.

    Parameters
    ----------
    y : array_like
        Uniformly sampled signal.
    period_s : float
        Sample period [s].
    """
    y = np.asarray(y, dtype=float)
    y = y[y.size % 2 :]
    y = y - y.mean()
    if y.size < 4 or not np.any(y):
        return math.nan
    spec = np.abs(np.fft.rfft(y * _hann(y.size)))
    spec[0] = 0.0
    k = int(np.argmax(spec))
    shift = 0.0
    if 0 < k < spec.size - 1 and spec[k - 1] > 0 and spec[k + 1] > 0:
        a, b, c = np.log(spec[k - 1]), np.log(spec[k]), np.log(spec[k + 1])
        den = a - 2 * b + c
        if den != 0:
            shift = 0.5 * (a - c) / den
    return float((k + shift) / (y.size * period_s))


def detect_sustained_oscillation(
    t: ArrayLike,
    x_hat: ArrayLike,
    *,
    delta_m: float,
    skip_s: float,
    min_reversals: int = 10,
    span_tolerance_counts: float = 1.0,
    max_span_counts: float = 1e6,
) -> SustainedOscillation:
    """Is there a sustained, bounded oscillation after the transient?

    Parameters
    ----------
    t : array_like
        Sample times [s], uniformly spaced.
    x_hat : array_like
        Quantized position [m].
    delta_m : float
        Quantization interval Δ [m], > 0 (amplitudes are reported in Δ).
    skip_s : float
        Transient to discard [s]; the rest is the analysis window.
    min_reversals : int
        Reversals of ``x_hat`` required in *each* half of the window.
    span_tolerance_counts : float
        Largest allowed difference of peak-to-peak span between the two
        halves [counts]; a larger change is growth or decay, not a cycle.
    max_span_counts : float
        Largest peak-to-peak span still called bounded [counts].

    Returns
    -------
    SustainedOscillation
    """
    if not delta_m > 0:
        raise ValueError(
            f"delta_m must be positive to count amplitudes in quantization intervals, got {delta_m}"
        )
    t = np.asarray(t, dtype=float)
    x = np.asarray(x_hat, dtype=float)
    # the samples at or after t[0] + skip_s (t is increasing: a slice, no copy)
    start = int(np.searchsorted(t, t[0] + skip_s, side="left"))
    t, x = t[start:], x[start:]
    if t.size < 8:
        raise ValueError(f"only {t.size} samples after the {skip_s} s transient; simulate longer")
    if not np.isfinite(x).all():
        return SustainedOscillation(False, math.inf, math.nan, 0, "non-finite position: unstable")
    counts = np.rint(x / delta_m)
    half = counts.size // 2
    # Steps of the counts (exact: whole numbers) and their signs, once for both
    # halves; a half's steps are those between its own samples.
    steps = np.sign(np.diff(counts))

    def reversals(s: NDArray[np.float64]) -> int:
        s = s[s != 0]  # the moves; a reversal is a move against the previous one
        return int(np.count_nonzero(s[1:] != s[:-1]))

    revs = [reversals(steps[: half - 1]), reversals(steps[half:])]
    lo = (float(counts[:half].min()), float(counts[half:].min()))
    hi = (float(counts[:half].max()), float(counts[half:].max()))
    spans = [hi[0] - lo[0], hi[1] - lo[1]]
    span = max(hi) - min(lo)
    amplitude = 0.5 * span
    dt = float(t[1] - t[0])
    freq = dominant_frequency(counts, dt) if span > 0 else math.nan
    total = sum(revs)
    if min(revs) < min_reversals:
        why = (
            f"at rest or dying out: {revs[0]} and {revs[1]} reversals in the two halves "
            f"(< {min_reversals})"
        )
        return SustainedOscillation(False, amplitude, freq, total, why)
    if abs(spans[1] - spans[0]) > span_tolerance_counts:
        why = f"span changes from {spans[0]:g} to {spans[1]:g} counts: growing or decaying"
        return SustainedOscillation(False, amplitude, freq, total, why)
    if span > max_span_counts:
        why = f"span {span:g} counts exceeds the bound {max_span_counts:g}"
        return SustainedOscillation(False, amplitude, freq, total, why)
    why = f"{total} reversals over {t[-1] - t[0]:.3g} s with a steady span of {span:g} counts"
    return SustainedOscillation(True, amplitude, freq, total, why)
