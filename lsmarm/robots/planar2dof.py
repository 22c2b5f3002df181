"""The chapter-3 planar 2-DOF arm: analytic model, MuJoCo model and teacher data (thesis sections
3.2.1-3.2.2; the author's IJCNN2017 repository, simulation_2DoF_Arm_physics.py).

Units: m, kg, kg m^2, rad, rad/s, N m; times in ms at the interface (dt = 2 ms), seconds inside the
integrators. The arm moves in the horizontal plane with the shoulder at (0, 0); no gravity, no friction.

Dynamics (thesis section 3.2.1; the author's IJCNN2017 simulation_2DoF_Arm_physics.py, twojointarm):
tau = M(q) q'' + C(q, q') with
M11 = I1 + I2 + m1 lc1^2 + m2 (l1^2 + lc2^2 + 2 l1 lc2 cos q2), M12 = M21 = I2 + m2 (lc2^2 + l1 lc2 cos q2),
M22 = I2 + m2 lc2^2, C1 = -m2 l1 lc2 sin q2 (q2'^2 + 2 q1' q2'), C2 = m2 l1 lc2 q1'^2 sin q2.

Teacher data (the author's procedure, IJCNN2017 2DofArm_simulation_data_generator_and_physics.ipynb):
Cartesian minimum jerk -> IK -> joints -> two copies of the last sample appended -> forward differences
for velocity and acceleration -> inverse dynamics torques.
The analytic model has no joint limits; the MuJoCo model has the encoding ranges as hinge limits
(thesis Figure 3.3), which the teacher trajectories never reach.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numpy as np

from ..backends.protocol import InputMap, Plant
from ..tasks import ARM_LINES, arm_line

L1 = 0.5
"""Upper-arm length (m)."""
L2 = 0.5
"""Forearm length (m)."""
LC1 = 0.25
"""Shoulder to upper-arm centre of mass (m)."""
LC2 = 0.25
"""Elbow to forearm centre of mass (m)."""
M1 = 1.0
"""Upper-arm mass (kg)."""
M2 = 1.0
"""Forearm mass (kg)."""
I1 = 0.03
"""Upper-arm inertia about its centre of mass, z axis (kg m^2)."""
I2 = 0.03
"""Forearm inertia about its centre of mass, z axis (kg m^2)."""

THETA1_RANGE = (-np.pi / 6, np.pi)
"""Shoulder range used by the encoding and the MuJoCo hinge limit (rad)."""
THETA2_RANGE = (0.0, np.pi)
"""Elbow range used by the encoding and the MuJoCo hinge limit (rad)."""

DT_MS = 2.0
MOVEMENT_TIMES_MS = (500.0, 1000.0, 2000.0)
"""Movement times of the thesis's experiment groups (ms)."""

AUTHOR_TORQUE_RANGE = {"tau1": (-11.93, 9.93), "tau2": (-2.30, 3.35)}
"""Torque ranges seen in the author's training (N m; IJCNN2017 2DofArm_simulation_linear_regression.ipynb),
for comparison."""



def _check_dt(dt_ms: float) -> float:
    dt_ms = float(dt_ms)
    if not dt_ms > 0:
        raise ValueError(f"dt_ms={dt_ms} must be > 0 ms")
    return dt_ms


def _pair(name: str, a, last: int = 2) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 0 or a.shape[-1] != last:
        raise ValueError(f"{name} must have a last axis of length {last}, got shape {a.shape}")
    return a


# ----------------------------------------------------------------------------------- kinematics


def forward_kinematics(q) -> np.ndarray:
    """Hand position (..., 2) in m for joint angles ``q`` (..., 2) in rad (shoulder at the origin)."""
    q = _pair("q", q)
    a1, a12 = q[..., 0], q[..., 0] + q[..., 1]
    return np.stack([L1 * np.cos(a1) + L2 * np.cos(a12), L1 * np.sin(a1) + L2 * np.sin(a12)], axis=-1)


def elbow_position(q) -> np.ndarray:
    """Elbow position (..., 2) in m for joint angles ``q`` (..., 2) in rad."""
    q = _pair("q", q)
    return np.stack([L1 * np.cos(q[..., 0]), L1 * np.sin(q[..., 0])], axis=-1)


