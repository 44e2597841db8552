"""Gait cycles: heel strikes from vertical GRF, cutting, time normalisation, closure, means.

Conventions
-----------
- A cycle runs from one heel strike to the next of the same foot; τ = 0..1 inclusive, sampled
  at ``n_samples`` equally spaced points (default 101, i.e. 0, 1, …, 100 %).
- Closure rule: a measured cycle does not end exactly where it began. With the closure gap
  g = θ(τ=1) − θ(τ=0) per angle, every sample is corrected by −g·(τ − ½): both endpoints
  become their average (θ0 + θ1)/2 and the correction is spread linearly over the cycle
  (|correction| ≤ |g|/2, zero at mid-cycle; it adds the constant −g/T to dθ/dt). The last
  sample is then set equal to the first, exactly. The gap is kept per cycle
  (``Cycles.closure_gap`` [K, 3] rad). Changing only the two endpoints would leave a kink at
  heel strike whose spline derivative is a spurious velocity spike.
- Periodic cubic splines (``scipy.interpolate.CubicSpline(bc_type="periodic")``) interpolate
  closed cycles; dθ/dτ [rad per cycle] / T [s] = dθ/dt [rad/s].
- Heel strike: an upward crossing of the vertical GRF through ``threshold_n`` (default 20 N),
  located by linear interpolation between the two samples, and kept only if the force then
  stays at or above the threshold for at least ``min_stance_s`` (default 0.1 s), so that
  noise around the threshold during swing is ignored; a stance cut short by the end of the
  record is kept.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pandas as pd
from scipy.interpolate import CubicSpline

from ..errors import GaitDataError
from ..numerics import power
from .series import AngleSeries, readonly
from .validate import MIN_SAMPLES_PER_CYCLE, check_finite, check_time

G = 9.81  # m/s²
WINTER_LEG_LENGTH_RATIO = 0.530  # hip (greater trochanter) height / body height, Winter
ALEXANDER_A, ALEXANDER_B = 2.3, 0.3  # λ/h = 2.3 (v²/(g h))^0.3, Alexander (1984)


@dataclass(frozen=True, eq=False)
class Cycles:
    """All cycles of one gait, flat (K cycles, T samples).

    Attributes
    ----------
    angles : ndarray [K, T, 3] rad
        Time-normalised, periodic (last sample == first).
    duration_s : ndarray [K] s
    duration_source : ndarray [K] str
        One of "cadence", "alexander1984", "time_column", "study".
    subject_index : ndarray [K] int
        Row into the subjects table the cycles belong with.
    side : ndarray [K] str
        "R", "L" or "?".
    speed_mps : ndarray [K] m/s
        NaN where unknown.
    source : ndarray [K] str
        Dataset / file the cycle came from.
    closure_gap : ndarray [K, 3] rad or None
        θ(τ=1) − θ(τ=0) before closure (module docstring).
    info : DataFrame [K rows] or None
        Extra per-cycle columns (e.g. stride_length_m, cadence_steps_per_min, trial).
    moments : ndarray [K, T, 3] N·m/kg or None
        Internal joint moments per kg body mass (hip flexor, knee flexor, ankle dorsiflexor
        positive: the sign of a positive angle), on the same samples, closed like the angles;
        NaN where a cycle has none (``None`` → all NaN).
    moment_source : ndarray [K] str or None
        Where each cycle's moments came from ("" where none).
    """

    angles: np.ndarray
    duration_s: np.ndarray
    duration_source: np.ndarray
    subject_index: np.ndarray
    side: np.ndarray
    speed_mps: np.ndarray
    source: np.ndarray
    closure_gap: np.ndarray | None = None
    info: pd.DataFrame | None = None
    moments: np.ndarray | None = None
    moment_source: np.ndarray | None = None

    def __post_init__(self):
        conv = {"angles": np.float64, "duration_s": np.float64, "duration_source": str,
                "subject_index": np.int64, "side": str, "speed_mps": np.float64, "source": str}
        for name, dt in conv.items():
            object.__setattr__(self, name, readonly(getattr(self, name), dt))
        k = self.angles.shape[0]
        if self.angles.ndim != 3 or self.angles.shape[2] != 3:
            raise ValueError(f"Cycles.angles must be [K, T, 3], got {self.angles.shape}")
        for name in conv:
            if name != "angles" and getattr(self, name).shape != (k,):
                raise ValueError(f"Cycles.{name} must have shape ({k},), "
                                 f"got {getattr(self, name).shape}")
        gap = np.zeros((k, 3)) if self.closure_gap is None else self.closure_gap
        object.__setattr__(self, "closure_gap", readonly(gap, np.float64))
        mom = np.full(self.angles.shape, np.nan) if self.moments is None else self.moments
        object.__setattr__(self, "moments", readonly(mom, np.float64))
        if self.moments.shape != self.angles.shape:
            raise ValueError(f"Cycles.moments must have the angles' shape {self.angles.shape}, "
                             f"got {self.moments.shape}")
        msrc = np.full(k, "") if self.moment_source is None else self.moment_source
        object.__setattr__(self, "moment_source", readonly(msrc, str))
        if self.moment_source.shape != (k,):
            raise ValueError(f"Cycles.moment_source must have shape ({k},), got {self.moment_source.shape}")
        if self.info is not None and len(self.info) != k:
            raise ValueError(f"Cycles.info must have {k} rows, got {len(self.info)}")

    @property
    def n_cycles(self) -> int:
        """K."""
        return int(self.angles.shape[0])

    @property
    def n_samples(self) -> int:
        """T."""
        return int(self.angles.shape[1])

    def take(self, index) -> "Cycles":
        """Subset of cycles (index: int array or bool mask [K]); subject_index kept as is."""
        idx = np.arange(self.n_cycles)[np.asarray(index)]
        info = None if self.info is None else self.info.iloc[idx].reset_index(drop=True)
        assert self.closure_gap is not None and self.moments is not None  # set by __post_init__
        assert self.moment_source is not None
        return Cycles(self.angles[idx], self.duration_s[idx], self.duration_source[idx],
                      self.subject_index[idx], self.side[idx], self.speed_mps[idx],
                      self.source[idx], self.closure_gap[idx], info, self.moments[idx],
                      self.moment_source[idx])

    def with_subject_index(self, subject_index) -> "Cycles":
        """Same cycles, new subject_index [K]."""
        return replace(self, subject_index=subject_index)

    def with_moments(self, moments, moment_source) -> "Cycles":
        """Same cycles with moments [K, T, 3] N·m/kg (NaN: none) from ``moment_source`` [K] or str."""
        src = np.full(self.n_cycles, moment_source) if isinstance(moment_source, str) else moment_source
        return replace(self, moments=moments, moment_source=src)

    @property
    def has_moments(self) -> np.ndarray:
        """[K] bool: the cycle has moments at every sample."""
        assert self.moments is not None         # set by __post_init__
        return np.isfinite(self.moments).all(axis=(1, 2))

    def resampled(self, n_samples: int) -> "Cycles":
        """The same cycles on ``n_samples`` samples (periodic spline; moments where they exist)."""
        if n_samples == self.n_samples:
            return self
        mom = np.full((self.n_cycles, n_samples, 3), np.nan)
        have = self.has_moments
        if have.any():
            assert self.moments is not None     # set by __post_init__
            mom[have] = resample_closed(self.moments[have], n_samples)
        return replace(self, angles=resample_closed(self.angles, n_samples), moments=mom)

    @staticmethod
    def concat(*given: "Cycles | None") -> "Cycles":
        """Concatenate (subject_index kept as given: offset it first if tables are joined)."""
        parts = [p for p in given if p is not None]
        if not parts:
            raise ValueError("nothing to concatenate")
        ts = {p.n_samples for p in parts if p.n_cycles}
        if len(ts) > 1:
            raise ValueError(f"cycles with different sample counts: {sorted(ts)}")
        cat = lambda name: np.concatenate([getattr(p, name) for p in parts])  # noqa: E731
        infos = [p.info if p.info is not None else pd.DataFrame(index=range(p.n_cycles))
                 for p in parts]
        info = pd.concat(infos, ignore_index=True) if any(p.info is not None for p in parts) \
            else None
        return Cycles(cat("angles"), cat("duration_s"), cat("duration_source"),
                      cat("subject_index"), cat("side"), cat("speed_mps"), cat("source"),
                      cat("closure_gap"), info, cat("moments"), cat("moment_source"))


# ---------------------------------------------------------------- phase, closure, splines

def phase_grid(n_samples: int = 101) -> np.ndarray:
    """τ [n_samples], 0..1 inclusive."""
    if n_samples < MIN_SAMPLES_PER_CYCLE:
        raise ValueError(f"n_samples must be >= {MIN_SAMPLES_PER_CYCLE}, got {n_samples}")
    return np.linspace(0.0, 1.0, int(n_samples))


def close_cycle(angles) -> tuple[np.ndarray, np.ndarray]:
    """Close cycles by the linear rule of the module docstring.

    angles : ndarray [..., T, C] on an equally spaced τ grid 0..1 inclusive.
    Returns (closed [..., T, C], gap [..., C]) with closed[..., -1, :] == closed[..., 0, :].
    """
    a = np.asarray(angles, dtype=np.float64)
    t = a.shape[-2]
    tau = np.linspace(0.0, 1.0, t)
    gap = a[..., -1, :] - a[..., 0, :]
    closed = a - gap[..., None, :] * (tau - 0.5)[:, None]
    closed[..., -1, :] = closed[..., 0, :]
    return closed, gap


def is_closed(angles) -> bool:
    """True when the last sample equals the first exactly. angles : [..., T, C]."""
    a = np.asarray(angles)
    return bool(np.array_equal(a[..., -1, :], a[..., 0, :]))


class PeriodicInterpolant:
    """Periodic cubic spline of closed cycles over τ (wraps τ modulo 1).

    Parameters
    ----------
    angles : ndarray [T, C] or [S, T, C] rad, last sample == first.
    phase : ndarray [T], 0..1 inclusive (default: equally spaced).
    """

    def __init__(self, angles, phase=None):
        y = np.asarray(angles, dtype=np.float64)
        if y.ndim not in (2, 3):
            raise ValueError(f"angles must be [T, C] or [S, T, C], got shape {y.shape}")
        t = y.shape[-2]
        x = np.linspace(0.0, 1.0, t) if phase is None else np.asarray(phase, dtype=np.float64)
        if x.shape != (t,) or x[0] != 0.0 or x[-1] != 1.0 or np.any(np.diff(x) <= 0):
            raise ValueError("phase must be [T], increasing from 0 to 1 inclusive")
        if not is_closed(y):
            raise ValueError("cycles are not closed (last sample != first): use close_cycle()")
        self.phase = x
        self.batched = y.ndim == 3
        self.spline = CubicSpline(x, y, axis=-2, bc_type="periodic")

    def __call__(self, tau, nu: int = 0) -> np.ndarray:
        """θ (nu=0) or dθ/dτ (nu=1) at tau.

        tau : [M] → [M, C] (or [S, M, C] when batched); [S, M] (batched only, one τ row per
        subject) → [S, M, C].
        """
        tau = np.asarray(tau, dtype=np.float64)
        if tau.ndim <= 1:
            return self.spline(np.mod(tau, 1.0), nu)
        if not self.batched or tau.ndim != 2:
            raise ValueError("tau [S, M] needs batched angles [S, T, C]")
        c = self.spline.c                         # [4, T-1, S, C]
        s = c.shape[2]
        if tau.shape[0] != s:
            raise ValueError(f"tau has {tau.shape[0]} rows, interpolant has {s} subjects")
        tw = np.mod(tau, 1.0)
        k = np.clip(np.searchsorted(self.phase, tw, side="right") - 1, 0, len(self.phase) - 2)
        dx = (tw - self.phase[k])[..., None]
        cs = c[:, k, np.arange(s)[:, None], :]    # [4, S, M, C]
        if nu == 0:
            return ((cs[0] * dx + cs[1]) * dx + cs[2]) * dx + cs[3]
        if nu == 1:
            return (3.0 * cs[0] * dx + 2.0 * cs[1]) * dx + cs[2]
        raise ValueError("nu must be 0 or 1")

    def angles(self, tau) -> np.ndarray:
        """θ(τ) [rad], shapes as :meth:`__call__`."""
        return self(tau, 0)

    def dtau(self, tau) -> np.ndarray:
        """dθ/dτ [rad per cycle], shapes as :meth:`__call__`."""
        return self(tau, 1)

    def rates(self, tau, duration_s) -> np.ndarray:
        """dθ/dt [rad/s] = dθ/dτ / T; duration_s scalar or [S]."""
        d = np.asarray(duration_s, dtype=np.float64)
        out = self.dtau(tau)
        if d.ndim == 0:
            return out / d
        return out / d.reshape((-1,) + (1,) * (out.ndim - 1))


def periodic_interpolant(angles, phase=None) -> PeriodicInterpolant:
    """Periodic spline of closed cycles: angles [T, 3] or [S, T, 3] rad → .angles(τ), .dtau(τ)."""
    return PeriodicInterpolant(angles, phase)


def resample_closed(angles, n_samples: int) -> np.ndarray:
    """Closed cycles [..., T, C] (equally spaced τ) → [..., n_samples, C] by periodic spline."""
    a = np.asarray(angles, dtype=np.float64)
    if a.shape[-2] == n_samples:
        return a.copy()
    lead = a.shape[:-2]
    flat = a.reshape((-1,) + a.shape[-2:])
    out = PeriodicInterpolant(flat).angles(phase_grid(n_samples))   # [B, n, C]
    out[..., -1, :] = out[..., 0, :]
    return out.reshape(lead + out.shape[-2:])


def normalise_cycles(angles, n_samples: int = 101) -> tuple[np.ndarray, np.ndarray]:
    """Already time-normalised cycles [..., T, 3] on τ = 0..1 inclusive → closed [..., n, 3].

    Returns (angles [..., n_samples, 3] rad, closure gap [..., 3] rad).
    """
    closed, gap = close_cycle(angles)
    return resample_closed(closed, n_samples), gap


def mean_and_sd(angles) -> tuple[np.ndarray, np.ndarray]:
    """Mean and sample SD (ddof=1; 0 for one cycle) over cycles. [K, T, C] → ([T, C], [T, C])."""
    a = np.asarray(angles, dtype=np.float64)
    mean = a.mean(axis=0)
    sd = a.std(axis=0, ddof=1) if a.shape[0] > 1 else np.zeros_like(mean)
    mean[-1] = mean[0]
    sd[-1] = sd[0]
    return mean, sd


# ---------------------------------------------------------------- events and cutting

def heel_strikes(time, force, threshold_n: float = 20.0, min_stance_s: float = 0.1,
                 source: str = "", column: str = "ground_force_vy") -> np.ndarray:
    """Heel-strike times [E] s from a vertical GRF (module docstring for the rule).

    time : ndarray [N] s, force : ndarray [N] N.
    """
    t = np.asarray(time, dtype=np.float64)
    f = np.asarray(force, dtype=np.float64)
    check_time(source, t)
    check_finite(source, f[:, None], [column])
    above = f >= threshold_n
    ups = np.flatnonzero(~above[:-1] & above[1:]) + 1      # first sample at/above threshold
    downs = np.flatnonzero(above[:-1] & ~above[1:]) + 1    # first sample below again
    out = []
    for i in ups:
        nxt = downs[downs > i]
        if nxt.size and t[nxt[0]] - t[i] < min_stance_s:
            continue
        f0, f1 = f[i - 1], f[i]
        frac = (threshold_n - f0) / (f1 - f0) if f1 != f0 else 1.0
        out.append(t[i - 1] + frac * (t[i] - t[i - 1]))
    return np.asarray(out, dtype=np.float64)


@dataclass(frozen=True, eq=False)
class CutCycles:
    """Cycles cut from one time series. angles [K, T, 3] rad (closed), start_s/end_s/duration_s
    [K] s, closure_gap [K, 3] rad, n_raw_samples [K] (samples of the record inside each cycle)."""

    angles: np.ndarray
    start_s: np.ndarray
    end_s: np.ndarray
    duration_s: np.ndarray
    closure_gap: np.ndarray
    n_raw_samples: np.ndarray


def cut_cycles(series: AngleSeries, events, n_samples: int = 101,
               min_samples: int = MIN_SAMPLES_PER_CYCLE) -> CutCycles:
    """Cut a time series at consecutive events (heel strikes) and normalise each cycle.

    Each cycle [t0, t1] must lie inside the record; the record is interpolated with a cubic
    spline (not-a-knot) at t0 + τ (t1 − t0), τ = 0..1 (``n_samples`` points), then closed.
    events : [E] s → K = E − 1 cycles (fewer if some fall outside the record).
    """
    if series.time_s is None:
        raise GaitDataError(series.source, "time", "cutting cycles needs a time column")
    t = np.asarray(series.time_s)
    ev = np.sort(np.asarray(events, dtype=np.float64))
    tau = phase_grid(n_samples)
    spline = CubicSpline(t, series.angles, axis=0)
    rows, starts, ends, nraw = [], [], [], []
    for t0, t1 in zip(ev[:-1], ev[1:]):
        if t0 < t[0] or t1 > t[-1]:
            continue
        n_in = int(np.count_nonzero((t >= t0) & (t <= t1)))
        if n_in < min_samples:
            raise GaitDataError(series.source, "time", f"cycle {t0:.3f}-{t1:.3f} s has {n_in} "
                                                       f"samples < {min_samples}")
        rows.append(spline(t0 + tau * (t1 - t0)))
        starts.append(t0)
        ends.append(t1)
        nraw.append(n_in)
    if rows:
        closed, gap = close_cycle(np.stack(rows))
    else:
        closed, gap = np.zeros((0, n_samples, 3)), np.zeros((0, 3))
    start_s, end_s = np.asarray(starts, float), np.asarray(ends, float)
    return CutCycles(angles=closed, start_s=start_s, end_s=end_s, duration_s=end_s - start_s,
                     closure_gap=gap, n_raw_samples=np.asarray(nraw, dtype=np.int64))


# ---------------------------------------------------------------- durations

def alexander_stride_length(speed_mps, leg_length_m, g: float = G) -> np.ndarray:
    """Stride length λ [m] = 2.3 h (v²/(g h))^0.3 (Alexander 1984). speed [m/s], h [m]."""
    v = np.asarray(speed_mps, dtype=np.float64)
    h = np.asarray(leg_length_m, dtype=np.float64)
    return ALEXANDER_A * h * power(v ** 2 / (g * h), ALEXANDER_B)     # the same last bit on any CPU


def alexander_stride_duration(speed_mps, leg_length_m, g: float = G) -> np.ndarray:
    """Stride (cycle) duration T = λ / v [s] from Alexander's relation. speed [m/s], h [m]."""
    v = np.asarray(speed_mps, dtype=np.float64)
    return alexander_stride_length(v, leg_length_m, g) / v


def leg_length_from_height(height_m) -> np.ndarray:
    """Leg length h = 0.530 H [m] (Winter's greater-trochanter height ratio)."""
    return WINTER_LEG_LENGTH_RATIO * np.asarray(height_m, dtype=np.float64)


def duration_from_cadence(cadence_steps_per_min) -> np.ndarray:
    """Stride duration T = 120 / cadence [s] (cadence in steps/min; a stride is two steps)."""
    return 120.0 / np.asarray(cadence_steps_per_min, dtype=np.float64)
