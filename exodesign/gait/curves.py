"""Joint curves checked beyond their shape: offset, range of motion (units), spikes, strides per cycle.

The shape check (:mod:`exodesign.gait.shape`) correlates each joint's mean cycle with the shipped
population's, so it is blind to a constant offset, a scale error and a short spike, and a record of
two strides taken whole as one cycle can pass the intake as one cycle with every phase halved.
These checks compare a user's joint curves with the shipped default population of the same gait
(the population the shape check uses) and refuse, in one line naming the file, the column and the
likely cause:

1. **Offset** (:func:`check_offsets`): the mean angle over the file's mean cycle must lie within
   ``mean ± tolerance``: mean = the mean over the population's single cycles of each cycle's mean
   angle; tolerance = max(:data:`OFFSET_SD` × SD, :data:`OFFSET_MIN_DEG`), SD = the SD of those
   cycle means, the larger of the walking and the running population's joint by joint (the
   running population is one lab's, and an offset — pelvic tilt, marker placement, a lab's zero —
   is not gait-specific). Single cycles, not per-wearer means, because a user's file may be one
   stride. Measured (default population, walking 212 cycles, running 217): SD hip 7.9°, knee
   5.6°, ankle 4.2° (walking's) → ±31.5°, ±22.6°, ±16.7°; means walking 13.7°, 21.2°, −0.2°,
   running 12.3°, 41.9°, 3.3°. The shipped single cycles ("all", children included) reach at most
   0.81 of the tolerance. The likely cause named: a hip offset is a pelvic tilt left in the hip
   angle, a knee offset a zero not at full extension, an ankle offset a neutral not at a right
   angle between shank and foot.
2. **Range of motion** (:func:`check_ranges`): the range (max − min over the file's mean cycle)
   divided by the population's (geometric mean of the single cycles' ranges: walking 42.9°,
   60.3°, 29.0°; running 49.1°, 83.4°, 40.3°) must lie within ``[lo, hi]``. With f = exp(
   :data:`RANGE_SD` × SD of the log range), SD the larger of the two gaits' (0.108, 0.111, 0.194;
   f = 1.54, 1.56, 2.17): hi = max(f, :data:`RANGE_MIN_FACTOR`) = 1.7, 1.7, 2.17 — a range far
   above the population's cannot be walked or run; lo = 1 / max(f, :data:`RANGE_LOW_FACTOR`) =
   0.4 — a range well below it can be a stiff joint (pathology, an orthosis: the gait
   ``--no-shape-check`` is for), so the lower bound is wider. Shipped single cycles span 0.68–1.42
   (hip), 0.76–1.39 (knee), 0.58–1.73 (ankle) walking, 0.71–1.25, 0.75–1.31, 0.67–1.43 running,
   at most 0.71 of the bounds in log. When the range divided by a known factor (× 180/π degrees
   read as radians, × π/180 radians read as degrees, × 2, × ½) fits, the error names that unit
   error ("consistent with ×2: twice the angle?"); otherwise it says "not a unit factor". The ratio
   cannot be asked to match the factor within a few per cent: one wearer's own range is up to
   ±40 % off the population's. Not seen: a **gradian** column (× 400/360 = 1.11) is a wearer with an
   11 % larger range — 21 of the 212 shipped walking cycles (3 of 53 wearers) have a hip range
   ≥ 1.11× the population's — and a halved column whose range stays above 0.4×.
3. **Spikes** (:func:`check_spikes`): on the raw record (before the low-pass filter, which would
   smear a spike into a plausible-looking bump), each sample-to-sample change |Δθ| must stay below
   ``SPIKE_RATE_FACTOR × ω_max × Δt + SPIKE_NOISE_SD × σ + SPIKE_MIN_DEG`` (2 × ω_max Δt + 6 σ +
   1°): ω_max is the largest |dθ/dt| over the population's single cycles of the gait (walking hip
   332, knee 576, ankle 521 °/s; running 428, 849, 692 °/s), Δt the record's own step at that
   sample, σ the record's white-noise level (1.4826 × median absolute second difference / √6, which
   a few spiked samples do not move). The shipped cycles reach at most 0.45 of the bound; the five
   Fukuchi cycles of g01s23 left out for hip artefacts exceed it 5.6–41×.
4. **Strides per cycle** (:func:`stride_repeats`): a cycle whose joint curves repeat after 1/2, 1/3
   or 1/4 of it (circular autocorrelation, averaged over the three joints, at least
   :data:`STRIDE_REPEAT_MIN` = 0.6) holds that many strides. Over every single shipped cycle
   ("all": 393 walking, 217 running) this correlation is at most −0.12 walking, −0.01 running; a
   mean cycle repeated twice gives 1.00. A record taken whole (heel strike to heel strike, closing)
   that repeats is cut into its strides: its ends plus the kinematic heel strike
   (``intake.kinematic_heel_strikes``) nearest each k/n of it, within :data:`SPLIT_WINDOW` (8 %) of
   a stride (else refused: its ends are then not heel strikes); each stride must be a plausible
   stride (``population.STRIDE_DURATION_S``), and a record too long for one stride is cut the same
   way when it closes. Cycles cut at given events, GRF or kinematic events, and phase-normalised
   files, that repeat are refused (heel strikes skipped; a file of two strides).

Offsets and ranges are compared with the population of the gait the data look like: the declared
one, unless the knee peak and the stride both point to the other (``intake.gait_looks_like``, the
thresholds of the gait-type warning, which is then given). Checks 3 and 4 always run; 1 and 2 are
skipped with ``load_gait_files(curve_check=False)`` (gait genuinely unlike the healthy
population's, e.g. pathology; no command-line switch or study field does it).
``--no-shape-check`` does not turn any of them off. Tolerances are checked against every shipped wearer, every shipped single cycle and the
shipped records (``tests/unit/test_gait_curves.py``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import GaitDataError
from .cycles import cut_cycles
from .intake import CLOSE_GAP_DEG
from .series import ANGLE_NAMES

#: Offset tolerance: this many SDs of the population's single-cycle mean angles …
OFFSET_SD = 4.0
#: … or this many degrees, whichever is larger.
OFFSET_MIN_DEG = 10.0
#: Range-of-motion tolerance: this many SDs of the log of the single cycles' ranges …
RANGE_SD = 4.0
#: … or this factor above the population's range, whichever is larger …
RANGE_MIN_FACTOR = 1.7
#: … and below it, this factor (a range well below the population's can be a stiff joint: pathology, an
#: orthosis; one far above it cannot be walked or run).
RANGE_LOW_FACTOR = 2.5
#: Spike bound: this many times the population's fastest |dθ/dt| over one step …
SPIKE_RATE_FACTOR = 2.0
#: … plus this many times the record's white-noise SD …
SPIKE_NOISE_SD = 6.0
#: … plus this many degrees (quantisation, rounding in the file).
SPIKE_MIN_DEG = 1.0
#: Smallest circular autocorrelation (mean of the three joints) at 1/n of a cycle that makes it n strides.
STRIDE_REPEAT_MIN = 0.6
#: Numbers of strides looked for inside one cycle.
STRIDE_COUNTS = (2, 3, 4)

JOINT_WORDS = {"hip_flexion": "hip", "knee_flexion": "knee", "ankle_dorsiflexion": "ankle"}
OFFSET_CAUSE = {
    "hip_flexion": "pelvic tilt not removed? (the hip angle is the thigh relative to the pelvis)",
    "knee_flexion": "zero not at full extension? (a static-trial or calibration offset left in)",
    "ankle_dorsiflexion": "neutral not at a right angle between shank and foot? (a standing-trial offset left in, "
                          "or the foot segment defined otherwise)",
}
#: (factor, what it means) of the unit errors named by the range check.
UNIT_FACTORS = (
    (180.0 / math.pi, "degrees read as radians? (check inDegrees / the column unit)"),
    (math.pi / 180.0, "radians read as degrees? (check inDegrees / the column unit)"),
    (2.0, "twice the angle? (a doubled or summed column)"),
    (0.5, "half the angle? (a halved column)"),
)


@dataclass(frozen=True)
class CurveReference:
    """What a user's joint curves are compared with (``population.curve_reference(gait)``): statistics [3]
    (hip, knee, ankle) of the shipped default population's single cycles of one gait, degrees.

    mean_deg, mean_sd_deg : mean and SD (ddof=1) of each cycle's mean angle;
    range_deg, range_log_sd : geometric mean of each cycle's range of motion and the SD of its log;
    max_rate_deg_s : largest |dθ/dt| over the cycles (finite differences × samples / duration);
    n_cycles : cycles they come from.
    """

    gait: str
    mean_deg: np.ndarray
    mean_sd_deg: np.ndarray
    range_deg: np.ndarray
    range_log_sd: np.ndarray
    max_rate_deg_s: np.ndarray
    n_cycles: int

    @property
    def offset_tolerance_deg(self) -> np.ndarray:
        """[3] deg: max(OFFSET_SD × SD, OFFSET_MIN_DEG)."""
        return np.maximum(OFFSET_SD * self.mean_sd_deg, OFFSET_MIN_DEG)

    @property
    def range_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """([3], [3]): the accepted range ratios (user / population) [lo, hi]:
        lo = 1 / max(exp(RANGE_SD × SD), RANGE_LOW_FACTOR), hi = max(exp(RANGE_SD × SD), RANGE_MIN_FACTOR)."""
        f = np.exp(RANGE_SD * self.range_log_sd)
        return 1.0 / np.maximum(f, RANGE_LOW_FACTOR), np.maximum(f, RANGE_MIN_FACTOR)


def reference_from_cycles(gait: str, angles, duration_s) -> CurveReference:
    """CurveReference of cycles ``angles`` [K, T, 3] rad (closed) lasting ``duration_s`` [K] s."""
    deg = np.degrees(np.asarray(angles, dtype=np.float64))
    dur = np.asarray(duration_s, dtype=np.float64)
    means = deg[:, :-1].mean(axis=1)
    rom = np.ptp(deg, axis=1)
    steps = deg.shape[1] - 1
    rate = np.abs(np.diff(deg, axis=1)) * steps / dur[:, None, None]
    return CurveReference(gait=gait, mean_deg=means.mean(axis=0), mean_sd_deg=means.std(axis=0, ddof=1),
                          range_deg=np.exp(np.log(rom).mean(axis=0)), range_log_sd=np.log(rom).std(axis=0, ddof=1),
                          max_rate_deg_s=rate.max(axis=(0, 1)), n_cycles=int(deg.shape[0]))


def _names(columns):
    return list(columns) if columns is not None else list(ANGLE_NAMES)


# ---------------------------------------------------------------- 1. offset

def check_offsets(source, angles, ref: CurveReference, columns=None) -> None:
    """Refuse a joint whose mean angle over the mean cycle of ``angles`` [K, T, 3] rad (closed) lies
    outside the population's mean ± :attr:`CurveReference.offset_tolerance_deg` (``ref``: the shipped
    population's, ``population.curve_reference(gait)``)."""
    gait = ref.gait
    mean_cycle = np.degrees(np.asarray(angles, dtype=np.float64).reshape(-1, *np.shape(angles)[-2:]).mean(axis=0))
    m = mean_cycle[:-1].mean(axis=0)
    tol = ref.offset_tolerance_deg
    names = _names(columns)
    for j, joint in enumerate(ANGLE_NAMES):
        d = m[j] - ref.mean_deg[j]
        if abs(d) <= tol[j]:
            continue
        why = OFFSET_CAUSE[joint]
        raise GaitDataError(source, names[j], f"{JOINT_WORDS[joint]} mean {m[j]:.0f}° vs {ref.mean_deg[j]:.0f} ± "
                                              f"{ref.mean_sd_deg[j]:.0f}° in the shipped {gait} population (accepted "
                                              f"within ±{tol[j]:.0f}°), {abs(d):.0f}° {'above' if d > 0 else 'below'}: "
                                              f"{why}")


