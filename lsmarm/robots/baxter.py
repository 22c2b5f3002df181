"""Baxter's left arm with a felt pen over a table, in the thesis's V-REP world frame (thesis sections 2.3.4
and 5.2.6; kinematics from the Baxter URDF of baxter_common 1.2.0, baxter_description/urdf/baxter.urdf;
world frame and pen offset fitted to the author's forward kinematics, IJCNN2017-2
ForwardKinematicsWithoutVREP.ipynb).

Units: m, rad, s at the MuJoCo level, times in ms at the interface (dt = 2 ms).

Joints come either as (..., 4) = (S0, S1, E1, W1) with E0 = W0 = W2 = 0 (the thesis's four joints) or as
(..., 7) in SDK order (S0, S1, E0, E1, W0, W1, W2). World frame: the URDF torso frame sits at world
(0, -0.2003, 0.9244) m rotated +90 degrees about z, the robot faces +y and the table top is at
z = 0.73993 m; the pen tip is 0.147012 m beyond the hand flange along the flange z axis.

- ``pen_tip`` / ``pen_pose``: fast vectorised forward kinematics (numpy) for whole joint trajectories;
  ``pen_tip_mujoco`` the same from the MuJoCo scene (they agree to ~1e-15 m).
- ``solve_ik`` / ``path_to_joints`` / ``shape_joints`` / ``line_joints``: damped-least-squares IK over
  S0, S1, E1, W1 for the tip position with the pen vertical (or held at the start pose's direction,
  as the author's V-REP scene did), continuous from a start pose.
- ``compare_with_vrep``: our joint trajectories against the author's V-REP ones.
- ``replay``: drive the MuJoCo arm in position mode along a joint trajectory and record the tip.
- ``write_playback_csv``: the Baxter SDK ``joint_position_file_playback.py`` file format.
"""

from __future__ import annotations

import contextlib
import csv
import os
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np

from ..tasks import SHAPES, baxter_line, shape_path

JOINTS = ("s0", "s1", "e0", "e1", "w0", "w1", "w2")
"""Left-arm joints in SDK order (the SDK names are ``left_`` + these)."""
ACTIVE = (0, 1, 3, 5)
"""Indices of S0, S1, E1, W1 in SDK order: the four joints the thesis moves."""
ACTIVE_NAMES = ("s0", "s1", "e1", "w1")

LOWER = np.array([-1.70167993878, -2.147, -3.05417993878, -0.05, -3.059, -1.57079632679, -3.059])
"""URDF lower joint limits (rad), SDK order."""
UPPER = np.array([1.70167993878, 1.047, 3.05417993878, 2.618, 3.059, 2.094, 3.059])
"""URDF upper joint limits (rad), SDK order."""

TORSO_POS = np.array([0.0, -0.2003, 0.9244])
"""World position of the URDF torso frame (m); the torso is rotated +90 degrees about world z."""
TORSO_YAW = np.pi / 2
MOUNT_POS = np.array([0.024645, 0.219645, 0.118588])
"""left_arm_mount in the torso frame (m), yaw 0.7854 rad."""
MOUNT_YAW = 0.7854
_H = np.sqrt(0.5)
CHAIN = (  # body position in the parent (m) and quaternion (w, x, y, z), URDF joint origins
    ((0.055695, 0.0, 0.011038), (1.0, 0.0, 0.0, 0.0)),       # S0
    ((0.069, 0.0, 0.27035), (_H, -_H, 0.0, 0.0)),           # S1
    ((0.102, 0.0, 0.0), (0.5, 0.5, 0.5, 0.5)),              # E0
    ((0.069, 0.0, 0.26242), (0.5, -0.5, -0.5, -0.5)),       # E1
    ((0.10359, 0.0, 0.0), (0.5, 0.5, 0.5, 0.5)),            # W0
    ((0.01, 0.0, 0.2707), (0.5, -0.5, -0.5, -0.5)),         # W1
    ((0.115975, 0.0, 0.0), (0.5, 0.5, 0.5, 0.5)),           # W2
)
FLANGE = 0.11355
"""Hand flange beyond the W2 frame along its z axis (m)."""
PEN_LENGTH = 0.147012
"""Pen tip beyond the hand flange along the flange z axis (m)."""
TABLE_Z = 0.73993
"""Table top height (m): the thesis's pen height for the square, Z original 739.93 mm."""

