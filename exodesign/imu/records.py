"""The data of one IMU as read from a file, and a synchronised set of them.

Units inside: time [s], acceleration [m/s²] (specific force, +g upward at rest), angular
velocity [rad/s], magnetic field in the file's unit (only its direction is used), orientation
as unit quaternions (w, x, y, z) that rotate sensor coordinates into the global frame
(``x_global = R · x_sensor``).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ..errors import InputError

G = 9.80665          # standard gravity [m/s²]
RATE_TOLERANCE = 0.01  # relative: a rate that differs by more than 1 % is "wrong"
MAX_GAP_S = 0.1      # gaps up to this long are filled (with a warning); longer ones are errors


class ImuWarning(UserWarning):
    """Something in the IMU data was repaired or looks doubtful (the message says what)."""


def warn(message: str) -> None:
    warnings.warn(message, ImuWarning, stacklevel=3)


@dataclass(frozen=True, eq=False)
class SensorData:
    """The signals of one sensor.

    Attributes
    ----------
    name : str
        The sensor's key in the mapping (Xsens device id, OpenSim column label, CSV sensor name).
    source : str
        File it came from.
    time_s : ndarray [N] s
        Sample times, equally spaced at ``rate_hz`` (gaps filled, see ``filled``).
    rate_hz : float
    acc : ndarray [N, 3] m/s² or None
    gyr : ndarray [N, 3] rad/s or None
    mag : ndarray [N, 3] or None
    quat : ndarray [N, 4] (w, x, y, z) or None
        Orientation given by the file (sensor → global).
    filled : ndarray [N] bool
        Samples interpolated over a gap in the file.
    fields : dict
        Name of the file's column (or field) behind each signal, for messages.
    notes : list of str
    """

    name: str
    source: str
    time_s: np.ndarray
    rate_hz: float
    acc: np.ndarray | None = None
    gyr: np.ndarray | None = None
    mag: np.ndarray | None = None
    quat: np.ndarray | None = None
    filled: np.ndarray | None = None
    fields: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)

    @property
    def n_samples(self) -> int:
        return int(self.time_s.shape[0])

    @property
    def rotation(self) -> Rotation | None:
        """The given orientation as a scipy Rotation [N] (sensor → global), or None."""
        if self.quat is None:
            return None
        return Rotation.from_quat(self.quat, scalar_first=True)

    def field_name(self, signal: str) -> str:
        return self.fields.get(signal, signal)

    def take(self, index) -> "SensorData":
        """Rows ``index`` (a slice or an index array) of every signal."""
        def cut(a):
            return None if a is None else np.asarray(a)[index]
        return replace(self, time_s=cut(self.time_s), acc=cut(self.acc), gyr=cut(self.gyr),
                       mag=cut(self.mag), quat=cut(self.quat), filled=cut(self.filled))


# ------------------------------------------------------------------ regular time base, gaps

def regularise(name, source, index, rate_hz, signals: dict, time_field: str,
               max_gap_s: float = MAX_GAP_S) -> tuple[np.ndarray, dict, np.ndarray, list]:
    """Put samples on a gap-free grid.

    index : ndarray [N] of sample numbers (integers, increasing; packet counters or rounded
    time × rate). Missing sample numbers are gaps: up to ``max_gap_s`` long they are filled
    (linear for vectors, slerp for quaternions ``"quat"``) with a warning; a longer gap raises
    InputError naming ``time_field``. Rows whose values are not finite count as missing too.

    Returns (time_s [M], signals on the grid, filled [M] bool, notes).
    """
    index = np.asarray(index, dtype=np.int64)
    d = np.diff(index)
    if np.any(d <= 0):
        i = int(np.argmax(d <= 0)) + 1
        raise InputError(source, time_field, f"sample {i + 1}: time/counter not increasing "
                                             f"({index[i - 1]} then {index[i]})")
    good = np.ones(len(index), dtype=bool)
    for key, a in signals.items():
        if a is not None:
            good &= np.all(np.isfinite(a), axis=1)
    if not good.any():
        raise InputError(source, time_field, f"sensor {name}: no complete sample")
    # drop non-finite rows at the ends quietly only if they are the record's ends; inside: gaps
    first, last = np.flatnonzero(good)[[0, -1]]
    notes = []
    if first > 0 or last < len(index) - 1:
        notes.append(f"{name}: {first + len(index) - 1 - last} incomplete rows at the ends dropped")
    keep = good.copy()
    keep[:first] = False
    keep[last + 1:] = False
    idx = index[keep]
    grid = np.arange(idx[0], idx[-1] + 1)
    missing = np.setdiff1d(grid, idx, assume_unique=True)
    filled = np.isin(grid, missing)
    out: dict[str, np.ndarray | None] = {}
    if missing.size:
        # longest run of missing samples
        runs = np.split(missing, np.flatnonzero(np.diff(missing) > 1) + 1)
        longest = max(runs, key=len)
        dur = len(longest) / rate_hz
        t_at = (longest[0] - grid[0]) / rate_hz
        if dur > max_gap_s:
            raise InputError(source, time_field, f"sensor {name}: gap of {len(longest)} samples "
                                                 f"({dur:.3g} s) at t = {t_at:.3f} s, longer than "
                                                 f"{max_gap_s:g} s: cut the record or re-export it")
        msg = (f"{source}: sensor {name}: {missing.size} missing samples in {len(runs)} gap(s) "
               f"(longest {dur * 1000:.0f} ms at t = {t_at:.3f} s) filled by interpolation")
        warn(msg)
        notes.append(msg)
    for key, a in signals.items():
        if a is None:
            out[key] = None
            continue
        a = np.asarray(a, dtype=np.float64)[keep]
        if not missing.size:
            out[key] = a
        elif key == "quat":
            rot = Rotation.from_quat(a, scalar_first=True)
            out[key] = Slerp(idx.astype(float), rot)(grid.astype(float)).as_quat(scalar_first=True)
        else:
            out[key] = np.column_stack([np.interp(grid, idx, a[:, j]) for j in range(a.shape[1])])
    time_s = grid / rate_hz
    return time_s, out, filled, notes


def check_rate(source, field, found_hz: float, expected_hz: float | None, what: str) -> None:
    """Raise if ``found_hz`` differs from ``expected_hz`` by more than RATE_TOLERANCE."""
    if expected_hz is None:
        return
    if not (abs(found_hz - expected_hz) <= RATE_TOLERANCE * expected_hz):
        raise InputError(source, field, f"sampling rate {found_hz:g} Hz ({what}) but "
                                        f"{expected_hz:g} Hz expected: wrong rate_hz or file")


def rate_from_time(source, field, t) -> float:
    """Sampling rate [Hz] from the median step of a time column; raises if steps are irregular."""
    t = np.asarray(t, dtype=np.float64)
    if t.size < 3:
        raise InputError(source, field, "fewer than 3 samples")
    d = np.diff(t)
    if np.any(~np.isfinite(d)) or np.any(d <= 0):
        i = int(np.argmax(~np.isfinite(d) | (d <= 0))) + 1
        raise InputError(source, field, f"time not increasing at sample {i + 1}")
    step = float(np.median(d))
    # jitter beyond 10 % of a step that is not a whole number of steps: not a fixed-rate record
    k = np.round(d / step)
    if np.any(np.abs(d - k * step) > 0.1 * step):
        i = int(np.argmax(np.abs(d - k * step) > 0.1 * step)) + 1
        raise InputError(source, field, f"irregular sampling at sample {i + 1} (step {d[i - 1]:.4g} s, "
                                        f"median {step:.4g} s): resample to a fixed rate first")
    return 1.0 / step