# ---------------------------------------------------------------- 2. range of motion, units

def unit_error(ratio: float, lo: float, hi: float) -> str | None:
    """The unit error a range ``ratio`` (user / population, outside [lo, hi]) points to, or None: the
    known factor f of :data:`UNIT_FACTORS` for which ratio / f fits [lo, hi] (the closest to 1 if
    several)."""
    fits = [(abs(math.log(ratio / f)), f, what) for f, what in UNIT_FACTORS if lo <= ratio / f <= hi]
    if not fits:
        return None
    _, f, what = min(fits)
    return f"×{f:.3g}: {what}" if f >= 1 else f"÷{1.0 / f:.3g}: {what}"


def check_ranges(source, angles, ref: CurveReference, columns=None) -> None:
    """Refuse a joint whose range of motion over the mean cycle of ``angles`` [K, T, 3] rad is outside
    [lo, hi] × the population's (:attr:`CurveReference.range_bounds`), naming a unit error when the
    range divided by a known factor fits."""
    gait = ref.gait
    mean_cycle = np.degrees(np.asarray(angles, dtype=np.float64).reshape(-1, *np.shape(angles)[-2:]).mean(axis=0))
    rom = np.ptp(mean_cycle, axis=0)
    lo, hi = ref.range_bounds
    names = _names(columns)
    for j, joint in enumerate(ANGLE_NAMES):
        ratio = rom[j] / ref.range_deg[j]
        if lo[j] <= ratio <= hi[j]:
            continue
        unit = unit_error(ratio, lo[j], hi[j])
        why = (f"consistent with {unit}" if unit else
               "not a unit factor: the wrong column, a different angle definition, or not this gait?")
        raise GaitDataError(source, names[j], f"{JOINT_WORDS[joint]} range of motion {rom[j]:.3g}° is {ratio:.3g}× the "
                                              f"shipped {gait} population's {ref.range_deg[j]:.0f}° (accepted "
                                              f"{lo[j]:.2f}-{hi[j]:.2f}×): {why}")


