"""The exoskeleton leg as a MuJoCo model (MJCF text at full precision; cross-check and speed).

Axes: the model's sagittal plane (x anterior, z superior) is MuJoCo's (x anterior, z up);
MuJoCo's y is lateral (to the left, right-handed frame). A rotation about +y by φ maps
(x, z) to (x cos φ + z sin φ, −x sin φ + z cos φ) = the model's R(−φ); so a hinge about
**−y** turns a hanging segment forward for a positive angle (the model's R(φ)):

==========  ===========  =================================================================
joint       hinge axis   qpos
==========  ===========  =================================================================
hip         0 −1 0       θh (thigh absolute angle φT; the tilt is undone by the femur frame)
knee        0 +1 0       θk (the shank turns by −θk relative to the thigh: R(−θk) = Ry(+θk))
ankle       0 −1 0       θa (the foot turns by +θa relative to the shank)
==========  ===========  =================================================================

Bodies: ``pelvis`` (no joint: welded to the world) with quat = rotation about +y by αp, so a
pelvis point p sits at R(−αp)·p; ``femur`` inside it at the hip centre with the inverse
rotation (so hip qpos = thigh angle), ``tibia`` at (0, 0, −lT) in the femur, ``foot`` at
(0, 0, −lS) in the tibia. Sites at every path point (x, 0, z) in its body; one spatial tendon
per muscle through its sites in path order; one ``cylinder`` actuator per tendon with
``gear="-1"`` (a positive control, read as gauge pressure [Pa], pulls: force = area·act along
−dL, area = πD0²/4), ``tendonpos``/``tendonvel`` sensors (for ``mujoco.rollout``).
``ten_J`` = +dL/dq, so moment arms in the model's sign are −ten_J.

Numbers are written with ``repr(float)`` (shortest round-trip) — ``MjSpec.to_xml()`` rounds to
about six digits and would cost ~1e-7 m. ``<compiler angle="radian"/>`` (MJCF's default is
degrees). MuJoCo 4.0 keeps ``data.ten_J`` sparse (compressed rows, structure in
``model.ten_J_rownnz/rowadr/colind``) even with ``<option jacobian="dense"/>``; the helpers
scatter it into a dense [6, 3] array.

mujoco is imported inside the functions; this module imports without it.
"""
from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

import numpy as np

from ..geometry import MUSCLE_JOINT, MUSCLE_NAMES, Design
from . import require
from ._common import BODY_NAMES, as_angles, body_inertia, leg_geometry, model_name

JOINT_NAMES = ("hip", "knee", "ankle")
#: Hinge axes giving qpos = (θh, θk, θa).
JOINT_AXES = {"hip": (0.0, -1.0, 0.0), "knee": (0.0, 1.0, 0.0), "ankle": (0.0, -1.0, 0.0)}


def _f(x) -> str:
    """Shortest string that reads back as the same float64 (repr of a Python float)."""
    v = float(x)
    if not math.isfinite(v):
        raise ValueError(f"non-finite number in the model: {x!r}")
    return repr(v)


def _v(*xs) -> str:
    return " ".join(_f(x) for x in xs)


