"""Time-based gait CSVs of a shipped mean cycle, clean or with one deliberate fault (the joint-curve
checks' tests: ``tests/unit/test_gait_curves.py``, ``tests/cli/test_joint_curves.py``)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

from exodesign.gait import write_angle_csv
from tests._gaitfiles import mean_cycle

HIP, KNEE, ANKLE = 0, 1, 2


def cycle_csv(path: Path, *, n_strides: int = 1, rate_hz: float = 100.0, gait: str = "walking", subject: int = 0,
              edit=None, start_phase: float = 0.0) -> Path:
    """Subject ``subject``'s shipped mean ``gait`` cycle repeated ``n_strides`` times from heel strike to
    heel strike (or from ``start_phase`` of the cycle to the same phase), sampled at ``rate_hz`` (the last
    sample the closing one), as a CSV with a time column and ``*_deg`` columns.
    ``edit(t [N] s, angles [N, 3] deg) -> angles [N, 3]`` changes it first.

    Subject 0 is wbds-walk-s01 (walking: 0.990 s; hip mean 20.9°)."""
    a, T = mean_cycle(gait, subject)
    spline = CubicSpline(np.linspace(0.0, 1.0, len(a)), a, axis=0, bc_type="periodic")
    t = np.arange(0.0, n_strides * T - 0.5 / rate_hz, 1.0 / rate_hz)
    t = np.append(t, n_strides * T)
    deg = np.degrees(spline((t / T + start_phase) % 1.0))
    deg[-1] = deg[0]
    if edit is not None:
        deg = np.asarray(edit(t, deg.copy()), dtype=np.float64)
    write_angle_csv(path, np.radians(deg), time_s=t)
    return Path(path)


def offset(joint: int, deg: float):
    """An edit adding ``deg`` to one joint (a pelvic tilt left in the hip, a knee zero off, …)."""
    def edit(t, a):
        a[:, joint] += deg
        return a
    return edit


def scaled(joint: int, factor: float):
    """An edit multiplying one joint by ``factor`` (400/360: gradians; 180/π: radians → degrees twice)."""
    def edit(t, a):
        a[:, joint] *= factor
        return a
    return edit


def spike(joint: int, deg: float, at_s: float, n_samples: int = 3):
    """An edit adding ``deg`` to ``n_samples`` consecutive samples from the first at or after ``at_s`` (a
    marker swap)."""
    def edit(t, a):
        i = int(np.searchsorted(t, at_s))
        a[i:i + n_samples, joint] += deg
        return a
    return edit