UNTUCK = np.array([-0.08, -1.0, -1.19, 1.94, 0.67, 1.03, -0.50])
"""SDK untuck pose of the left arm (rad, SDK order)."""
RIGHT_UNTUCK = np.array([0.08, -1.0, 1.19, 1.94, -0.67, 1.03, 0.50])
"""SDK untuck pose of the right arm (rad, SDK order), held in exported playback files."""
SQUARE_START = np.array([-0.59881723, -0.64028174, 2.04201794, 0.20936458])
"""Square and triangle start joints (S0, S1, E1, W1) in rad (the author's IJCNN2016
BaxterArm_VREP_simulation_data/triangle/starting_joint_pos.npy)."""
CIRCLE_START = np.array([-0.94075072, -0.58277339, 1.7745688, 0.41333145])
"""Circle start joints (S0, S1, E1, W1) in rad: the start of the author's V-REP circle trajectory
(IJCNN2016 BaxterArm_VREP_simulation_data/circle/XY_movement_circle.npy, to 2e-7 rad)."""
START_JOINTS = {"square": SQUARE_START, "triangle": SQUARE_START, "circle": CIRCLE_START}

AUTHOR_SQUARE_RANGES = {"s0": (-0.969, -0.599), "s1": (-0.642, -0.484), "e1": (1.467, 2.057),
                       "w1": (0.190, 0.622)}
"""Joint ranges over the author's square (rad; min and max of the author's IJCNN2016
BaxterArm_VREP_simulation_data/square/XY_movement_square.npy), for comparison."""

ORIENTATIONS = ("vertical", "start")


def _quat_to_matrix(q) -> np.ndarray:
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _rz(a) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    r = np.zeros(a.shape + (3, 3))
    r[..., 0, 0] = c
    r[..., 0, 1] = -s
    r[..., 1, 0] = s
    r[..., 1, 1] = c
    r[..., 2, 2] = 1.0
    return r


_R_BASE = _rz(TORSO_YAW)
_P_MOUNT = TORSO_POS + _R_BASE @ MOUNT_POS
_R_MOUNT = _R_BASE @ _rz(MOUNT_YAW)
_POS = tuple(np.array(p) for p, _ in CHAIN)
_ROT = tuple(_quat_to_matrix(q) for _, q in CHAIN)


def as_sdk_joints(joints) -> np.ndarray:
    """(..., 7) SDK-order joints (rad) from (..., 4) = (S0, S1, E1, W1) with E0 = W0 = W2 = 0, or (..., 7)."""
    q = np.asarray(joints, dtype=np.float64)
    if q.ndim == 0 or q.shape[-1] not in (4, 7):
        raise ValueError(f"joints must have a last axis of 4 (S0, S1, E1, W1) or 7 (SDK order), "
                         f"got shape {q.shape}")
    if q.shape[-1] == 7:
        return q
    out = np.zeros(q.shape[:-1] + (7,))
    out[..., ACTIVE] = q
    return out


def _times(r: np.ndarray, b: np.ndarray) -> np.ndarray:
    """r @ b for a stack r (..., 3, 3) and one b (3, 3) or (3,): once r is a C-contiguous array, as one BLAS
    call over all its rows (the same values as numpy's call per pose, tested), else numpy's matmul."""
    if r.ndim >= 3 and r.flags.c_contiguous:
        return (r.reshape(-1, 3) @ b).reshape(r.shape[:-1] + b.shape[1:])
    return r @ b