def inverse_kinematics(xy) -> np.ndarray:
    """Joint angles (n, 2) rad for a hand path ``xy`` (n, 2) m, elbow angle in [0, pi] (the author's
    IJCNN2017 simulation_2DoF_Arm_physics.py, hand_to_joints).

    a2 = arccos((x^2 + y^2 - l1^2 - l2^2) / (2 l1 l2)), a1 = atan2(y, x) - atan2(l2 sin a2, l1 + l2 cos a2),
    both unwrapped along the path so the joints are continuous. Raises ValueError naming the first
    unreachable sample (distance from the shoulder outside [|l1 - l2|, l1 + l2])."""
    xy = _pair("xy", xy)
    if xy.ndim == 1:
        return inverse_kinematics(xy[None])[0]
    if xy.ndim != 2:
        raise ValueError(f"xy must be (n, 2), got shape {xy.shape}")
    c2 = (np.sum(xy ** 2, axis=1) - L1 ** 2 - L2 ** 2) / (2 * L1 * L2)
    bad = np.flatnonzero(~(np.abs(c2) <= 1.0 + 1e-12))
    if bad.size:
        i = int(bad[0])
        r = float(np.hypot(*xy[i]))
        raise ValueError(f"xy sample {i} = {xy[i].tolist()} m is unreachable: distance {r:.4f} m is outside "
                         f"[{abs(L1 - L2)}, {L1 + L2}] m")
    a2 = np.arccos(np.clip(c2, -1.0, 1.0))
    a1 = np.arctan2(xy[:, 1], xy[:, 0]) - np.arctan2(L2 * np.sin(a2), L1 + L2 * np.cos(a2))
    return np.stack([np.unwrap(a1), np.unwrap(a2)], axis=1)


# ----------------------------------------------------------------------------------- dynamics


def mass_matrix(q) -> np.ndarray:
    """Inertia matrix M(q) (..., 2, 2) in kg m^2 for joint angles ``q`` (..., 2) rad."""
    q = _pair("q", q)
    c2 = np.cos(q[..., 1])
    m11 = I1 + I2 + M1 * LC1 ** 2 + M2 * (L1 ** 2 + LC2 ** 2 + 2 * L1 * LC2 * c2)
    m12 = I2 + M2 * (LC2 ** 2 + L1 * LC2 * c2)
    m22 = np.full_like(c2, I2 + M2 * LC2 ** 2)
    return np.stack([np.stack([m11, m12], -1), np.stack([m12, m22], -1)], -2)


def coriolis(q, qd) -> np.ndarray:
    """Coriolis and centrifugal torques C(q, q') (..., 2) in N m (thesis section 3.2.1; the author's IJCNN2017
    simulation_2DoF_Arm_physics.py)."""
    q, qd = _pair("q", q), _pair("qd", qd)
    h = M2 * L1 * LC2 * np.sin(q[..., 1])
    c1 = -h * (qd[..., 1] ** 2 + 2 * qd[..., 0] * qd[..., 1])
    c2 = h * qd[..., 0] ** 2
    return np.stack([c1, c2], axis=-1)


def inverse_dynamics(q, qd, qdd) -> np.ndarray:
    """Joint torques tau = M(q) q'' + C(q, q') (..., 2) in N m; q rad, qd rad/s, qdd rad/s^2."""
    qdd = _pair("qdd", qdd)
    return np.einsum("...ij,...j->...i", mass_matrix(q), qdd) + coriolis(q, qd)


def forward_dynamics(q, qd, tau) -> np.ndarray:
    """Joint accelerations q'' = M(q)^-1 (tau - C(q, q')) (..., 2) in rad/s^2; tau in N m."""
    tau = _pair("tau", tau)
    return np.linalg.solve(mass_matrix(q), (tau - coriolis(q, qd))[..., None])[..., 0]


def _accel(q, qd, tau):
    """forward_dynamics for one (2,) state with the 2 x 2 inverse written out (fast scalar path)."""
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    m11 = I1 + I2 + M1 * LC1 ** 2 + M2 * (L1 ** 2 + LC2 ** 2 + 2 * L1 * LC2 * c2)
    m12 = I2 + M2 * (LC2 ** 2 + L1 * LC2 * c2)
    m22 = I2 + M2 * LC2 ** 2
    h = M2 * L1 * LC2 * s2
    r1 = tau[0] + h * (qd[1] ** 2 + 2 * qd[0] * qd[1])
    r2 = tau[1] - h * qd[0] ** 2
    det = m11 * m22 - m12 * m12
    return np.array([(m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det])


def _rk4_step(q, qd, tau, h):
    def f(q_, qd_):
        return qd_, _accel(q_, qd_, tau)
    k1q, k1v = f(q, qd)
    k2q, k2v = f(q + 0.5 * h * k1q, qd + 0.5 * h * k1v)
    k3q, k3v = f(q + 0.5 * h * k2q, qd + 0.5 * h * k2v)
    k4q, k4v = f(q + h * k3q, qd + h * k3v)
    return (q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q), qd + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v))