def build_mjcf(design: Design, height: float, *, timestep: float = 0.001,
               timeconst: float = 0.01, max_pressure=6e5, name: str | None = None) -> str:
    """MJCF XML text of ``design`` worn by a subject of body height ``height`` [m].

    Parameters
    ----------
    design : Design
    height : float [m]
    timestep : float [s]
    timeconst : float [s]
        Pressure filter time constant of the cylinder actuators.
    max_pressure : float or sequence of 6 floats [Pa]
        Control range upper limit (0 … max_pressure), one value for all muscles or one per
        muscle (in ``MUSCLE_NAMES`` order).
    name : str, optional

    Returns
    -------
    str
        Load with ``mujoco.MjModel.from_xml_string``.
    """
    geo = leg_geometry(design, height)
    p_max = np.broadcast_to(np.asarray(max_pressure, dtype=float), (6,))
    tilt = geo.pelvic_tilt
    name = model_name(design, geo.height, name)
    sites: dict[str, list[str]] = {seg: [] for seg in BODY_NAMES}
    for path in geo.paths:
        for pt in path:
            sites[pt.segment].append(
                f'<site name={quoteattr(pt.name)} pos="{_v(pt.x, 0.0, pt.z)}" size="0.008"/>')

    def inertial(seg):
        mass, com, mom = body_inertia(seg, geo)
        return f'<inertial pos="{_v(com[0], 0.0, com[1])}" mass="{_f(mass)}" diaginertia="{_v(mom[0], mom[2], mom[1])}"/>'

    def joint(jn):
        return (f'<joint name="{jn}" type="hinge" pos="0 0 0" axis="{_v(*JOINT_AXES[jn])}" '
                f'limited="false" damping="0" armature="0"/>')

    def capsule(x0, z0, x1, z1, r=0.04):
        return (f'<geom type="capsule" fromto="{_v(x0, 0.0, z0, x1, 0.0, z1)}" size="{_f(r)}" '
                f'contype="0" conaffinity="0" rgba="0.8 0.7 0.6 0.5"/>')

    pad = "  "
    heel = -0.25 * geo.foot_length
    lines = [
        f"<mujoco model={quoteattr(name)}>",
        f'{pad}<compiler angle="radian" autolimits="true" inertiafromgeom="false"/>',
        f'{pad}<option timestep="{_f(timestep)}" gravity="0 0 -9.80665" integrator="Euler"/>',
        f"{pad}<worldbody>",
        f'{pad * 2}<body name="pelvis" pos="0 0 0" quat="{_v(math.cos(tilt / 2), 0.0, math.sin(tilt / 2), 0.0)}">',
        f"{pad * 3}{inertial('pelvis')}",
        *(f"{pad * 3}{s}" for s in sites["pelvis"]),
        f'{pad * 3}<body name="femur" pos="0 0 0" quat="{_v(math.cos(tilt / 2), 0.0, -math.sin(tilt / 2), 0.0)}">',
        f"{pad * 4}{joint('hip')}",
        f"{pad * 4}{inertial('thigh')}",
        f"{pad * 4}{capsule(0.0, 0.0, 0.0, -geo.thigh)}",
        *(f"{pad * 4}{s}" for s in sites["thigh"]),
        f'{pad * 4}<body name="tibia" pos="{_v(0.0, 0.0, -geo.thigh)}">',
        f"{pad * 5}{joint('knee')}",
        f"{pad * 5}{inertial('shank')}",
        f"{pad * 5}{capsule(0.0, 0.0, 0.0, -geo.shank, 0.035)}",
        *(f"{pad * 5}{s}" for s in sites["shank"]),
        f'{pad * 5}<body name="foot" pos="{_v(0.0, 0.0, -geo.shank)}">',
        f"{pad * 6}{joint('ankle')}",
        f"{pad * 6}{inertial('foot')}",
        f"{pad * 6}{capsule(heel, 0.0, heel + geo.foot_length, 0.0, 0.025)}",
        *(f"{pad * 6}{s}" for s in sites["foot"]),
        f"{pad * 5}</body>",
        f"{pad * 4}</body>",
        f"{pad * 3}</body>",
        f"{pad * 2}</body>",
        f"{pad}</worldbody>",
        f"{pad}<tendon>",
    ]
    for i, path in enumerate(geo.paths):
        lines.append(f'{pad * 2}<spatial name="{MUSCLE_NAMES[i]}" width="0.005">')
        lines += [f"{pad * 3}<site site={quoteattr(pt.name)}/>" for pt in path]
        lines.append(f"{pad * 2}</spatial>")
    lines += [f"{pad}</tendon>", f"{pad}<actuator>"]
    for i in range(6):
        area = math.pi * geo.diameter[i] ** 2 / 4.0
        lines.append(f'{pad * 2}<cylinder name="{MUSCLE_NAMES[i]}" tendon="{MUSCLE_NAMES[i]}" gear="-1" '
                     f'area="{_f(area)}" timeconst="{_f(timeconst)}" ctrlrange="0 {_f(p_max[i])}"/>')
    lines += [f"{pad}</actuator>", f"{pad}<sensor>"]
    lines += [f'{pad * 2}<tendonpos name="{n}_length" tendon="{n}"/>' for n in MUSCLE_NAMES]
    lines += [f'{pad * 2}<tendonvel name="{n}_velocity" tendon="{n}"/>' for n in MUSCLE_NAMES]
    lines += [f"{pad}</sensor>", "</mujoco>", ""]
    return "\n".join(lines)


def build_mujoco_model(design: Design, height: float, **kwargs):
    """(MjModel, MjData) compiled from :func:`build_mjcf` for a wearer of ``height`` [m]."""
    mujoco = require("mujoco")
    model = mujoco.MjModel.from_xml_string(build_mjcf(design, height, **kwargs))
    return model, mujoco.MjData(model)