def _chain(q7: np.ndarray, frames: bool = False):
    """Tip (..., 3), pen axis (..., 3) and, with ``frames``, joint axes and origins (..., 7, 3).

    The per-pose product with each joint's z rotation runs in the kernel (``_kernel.rz_product``: the
    entries as the BLAS call per pose formed them, a fused multiply-add chain); the constant link
    transforms as one BLAS call per link. The values are those of numpy's stacked matmuls (tested bit for
    bit), in about a third of the time."""
    from .. import _kernel

    shape = q7.shape[:-1]
    p = np.broadcast_to(_P_MOUNT, shape + (3,))
    r = np.broadcast_to(_R_MOUNT, shape + (3, 3))
    c, s = np.cos(q7).reshape(-1, 7).T.copy(), np.sin(q7).reshape(-1, 7).T.copy()  # (7, poses): joint i's row
    axes, origins = [], []
    for i in range(7):
        p = p + _times(r, _POS[i])
        r = _times(r, _ROT[i])
        if frames:
            axes.append(r[..., :, 2])
            origins.append(p)
        r = _kernel.rz_product(np.ascontiguousarray(r).reshape(-1, 3, 3), c[i], s[i]).reshape(shape + (3, 3))
    z = r[..., :, 2]
    tip = p + (FLANGE + PEN_LENGTH) * z
    if frames:
        return tip, z, np.stack(axes, -2), np.stack(origins, -2)
    return tip, z


def pen_pose(joints) -> tuple[np.ndarray, np.ndarray]:
    """Pen tip (..., 3) in world m and pen direction (..., 3) (unit, flange z; (0, 0, -1) is vertical,
    pointing down) for joints (..., 4) or (..., 7) in rad."""
    return _chain(as_sdk_joints(joints))


def pen_tip(joints) -> np.ndarray:
    """Pen-tip position (..., 3) in world m for joints (..., 4) = (S0, S1, E1, W1) or (..., 7) SDK order, rad."""
    return pen_pose(joints)[0]


def pen_tilt_deg(joints) -> np.ndarray:
    """Angle (...,) in degrees between the pen and the downward vertical."""
    z = pen_pose(joints)[1]
    return np.degrees(np.arccos(np.clip(-z[..., 2], -1.0, 1.0)))


# ----------------------------------------------------------------------------------- MuJoCo


@contextlib.contextmanager
def _asset_path(name: str):
    with resources.as_file(resources.files("lsmarm.robots") / "assets" / "baxter" / name) as p:
        yield p


def load_scene():
    """The MuJoCo scene (mujoco.MjModel): arm, pen, table, floor, lights, keyframes untuck, square_start,
    circle_start. Joint and actuator names are left_s0 ... left_w2; the tip is site left_pen_tip."""
    import mujoco
    with _asset_path("scene.xml") as p:
        return mujoco.MjModel.from_xml_path(str(p))


def load_arm():
    """The arm alone (mujoco.MjModel) in the URDF torso frame (names without the left_ prefix)."""
    import mujoco
    with _asset_path("baxter_left_arm.xml") as p:
        return mujoco.MjModel.from_xml_path(str(p))


@lru_cache(maxsize=1)
def _scene_cached():
    return load_scene()


def pen_tip_mujoco(joints, model=None) -> np.ndarray:
    """Pen-tip position (..., 3) in world m computed by MuJoCo kinematics of the scene (slow path)."""
    import mujoco
    model = _scene_cached() if model is None else model
    q7 = as_sdk_joints(joints)
    flat = q7.reshape(-1, 7)
    data = mujoco.MjData(model)
    site = model.site("left_pen_tip").id
    out = np.empty((len(flat), 3))
    for k, q in enumerate(flat):
        data.qpos[:7] = q
        mujoco.mj_kinematics(model, data)
        out[k] = data.site_xpos[site]
    return out.reshape(q7.shape[:-1] + (3,))


# ----------------------------------------------------------------------------------- IK