def _check_sim_inputs(q0, qd0, torques):
    q0, qd0 = _pair("q0", q0), _pair("qd0", qd0)
    torques = _pair("torques", torques)
    if q0.shape != (2,) or qd0.shape != (2,):
        raise ValueError(f"q0 and qd0 must be (2,), got {q0.shape} and {qd0.shape}")
    if torques.ndim != 2:
        raise ValueError(f"torques must be (n, 2), got shape {torques.shape}")
    return q0, qd0, torques


def simulate(q0, qd0, torques, dt_ms: float = DT_MS, substeps: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Integrate the analytic model with fixed-step RK4, each torque sample held for one step.

    q0 (2,) rad, qd0 (2,) rad/s, torques (n, 2) N m, dt_ms per sample, ``substeps`` RK4 steps per
    sample (the author used odeint over each 2 ms step; 8 RK4 substeps agree with it to ~1e-12 rad).
    Returns q, qd of shape (n + 1, 2): the state before the first torque and after every step."""
    q0, qd0, torques = _check_sim_inputs(q0, qd0, torques)
    dt_ms = _check_dt(dt_ms)
    if int(substeps) < 1:
        raise ValueError(f"substeps={substeps} must be >= 1")
    h = dt_ms * 1e-3 / int(substeps)
    qs, vs = [q0.copy()], [qd0.copy()]
    q, v = q0.copy(), qd0.copy()
    for tau in torques:
        for _ in range(int(substeps)):
            q, v = _rk4_step(q, v, tau, h)
        qs.append(q)
        vs.append(v)
    return np.array(qs), np.array(vs)


# ----------------------------------------------------------------------------------- MuJoCo


@lru_cache(maxsize=1)
def _mjcf_text() -> str:
    return (resources.files("lsmarm.robots") / "assets" / "planar2dof" / "planar2dof.xml").read_text()


def load_model(timestep_ms: float | None = None):
    """The MuJoCo model of the arm (mujoco.MjModel) from the packaged MJCF; ``timestep_ms`` overrides
    the physics step (default 0.5 ms, RK4 integrator)."""
    import mujoco
    model = mujoco.MjModel.from_xml_string(_mjcf_text())
    if timestep_ms is not None:
        if not timestep_ms > 0:
            raise ValueError(f"timestep_ms={timestep_ms} must be > 0 ms")
        model.opt.timestep = timestep_ms * 1e-3
    return model


def simulate_mujoco(q0, qd0, torques, dt_ms: float = DT_MS, model=None) -> tuple[np.ndarray, np.ndarray]:
    """Integrate the MuJoCo model with torque control, each torque sample (n, 2) N m held for dt_ms.

    dt_ms must be a whole multiple of the model's timestep. Returns q, qd (n + 1, 2) like ``simulate``."""
    import mujoco
    q0, qd0, torques = _check_sim_inputs(q0, qd0, torques)
    dt_ms = _check_dt(dt_ms)
    model = load_model() if model is None else model
    n_sub = dt_ms * 1e-3 / model.opt.timestep
    if abs(n_sub - round(n_sub)) > 1e-9 or round(n_sub) < 1:
        raise ValueError(f"dt_ms={dt_ms} is not a whole multiple of the model timestep "
                         f"{model.opt.timestep * 1e3} ms")
    data = mujoco.MjData(model)
    data.qpos[:] = q0
    data.qvel[:] = qd0
    mujoco.mj_forward(model, data)
    qs, vs = [q0.copy()], [qd0.copy()]
    for tau in torques:
        data.ctrl[:] = tau
        mujoco.mj_step(model, data, nstep=int(round(n_sub)))
        qs.append(data.qpos.copy())
        vs.append(data.qvel.copy())
    return np.array(qs), np.array(vs)


# ----------------------------------------------------------------------------------- teacher data


@dataclass(frozen=True)
class Teacher:
    """Teacher data of one chapter-3 line: n samples at dt_ms.

    xy (n, 2) planned hand path (m); q (n, 2) joints (rad); qd (n, 2) rad/s and qdd (n, 2) rad/s^2 by
    forward differences after appending two copies of the last joint sample; tau (n, 2) inverse
    dynamics torques (N m)."""

    number: int
    mt_ms: float
    dt_ms: float
    xy: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray

    @property
    def t_ms(self) -> np.ndarray:
        """Sample times (ms)."""
        return np.arange(len(self.q)) * self.dt_ms


def teacher(number: int, mt_ms: float = 500.0, dt_ms: float = DT_MS) -> Teacher:
    """Teacher data for chapter-3 line ``number`` (1-4) with movement time ``mt_ms`` (thesis
    section 3.2.2)."""
    dt_ms = _check_dt(dt_ms)
    return _teacher_of(number, arm_line(number, mt_ms, dt_ms), mt_ms, dt_ms)


def rotated_end(number: int, angle: float) -> np.ndarray:
    """The end (2,) m of chapter-3 line ``number`` rotated by ``angle`` rad about its start (thesis Figure
    3.13: the generalisation targets, +-pi/16)."""
    if number not in ARM_LINES:
        raise ValueError(f"number={number} is out of range; allowed {sorted(ARM_LINES)}")
    a, b = (np.asarray(v, dtype=np.float64) for v in ARM_LINES[number])
    c, s_ = np.cos(angle), np.sin(angle)
    d = b - a
    return a + np.array([c * d[0] - s_ * d[1], s_ * d[0] + c * d[1]])


def teacher_to(number: int, end, mt_ms: float = 500.0, dt_ms: float = DT_MS) -> Teacher:
    """Teacher data of a minimum-jerk line from line ``number``'s start to ``end`` (2,) m (the
    generalisation lines of thesis section 3.2.5.1)."""
    from ..tasks import minimum_jerk

    dt_ms = _check_dt(dt_ms)
    if number not in ARM_LINES:
        raise ValueError(f"number={number} is out of range; allowed {sorted(ARM_LINES)}")
    return _teacher_of(number, minimum_jerk(ARM_LINES[number][0], end, mt_ms, dt_ms), mt_ms, dt_ms)


def _teacher_of(number: int, xy: np.ndarray, mt_ms: float, dt_ms: float) -> Teacher:
    q = inverse_kinematics(xy)
    qq = np.concatenate([q, q[-1:], q[-1:]])
    dt = dt_ms * 1e-3
    vel = np.diff(qq, axis=0) / dt            # n + 1
    acc = np.diff(vel, axis=0) / dt           # n
    qd = vel[:-1]
    tau = inverse_dynamics(q, qd, acc)
    return Teacher(number, float(mt_ms), dt_ms, xy, q, qd, acc, tau)


def torque_ranges(mt_ms_values=(500.0,), dt_ms: float = DT_MS) -> dict[str, tuple[float, float]]:
    """Min and max (N m) of tau1 and tau2 over the teacher torques of all four lines and the given
    movement times, to compare with ``AUTHOR_TORQUE_RANGE``."""
    taus = np.concatenate([teacher(n, mt, dt_ms).tau for mt in mt_ms_values for n in ARM_LINES])
    return {"tau1": (float(taus[:, 0].min()), float(taus[:, 0].max())),
            "tau2": (float(taus[:, 1].min()), float(taus[:, 1].max()))}


def replay_teacher(tch: Teacher, engine: str = "analytic") -> np.ndarray:
    """Re-simulate the teacher torques from rest at the first joint sample; returns the (n, 2) hand path
    (m) at the sample times (state before torque k is applied, like ``tch.xy[k]``).

    engine: "analytic" (RK4) or "mujoco"."""
    q0, qd0 = tch.q[0], np.zeros(2)
    if engine == "analytic":
        q, _ = simulate(q0, qd0, tch.tau, tch.dt_ms)
    elif engine == "mujoco":
        q, _ = simulate_mujoco(q0, qd0, tch.tau, tch.dt_ms)
    else:
        raise ValueError(f"engine={engine!r} is not allowed; choose 'analytic' or 'mujoco'")
    return forward_kinematics(q[:-1])


def workspace(n: int = 61) -> np.ndarray:
    """Hand positions (n*n, 2) in m over a grid of the joint ranges (thesis Figure 3.3)."""
    if int(n) < 2:
        raise ValueError(f"n={n} must be >= 2")
    t1 = np.linspace(*THETA1_RANGE, int(n))
    t2 = np.linspace(*THETA2_RANGE, int(n))
    g = np.stack(np.meshgrid(t1, t2, indexing="ij"), axis=-1).reshape(-1, 2)
    return forward_kinematics(g)


# ----------------------------------------------------------------------------------- closed loop


class TorquePlant(Plant):
    """The arm driven by torques in a closed loop (thesis section 3.2; the author's IJCNN2017
    2DofArm_simulation_testing_learned_readouts-*.ipynb test loop): state
    (q1, q2, q1', q2') in rad and rad/s; each step's (2,) torque (N m) is held for one step of
    ``dt_ms`` and integrated by ``substeps`` RK4 steps (as :func:`simulate`). The step-0 command
    never drives the arm (the author's test loop integrates from k = 1), so ``step(0, .)`` returns
    the initial state."""

    def __init__(self, q0, qd0=(0.0, 0.0), dt_ms: float = DT_MS, substeps: int = 8):
        self.q0, self.qd0 = _pair("q0", q0), _pair("qd0", qd0)
        if self.q0.shape != (2,) or self.qd0.shape != (2,):
            raise ValueError(f"q0 and qd0 must be (2,), got {self.q0.shape} and {self.qd0.shape}")
        self.dt_ms = _check_dt(dt_ms)
        if isinstance(substeps, bool) or int(substeps) != substeps or int(substeps) < 1:
            raise ValueError(f"substeps={substeps!r} is out of range; allowed integers in [1, inf)")
        self.h = self.dt_ms * 1e-3 / int(substeps)
        self.substeps = int(substeps)

    def kernel_form(self) -> dict:
        """The plant as the native kernel's C++ torque loop takes it (lsmarm.backends.native): the start state,
        the RK4 steps and their length (s), and the arm's constants L1, L2, LC1, LC2, M1, M2, I1, I2."""
        return {"plant": "planar2dof_torque", "q0": self.q0, "qd0": self.qd0, "substeps": self.substeps,
                "h": self.h, "arm": np.array([L1, L2, LC1, LC2, M1, M2, I1, I2])}

    def reset(self) -> np.ndarray:
        self.q, self.qd = self.q0.copy(), self.qd0.copy()
        return np.concatenate([self.q, self.qd])

    def step(self, k: int, command) -> np.ndarray:
        if k > 0:
            tau = np.asarray(command, dtype=np.float64)
            for _ in range(self.substeps):
                self.q, self.qd = _rk4_step(self.q, self.qd, tau, self.h)
        return np.concatenate([self.q, self.qd])


class ReachInputMap(InputMap):
    """Chapter 3's inputs at step k (thesis sections 3.2.2-3.2.3; the author's IJCNN2017 test notebooks),
    in the order of :func:`lsmarm.encoding.arm2dof_code`'s groups: the target ``targets[k]`` (x_dest,
    y_dest; the last row repeats past the end), the joints as the author's list ``teta[k - delay]`` holds
    them (silent, NaN, for k < delay): for a delay d > 0 the arm after step k - d's torque acted (his list
    starts with the start pose and gains the state after every step, step 0 leaving the arm still), for
    d = 0 the state before step k's torque acts (his extra first entry); and the fed-back previous torque
    (0 at k = 0: the task's start)."""

    def __init__(self, targets, delay_steps: int):
        self.targets = np.asarray(targets, dtype=np.float64)
        if self.targets.ndim != 2 or self.targets.shape[1] != 2 or self.targets.shape[0] < 1:
            raise ValueError(f"targets must be shaped (steps >= 1, 2), got {self.targets.shape}")
        if isinstance(delay_steps, bool) or int(delay_steps) != delay_steps or int(delay_steps) < 0:
            raise ValueError(f"delay_steps={delay_steps!r} is out of range; allowed integers in [0, inf)")
        self.delay = int(delay_steps)

    def kernel_form(self) -> dict:
        """The input map as the native kernel's C++ torque loop takes it: the targets and the delay (steps)."""
        return {"inputs": "reach", "targets": self.targets, "delay": self.delay}

    def reset(self, state) -> None:
        self.history = [np.asarray(state, dtype=np.float64)[:2].copy()]

    def values(self, k: int, state, feedback) -> np.ndarray:
        if len(self.history) < k + 1:  # the state before step k's torque acts, once per step
            self.history.append(np.asarray(state, dtype=np.float64)[:2].copy())
        xy = self.targets[min(k, self.targets.shape[0] - 1)]
        # history[j]: the state before step j's torque acts, i.e. after step j - 1's
        theta = self.history[k - self.delay + (self.delay > 0)] if k >= self.delay else np.full(2, np.nan)
        return np.concatenate([xy, theta, np.asarray(feedback, dtype=np.float64)])


# ----------------------------------------------------------------------------------- training


def reach_training_values(tch: Teacher, delay_steps: int) -> np.ndarray:
    """The (T + 1, 6) values chapter 3's six input groups encode in a teacher-forced trial of ``tch`` (T samples;
    the author's IJCNN2017 training notebook ``2DofArm_simulation-Main.ipynb``, ``generates_input_spikes_lsm``):
    the destination every step, the joints silent (NaN) for ``delay_steps`` and then theta(k - delay), the
    teacher torque tau(k) of the step (``input_spikes_tau[k] = tau_lsm[k]``), and one silent step at the end."""
    if isinstance(delay_steps, bool) or int(delay_steps) != delay_steps or int(delay_steps) < 0:
        raise ValueError(f"delay_steps={delay_steps!r} is out of range; allowed integers in [0, inf)")
    d = int(delay_steps)
    T = len(tch.q)
    vals = np.full((T + 1, 6), np.nan)
    vals[:T, 0:2] = tch.xy[-1]
    k = np.arange(T)
    late = k >= d
    vals[np.flatnonzero(late), 2:4] = tch.q[k[late] - d]
    vals[:T, 4:6] = tch.tau
    return vals


class ReachTraining:
    """Chapter 3's teacher-forced training trials of one readout for both torques (thesis section 3.2.5; the
    author's IJCNN2017 notebooks): trial k is line ``order[k % L]``; ``inputs(rng)`` gives its input indices
    (:func:`reach_training_values` on ``code``) with the index noise randint(-1, 2) on ``noisy_groups``;
    ``rows(filtered)`` its rows X = every state + N(0, x_noise), y = the next step's torque + N(0, y_noise),
    drawn from the trial's generator: the author's ``2DofArm_simulation_linear_regression.ipynb`` appends a 0 to
    each trial's T torques and shifts the concatenation of all trials by one row (``y[1:] + [0]``), so row k of a
    trial is tau(k + 1), row T - 1 the appended 0 and the silent step's row T the next trial's tau(0) (here the
    line's own tau(0): the author's trials of a line follow each other; he has the next line's at 3 of 80
    rows and 0 at the last). The training loop calls inputs then rows
    once per trial, in order; anything else is refused. ``line_inputs(n, rng)`` draws one trial's inputs of line
    ``n`` without advancing the cycle (for open-loop tests on the training inputs)."""

    def __init__(self, teachers: dict, code, delay_steps: int, noisy_groups, x_noise: float, y_noise: float):
        from ..encoding import arm2dof_index_noise

        self._noise = arm2dof_index_noise
        self.order = list(teachers)
        self.teachers = teachers
        self.code = code
        self.groups = tuple(int(g) for g in noisy_groups)
        self.clean = {n: code.indices(reach_training_values(t, delay_steps)) for n, t in teachers.items()}
        self.x_noise, self.y_noise = float(x_noise), float(y_noise)
        self.trial = 0
        self.pending = None

    def inputs(self, rng: np.random.Generator) -> np.ndarray:
        if self.pending is not None:
            raise RuntimeError("ReachTraining.inputs called twice without rows: the training loop changed")
        n = self.order[self.trial % len(self.order)]
        self.trial += 1
        self.pending = (n, rng)
        return self.line_inputs(n, rng)

    def targets(self, n) -> np.ndarray:
        """The (T + 1, 2) torques (N m) the readout is trained to give at each step of line ``n`` (without the
        noise): the next step's torque."""
        tau = self.teachers[n].tau
        return np.vstack([tau[1:], np.zeros((1, tau.shape[1])), tau[:1]])

    def line_inputs(self, n, rng: np.random.Generator) -> np.ndarray:
        """One trial's input indices of line ``n`` with the training index noise drawn from ``rng``."""
        return self._noise(self.clean[n], self.code, self.groups, rng)

    def rows(self, filtered: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.pending is None:
            raise RuntimeError("ReachTraining.rows called before inputs: the training loop changed")
        n, rng = self.pending
        self.pending = None
        y = self.targets(n)
        if filtered.shape[0] != y.shape[0]:
            raise RuntimeError(f"chapter-3 line {n}: {filtered.shape[0]} states for {y.shape[0]} targets")
        X = filtered + rng.normal(0.0, self.x_noise, filtered.shape)
        return X, y + rng.normal(0.0, self.y_noise, y.shape)