# ---------------------------------------------------------------- 3. spikes

def noise_sd(values) -> np.ndarray:
    """White-noise SD [C] of ``values`` [N, C] from the median absolute second difference (robust to
    a few spikes): 1.4826 × MAD(Δ²) / √6."""
    v = np.asarray(values, dtype=np.float64)
    if v.shape[0] < 5:
        return np.zeros(v.shape[1])
    d2 = np.diff(v, n=2, axis=0)
    mad = np.median(np.abs(d2 - np.median(d2, axis=0)), axis=0)
    return 1.4826 * mad / math.sqrt(6.0)


def spike_bounds(dt, noise_deg, ref: CurveReference) -> np.ndarray:
    """Largest plausible |Δθ| [N-1, 3] deg between samples ``dt`` [N-1] s apart with white noise
    ``noise_deg`` [3]."""
    return (SPIKE_RATE_FACTOR * ref.max_rate_deg_s[None, :] * np.asarray(dt, float)[:, None]
            + SPIKE_NOISE_SD * np.asarray(noise_deg, float)[None, :] + SPIKE_MIN_DEG)


def check_spikes(source, angles, time_s, ref: CurveReference, columns=None, cycle_s: float | None = None) -> None:
    """Refuse a sample-to-sample jump a gait cannot make (module docstring): ``angles`` [N, 3] rad as
    read (before any filter), ``time_s`` [N] s. A phase-normalised file passes ``time_s`` = phase ×
    ``cycle_s`` (its given or estimated cycle duration [s]); the message then gives % of the cycle."""
    gait = ref.gait
    a = np.degrees(np.asarray(angles, dtype=np.float64))
    t = np.asarray(time_s, dtype=np.float64)
    if a.shape[0] < 3:
        return
    dt = np.diff(t)
    jump = np.abs(np.diff(a, axis=0))
    bound = spike_bounds(dt, noise_sd(a), ref)
    bad = jump > bound
    if not bad.any():
        return
    i, j = (int(x) for x in np.argwhere(bad)[0])          # the first jump (where a spike starts)
    n_bad = int(np.count_nonzero(bad[:, j]))
    names = _names(columns)
    joint = ANGLE_NAMES[j]
    more = f"; {n_bad} such jumps" if n_bad > 1 else ""
    if cycle_s is None:
        where = f"between {t[i]:.3f} and {t[i + 1]:.3f} s"
        step = f"at {1.0 / float(np.median(dt)):.0f} Hz"
        cause = "a marker swap or a dropped frame?"
    else:
        where = f"between {100 * t[i] / cycle_s:.1f} and {100 * t[i + 1] / cycle_s:.1f} % of the cycle"
        step = f"in {1000 * dt[i]:.0f} ms of a {cycle_s:.2f} s cycle"
        cause = "a marker swap or a dropped frame? (or the cycle duration too short?)"
    raise GaitDataError(source, names[j], f"{JOINT_WORDS[joint]} jumps {a[i + 1, j] - a[i, j]:+.1f}° {where} ({step} "
                                          f"a {gait} gait moves it at most {bound[i, j]:.1f}°: {SPIKE_RATE_FACTOR:g} × "
                                          f"the shipped population's fastest {ref.max_rate_deg_s[j]:.0f}°/s, plus "
                                          f"noise{more}): {cause}")