def solve_ik(target, start, direction=(0.0, 0.0, -1.0), damping: float = 0.01, max_iter: int = 100,
             tol_m: float = 1e-8, require_convergence: bool = True,
             pitch_sum: float | None = None) -> tuple[np.ndarray, int]:
    """Damped least squares for one tip target (3,) m and pen direction (3,), over S0, S1, E1, W1.

    start: (4,) rad initial guess. Each iteration dq = J^T (J J^T + damping^2 I)^-1 e with e the
    position error (m) stacked on the pen-direction error (3 rows). With ``pitch_sum`` (rad) the
    orientation rows are replaced by S1 + E1 + W1 = pitch_sum, which fixes the pen's tilt in the arm's
    plane (pi/2 is vertical when E0 = W0 = 0). Returns (joints (4,), iterations). With
    ``require_convergence`` a target not reached within tol_m (and the direction within tol_m rad)
    after max_iter iterations, or a solution outside the URDF limits, raises ValueError; without it
    (the author's V-REP setting: damping 0.1, 3 iterations) the last iterate is returned."""
    q = np.array(start, dtype=np.float64).reshape(4)
    target = np.asarray(target, dtype=np.float64).reshape(3)
    d = np.asarray(direction, dtype=np.float64).reshape(3)
    d = d / np.linalg.norm(d)
    lam2 = float(damping) ** 2
    q7 = np.zeros(7)
    lo, hi = LOWER[list(ACTIVE)], UPPER[list(ACTIVE)]
    for it in range(int(max_iter) + 1):
        q7[list(ACTIVE)] = q
        tip, z, axes, origins = _chain(q7, frames=True)
        if pitch_sum is None:
            e = np.concatenate([target - tip, d - z])
        else:
            e = np.concatenate([target - tip, [pitch_sum - q[1] - q[2] - q[3]]])
        if np.max(np.abs(e)) < tol_m:
            break
        if it == int(max_iter):
            if require_convergence:
                raise ValueError(f"IK did not converge: residual {np.linalg.norm(e[:3]):.3e} m, "
                                 f"{np.linalg.norm(e[3:]):.3e} (direction) after {max_iter} iterations")
            break
        a = axes[list(ACTIVE)]
        o = origins[list(ACTIVE)]
        rows = np.cross(a, z).T if pitch_sum is None else np.array([[0.0, 1.0, 1.0, 1.0]])
        jac = np.concatenate([np.cross(a, tip - o).T, rows])   # (6, 4) or (4, 4)
        q = q + jac.T @ np.linalg.solve(jac @ jac.T + lam2 * np.eye(len(e)), e)
    if require_convergence and (np.any(q < lo) or np.any(q > hi)):
        raise ValueError(f"IK solution {q.tolist()} rad is outside the joint limits "
                         f"[{lo.tolist()}, {hi.tolist()}]")
    return q, it


def path_to_joints(tip_path_xy, start_joints, orientation: str = "vertical", z: float | None = None,
                   damping: float = 0.01, max_iter: int = 100, tol_m: float = 1e-8,
                   require_convergence: bool = True) -> np.ndarray:
    """Joint teacher trajectory (n, 4) rad (S0, S1, E1, W1) for a tip path on the table.

    tip_path_xy: (n, 2) m relative to the start pose's tip (the targets are start tip + (x, y, 0); z
    defaults to the start tip's height). start_joints: (4,) rad; each sample starts the IK from the
    previous solution, so the trajectory is continuous from the start pose. orientation: "vertical"
    (pen pointing straight down) or "start" (the start pose's pen direction held, as the author's V-REP
    IK target did: its tilt from vertical, S1 + E1 + W1, held; a fixed world direction is out of the
    arm's reach once S0 turns). Unreachable targets raise ValueError naming the sample index."""
    path = np.asarray(tip_path_xy, dtype=np.float64)
    if path.ndim != 2 or path.shape[1] != 2:
        raise ValueError(f"tip_path_xy must be (n, 2) m, got shape {path.shape}")
    start = np.asarray(start_joints, dtype=np.float64)
    if start.shape != (4,):
        raise ValueError(f"start_joints must be (4,) = (S0, S1, E1, W1) rad, got shape {start.shape}")
    if orientation not in ORIENTATIONS:
        raise ValueError(f"orientation={orientation!r} is not allowed; choose one of {ORIENTATIONS}")
    tip0 = pen_tip(start)
    direction = np.array([0.0, 0.0, -1.0])
    pitch = None if orientation == "vertical" else float(start[1] + start[2] + start[3])
    height = tip0[2] if z is None else float(z)
    targets = np.column_stack([tip0[0] + path[:, 0], tip0[1] + path[:, 1], np.full(len(path), height)])
    out = np.empty((len(path), 4))
    q = start
    for i, tgt in enumerate(targets):
        try:
            q, _ = solve_ik(tgt, q, direction, damping, max_iter, tol_m, require_convergence, pitch)
        except ValueError as err:
            raise ValueError(f"tip target sample {i} at {np.round(tgt, 5).tolist()} m is unreachable: {err}") \
                from None
        out[i] = q
    return out


