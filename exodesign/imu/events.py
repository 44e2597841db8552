"""Gait events from the sagittal angular velocity of the foot or the shank.

Input: ω_z [rad/s], the angular velocity about the segment's mediolateral Z axis (to the right,
:mod:`exodesign.imu.calibration`), positive when the distal end / the toes move forward and up.
In walking it shows one large positive peak per stride: **mid-swing**.

Rule (after Rampp et al. 2015 for the foot, Aminian et al. 2002 / Salarian et al. 2004 for the
shank; written for this project):

- *mid-swing* (MS): peaks of ω_z, low-passed at 8 Hz (zero phase), higher than 25 % of the
  record's 95th-percentile peak and at least 0.5 s apart;
- *initial contact* (IC, heel strike): the first downward zero crossing of ω_z (low-passed at
  20 Hz) after MS, within 60 % of the median MS–MS interval. Foot: it stops turning toes-up
  when the heel lands and the forefoot is lowered (toes-down) from then on. Shank: the forward
  swing ends at the landing; the negative dips that follow (the shank turning back in loading
  response, 20–90 ms later) are not the contact;
- *toe off* (TO, terminal contact): foot: the last upward zero crossing of ω_z (20 Hz) before MS
  (the foot turns from plantar flexion to dorsal extension when it leaves the ground); shank: the
  minimum of ω_z in the 40 % of the MS–MS interval before MS (after the previous IC), so that
  the dip after the previous heel strike is not taken.

Measured against the shipped gaitmap foot-IMU reference, the synthetic truth and the foot sensors
of the OpenSense walk: ``docs/imu.md``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import butter, filtfilt, find_peaks

MS_LOWPASS_HZ = 8.0
IC_LOWPASS_HZ = 20.0
MS_MIN_DISTANCE_S = 0.5
MS_REL_HEIGHT = 0.25
IC_WINDOW_FRACTION = 0.6
SHANK_TO_WINDOW_FRACTION = 0.4


@dataclass(frozen=True)
class GaitEvents:
    """Events of one leg, as sample indices (float: sub-sample IC by parabolic refinement) and s.

    ic_s, to_s, ms_s : ndarray [E] s ; to_s/ms_s aligned with ic_s: the TO and MS that precede
    each IC (nan if not found).
    """

    ic_s: np.ndarray
    to_s: np.ndarray
    ms_s: np.ndarray
    segment: str


def _lowpass(x, rate_hz, fc):
    if fc >= 0.45 * rate_hz:
        return np.asarray(x, dtype=np.float64)
    b, a = butter(2, fc / (0.5 * rate_hz))
    return filtfilt(b, a, x)


def _parabolic(y, i) -> float:
    """Sub-sample position of an extremum at integer i."""
    if i <= 0 or i >= len(y) - 1:
        return float(i)
    d = y[i - 1] - 2 * y[i] + y[i + 1]
    if d == 0:
        return float(i)
    return float(i + 0.5 * (y[i - 1] - y[i + 1]) / d)


def detect_events(omega_z, rate_hz: float, segment: str = "foot", t0: float = 0.0) -> GaitEvents:
    """Mid-swing, initial contact and toe off from ω_z [N] rad/s (module docstring)."""
    w = np.asarray(omega_z, dtype=np.float64)
    n = w.size
    ms_sig = _lowpass(w, rate_hz, MS_LOWPASS_HZ)
    ic_sig = _lowpass(w, rate_hz, IC_LOWPASS_HZ)
    empty = GaitEvents(np.array([]), np.array([]), np.array([]), segment)
    if n < 3 or np.max(ms_sig) <= 0:
        return empty
    peaks, _ = find_peaks(ms_sig, distance=max(1, int(MS_MIN_DISTANCE_S * rate_hz)))
    if peaks.size == 0:
        return empty
    ref = np.percentile(ms_sig[peaks], 95)
    peaks = peaks[ms_sig[peaks] >= MS_REL_HEIGHT * ref]
    if peaks.size < 2:
        interval = int(1.1 * rate_hz)
    else:
        interval = int(np.median(np.diff(peaks)))
    ics, tos, mss = [], [], []
    prev_ic = None
    for p in peaks:
        end = min(n, p + int(IC_WINDOW_FRACTION * interval))
        if end - p < 3:
            continue
        seg = ic_sig[p:end]
        down = np.flatnonzero((seg[:-1] > 0) & (seg[1:] <= 0))
        if not down.size:
            continue
        k = down[0]
        ic = p + k + seg[k] / (seg[k] - seg[k + 1])
        # toe off before this mid-swing
        lo = int(prev_ic) if prev_ic is not None else max(0, p - interval)
        if segment != "foot":
            lo = max(lo, p - int(SHANK_TO_WINDOW_FRACTION * interval))
        to = np.nan
        if p - lo >= 2:
            seg = ic_sig[lo:p + 1]
            if segment == "foot":
                up = np.flatnonzero((seg[:-1] < 0) & (seg[1:] >= 0))
                if up.size:
                    k = up[-1]
                    frac = -seg[k] / (seg[k + 1] - seg[k])
                    to = lo + k + frac
            else:
                k = int(np.argmin(seg))
                to = lo + _parabolic(seg, k) if 0 < k < len(seg) - 1 else np.nan
        if prev_ic is not None and ic - prev_ic < MS_MIN_DISTANCE_S * rate_hz:
            continue                         # the same heel strike found from two peaks
        ics.append(ic)
        tos.append(to)
        mss.append(_parabolic(ms_sig, int(p)))
        prev_ic = ic
    ic_a, to_a, ms_a = (np.asarray(v, dtype=np.float64) for v in (ics, tos, mss))
    return GaitEvents(ic_s=t0 + ic_a / rate_hz, to_s=t0 + to_a / rate_hz, ms_s=t0 + ms_a / rate_hz,
                      segment=segment)


def sensor_events(gyr, rate_hz: float, segment: str = "foot", t0: float = 0.0) -> tuple[GaitEvents, dict]:
    """Events from one foot (or shank) gyroscope alone [N, 3] rad/s, no calibration pose needed.

    The mediolateral axis is the principal axis of the angular velocity; its sign comes from
    the foot-flat rule (foot) or the swing rule (shank) of :mod:`exodesign.imu.calibration`.
    Returns (events, info with the axis and the rule's confidence).
    """
    from . import calibration as cal

    g = np.asarray(gyr, dtype=np.float64)
    z, _ = cal.functional_axis(g)
    wz = g @ z
    if segment == "foot":
        s, conf = cal.foot_flat_sign(wz, np.linalg.norm(g, axis=1), rate_hz)
    else:
        s, conf = cal.swing_sign(wz)
    return detect_events(s * wz, rate_hz, segment, t0), {"axis": (s * z).tolist(), "confidence": conf}


def match_events(detected_s, reference_s, max_dt_s: float = 0.25) -> dict:
    """Pair each reference event with the nearest detected one (within ``max_dt_s``).

    Returns errors_s [M] (detected − reference, nan where unmatched), mae_s, bias_s, max_abs_s,
    n_reference, n_matched, n_unmatched.
    """
    det = np.sort(np.asarray(detected_s, dtype=np.float64))
    ref = np.asarray(reference_s, dtype=np.float64)
    err = np.full(ref.shape, np.nan)
    if det.size:
        j = np.clip(np.searchsorted(det, ref), 1, max(1, det.size - 1))
        cand = np.stack([det[np.clip(j - 1, 0, det.size - 1)], det[np.clip(j, 0, det.size - 1)]])
        d = cand - ref
        best = d[np.argmin(np.abs(d), axis=0), np.arange(ref.size)]
        err = np.where(np.abs(best) <= max_dt_s, best, np.nan)
    ok = np.isfinite(err)
    return {"errors_s": err, "mae_s": float(np.mean(np.abs(err[ok]))) if ok.any() else float("nan"),
            "bias_s": float(np.mean(err[ok])) if ok.any() else float("nan"),
            "max_abs_s": float(np.max(np.abs(err[ok]))) if ok.any() else float("nan"),
            "n_reference": int(ref.size), "n_matched": int(ok.sum()), "n_unmatched": int((~ok).sum())}