def _indices(model):
    """(qpos address [3], dof address [3], tendon ids [6]) by name."""
    mujoco = require("mujoco")
    jids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in JOINT_NAMES]
    tids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, n) for n in MUSCLE_NAMES]
    if min(jids) < 0 or min(tids) < 0:
        raise ValueError("model lacks the hip/knee/ankle joints or the six muscle tendons")
    return (np.array([model.jnt_qposadr[j] for j in jids]), np.array([model.jnt_dofadr[j] for j in jids]),
            np.array(tids))


def _tendon_jacobian_map(model):
    """(rows, cols) scattering ``data.ten_J`` into a dense [ntendon, nv] array.

    MuJoCo 4.0 stores ``ten_J`` in compressed-row form whatever ``<option jacobian>`` says:
    structure in ``model.ten_J_rownnz/ten_J_rowadr/ten_J_colind`` (the structural non-zeros
    are all dofs of the bodies the tendon touches and their parents), values in
    ``data.ten_J``. Older versions store it dense (ntendon·nv values) — both handled.
    """
    if not hasattr(model, "ten_J_colind"):
        rows, cols = np.divmod(np.arange(model.ntendon * model.nv), model.nv)
        return rows, cols
    nnz = np.asarray(model.ten_J_rownnz)
    adr = np.asarray(model.ten_J_rowadr)
    colind = np.asarray(model.ten_J_colind)
    rows = np.concatenate([np.full(nnz[i], i) for i in range(model.ntendon)])
    idx = np.concatenate([adr[i] + np.arange(nnz[i]) for i in range(model.ntendon)])
    return rows, colind[idx], idx


def _tendon_jacobian(model, data, jmap=None) -> np.ndarray:
    """Dense ten_J [ntendon, nv] = dL/dq."""
    jmap = _tendon_jacobian_map(model) if jmap is None else jmap
    J = np.zeros((model.ntendon, model.nv))
    vals = np.asarray(data.ten_J)
    if len(jmap) == 2:
        J[jmap[0], jmap[1]] = vals[: model.ntendon * model.nv]
    else:
        J[jmap[0], jmap[1]] = vals[jmap[2]]
    return J


def mujoco_path_lengths(model, data, qpos, *, jacobian: bool = False):
    """Tendon (path) lengths [N, 6] m at joint angles qpos [N, 3] = (θh, θk, θa) rad.

    Per sample: set ``data.qpos``, ``mj_kinematics`` (site positions), ``mj_comPos`` (only with
    ``jacobian=True``: the tendon Jacobian needs it), ``mj_tendon``; read ``data.ten_length`` (and ``data.ten_J``). The
    raw arrays are copied in the loop and reordered/scattered once after it.

    Returns
    -------
    L : ndarray [N, 6] m
    J : ndarray [N, 6, 3] m/rad, only with ``jacobian=True``: dL/dq (+ sign, MuJoCo's ten_J)
        of each tendon w.r.t. (hip, knee, ankle).
    """
    mujoco = require("mujoco")
    q = as_angles(qpos)
    N = q.shape[0]
    qadr, dadr, tids = _indices(model)
    raw_L = np.empty((N, model.ntendon))
    raw_J = np.empty((N, np.asarray(data.ten_J).size)) if jacobian else None
    kin, com, ten = mujoco.mj_kinematics, mujoco.mj_comPos, mujoco.mj_tendon
    qpos_view, len_view, jac_view = data.qpos, data.ten_length, data.ten_J
    contiguous = np.array_equal(qadr, np.arange(3)) and model.nq == 3
    for n in range(N):
        if contiguous:
            qpos_view[:] = q[n]
        else:
            qpos_view[qadr] = q[n]
        kin(model, data)
        if jacobian:
            com(model, data)
        ten(model, data)
        raw_L[n] = len_view
        if jacobian:
            raw_J[n] = jac_view
    L = raw_L[:, tids]
    if not jacobian:
        return L
    jmap = _tendon_jacobian_map(model)
    dense = np.zeros((N, model.ntendon, model.nv))
    if len(jmap) == 2:
        dense[:, jmap[0], jmap[1]] = raw_J[:, : model.ntendon * model.nv]
    else:
        dense[:, jmap[0], jmap[1]] = raw_J[:, jmap[2]]
    return L, dense[:, tids][:, :, dadr]