def tip_targets(tip_path_xy, start_joints, z: float | None = None) -> np.ndarray:
    """World targets (n, 3) m of a tip path (n, 2) relative to the start pose's tip (as path_to_joints)."""
    path = np.asarray(tip_path_xy, dtype=np.float64)
    tip0 = pen_tip(np.asarray(start_joints, dtype=np.float64))
    height = tip0[2] if z is None else float(z)
    return np.column_stack([tip0[0] + path[:, 0], tip0[1] + path[:, 1], np.full(len(path), height)])


@lru_cache(maxsize=16)
def _shape_joints_cached(name: str, orientation: str) -> np.ndarray:
    return path_to_joints(shape_path(name, relative=True), START_JOINTS[name], orientation)


def shape_joints(name: str, orientation: str = "vertical") -> np.ndarray:
    """Joint teacher trajectory (n, 4) rad of shape ``name`` from its start joints (the circle starts at
    CIRCLE_START, the others at SQUARE_START), the tip path being ``shape_path(name, relative=True)``."""
    if name not in SHAPES:
        raise ValueError(f"name={name!r} is not allowed; choose one of {SHAPES}")
    return _shape_joints_cached(name, orientation).copy()


def line_joints(number: int, mt_ms: float = 500.0, start_joints=SQUARE_START,
                orientation: str = "vertical") -> np.ndarray:
    """Joint trajectory (n, 4) rad of chapter-4 line ``number`` (the chapter-3 line / 3, relative to its
    start) drawn from ``start_joints`` (default: the shapes' start pose; the thesis does not state it)."""
    return path_to_joints(baxter_line(number, mt_ms), start_joints, orientation)


def ik_report(joints, tip_path_xy, start_joints, table_z: float = TABLE_Z) -> dict:
    """Checks of a joint trajectory (n, 4) against its tip path (n, 2) relative to the start tip:
    max target error (m), max pen tilt from vertical (deg), max |tip z - table_z| (m) and joint ranges."""
    joints = np.asarray(joints, dtype=np.float64)
    tip, z = pen_pose(joints)
    tgt = tip_targets(tip_path_xy, start_joints)
    tilt = np.degrees(np.arccos(np.clip(-z[:, 2], -1, 1)))
    return {"max_target_error_m": float(np.max(np.linalg.norm(tip - tgt, axis=1))),
            "max_tilt_deg": float(tilt.max()),
            "max_table_error_m": float(np.max(np.abs(tip[:, 2] - table_z))),
            "ranges": {n: (float(joints[:, i].min()), float(joints[:, i].max()))
                       for i, n in enumerate(ACTIVE_NAMES)}}


# ----------------------------------------------------------------------------------- author's data


def author_data_dir(path=None) -> Path:
    """The author's data directory: ``path`` or the environment variable LSMARM_AUTHOR_DATA.
    Raises FileNotFoundError when neither names an existing directory."""
    p = path if path is not None else os.environ.get("LSMARM_AUTHOR_DATA")
    if p is None:
        raise FileNotFoundError("no author-data directory: pass a path or set LSMARM_AUTHOR_DATA")
    p = Path(p)
    if not p.is_dir():
        raise FileNotFoundError(f"author-data directory {p} does not exist")
    return p