# ---------------------------------------------------------------- 4. strides inside one cycle

def _circular_corr(x, shift: float) -> np.ndarray:
    """Pearson correlation [C] of periodic ``x`` [M, C] (one period, no repeated end) with itself
    shifted by ``shift`` samples (fractional: by the Fourier shift theorem)."""
    M = x.shape[0]
    X = np.fft.rfft(x, axis=0)
    k = np.arange(X.shape[0])
    y = np.fft.irfft(X * np.exp(-2j * np.pi * k * shift / M)[:, None], n=M, axis=0)
    a = x - x.mean(axis=0)
    b = y - y.mean(axis=0)
    den = np.sqrt((a * a).sum(axis=0) * (b * b).sum(axis=0))
    return np.where(den > 0, (a * b).sum(axis=0) / np.where(den > 0, den, 1.0), 0.0)


def repeat_correlations(cycle) -> dict[int, float]:
    """{n: mean over the three joints of the circular autocorrelation of ``cycle`` [T, 3] (closed) at
    1/n of it} for n in :data:`STRIDE_COUNTS`."""
    x = np.asarray(cycle, dtype=np.float64)[:-1]
    return {n: float(_circular_corr(x, x.shape[0] / n).mean()) for n in STRIDE_COUNTS}


def stride_repeats(cycle) -> tuple[int, float]:
    """(n, correlation): the largest n of :data:`STRIDE_COUNTS` whose repeat correlation reaches
    :data:`STRIDE_REPEAT_MIN` (the cycle holds n strides), else (1, the largest correlation)."""
    r = repeat_correlations(cycle)
    hits = [n for n in STRIDE_COUNTS if r[n] >= STRIDE_REPEAT_MIN]
    if hits:
        n = max(hits)
        return n, r[n]
    return 1, max(r.values())