def mujoco_moment_arms(model, data, qpos) -> np.ndarray:
    """Moment arms [N, 6] m in the model's sign, −ten_J about each muscle's spanned joint."""
    _, J = mujoco_path_lengths(model, data, qpos, jacobian=True)
    return -J[:, np.arange(6), MUSCLE_JOINT]


def mujoco_path_kinematics(model, data, qpos, qvel):
    """(lengths [N, 6] m, velocities [N, 6] m/s) by a plain loop, velocity = ten_J · qvel."""
    L, J = mujoco_path_lengths(model, data, qpos, jacobian=True)
    v = np.einsum("nij,nj->ni", J, as_angles(qvel))
    return L, v


class RolloutRunner:
    """Batched evaluation through ``mujoco.rollout``: one step from N initial states.

    Each initial state holds (qpos, qvel) of one sample; the ``tendonpos``/``tendonvel``
    sensors are computed in the step's forward pass, so ``sensordata[:, 0]`` is the lengths and
    velocities *at the initial state* (the integration that follows is discarded). A sequence of
    models (one per batch row, same sizes) lets one call cover subjects of different heights.
    Holds a ``mujoco.rollout.Rollout`` thread pool (``nthread`` > 1); use as a context manager
    or call :meth:`close`.
    """

    def __init__(self, nthread: int = 2):
        self._mujoco = require("mujoco")
        from mujoco import rollout
        self.nthread = max(1, int(nthread))
        self._pool = rollout.Rollout(nthread=self.nthread if self.nthread > 1 else 0)
        self._data = None
        self._layout = None
        self._first = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    def __del__(self):  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass

    def _state_layout(self, model):
        mj = self._mujoco
        spec = mj.mjtState.mjSTATE_FULLPHYSICS
        d = mj.MjData(model)
        d.qpos[:] = np.arange(1, model.nq + 1) * 1000.0
        d.qvel[:] = -np.arange(1, model.nv + 1) * 1000.0
        st = np.empty(mj.mj_stateSize(model, spec))
        mj.mj_getState(model, d, st, spec)
        qpos_i = [int(np.flatnonzero(st == (k + 1) * 1000.0)[0]) for k in range(model.nq)]
        qvel_i = [int(np.flatnonzero(st == -(k + 1) * 1000.0)[0]) for k in range(model.nv)]
        mj.mj_getState(model, mj.MjData(model), st, spec)  # defaults for every other field
        return st.copy(), np.array(qpos_i), np.array(qvel_i)

    def run(self, models, qpos, qvel):
        """Lengths and velocities [N, 6] for N samples; ``models`` is one MjModel or a list of N."""
        mj = self._mujoco
        if self._pool is None:
            raise RuntimeError("RolloutRunner is closed")
        q, u = as_angles(qpos), as_angles(qvel)
        first = models if not isinstance(models, (list, tuple)) else models[0]
        if self._layout is None:
            self._layout = self._state_layout(first)
            self._data = [mj.MjData(first) for _ in range(self.nthread)]
            sid = [mj.mj_name2id(first, mj.mjtObj.mjOBJ_SENSOR, f"{n}_{k}")
                   for k in ("length", "velocity") for n in MUSCLE_NAMES]
            self._sens = np.array([first.sensor_adr[s] for s in sid])
            self._idx = _indices(first)
        base, qpos_i, qvel_i = self._layout
        qadr, dadr, _ = self._idx
        state0 = np.tile(base, (q.shape[0], 1))
        state0[:, qpos_i[qadr]] = q
        state0[:, qvel_i[dadr]] = u
        data = self._data if self.nthread > 1 else self._data[0]
        _, sens = self._pool.rollout(models, data, state0, nstep=1)
        s = sens[:, 0, self._sens]
        return s[:, :6], s[:, 6:]


def mujoco_rollout_kinematics(models, qpos, qvel, nthread: int = 2):
    """One-off batched (lengths [N, 6], velocities [N, 6]); see :class:`RolloutRunner`."""
    with RolloutRunner(nthread=nthread) as runner:
        return runner.run(models, qpos, qvel)


__all__ = [
    "JOINT_AXES", "build_mjcf", "build_mujoco_model", "mujoco_path_lengths",
    "mujoco_moment_arms", "mujoco_path_kinematics", "RolloutRunner", "mujoco_rollout_kinematics",
]