def vrep_joints(name: str, data_dir=None) -> np.ndarray:
    """The author's V-REP joint trajectory of shape ``name``, (n, 4) rad (S0, S1, E1, W1), read from
    IJCNN2016/{name}/XY_movement_{name}.npy under the author-data directory."""
    if name not in SHAPES:
        raise ValueError(f"name={name!r} is not allowed; choose one of {SHAPES}")
    f = author_data_dir(data_dir) / "IJCNN2016" / name / f"XY_movement_{name}.npy"
    return np.load(f, allow_pickle=False).astype(np.float64)


def compare_with_vrep(name: str, data_dir=None, orientation: str = "vertical", lag: int = 1) -> dict:
    """Our joint trajectory of shape ``name`` against the author's V-REP one.

    V-REP recorded the joints one sample late, so ours[k] is compared with vrep[k + lag]. Returns
    {"joints": names, "max_abs_rad": (4,), "rms_rad": (4,), "lag": lag, "n": samples compared,
    "tip_max_m" / "tip_rms_m": tip distance between the two trajectories, "vrep_tilt_deg": (min, max)
    pen tilt along the V-REP trajectory, "orientation": ...}."""
    ours = shape_joints(name, orientation)
    theirs = vrep_joints(name, data_dir)
    if lag < 0 or lag >= len(theirs):
        raise ValueError(f"lag={lag} must be in [0, {len(theirs) - 1}]")
    n = min(len(ours), len(theirs) - lag)
    a, b = ours[:n], theirs[lag:lag + n]
    diff = a - b
    dtip = np.linalg.norm(pen_tip(a) - pen_tip(b), axis=1)
    tilt = pen_tilt_deg(theirs)
    return {"shape": name, "orientation": orientation, "joints": ACTIVE_NAMES, "lag": lag, "n": n,
            "max_abs_rad": np.max(np.abs(diff), axis=0), "rms_rad": np.sqrt(np.mean(diff ** 2, axis=0)),
            "tip_max_m": float(dtip.max()), "tip_rms_m": float(np.sqrt(np.mean(dtip ** 2))),
            "vrep_tilt_deg": (float(tilt.min()), float(tilt.max()))}


# ----------------------------------------------------------------------------------- replay


@dataclass(frozen=True)
class Replay:
    """A joint trajectory played on the MuJoCo arm in position mode (one sample per dt_ms).

    commanded (n, 7) rad; qpos (n, 7) rad reached after each sample; tip (n, 3) m recorded pen tip;
    commanded_tip (n, 3) m pen tip of the commanded joints."""

    dt_ms: float
    commanded: np.ndarray
    qpos: np.ndarray
    tip: np.ndarray
    commanded_tip: np.ndarray

    @property
    def tip_error(self) -> np.ndarray:
        """Distance (n,) m between recorded and commanded tip at each sample."""
        return np.linalg.norm(self.tip - self.commanded_tip, axis=1)

    @property
    def max_tip_error(self) -> float:
        """Largest tip tracking error (m)."""
        return float(self.tip_error.max())

    @property
    def rms_tip_error(self) -> float:
        """RMS tip tracking error (m)."""
        return float(np.sqrt(np.mean(self.tip_error ** 2)))

    @property
    def max_joint_error(self) -> np.ndarray:
        """Largest |qpos - commanded| per joint (7,) rad."""
        return np.max(np.abs(self.qpos - self.commanded), axis=0)


