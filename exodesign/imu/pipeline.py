"""The IMU path into exodesign: files + mapping → segment orientations → joint angles → cycles.

:func:`process_imu` runs it all; the steps are public for tests and notebooks:

1. :func:`load_sensors` reads the files, keeps the mapped sensors, checks rates, gaps and
   saturation, and puts every sensor on one time base;
2. :func:`segment_kinematics` gets each sensor's orientation (given, or fused by ``imufusion``),
   finds the static pose, aligns sensor to segment (:mod:`exodesign.imu.calibration`);
3. :func:`exodesign.imu.angles.sagittal_angles` gives hip, knee, ankle per side;
4. :func:`exodesign.imu.events.detect_events` cuts cycles at heel strikes of the foot (else the
   shank) sensor, :func:`pelvis_heading_check` checks the pelvis heading against the walking,
   :func:`exodesign.imu.steps.side_cycles` screens and averages the cycles.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import InputError
from ..gait.cycles import mean_and_sd
from . import calibration as cal
from .angles import sagittal_angles
from .events import GaitEvents, detect_events
from .mapping import ImuMapping, SensorPlacement
from .orientation import angular_velocity, fuse
from .readers import read_imu_file
from .records import G, SensorData, warn
from .steps import SideCycles, side_cycles

MIN_OVERLAP_S = 5.0
SAT_FRACTION = 0.98       # |value| ≥ 98 % of the stated range counts as saturated
PLATEAU_SAMPLES = 3       # without a stated range: ≥ 3 equal samples at the channel's |max|
PLATEAU_MIN = {"acc": 2.0 * G, "gyr": np.radians(200.0)}


# ------------------------------------------------------------------ loading

def _side_list(side: str) -> tuple:
    s = str(side).strip().lower()
    if s in ("both", "b"):
        return ("R", "L")
    if s in ("r", "right"):
        return ("R",)
    if s in ("l", "left"):
        return ("L",)
    raise InputError("--side", None, f"must be R, L or both, not {side!r}")


def required_segments(sides) -> list[tuple]:
    out = [("pelvis", None)]
    for s in sides:
        out += [("thigh", s), ("shank", s), ("foot", s)]
    return out


def _saturation(sensor: SensorData, kind: str, rng) -> tuple[int, float | None]:
    """(number of saturated samples, time of the first) of acc or gyr."""
    a = getattr(sensor, kind)
    if a is None:
        return 0, None
    ab = np.abs(a)
    if rng is not None:
        hit = np.any(ab >= SAT_FRACTION * rng, axis=1)
    else:
        hit = np.zeros(len(a), dtype=bool)
        for j in range(3):
            m = ab[:, j].max()
            if m < PLATEAU_MIN[kind]:
                continue
            at = ab[:, j] >= m * (1 - 1e-9)
            # runs of PLATEAU_SAMPLES or more at the maximum: clipped
            run = np.convolve(at.astype(int), np.ones(PLATEAU_SAMPLES, dtype=int), "same")
            if np.any(run >= PLATEAU_SAMPLES):
                hit |= at
    n = int(hit.sum())
    return n, (float(sensor.time_s[np.argmax(hit)]) if n else None)


def load_sensors(files, mapping: ImuMapping, sides=("R", "L")) -> dict:
    """Read ``files``; return {(segment, side): SensorData} on one common time base.

    Raises InputError for a mapped sensor missing from the files, a needed segment missing
    from the mapping, rates that disagree, records that do not overlap.
    """
    files = [str(f) for f in files]
    if not files:
        raise InputError("FILES", None, "no IMU file given")
    found: dict[str, SensorData] = {}
    unmapped = []
    for f in files:
        recs = read_imu_file(f, rate_hz=mapping.rate_hz, gyr_units=mapping.gyr_units,
                             acc_units=mapping.acc_units, max_gap_s=mapping.max_gap_s)
        for name, rec in recs.items():
            p = mapping.placement(name)
            if p is None:
                unmapped.append(f"{name} ({f})")
                continue
            if p.name in found:
                raise InputError(f, name, f"sensor {p.name} found twice (also in {found[p.name].source})")
            found[p.name] = rec
    by_seg = mapping.by_segment()
    out = {}
    for key in required_segments(sides):
        seg, side = key
        place = by_seg.get(key)
        what = seg + (f" {side}" if side else "")
        joint = {"pelvis": "hip", "thigh": "hip and knee", "shank": "knee and ankle",
                 "foot": "ankle and the gait events"}[seg]
        if place is None:
            raise InputError(mapping.source, "sensors", f"no sensor on the {what} (needed for the "
                                                        f"{joint}{' angles' if seg != 'foot' else ''})")
        if place.name not in found:
            names = sorted(found) + [u.split(" ")[0] for u in unmapped]
            raise InputError(mapping.source, f"sensors.{place.name}",
                             f"sensor for the {what} is in none of the files (sensors found: "
                             f"{', '.join(names) or 'none'})")
        out[key] = found[place.name]
    if unmapped:
        warn(f"sensors not in the mapping, ignored: {', '.join(unmapped)}")
    rates = {k: r.rate_hz for k, r in out.items()}
    r0 = next(iter(rates.values()))
    for k, hz in rates.items():
        if abs(hz - r0) > 0.01 * r0:
            rec = out[k]
            raise InputError(rec.source, rec.name, f"sampling rate {hz:g} Hz differs from the other "
                                                   f"sensors' {r0:g} Hz: resample to one rate first")
    # common time base: the overlap of all records on the sample grid
    idx = {k: np.round(r.time_s * r0).astype(np.int64) for k, r in out.items()}
    lo = max(int(i[0]) for i in idx.values())
    hi = min(int(i[-1]) for i in idx.values())
    if (hi - lo) / r0 < MIN_OVERLAP_S:
        raise InputError(files[0], "time", f"the sensors' records overlap for only "
                                           f"{max(0, hi - lo) / r0:.2f} s (< {MIN_OVERLAP_S:g} s)")
    synced = {}
    for k, r in out.items():
        i = idx[k]
        a, b = int(np.searchsorted(i, lo)), int(np.searchsorted(i, hi)) + 1
        synced[k] = r.take(slice(a, b))
    # saturation
    for k, r in synced.items():
        for kind, rng in (("gyr", None if mapping.gyr_range_dps is None else np.radians(mapping.gyr_range_dps)),
                          ("acc", None if mapping.acc_range_g is None else mapping.acc_range_g * G)):
            n, t = _saturation(r, kind, rng)
            if not n:
                continue
            msg = (f"{r.source}: {r.field_name(kind)}: sensor {r.name}: {n} saturated samples "
                   f"(first at t = {t:.3f} s)")
            if kind == "gyr" and r.quat is None:
                raise InputError(r.source, r.field_name(kind),
                                 f"sensor {r.name}: gyroscope saturated at {n} samples (first at "
                                 f"t = {t:.3f} s): orientation would be wrong from there on; use a "
                                 "larger range")
            warn(msg + ("; the fusion ignores the accelerometer there" if kind == "acc" else
                        "; used only for events and the functional axis"))
    return synced


# ------------------------------------------------------------------ orientations and frames

@dataclass(frozen=True, eq=False)
class SegmentKinematics:
    """Segment orientations of every mapped segment on one time base.

    time_s [N]; rate_hz; frames {(segment, side): Rotation [N]} segment → global (z/up aligned,
    headings aligned in the static pose); omega_z {(segment, side): [N] rad/s} angular velocity
    about the segment's Z axis; acc_x {(segment, side): [N] m/s² or None} along the segment X;
    static (i0, i1); orientation_source "given" | "fused (gyr+acc)" | "fused (gyr+acc+mag)";
    alignment {(segment, side): SegmentAlignment}; filled [N] bool (any sensor); notes.
    """

    time_s: np.ndarray
    rate_hz: float
    frames: dict
    omega_z: dict
    static: tuple
    orientation_source: str
    alignment: dict
    filled: np.ndarray
    up: np.ndarray
    notes: list = field(default_factory=list)


ORIENTATIONS = ("auto", "given", "fused")


def _orientation_mode(sensors: dict, orientation: str = "auto", use_mag: bool = True) -> str:
    """"given", "fused (gyr+acc)" or "fused (gyr+acc+mag)" for ``orientation`` auto|given|fused."""
    if orientation not in ORIENTATIONS:
        raise InputError("--orientation", None, f"must be auto, given or fused, not {orientation!r}")
    if orientation == "given" and not use_mag:
        raise InputError("--no-mag", None, "applies to fused orientations only (--orientation fused)")
    have_quat = all(r.quat is not None for r in sensors.values())
    if orientation == "given" or (orientation == "auto" and have_quat):
        lacking = [r for r in sensors.values() if r.quat is None]
        if lacking:
            r = lacking[0]
            raise InputError(r.source, "Quat_q0..q3 / Mat[i][j]",
                             f"sensor {r.name} has no orientation columns: --orientation given "
                             "needs them (use --orientation fused to fuse Acc and Gyr)")
        if not use_mag:
            raise InputError("--no-mag", None, "applies to fused orientations only; the files hold "
                                               "orientations, used as given (add --orientation fused)")
        return "given"
    lacking = [r for r in sensors.values() if r.acc is None or r.gyr is None]
    if lacking:
        r = lacking[0]
        what, col = ("gyroscope", "Gyr_X..Z") if r.gyr is None else ("accelerometer", "Acc_X..Z")
        if orientation == "fused":
            raise InputError(r.source, col, f"sensor {r.name} has no {what} data: --orientation "
                                            "fused needs accelerometer and gyroscope")
        raise InputError(r.source, r.name, f"sensor {r.name} has neither an orientation nor "
                                           f"{what} data (needed to fuse one)")
    if use_mag and all(r.mag is not None for r in sensors.values()):
        return "fused (gyr+acc+mag)"
    return "fused (gyr+acc)"


def segment_kinematics(sensors: dict, mapping: ImuMapping, static_s=None, *,
                       orientation: str = "auto", use_mag: bool = True) -> SegmentKinematics:
    """Orientations, static pose, sensor-to-segment alignment (module docstrings).

    orientation : "given" (the files' orientations), "fused" (imufusion on Acc + Gyr, + Mag
    unless ``use_mag`` is False) or "auto" (given when every sensor has one, else fused).
    """
    first = next(iter(sensors.values()))
    rate = first.rate_hz
    t = first.time_s
    n = len(t)
    mode = _orientation_mode(sensors, orientation, use_mag)
    notes = []
    # angular velocity in sensor axes: the gyroscope if there is one, else from orientations
    omega = {}
    for k, r in sensors.items():
        omega[k] = r.gyr if r.gyr is not None else angular_velocity(r.rotation, rate)
    accs = {k: r.acc for k, r in sensors.items()}
    win = static_s if static_s is not None else mapping.static_s
    if win is not None:
        i0 = int(np.searchsorted(t, win[0]))
        i1 = int(np.searchsorted(t, win[1]))
        if i1 - i0 < max(3, int(0.2 * rate)):
            raise InputError(mapping.source, "static_s", f"[{win[0]:g}, {win[1]:g}] s holds "
                                                         f"{max(0, i1 - i0)} samples of the record "
                                                         f"({t[0]:.2f}–{t[-1]:.2f} s)")
        cal.check_static_window(omega, (i0, i1), rate, mapping.source)
        static = (i0, i1)
    else:
        static = cal.find_static_window(omega, accs, rate, mapping.source)
    # orientations
    rots = {}
    if mode == "given":
        up = np.asarray(mapping.orientation_up, dtype=np.float64)
        for k, r in sensors.items():
            rots[k] = r.rotation
    else:
        up = np.array([0.0, 0.0, 1.0])
        gr = None if mapping.gyr_range_dps is None else mapping.gyr_range_dps
        for k, r in sensors.items():
            rots[k], info = fuse(r.acc, r.gyr, rate, mag=r.mag if "mag" in mode else None,
                                 static=static, source=r.source, sensor=r.name, gyr_range_dps=gr)
            omega[k] = r.gyr - np.asarray(info["gyr_bias_rad_s"])
            notes.append(f"{r.name}: gyroscope bias {np.round(np.degrees(info['gyr_bias_rad_s']), 2).tolist()} "
                         f"deg/s removed; accelerometer ignored by the fusion in "
                         f"{100 * info['accelerometer_ignored_fraction']:.0f} % of the samples")
    common_heading = mode != "fused (gyr+acc)"
    i0, i1 = static
    moving = np.ones(n, dtype=bool)
    moving[:i1] = False
    # Y: up in sensor axes in the static pose
    y_s = {}
    for k, r in sensors.items():
        rs = rots[k][i0:i1].mean()
        y_given = rs.inv().apply(up)
        if r.acc is not None:
            a = r.acc[i0:i1].mean(axis=0)
            y_acc = a / np.linalg.norm(a)
            if mode == "given":
                ang = np.degrees(np.arccos(np.clip(np.dot(y_acc, y_given), -1, 1)))
                if ang > 15.0:
                    raise InputError(mapping.source, "orientation_up",
                                     f"sensor {r.name}: gravity is {ang:.0f}° away from "
                                     f"orientation_up {_axis_name(up)} of the given orientations "
                                     "(wrong orientation_up?)")
            y_s[k] = y_acc if mode != "given" else y_given
        else:
            y_s[k] = y_given
    by_seg = mapping.by_segment()
    # Z of thigh, shank, foot: 1. principal axis of ω (turning removed) as a first guess
    z0, mv_of = {}, {}
    for k, r in sensors.items():
        seg, side = k
        if seg == "pelvis":
            continue
        mv = moving & (np.linalg.norm(omega[k], axis=1) > cal.MOVING_OMEGA_RAD_S)
        if mv.sum() < 20:
            raise InputError(r.source, r.name, f"sensor {r.name} ({seg} {side}) hardly moves after "
                                               "the static pose: no walking to calibrate on")
        # turning rotates about the vertical: remove that part of ω before the principal axis
        u = rots[k].inv().apply(up)
        om_h = omega[k] - np.sum(omega[k] * u, axis=1)[:, None] * u
        z0[k], _ = cal.functional_axis(om_h, None, mv)
        mv_of[k] = mv
    # 2. the knee (thigh–shank) and ankle (shank–foot) axes refine them: with a common heading,
    #    the principal axis of the relative angular velocity; without, the hinge constraint
    z1, refine = dict(z0), {}
    knee_axes = []     # knee axes in the global frame while walking: independent of orientation_up
    sides_present = sorted({k[1] for k in z0})

    def rel_axis(kp_, kd_, m):
        w_rel = rots[kd_].apply(omega[kd_]) - rots[kp_].apply(omega[kp_])     # global
        ap, _ = cal.functional_axis(rots[kp_].inv().apply(w_rel), None, m)
        ad, _ = cal.functional_axis(rots[kd_].inv().apply(w_rel), None, m)
        return ap, ad

    def accept(k, z_new, how):
        z_new = z_new / np.linalg.norm(z_new)
        ang = float(np.degrees(np.arccos(min(1.0, abs(np.dot(z_new, z0[k]))))))
        tl = float(np.degrees(np.arcsin(min(1.0, abs(np.dot(z_new, y_s[k]))))))
        ok = ang <= cal.REFINE_MAX_DEG and tl <= cal.REFINE_MAX_DEG
        refine[k] = {"method": how, "moved_deg": round(ang, 2), "off_horizontal_deg": round(tl, 2),
                     "used": ok}
        if ok:
            z1[k] = np.sign(np.dot(z_new, z0[k]) or 1.0) * z_new

    for side in sides_present:
        kt, ks, kf = ("thigh", side), ("shank", side), ("foot", side)
        pairs = [(kt, ks), (ks, kf)]
        for kp_, kd_ in pairs:
            if kp_ not in z0 or kd_ not in z0:
                continue
            m = moving & (mv_of[kp_] | mv_of[kd_])
            if common_heading:
                ap, ad = rel_axis(kp_, kd_, m)
                how = "relative angular velocity"
                if kp_[0] == "thigh":
                    knee_axes.append(rots[kp_][m].apply(ap))
            else:
                ap, ad, _ = cal.hinge_axes(omega[kp_], omega[kd_], z0[kp_], z0[kd_], m)
                how = "hinge constraint"
            if kp_[0] == "thigh":
                accept(kp_, ap, how + " (knee)")
                accept(kd_, ad, how + " (knee)")
            else:
                accept(kd_, ad, how + " (ankle)")
    # 3. orthogonal to Y, then the signs
    z_s, src, conf, tilt = {}, {}, {}, {}
    for k, z in z1.items():
        y = y_s[k]
        tilt[k] = float(np.degrees(np.arcsin(min(1.0, abs(np.dot(z, y))))))
        z = z - np.dot(z, y) * y
        z_s[k] = z / np.linalg.norm(z)
    phi: dict[tuple[str, str], np.ndarray] = {}
    for side in sides_present:
        order = [("shank", side), ("thigh", side), ("foot", side)]
        for k in order:
            if k not in z_s:
                continue
            place: SensorPlacement = by_seg[k]
            seg = k[0]
            wz = omega[k] @ z_s[k]
            if place.right is not None or place.forward is not None:
                hz = cal.hint_z(y_s[k], place.forward, place.right)
                sgn = 1.0 if np.dot(z_s[k], hz) >= 0 else -1.0
                src[k], conf[k] = "hint", float("nan")
                if abs(np.dot(z_s[k], hz)) < np.cos(np.radians(45)):
                    warn(f"{mapping.source}: sensors.{place.name}: the functional axis is "
                         f"{np.degrees(np.arccos(abs(np.dot(z_s[k], hz)))):.0f}° from the hinted axis")
                unsure = False
            elif seg == "shank" or ("shank", side) not in phi:
                sgn, c = cal.swing_sign(wz[moving])
                src[k], conf[k] = "swing rule", c
                unsure = c < cal.SWING_CONFIDENCE_MIN
            else:
                p = cal.segment_angle(np.where(moving, wz, 0.0), rate)
                sgn, ratio = cal.pair_sign(phi[("shank", side)], p)
                src[k] = "knee rule" if seg == "thigh" else "ankle rule"
                conf[k] = 1.0 / ratio
                unsure = ratio > cal.PAIR_RATIO_MAX
            z_s[k] = sgn * z_s[k]
            phi[k] = cal.segment_angle(np.where(moving, omega[k] @ z_s[k], 0.0), rate)
            if unsure:
                warn(f"{mapping.source}: sensors.{place.name}: sign of the {seg} {side} flexion "
                     f"axis uncertain ({src[k]}, confidence {conf[k]:.2f}); add right: or "
                     "forward: to the mapping")
            if tilt[k] > 25.0:
                warn(f"{mapping.source}: sensors.{place.name}: the {seg} {side} flexion axis is "
                     f"{tilt[k]:.0f}° off the horizontal plane of the static pose: not standing "
                     "upright, or the sensor moved on the segment")
    # knee axes (from the relative rotation, which needs no vertical) stay horizontal while
    # walking and turn about the vertical in turns: they check orientation_up
    if mode == "given" and knee_axes:
        zg = np.concatenate(knee_axes)
        off = float(np.median(np.abs(zg @ up)))
        vals, vecs = np.linalg.eigh(zg.T @ zg / len(zg))
        turned = vals[1] > 0.05           # the axes span the horizontal plane: the subject turned
        up_seen = vecs[:, 0]
        if off > 0.5 or (turned and abs(np.dot(up_seen, up)) < np.cos(np.radians(30))):
            ang = np.degrees(np.arccos(min(1.0, abs(float(np.dot(up_seen, up))))))
            raise InputError(mapping.source, "orientation_up",
                             f"the flexion axes are not horizontal about orientation_up "
                             f"{_axis_name(up)} while walking (the vertical they show is {ang:.0f}° "
                             f"away, near {_axis_name(up_seen)}): wrong orientation_up?")
    # pelvis: its heading from the thighs when the sensors share one, else from the hint
    kp = ("pelvis", None)
    place = by_seg[kp]
    hinted = place.right is not None or place.forward is not None
    if common_heading:
        rp = rots[kp][i0:i1].mean()
        zg = np.mean([rots[k][i0:i1].mean().apply(z_s[k]) for k in z_s if k[0] == "thigh"], axis=0)
        z = rp.inv().apply(zg)
        z = z - np.dot(z, y_s[kp]) * y_s[kp]
        z_s[kp] = z / np.linalg.norm(z)
        src[kp], conf[kp] = "thighs", float("nan")
        if hinted:
            hz = cal.hint_z(y_s[kp], place.forward, place.right)
            if np.dot(hz, z_s[kp]) < np.cos(np.radians(60)):
                warn(f"{mapping.source}: sensors.{place.name}: the pelvis axis from the thighs is "
                     f"{np.degrees(np.arccos(np.clip(np.dot(hz, z_s[kp]), -1, 1))):.0f}° from the "
                     "hinted one; check the mapping")
    elif hinted:
        try:
            z_s[kp] = cal.hint_z(y_s[kp], place.forward, place.right)
        except ValueError:
            raise InputError(mapping.source, f"sensors.{place.name}", "the hinted axis is vertical "
                                                                       "in the static pose") from None
        src[kp], conf[kp] = "hint", float("nan")
    else:
        raise InputError(mapping.source, f"sensors.{place.name}.forward",
                         "without a magnetometer the pelvis heading cannot be told from the "
                         "thighs: say which sensor axis points forward (e.g. forward: -z) or to "
                         "the right")
    tilt.setdefault(kp, 0.0)
    # frames and heading alignment
    frames, align, omega_z = {}, {}, {}
    for k, r in sensors.items():
        r_sb = cal.frame_from_axes(y_s[k], z_s[k])
        rb = rots[k] * Rotation.from_matrix(r_sb)
        x_static = rb[i0:i1].mean().apply([1.0, 0.0, 0.0])
        psi = cal.heading_of(x_static, up)
        frames[k] = cal.about_up(-psi, up) * rb
        align[k] = cal.SegmentAlignment(r.name, k[0], k[1], r_sb, -psi, src[k], conf[k], tilt[k],
                                        refine.get(k))
        omega_z[k] = omega[k] @ z_s[k]
    filled = np.zeros(n, dtype=bool)
    for r in sensors.values():
        if r.filled is not None:
            filled |= r.filled
    return SegmentKinematics(time_s=t, rate_hz=rate, frames=frames, omega_z=omega_z, static=static,
                             orientation_source=mode, alignment=align, filled=filled, up=up,
                             notes=notes)


def _sources_label(sensors: dict) -> str:
    """The file of the sensors, or their folder and how many files, for messages."""
    import os
    srcs = sorted({r.source for r in sensors.values()})
    if len(srcs) == 1:
        return srcs[0]
    common = os.path.commonpath(srcs) if all(os.path.isabs(x) == os.path.isabs(srcs[0]) for x in srcs) else ""
    return f"{common or '.'}{os.sep}({len(srcs)} files)"


def _axis_name(v) -> str:
    v = np.asarray(v)
    j = int(np.argmax(np.abs(v)))
    return ("+" if v[j] > 0 else "-") + "xyz"[j]


HEADING_WINDOW = (0.1, 0.4)     # part of the cycle after a heel strike: that leg's stance
HEADING_MIN_STANCES = 4
HEADING_AGREE_MIN = 0.75        # ≥ this share of stances agree: heading confirmed
HEADING_AGREE_MAX_WRONG = 0.25  # ≤ this share agree: the heading is 180° off (error)
#: Largest heading error [deg] of the pelvis frame from the walking direction (beyond its 99 %
#: bound) that is accepted: a hint naming the sensor axis nearest to forward is at most 54.7° off
#: (the angle of (1, 1, 1) to an axis), so 60° refuses no right hint however the sensor is turned.
HEADING_MAX_ERROR_DEG = 60.0
HEADING_Z99 = 2.576             # two-sided 99 % normal quantile for the confidence bound
HEADING_HALF_TURN_DEG = 135.0   # an error at least this large is worded "about 180° off"


def walking_heading_error(time_s, a_fwd, a_lat, strikes: dict) -> tuple:
    """Angle [rad] of the pelvis X from the walking direction in the horizontal plane, and its SD.

    time_s [N] s; a_fwd, a_lat [N] m/s²: horizontal pelvis acceleration along its forward X and
    right Z; strikes {"R"/"L": [E] s} heel strikes of both feet. The mean acceleration vector over
    each stance (10–40 % of the cycle after that foot's heel strike) is the same for both feet
    forward and backward (braking, propulsion) and opposite sideways (toward the midline), so
    d = mean(left stances) − mean(right stances) points to the walking's right: the error is
    atan2(d_X, d_Z), + when the walking's right lies toward the pelvis X. SD from the spread of the
    stance vectors across d (rad). (None, None) without 2 stances of each foot.
    """
    t = np.asarray(time_s, dtype=np.float64)
    a = np.column_stack([a_fwd, a_lat])
    v = {}
    for side in ("R", "L"):
        ic = np.asarray(strikes.get(side, ()), dtype=np.float64)
        if ic.size < 2:
            return None, None
        win = ic[:, None] + np.asarray(HEADING_WINDOW) * float(np.median(np.diff(ic)))   # [E, 2] s
        i0, i1 = np.searchsorted(t, win).T
        keep = (i1 < len(t)) & (i1 - i0 >= 2)
        v[side] = np.asarray([a[j0:j1].mean(axis=0) for j0, j1 in zip(i0[keep], i1[keep])]).reshape(-1, 2)
        if len(v[side]) < 2:
            return None, None
    dvec = v["L"].mean(axis=0) - v["R"].mean(axis=0)
    norm = float(np.linalg.norm(dvec))
    if norm == 0.0:
        return None, None
    perp = np.array([dvec[1], -dvec[0]]) / norm
    var = sum(np.var(v[s] @ perp, ddof=1) / len(v[s]) for s in "RL")
    return float(np.arctan2(dvec[0], dvec[1])), float(np.sqrt(var) / norm)


def pelvis_heading_check(kin: SegmentKinematics, pelvis: SensorData, events: dict,
                         mapping: ImuMapping, other_events: dict | None = None) -> dict:
    """Check the pelvis heading (hint, magnetometer or thighs) against the walking itself.

    While one foot is on the ground the ground pushes the body toward the midline: between 10 %
    and 40 % of the cycle after a heel strike of the right foot, the pelvis accelerates to the
    left (−Z), after one of the left foot to the right (+Z). The horizontal acceleration of the
    pelvis sensor [m/s²] (gravity removed) along the pelvis Z axis is averaged over each such
    stance; with a heading 180° off, Z points to the left and the signs flip. ``other_events``
    {side: GaitEvents} of a side not processed (its sensor is there) serve the heading error only
    (it needs both feet).
    Returns {"checked", "n_stances", "agree_fraction", "median_medial_acc_ms2",
    "heading_error_deg", "heading_error_sd_deg"}; raises InputError when at most 25 % of the
    stances agree, or when the heading error (:func:`walking_heading_error`) exceeds
    :data:`HEADING_MAX_ERROR_DEG` by more than its 99 % bound; warns below 75 % agreement.
    """
    kp = ("pelvis", None)
    place = mapping.by_segment()[kp]
    out: dict[str, bool | int | float | None]
    out = {"checked": False, "n_stances": 0, "agree_fraction": None, "median_medial_acc_ms2": None,
           "heading_error_deg": None, "heading_error_sd_deg": None}
    if pelvis.acc is None:
        kin.notes.append("pelvis heading not checked: no accelerometer on the pelvis")
        return out
    fr, up, t = kin.frames[kp], kin.up, kin.time_s
    a_w = fr.apply(pelvis.acc @ kin.alignment[kp].r_sb) - G * up
    z = fr.apply([0.0, 0.0, 1.0])
    z = z - np.outer(z @ up, up)
    z /= np.linalg.norm(z, axis=1)[:, None]
    a_lat = np.sum(a_w * z, axis=1)                  # [N] m/s², + to the right
    a_fwd = np.sum(a_w * np.cross(up, z), axis=1)    # [N] m/s², + forward (X = Y × Z)
    strikes = {s: np.asarray(ev.ic_s) for s, ev in {**(other_events or {}), **events}.items()}
    err, err_sd = walking_heading_error(t, a_fwd, a_lat, strikes)
    medials = []
    for side, ev in events.items():
        ic = np.asarray(ev.ic_s)
        if ic.size < 2:
            continue
        d = float(np.median(np.diff(ic)))
        for a in ic:
            i0, i1 = np.searchsorted(t, [a + HEADING_WINDOW[0] * d, a + HEADING_WINDOW[1] * d])
            if i1 >= len(t) or i1 - i0 < 2:
                continue
            m = float(np.mean(a_lat[i0:i1]))
            medials.append(-m if side == "R" else m)  # toward the midline: + when right
    medial = np.asarray(medials)
    out["n_stances"] = int(medial.size)
    if medial.size < HEADING_MIN_STANCES:
        kin.notes.append(f"pelvis heading not checked: {medial.size} stances (< {HEADING_MIN_STANCES})")
        return out
    agree = float(np.mean(medial > 0))
    out.update(checked=True, agree_fraction=agree, median_medial_acc_ms2=float(np.median(medial)),
               heading_error_deg=None if err is None else float(np.degrees(err)),
               heading_error_sd_deg=None if err is None else float(np.degrees(err_sd)))
    how = kin.alignment[kp].z_source
    what = {"hint": f"the {'forward' if place.forward is not None else 'right'}: hint",
            "thighs": "the thighs (shared magnetic heading)"}.get(how, how)
    field_name = f"sensors.{place.name}"
    fix = ("a magnetometer disturbed at the pelvis or thighs? fuse with --no-mag and a forward: "
           "hint on the pelvis, and check the mapping's sides")
    if how == "hint":
        hint = place.forward if place.forward is not None else place.right
        key = "forward" if place.forward is not None else "right"
        field_name += f".{key}"
        fix = f"{key}: {_axis_name(-np.asarray(hint))}, or check the mapping's sides"
    msg = (f"in {100 * (1 - agree):.0f} % of {medial.size} stances the pelvis accelerates toward the "
           f"stance leg instead of the midline")
    half_turn = err is None or abs(err) >= np.radians(HEADING_HALF_TURN_DEG)
    if agree <= HEADING_AGREE_MAX_WRONG and half_turn:
        raise InputError(mapping.source, field_name, f"the pelvis heading from {what} is about "
                                                     f"180° off the walking ({msg}): {fix}")
    if err is not None and abs(err) - HEADING_Z99 * err_sd > np.radians(HEADING_MAX_ERROR_DEG):
        if how == "hint":
            walk = (np.array([np.cos(err), 0.0, -np.sin(err)]) if key == "forward"   # pelvis axes
                    else np.array([np.sin(err), 0.0, np.cos(err)]))
            fix = f"{key}: {_axis_name(kin.alignment[kp].r_sb @ walk)}, or check the mapping's sides"
        raise InputError(mapping.source, field_name, f"the pelvis heading from {what} is "
                                                     f"{abs(np.degrees(err)):.0f}° ± "
                                                     f"{HEADING_Z99 * np.degrees(err_sd):.0f}° (99 %) off the "
                                                     f"walking direction of {medial.size} stances (more than "
                                                     f"{HEADING_MAX_ERROR_DEG:g}°): {fix}")
    if agree <= HEADING_AGREE_MAX_WRONG:
        raise InputError(mapping.source, field_name, f"the pelvis heading from {what} is about "
                                                     f"180° off the walking ({msg}): {fix}")
    kin.notes.append(f"pelvis heading ({how}) agrees with the walking in {100 * agree:.0f} % of "
                     f"{medial.size} stances (median medial acceleration "
                     f"{out['median_medial_acc_ms2']:.2f} m/s²)")
    if err is not None:
        kin.notes.append(f"pelvis heading ({how}) {np.degrees(err):+.0f}° ± {np.degrees(err_sd):.0f}° (1 SD) "
                         "from the walking direction")
    else:
        kin.notes.append("pelvis heading error from the walking direction not estimated: it needs "
                         "at least 2 stances of each foot")
    if agree < HEADING_AGREE_MIN:
        warn(f"{mapping.source}: {field_name}: the pelvis heading from {what} is doubtful: the "
             f"pelvis accelerates toward the midline in only {100 * agree:.0f} % of "
             f"{medial.size} stances")
    return out


def joint_angles(kin: SegmentKinematics, side: str) -> np.ndarray:
    """Hip flexion, knee flexion, ankle dorsiflexion [N, 3] rad of one side."""
    fr = {"pelvis": kin.frames[("pelvis", None)]}
    for seg in ("thigh", "shank", "foot"):
        fr[seg] = kin.frames[(seg, side)]
    return sagittal_angles(fr)


# ------------------------------------------------------------------ the whole path

@dataclass(frozen=True, eq=False)
class ImuGait:
    """Result of :func:`process_imu`.

    angles {side: [N, 3] rad} time series; events {side: GaitEvents}; cycles {side: SideCycles};
    mean, sd [T, 3] rad over the selected cycles of all processed sides; duration_s (mean of the
    selected cycles), cadence_steps_per_min = 120 / duration_s; kinematics (SegmentKinematics);
    heading_check (:func:`pelvis_heading_check`); standing_angles (hip, knee, ankle) [rad], the
    calibration pose's joint angles added to every sample (mapping ``standing_angles_deg``).
    """

    sources: list
    sides: tuple
    kinematics: SegmentKinematics
    angles: dict
    events: dict
    cycles: dict
    mean: np.ndarray
    sd: np.ndarray
    duration_s: float
    cadence_steps_per_min: float
    n_samples: int
    n_steps: int | None
    event_segment: dict
    warnings: list = field(default_factory=list)
    heading_check: dict = field(default_factory=dict)
    standing_angles: tuple = (0.0, 0.0, 0.0)

    @property
    def time_s(self) -> np.ndarray:
        return self.kinematics.time_s

    def summary(self) -> dict:
        """Numbers for the JSON sidecar (degrees labelled)."""
        out: dict[str, Any]
        out = {"sources": self.sources, "sides": list(self.sides),
               "orientation_source": self.kinematics.orientation_source,
               "rate_hz": self.kinematics.rate_hz,
               "record_s": [float(self.time_s[0]), float(self.time_s[-1])],
               "static_pose_s": [float(self.time_s[self.kinematics.static[0]]),
                                 float(self.time_s[self.kinematics.static[1] - 1])],
               "joint_sequence": "ISB JCS, intrinsic Z-X'-Y'' (flexion, ab/adduction, rotation)",
               "n_samples_per_cycle": self.n_samples, "n_steps_asked": self.n_steps,
               "duration_s": self.duration_s, "cadence_steps_per_min": self.cadence_steps_per_min,
               "mean_cycle": {}, "per_side": {}, "alignment": [a.to_dict() for a in self.kinematics.alignment.values()],
               "notes": list(self.kinematics.notes), "warnings": list(self.warnings),
               "pelvis_heading_check": dict(self.heading_check),
               "standing_angles_deg": dict(zip(("hip", "knee", "ankle"),
                                               np.degrees(self.standing_angles).tolist()))}
        for j, name in enumerate(("hip_flexion", "knee_flexion", "ankle_dorsiflexion")):
            m = np.degrees(self.mean[:, j])
            out["mean_cycle"][name] = {"min_deg": float(m.min()), "max_deg": float(m.max()),
                                       "range_deg": float(m.max() - m.min())}
        for s in self.sides:
            c: SideCycles = self.cycles[s]
            ev: GaitEvents = self.events[s]
            reasons = {r: int(np.sum(c.reason == r)) for r in sorted(set(c.reason)) if r}
            knee = np.degrees(c.mean[:, 1])
            out["per_side"][s] = {
                "event_segment": self.event_segment[s], "n_heel_strikes": int(len(ev.ic_s)),
                "n_cycles": c.n_cycles, "n_accepted": c.n_accepted, "n_selected": c.n_selected,
                "rejected": reasons, "duration_s": c.mean_duration_s,
                "duration_sd_s": float(np.std(c.duration_s[c.selected], ddof=1)) if c.n_selected > 1 else 0.0,
                "cadence_steps_per_min": 120.0 / c.mean_duration_s,
                "knee_flexion_peak_deg": float(knee.max()),
                "knee_flexion_peak_percent": float(100 * np.argmax(knee) / (len(knee) - 1)),
                "hip_flexion_range_deg": float(np.ptp(np.degrees(c.mean[:, 0]))),
                "ankle_dorsiflexion_range_deg": float(np.ptp(np.degrees(c.mean[:, 2]))),
                "toe_off_percent": _toe_off_percent(c, ev),
            }
        return out


def _toe_off_percent(c: SideCycles, ev: GaitEvents) -> float | None:
    vals = []
    for a, b, sel in zip(c.start_s, c.end_s, c.selected):
        if not sel:
            continue
        to = ev.to_s[(ev.to_s > a) & (ev.to_s < b)]
        if to.size:
            vals.append(100 * (to[0] - a) / (b - a))
    return float(np.mean(vals)) if vals else None


def process_imu(files, mapping: ImuMapping, *, side: str = "both", n_samples: int = 101,
                n_steps: int | None = 30, static_s=None, event_segment: str = "auto",
                orientation: str = "auto", use_mag: bool = True) -> ImuGait:
    """The whole IMU path from files (module docstring). ``n_steps`` 0/None: every accepted cycle;
    ``orientation``/``use_mag``: :func:`segment_kinematics`."""
    import warnings as _w

    sides = _side_list(side)
    with _w.catch_warnings(record=True) as caught:
        _w.simplefilter("always")
        sensors = load_sensors(files, mapping, sides)
    msgs = _replay(caught)
    res = process_sensors(sensors, mapping, side=side, n_samples=n_samples, n_steps=n_steps,
                          static_s=static_s, event_segment=event_segment, sources=files,
                          orientation=orientation, use_mag=use_mag)
    return replace(res, warnings=msgs + res.warnings)


def _replay(caught) -> list:
    import warnings as _w
    msgs = []
    for w in caught:
        msgs.append(str(w.message))
        _w.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return msgs


def process_sensors(sensors: dict, mapping: ImuMapping, *, side: str = "both", n_samples: int = 101,
                    n_steps: int | None = 30, static_s=None, event_segment: str = "auto",
                    sources=None, orientation: str = "auto", use_mag: bool = True) -> ImuGait:
    """The IMU path from sensors already on one time base ({(segment, side): SensorData})."""
    import warnings as _w

    sides = _side_list(side)
    if n_steps is not None and n_steps < 0:
        raise InputError("--n-steps", None, f"must be >= 0, not {n_steps}")
    if event_segment not in ("auto", "foot", "shank"):
        raise InputError("--events", None, f"must be foot, shank or auto, not {event_segment!r}")
    for key in required_segments(sides):
        if key not in sensors:
            raise InputError(mapping.source, "sensors", f"no sensor on the {key[0]}"
                                                        f"{' ' + key[1] if key[1] else ''}")
    with _w.catch_warnings(record=True) as caught:
        _w.simplefilter("always")
        kin = segment_kinematics(sensors, mapping, static_s=static_s, orientation=orientation,
                                 use_mag=use_mag)
        source = _sources_label(sensors)
        angles, events, cycles, evseg = {}, {}, {}, {}
        for s in sides:
            a = joint_angles(kin, s) + np.asarray(mapping.standing_angles, dtype=np.float64)
            seg = "foot" if event_segment == "auto" else event_segment
            w = kin.omega_z[(seg, s)].copy()
            w[: kin.static[1]] = 0.0   # no events in the static pose
            ev = detect_events(w, kin.rate_hz, seg, t0=float(kin.time_s[0]))
            angles[s], events[s], evseg[s] = a, ev, seg
        other = {}
        for s in ("R", "L"):
            if s not in sides and (seg, s) in kin.omega_z:      # the other foot, for the heading
                w = kin.omega_z[(seg, s)].copy()
                w[: kin.static[1]] = 0.0
                other[s] = detect_events(w, kin.rate_hz, seg, t0=float(kin.time_s[0]))
        heading = pelvis_heading_check(kin, sensors[("pelvis", None)], events, mapping, other)
        for s in sides:
            cycles[s] = side_cycles(source, s, kin.time_s, angles[s], events[s].ic_s, kin.filled,
                                    n_samples, n_steps)
        sel = np.concatenate([cycles[s].angles[cycles[s].selected] for s in sides])
        mean, sd = mean_and_sd(sel)
        dur = float(np.mean(np.concatenate([cycles[s].duration_s[cycles[s].selected] for s in sides])))
    msgs = _replay(caught)
    srcs = [str(f) for f in sources] if sources is not None else sorted({r.source for r in sensors.values()})
    return ImuGait(sources=srcs, sides=sides, kinematics=kin, angles=angles,
                   events=events, cycles=cycles, mean=mean, sd=sd, duration_s=dur,
                   cadence_steps_per_min=120.0 / dur, n_samples=n_samples, n_steps=n_steps,
                   event_segment=evseg, warnings=msgs, heading_check=heading,
                   standing_angles=tuple(mapping.standing_angles))
