"""Closed-loop metrics (docs/specification.md#metrics) on sampled signals, all SI (metres, seconds).

Per step segment: settling time, overshoot, steady-state error and control dither (and, apart, the
10-90 % rise time); for a sine: the peak and RMS tracking error. Arrays are 1-D and sampled at the
same times t [s].
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .scenarios import TIME_TOLERANCE, Scenario, Segment

SETTLING_TOLERANCE = 1e-4  # m: the 0.1 mm band of the settling time
STEADY_WINDOW = 0.05  # s: the steady-state error is averaged over each segment's last 50 ms
DITHER_WINDOW = 0.1  # s: the dither is counted over each segment's last 100 ms
_MM_PER_M = 1e3


@dataclass(frozen=True)
class SegmentMetrics:
    """Metrics of one step segment: start, end [s], target [m], settling_time [s] (None: never settles),
    overshoot [m] (>= 0), steady_state_error [m], dither [1/s] and settling_time_interpolated [s]
    (`interpolated_settling_time`: the band's last crossing between two samples, None: never)."""

    start: float
    end: float
    target: float
    settling_time: float | None
    overshoot: float
    steady_state_error: float
    dither: float
    settling_time_interpolated: float | None = None

    def to_mm_dict(self) -> dict[str, float | None]:
        """JSON-ready values: positions in mm, times in s, dither in 1/s."""
        return {
            "start_s": float(self.start),
            "end_s": float(self.end),
            "target_mm": float(self.target * _MM_PER_M),
            "settling_time_s": None if self.settling_time is None else float(self.settling_time),
            "overshoot_mm": float(self.overshoot * _MM_PER_M),
            "steady_state_error_mm": float(self.steady_state_error * _MM_PER_M),
            "dither_per_s": float(self.dither),
        }


@dataclass(frozen=True)
class SineMetrics:
    """Peak and RMS of |r − y| [m] over the evaluated part of a sine scenario."""

    peak_error: float
    rms_error: float

    def to_mm_dict(self) -> dict[str, float]:
        """JSON-ready values in mm."""
        return {"peak_error_mm": float(self.peak_error * _MM_PER_M),
                "rms_error_mm": float(self.rms_error * _MM_PER_M)}


def settling_time(t: np.ndarray, e: np.ndarray, start: float,
                  tolerance: float = SETTLING_TOLERANCE) -> float | None:
    """Time [s] after `start` from which |e| [m] stays within `tolerance` [m] to the last sample.

    t and e are one segment's samples. 0.0 if |e| is within tolerance at every sample, None if the last
    sample is outside, else (time of the first sample after the last one outside) − start.
    """
    t, e = _arrays(t, e)
    outside = np.flatnonzero(np.abs(e) > tolerance)
    if outside.size == 0:
        return 0.0
    last = int(outside[-1])
    if last == len(t) - 1:
        return None
    return float(t[last + 1] - start)


def interpolated_settling_time(t: np.ndarray, e: np.ndarray, start: float,
                               tolerance: float = SETTLING_TOLERANCE) -> float | None:
    """`settling_time` with the last crossing into the band located between its two samples: linear in
    |e| from the last sample outside (t_k, |e_k| > tolerance) to the next (t_k+1), minus `start` [s].

    For comparing a sampled run with a continuous bound (T_min, `fastest.py`): the sample after the
    crossing is up to one sample late, 1 ms in 6 ms on the shortest steps of the envelope.
    """
    t, e = _arrays(t, e)
    a = np.abs(e)
    outside = np.flatnonzero(a > tolerance)
    if outside.size == 0:
        return 0.0
    k = int(outside[-1])
    if k == len(t) - 1:
        return None
    fraction = (a[k] - tolerance) / (a[k] - a[k + 1])  # a[k] > tolerance >= a[k+1]: in (0, 1]
    return float(t[k] + fraction * (t[k + 1] - t[k]) - start)


def rise_time(t: np.ndarray, y: np.ndarray, segment: Segment, low: float = 0.1,
              high: float = 0.9) -> float | None:
    """Time [s] the position y [m] takes from `low` to `high` of a step segment's jump (previous ->
    target; either direction): between the first samples at or past each level after the segment's
    start (whole samples, no interpolation). None if it does not get past both within the segment or
    the segment has no jump."""
    t, y = _arrays(t, y)
    jump = segment.target - segment.previous
    if jump == 0.0:
        return None
    inside = (t >= segment.start - TIME_TOLERANCE) & (t <= segment.end + TIME_TOLERANCE)
    progress = (y[inside] - segment.previous) / jump  # 0 at the previous target, 1 at the new one
    times = t[inside]
    past_low, past_high = np.flatnonzero(progress >= low), np.flatnonzero(progress >= high)
    if past_low.size == 0 or past_high.size == 0:
        return None
    return float(times[past_high[0]] - times[past_low[0]])


def segment_metrics(t: np.ndarray, r: np.ndarray, y: np.ndarray, u: np.ndarray, segments: Sequence[Segment],
                    *, tolerance: float = SETTLING_TOLERANCE) -> list[SegmentMetrics]:
    """The metrics of each segment from the reference r [m], position y [m] and duty u at times t [s].

    A segment holds the samples with start <= t < end; the last one of `segments` also t == end (its end
    is the stop time).
    """
    t, r, y, u = _arrays(t, r, y, u)
    results = []
    for i, seg in enumerate(segments):
        lo = t >= seg.start - TIME_TOLERANCE
        hi = t <= seg.end + TIME_TOLERANCE if i == len(segments) - 1 else t < seg.end - TIME_TOLERANCE
        idx = np.flatnonzero(lo & hi)
        if idx.size == 0:
            raise ValueError(f"segment [{seg.start}, {seg.end}] s has no samples")
        e = r[idx] - y[idx]
        direction = np.sign(seg.target - seg.previous)
        overshoot = max(0.0, float(np.max(direction * (y[idx] - seg.target)))) if direction else 0.0
        steady = idx[t[idx] >= seg.end - STEADY_WINDOW - TIME_TOLERANCE]
        dither = idx[(t[idx] >= seg.end - DITHER_WINDOW - TIME_TOLERANCE) & (idx >= 1)]
        results.append(SegmentMetrics(
            start=seg.start, end=seg.end, target=seg.target,
            settling_time=settling_time(t[idx], e, seg.start, tolerance),
            overshoot=overshoot,
            steady_state_error=float(np.mean(np.abs(r[steady] - y[steady]))) if steady.size else float("nan"),
            dither=float(np.sum(np.abs(u[dither] - u[dither - 1]))) / DITHER_WINDOW,
            settling_time_interpolated=interpolated_settling_time(t[idx], e, seg.start, tolerance),
        ))
    return results


def sine_metrics(t: np.ndarray, r: np.ndarray, y: np.ndarray, start: float) -> SineMetrics:
    """Peak and RMS of |r − y| [m] over the samples with t >= start [s]."""
    t, r, y = _arrays(t, r, y)
    keep = t >= start - TIME_TOLERANCE
    if not keep.any():
        raise ValueError(f"no samples at t >= {start} s")
    e = r[keep] - y[keep]
    return SineMetrics(peak_error=float(np.max(np.abs(e))), rms_error=float(np.sqrt(np.mean(e * e))))


def scenario_metrics(scenario: Scenario, t: np.ndarray, r: np.ndarray, y: np.ndarray, u: np.ndarray,
                     *, tolerance: float = SETTLING_TOLERANCE) -> list[SegmentMetrics] | SineMetrics:
    """The segment metrics of a step scenario, or the sine metrics (from `metrics_from`) of a sine."""
    if scenario.kind == "sine":
        return sine_metrics(t, r, y, scenario.metrics_from)
    return segment_metrics(t, r, y, u, scenario.segments(), tolerance=tolerance)


def _arrays(*arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    out = tuple(np.asarray(a, dtype=float) for a in arrays)
    if any(a.ndim != 1 or a.shape != out[0].shape for a in out):
        raise ValueError(f"signals must be 1-D arrays of one length, got shapes {[a.shape for a in out]}")
    return out