def replay(joints, dt_ms: float = 2.0, velocity_feedforward: bool = True, model=None) -> Replay:
    """Drive the MuJoCo arm in position mode along ``joints`` ((n, 4) or (n, 7) rad, one sample every
    dt_ms) from rest at the first sample, and record the pen tip after each sample (the thesis's "load
    the joint values into the simulated robot"). dt_ms must be a multiple of the 1 ms physics step.

    The position servos apply kp (ctrl - q) - kv q'; with ``velocity_feedforward`` the command is
    q_ref + (kv / kp) q'_ref (q'_ref by central differences), i.e. a PD law on the reference velocity
    as well, which removes the servo's velocity lag."""
    import mujoco
    model = load_scene() if model is None else model
    q7 = as_sdk_joints(joints)
    if q7.ndim != 2 or len(q7) < 1:
        raise ValueError(f"joints must be (n, 4) or (n, 7) with n >= 1, got shape {np.shape(joints)}")
    n_sub = dt_ms * 1e-3 / model.opt.timestep
    if not dt_ms > 0 or abs(n_sub - round(n_sub)) > 1e-9:
        raise ValueError(f"dt_ms={dt_ms} must be a positive multiple of the {model.opt.timestep * 1e3} ms step")
    data = mujoco.MjData(model)
    data.qpos[:7] = q7[0]
    data.ctrl[:7] = q7[0]
    mujoco.mj_forward(model, data)
    site = model.site("left_pen_tip").id
    cmd = q7.copy()
    if velocity_feedforward and len(q7) > 1:
        ratio = -model.actuator_biasprm[:7, 2] / model.actuator_gainprm[:7, 0]
        cmd = q7 + ratio * np.gradient(q7, dt_ms * 1e-3, axis=0)
    qpos, tip = np.empty_like(q7), np.empty((len(q7), 3))
    for k, q in enumerate(cmd):
        data.ctrl[:7] = q
        mujoco.mj_step(model, data, nstep=int(round(n_sub)))
        qpos[k] = data.qpos[:7]
        tip[k] = data.site_xpos[site]
    return Replay(float(dt_ms), q7, qpos, tip, pen_tip(q7))


# ----------------------------------------------------------------------------------- real robot


PLAYBACK_HEADER = (["time"] + [f"left_{j}" for j in JOINTS] + ["left_gripper"]
                   + [f"right_{j}" for j in JOINTS] + ["right_gripper"])
"""Column names of the Baxter SDK joint_position_file_playback.py / joint_recorder.py files."""


def write_playback_csv(path, joints, dt_ms: float = 2.0, right_joints=RIGHT_UNTUCK,
                       left_gripper: float = 0.0, right_gripper: float = 100.0, t0_s: float = 0.0) -> Path:
    """Write a left-arm joint trajectory in the Baxter SDK playback format and return the path.

    joints: (n, 4) (S0, S1, E1, W1, with E0 = W0 = W2 held at 0) or (n, 7) SDK order, rad; one row every
    dt_ms, time column in s from t0_s. The right arm is held at ``right_joints`` (default: the SDK untuck
    pose); grippers in the SDK's 0 (closed, holding the pen) .. 100 (open) percent."""
    q7 = as_sdk_joints(joints)
    if q7.ndim != 2:
        raise ValueError(f"joints must be (n, 4) or (n, 7), got shape {np.shape(joints)}")
    right = np.asarray(right_joints, dtype=np.float64)
    if right.shape != (7,):
        raise ValueError(f"right_joints must be (7,) rad in SDK order, got shape {right.shape}")
    for nm, g in (("left_gripper", left_gripper), ("right_gripper", right_gripper)):
        if not 0.0 <= g <= 100.0:
            raise ValueError(f"{nm}={g} is out of range [0, 100] percent")
    if not dt_ms > 0:
        raise ValueError(f"dt_ms={dt_ms} must be > 0 ms")
    bad = np.flatnonzero(np.any((q7 < LOWER - 1e-9) | (q7 > UPPER + 1e-9), axis=1))
    if bad.size:
        raise ValueError(f"joints sample {int(bad[0])} = {q7[bad[0]].tolist()} rad is outside the URDF limits")
    path = Path(path)
    with path.open("w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(PLAYBACK_HEADER)
        for k, q in enumerate(q7):
            w.writerow([f"{t0_s + k * dt_ms * 1e-3:.6f}"] + [repr(float(v)) for v in q] + [f"{left_gripper:g}"]
                       + [repr(float(v)) for v in right] + [f"{right_gripper:g}"])
    return path


def read_playback_csv(path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Read a playback file: (time (n,) s, {column: (n,) values}) for every non-time column."""
    with Path(path).open(newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], np.array(rows[1:], dtype=np.float64)
    if header[0] != "time":
        raise ValueError(f"{path}: first column is {header[0]!r}, expected 'time'")
    return body[:, 0], {h: body[:, i] for i, h in enumerate(header) if i > 0}