#: Largest distance [share of a stride] of a kinematic heel strike from k/n of a record of n strides taken
#: whole (the kinematic heel strike is within ±9 ms, strides of one walk differ by a few per cent; a record
#: whose ends are not heel strikes puts them further).
SPLIT_WINDOW = 0.08


def split_whole_record(source, time_s, kinematic_events, n: int, column: str) -> np.ndarray:
    """Heel strikes [n + 1] s of a record taken whole (its ends are heel strikes) that holds ``n``
    strides: its ends and, between them, the kinematic heel strike nearest each k/n of the record
    (within :data:`SPLIT_WINDOW` of a stride). Raises naming the record when one is not there."""
    t = np.asarray(time_s, dtype=np.float64)
    t0, t1 = float(t[0]), float(t[-1])
    stride = (t1 - t0) / n
    ev = np.asarray(kinematic_events, dtype=np.float64)
    out = [t0]
    for k in range(1, n):
        want = t0 + k * stride
        near = ev[np.abs(ev - want) <= SPLIT_WINDOW * stride] if ev.size else ev
        if near.size == 0:
            seen = (f"the nearest at {ev[np.argmin(np.abs(ev - want))]:.2f} s" if ev.size else "none found")
            raise GaitDataError(source, column, f"the record ({t1 - t0:.2f} s) repeats {n} times: it is {n} strides, "
                                                f"not one cycle, but no kinematic heel strike lies within "
                                                f"{100 * SPLIT_WINDOW:.0f} % of a stride of {want:.2f} s ({seen}): "
                                                "do its ends fall on heel strikes? give the heel-strike times "
                                                "(--events; events_s:) or the ground reaction forces (--grf; grf:)")
        out.append(float(near[np.argmin(np.abs(near - want))]))
    out.append(t1)
    return np.asarray(out)


def record_strides(series) -> tuple[int, float]:
    """:func:`stride_repeats` of a time-based ``series`` taken whole (resampled to 401 points and closed)."""
    t = np.asarray(series.time_s, dtype=np.float64)
    cut = cut_cycles(series, [t[0], t[-1]], 401)
    return stride_repeats(cut.angles[0])


def record_closes(series) -> bool:
    """Whether every joint's end-to-end gap of ``series`` is below ``intake.CLOSE_GAP_DEG``."""
    a = np.asarray(series.angles, dtype=np.float64)
    return bool(np.all(np.abs(np.degrees(a[-1] - a[0])) < CLOSE_GAP_DEG))


def check_one_stride(source, cycle, column: str, what: str, advice: str) -> None:
    """Refuse a cycle [T, 3] that holds several strides; ``what`` names it ("cycle 0.60-2.58 s"),
    ``advice`` says what to do."""
    n, r = stride_repeats(cycle)
    if n > 1:
        raise GaitDataError(source, column, f"the {what} repeats {n} times (its joint curves correlate {r:.2f} with "
                                            f"themselves shifted by 1/{n} of it; a single stride stays below "
                                            f"{STRIDE_REPEAT_MIN:g}): it holds {n} strides, not one; {advice}")
