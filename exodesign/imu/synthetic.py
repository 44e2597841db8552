"""Synthetic IMU recordings with known joint angles: the ground truth of the IMU path.

Known sagittal cycles (by default a real subject's right and left mean cycles from the shipped
WBDS data) drive a leg chain: pelvis → hip → thigh → knee → shank → ankle → foot, ISB segment
frames, Z-X'-Y'' joints. The pelvis moves forward with small tilt, obliquity, rotation and
vertical/lateral sway; the hips also ab/adduct and rotate a little, so the segments do not move
in one plane. Knee and ankle are hinges about the segment Z axes. The recording starts with a
standing calibration pose (all angles 0), ramps into walking, and stride duration varies
slowly (± 3 %). Sensors sit on each segment at plausible places and at arbitrary (random,
known) rotations.

Signals, each sensor:

- orientation R_WS (sensor → world, z up): the exact one;
- gyroscope = the angular velocity in sensor axes + constant bias + white noise;
- accelerometer = R_WSᵀ (a_W + g e_z) (specific force of the sensor's own point) + bias + noise.

Derivatives are central differences of the exact chain (step 1 ms), so the signals are
consistent with the orientations to ~1e-6.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from ..gait.cycles import periodic_interpolant
from .mapping import ImuMapping, SensorPlacement
from .records import G, SensorData

SEGMENTS = (("pelvis", None), ("thigh", "R"), ("shank", "R"), ("foot", "R"),
            ("thigh", "L"), ("shank", "L"), ("foot", "L"))


@dataclass(frozen=True, eq=False)
class SyntheticRecording:
    """sensors {(segment, side): SensorData}; true_angles {side: [N, 3] rad};
    true_heel_strikes {side: [E] s}; r_bs {(segment, side): [3, 3] sensor axes in segment axes};
    walking_from_s: the ramp into walking is over from here on; mapping: placements (names =
    'pelvis', 'thigh_R', …; the pelvis with its forward hint)."""

    time_s: np.ndarray
    rate_hz: float
    sensors: dict
    true_angles: dict
    true_heel_strikes: dict
    r_bs: dict
    walking_from_s: float
    mapping: ImuMapping
    info: dict = field(default_factory=dict)


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (10 - 15 * x + 6 * x * x)


def _name(key):
    seg, side = key
    return seg if side is None else f"{seg}_{side}"


def default_cycles():
    """Right and left mean cycles [101, 3] rad of WBDS subject s01 (shipped data)."""
    from ..gait.datasets import load_wbds_walking
    c = load_wbds_walking().cycles
    r = c.angles[(c.subject_index == 0) & (c.side == "R")][0]
    l_ = c.angles[(c.subject_index == 0) & (c.side == "L")][0]
    return np.asarray(r), np.asarray(l_)


def make_recording(cycles_r=None, cycles_l=None, *, stride_s: float = 1.1, n_strides: int = 34,
                   rate_hz: float = 100.0, static_s: float = 3.0, ramp_s: float = 2.0,
                   heading_deg: float = 35.0, height_m: float = 1.75, seed: int = 0,
                   gyr_noise_rad_s: float = np.radians(0.3), gyr_bias_rad_s: float = np.radians(1.0),
                   acc_noise_ms2: float = 0.03, acc_bias_ms2: float = 0.05,
                   off_plane: bool = True) -> SyntheticRecording:
    """A synthetic walking recording (module docstring). Noise/bias 0 → exact signals."""
    rng = np.random.default_rng(seed)
    if cycles_r is None:
        cycles_r, cycles_l = default_cycles()
    cyc = {"R": periodic_interpolant(np.asarray(cycles_r)), "L": periodic_interpolant(np.asarray(cycles_l))}
    l_t, l_s = 0.245 * height_m, 0.246 * height_m
    t_walk0 = static_s
    total = static_s + ramp_s + n_strides * stride_s + 1.0
    n = int(round(total * rate_hz))
    t = np.arange(n) / rate_hz
    psi = np.radians(heading_deg)
    # ISB body axes (x fwd, y up, z right) → world (z up)
    body_to_world = Rotation.from_matrix(np.array([[np.cos(psi), 0.0, np.sin(psi)],
                                                   [np.sin(psi), 0.0, -np.cos(psi)],
                                                   [0.0, 1.0, 0.0]]))
    speed = 1.3

    def freq(tt):
        return (1.0 / stride_s) * (1.0 + 0.03 * np.sin(2 * np.pi * tt / 9.0))

    # phase of the right leg: ∫ f dt from the start of walking (analytic)
    def phase(tt):
        tt = np.asarray(tt, dtype=np.float64)
        u = np.maximum(tt - t_walk0, 0.0)
        a = (1.0 / stride_s)
        return a * u + a * 0.03 * (9.0 / (2 * np.pi)) * (np.cos(2 * np.pi * t_walk0 / 9.0)
                                                        - np.cos(2 * np.pi * (t_walk0 + u) / 9.0))

    def weight(tt):
        return _smoothstep((np.asarray(tt) - t_walk0) / ramp_s)

    def dist(tt):
        # forward distance: speed ramps with the weight; integrate numerically on a fine grid
        grid = np.linspace(0, total + 0.01, int(total * 2000) + 2)
        w = weight(grid)
        d = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(grid))]) * speed
        return np.interp(tt, grid, d)

    sin = np.sin
    amp = 1.0 if off_plane else 0.0

    def chain(tt):
        """Segment rotations (body axes → world) and sensor points for times tt [M]."""
        ph = phase(tt)
        w = weight(tt)
        ang = {}
        for side, off in (("R", 0.0), ("L", 0.5)):
            ang[side] = w[:, None] * cyc[side].angles(np.mod(ph + off, 1.0))
        two = 2 * np.pi * ph
        tilt = w * np.radians(2.0) * sin(2 * two + 0.3) * amp
        obliq = w * np.radians(4.0) * sin(two + 0.5) * amp
        prot = w * np.radians(5.0) * sin(two) * amp
        r_p = body_to_world * Rotation.from_euler("ZXY", np.column_stack([tilt, obliq, prot]))
        pos_p = np.column_stack([dist(tt), 0.95 * height_m * 0.55 + w * 0.02 * sin(2 * two),
                                 w * 0.02 * sin(two) * amp])
        pos_p = body_to_world.apply(pos_p)
        out = {("pelvis", None): (r_p, pos_p)}
        for side, zs in (("R", 1.0), ("L", -1.0)):
            a = ang[side]
            phs = two + (np.pi if side == "L" else 0.0)
            add = w * np.radians(3.0) * sin(phs + 1.0) * amp * zs
            rot = w * np.radians(4.0) * sin(phs + 2.0) * amp * zs
            hip_c = pos_p + r_p.apply(np.array([0.0, -0.07, zs * 0.085]) * np.ones((len(tt), 1)))
            r_t = r_p * Rotation.from_euler("ZXY", np.column_stack([a[:, 0], add, rot]))
            knee = hip_c + r_t.apply(np.array([0.0, -l_t, 0.0]) * np.ones((len(tt), 1)))
            r_s = r_t * Rotation.from_euler("Z", -a[:, 1:2])
            ankle = knee + r_s.apply(np.array([0.0, -l_s, 0.0]) * np.ones((len(tt), 1)))
            r_f = r_s * Rotation.from_euler("Z", a[:, 2:3])
            out[("thigh", side)] = (r_t, hip_c)
            out[("shank", side)] = (r_s, knee)
            out[("foot", side)] = (r_f, ankle)
        return out, ang

    # sensor places on the segments (segment axes, from the segment's proximal joint / pelvis origin)
    place: dict[tuple[str, str | None], np.ndarray] = {("pelvis", None): np.array([-0.10, 0.05, 0.0])}
    for side, zs in (("R", 1.0), ("L", -1.0)):
        place[("thigh", side)] = np.array([0.03, -0.45 * l_t, zs * 0.07])
        place[("shank", side)] = np.array([0.03, -0.35 * l_s, zs * 0.045])
        place[("foot", side)] = np.array([0.06, 0.03, 0.0])
    r_bs = {k: Rotation.random(random_state=rng) for k in SEGMENTS}

    h = 1e-3
    seg_m, ang = chain(t)
    seg_a, _ = chain(t - h)
    seg_b, _ = chain(t + h)
    sensors = {}
    for k in SEGMENTS:
        rb, pb = seg_m[k]
        rs = rb * r_bs[k]
        pa = seg_a[k][1] + seg_a[k][0].apply(np.tile(place[k], (n, 1)))
        pm = pb + rb.apply(np.tile(place[k], (n, 1)))
        pc = seg_b[k][1] + seg_b[k][0].apply(np.tile(place[k], (n, 1)))
        acc_w = (pa - 2 * pm + pc) / h ** 2
        ra, rc = seg_a[k][0] * r_bs[k], seg_b[k][0] * r_bs[k]
        gyr = (ra.inv() * rc).as_rotvec() / (2 * h)
        acc = rs.inv().apply(acc_w + np.array([0.0, 0.0, G]))
        gyr = gyr + rng.uniform(-1, 1, 3) * gyr_bias_rad_s + rng.normal(0, gyr_noise_rad_s, (n, 3))
        acc = acc + rng.uniform(-1, 1, 3) * acc_bias_ms2 + rng.normal(0, acc_noise_ms2, (n, 3))
        sensors[k] = SensorData(name=_name(k), source="synthetic", time_s=t, rate_hz=rate_hz,
                                acc=acc, gyr=gyr, quat=rs.as_quat(scalar_first=True),
                                filled=np.zeros(n, dtype=bool),
                                fields={"acc": f"{_name(k)}_acc_x", "gyr": f"{_name(k)}_gyr_x",
                                        "quat": f"{_name(k)}_quat_w"})
    # heel strikes: phase crossings of whole numbers (right) and of n + 0.5 (left), after the ramp
    hs = {}
    fine = np.arange(0, total, 1e-4)
    ph = phase(fine)
    for side, off in (("R", 0.0), ("L", 0.5)):
        q = np.floor(ph + off)
        idx = np.flatnonzero(np.diff(q) > 0) + 1
        hs[side] = fine[idx][fine[idx] > t_walk0]
    # mapping: the pelvis with a forward hint = the sensor axis closest to the pelvis X axis
    m_p = r_bs[("pelvis", None)].inv().apply([1.0, 0.0, 0.0])   # pelvis X in sensor axes
    j = int(np.argmax(np.abs(m_p)))
    fwd = np.zeros(3)
    fwd[j] = np.sign(m_p[j])
    placements = {_name(k): SensorPlacement(_name(k), k[0], k[1], tuple(fwd) if k[0] == "pelvis" else None)
                  for k in SEGMENTS}
    mapping = ImuMapping(source="synthetic mapping", sensors=placements, rate_hz=rate_hz)
    return SyntheticRecording(time_s=t, rate_hz=rate_hz, sensors=sensors, true_angles=ang,
                              true_heel_strikes=hs,
                              r_bs={k: v.as_matrix() for k, v in r_bs.items()},
                              walking_from_s=t_walk0 + ramp_s, mapping=mapping,
                              info={"stride_s": stride_s, "height_m": height_m,
                                    "pelvis_forward_hint": "".join(("+" if fwd[j] > 0 else "-", "xyz"[j])),
                                    "pelvis_hint_off_deg": float(np.degrees(np.arccos(abs(m_p[j]))))})


def without(sensors: dict, *signals) -> dict:
    """Copies of ``sensors`` with the named signals ("quat", "acc", "gyr") removed."""
    from dataclasses import replace
    return {k: replace(v, **{s: None for s in signals}) for k, v in sensors.items()}


def write_csv(rec: SyntheticRecording, path, signals=("acc", "gyr"), gyr_units="deg/s") -> None:
    """Write the sensors as one plain CSV (``time`` + ``<name>_acc_x`` … columns)."""
    import pandas as pd
    cols = {"time": rec.time_s}
    for k, s in rec.sensors.items():
        for sig in signals:
            a = getattr(s, sig)
            if a is None:
                continue
            if sig == "gyr" and gyr_units == "deg/s":
                a = np.degrees(a)
            axes = "wxyz" if sig == "quat" else "xyz"
            for j, ax in enumerate(axes):
                cols[f"{s.name}_{sig}_{ax}"] = a[:, j]
    pd.DataFrame(cols).to_csv(path, index=False, float_format="%.9g")
