"""Chapter 4 experiment: Baxter draws four lines with a liquid as a central pattern generator (thesis
section 4.2; methods and every choice the text leaves open: chapters/ch4/README.md).

Written on :mod:`lsmarm.experiment`:

- ``train-cpg`` (one trial): ``train_trials`` teacher-forced trials of each line, interleaved (trial k draws
  line ``lines[k % 4]``), of chapter 3's liquid without STP and with i_noise and i_offset / 10; inputs: the
  teacher's raw joints (S0, S1, E1, W1) on a 4 x 75 grid spanning the four lines, training noise on every
  group; one readout for the four joints, chapter 3's noisy OLS (ordinary least squares with intercept on
  X + N(0, 0.1) and y + N(0, 0.01)) on the next sample normalised per line (each curve from 0 to 1).
- ``line<n>-cpg`` (``max(test_trials, large_trials)`` trials): the closed loop from the line's start joints,
  fed its own output (a joint-position plant), the output de-normalised by the line's bias and gain; no
  input noise. Stored: the commanded joints and the pen tip by forward kinematics.
- ``train-ch3`` / ``line<n>-ch3`` (with ``config.chapter3``): our chapter-3 Set B reference (thesis
  section 3.2 and Table 3.1: STP, i_noise and i_offset / 10, 200 ms proprioceptive delay, noise only at
  the torques, 20 training trials per line), the torque-driven planar arm, for the comparison of section
  4.3 (error accumulating there, not here). Stored: the torques and the arm's states.

:func:`analyse` turns the stored trials into the chapter's measures (joint errors, lags, tip errors over
time, jerky moments, repeatability).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lsmarm.backends import ClosedLoopTask, InputMap, JointPositionPlant
from lsmarm.encoding import PopulationCode, arm2dof_code, arm2dof_index_noise
from lsmarm.experiment import Condition, Ensemble, Experiment, RunResult, TeacherForcing
from lsmarm.liquid import N_NEURONS, LiquidSpec, brian_era_liquid
from lsmarm.params import BRIAN_ERA_PARAMS, LIFParams
from lsmarm.readout import RidgeAccumulator

from .config import BOUNDS, Ch4Config

DT_MS = 2.0
JOINTS = ("S0", "S1", "E1", "W1")
CH3_TRAIN_TRIALS = 20
"""Chapter 3's training trials per line (thesis section 3.2.5)."""
CH3_DELAY_STEPS = 100
"""Chapter 3's default proprioceptive delay: 200 ms = 100 steps (thesis Table 3.1, Set B)."""
CH3_NOISY_GROUPS = (4, 5)
"""Set B's training input noise: only at the torques (thesis Table 3.1)."""
CH3_RK4_SUBSTEPS = 2
"""RK4 steps per 2 ms step of chapter 3's arm (1 ms each): on the teacher's torques the hand path differs
from 8 substeps' by under 1e-11 m, at a quarter of the cost."""


# --------------------------------------------------------------------------------------------------
# the liquid


def chapter3_liquid(seed: int = 93200, params: LIFParams = BRIAN_ERA_PARAMS, stp: bool = True,
                    delay_rule: str = "truncate") -> LiquidSpec:
    """Chapter 3's liquid, :func:`lsmarm.liquid.brian_era_liquid` (the fast builder, bit for bit the author's
    construction; the refractoriness this chapter's runs used: the one-step hold)."""
    return brian_era_liquid(seed, params, stp=stp, delay_rule=delay_rule)


def scaled_params(scale: float) -> LIFParams:
    """Chapter 3's neuron with i_noise and i_offset multiplied by ``scale`` (section 4.2.2: ten times
    smaller, scale 0.1; Table 3.1's Default/10)."""
    p = BRIAN_ERA_PARAMS
    return p.replace(i_noise=p.i_noise * scale, i_offset=(p.i_offset[0] * scale, p.i_offset[1] * scale))


def chapter4_liquid(config: Ch4Config) -> LiquidSpec:
    """Chapter 3's liquid (structure seed ``liquid_seed``), exact integration, no STP (section 4.2.2)."""
    return chapter3_liquid(config.liquid_seed, scaled_params(config.current_scale), stp=False)


# --------------------------------------------------------------------------------------------------
# the lines and the teacher


@dataclass
class LineSetup:
    """One line: number; xy (T, 2) planned pen path on the table (world m); teacher (T, 4) joints
    (S0, S1, E1, W1) rad by our IK with the pen vertical; tip (T, 3) the teacher's pen tip (world m);
    bias and gain (4,) rad, the de-normalisation (each joint curve (theta - bias)/gain goes from 0 to 1)."""

    number: int
    xy: np.ndarray
    teacher: np.ndarray
    tip: np.ndarray
    bias: np.ndarray
    gain: np.ndarray

    @property
    def length(self) -> float:
        """The line's length (m)."""
        return float(np.linalg.norm(self.xy[-1] - self.xy[0]))


def line_path(number: int, origin, mt_ms: float) -> np.ndarray:
    """Line ``number``'s planned pen path (T, 2) in world m: ``origin`` plus the chapter-3 line / 3
    (minimum jerk, one sample every 2 ms)."""
    from lsmarm.tasks import arm_line

    return np.asarray(origin, dtype=np.float64) + arm_line(number, mt_ms, DT_MS) / 3.0


def line_normalisation(teacher: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint bias and gain (rad) of a (T, 4) joint curve: bias = its start, gain = its value farthest
    from the start minus the start (signed), so ``(theta - bias) / gain`` starts at 0 and reaches 1
    (section 4.2.2: the bias makes every curve start at zero, the gain normalises its maximum to one)."""
    teacher = np.asarray(teacher, dtype=np.float64)
    bias = teacher[0].copy()
    far = np.argmax(np.abs(teacher - bias), axis=0)
    gain = teacher[far, np.arange(teacher.shape[1])] - bias
    if np.any(gain == 0):
        raise ValueError(f"a joint does not move along the line (gain {gain}); its curve cannot be normalised")
    return bias, gain


def place_lines(config: Ch4Config) -> dict[int, LineSetup]:
    """Every line of ``config`` at its absolute place on the table, with its teacher joints: the start
    pose by IK from the shapes' start pose (chapter 5) with the pen vertical and the tip on the table, then
    the path by our IK continuous from it (raises ValueError when a sample is unreachable)."""
    from lsmarm.robots import baxter

    origin = (config.origin_x, config.origin_y)
    out = {}
    for n in config.lines:
        xy = line_path(n, origin, config.movement_ms)
        start, _ = baxter.solve_ik([xy[0, 0], xy[0, 1], baxter.TABLE_Z], baxter.SQUARE_START)
        teacher = baxter.path_to_joints(xy - xy[0], start, "vertical", z=baxter.TABLE_Z)
        bias, gain = line_normalisation(teacher)
        out[n] = LineSetup(n, xy, teacher, baxter.pen_tip(teacher), bias, gain)
    return out


def joint_code(lines: dict[int, LineSetup], per_joint: int = 75, amplitude: float = 105.0) -> PopulationCode:
    """The input code: per joint (S0, S1, E1, W1) ``per_joint`` input neurons on a grid in raw joint space
    from the smallest to the largest value the joint takes on any line, so the four lines start from
    different input patterns; chapter 3's projection (each group onto the excitatory neurons of its own
    slice of 150, Gaussian receptive fields of SD 3, input neuron i centred at i * 149 / per_joint)."""
    allj = np.concatenate([s.teacher for s in lines.values()])
    grids = tuple(np.linspace(allj[:, j].min(), allj[:, j].max(), per_joint) for j in range(allj.shape[1]))
    slice_size = N_NEURONS // len(grids)
    return PopulationCode(grids=grids, slice_size=slice_size, amplitude=float(amplitude), sigma=3.0,
                          center_scale=(slice_size - 1) / per_joint, excitatory_only=True, names=JOINTS)


class RawJoints(InputMap):
    """The input at step k: the fed-back joints themselves (rad), encoded on the raw-joint grid (the start
    joints at k = 0, then the liquid's own previous output)."""

    def values(self, k: int, state: np.ndarray, feedback: np.ndarray) -> np.ndarray:
        return np.asarray(feedback, dtype=np.float64)


def line_task(code: PopulationCode, coef: np.ndarray, intercept: np.ndarray, line: LineSetup,
              loop: str = "kernel") -> ClosedLoopTask:
    """The closed loop of one line: one liquid, from the line's first teacher sample, fed its own previous
    output; the readout's output ``bias + (state . coef + intercept) * gain`` with the line's bias and gain.

    loop "host": the task's bias and range are the line's, the input map :class:`RawJoints` encodes the
    fed-back joints themselves on the raw-joint grid, and a :class:`JointPositionPlant` holds them (the
    generic host path, :func:`lsmarm.backends.hostloop.run_stepwise`). loop "kernel": the same loop with
    the line's bias and gain folded into the readout (``coef * gain``, ``intercept * gain + bias``) and the
    task's bias 0 and range 1, so the default input map encodes the raw fed-back joints too and the
    backend runs the joint-position loop on its own path (the native kernel's C++ loop, ~15x faster); the
    two give the same outputs up to the rounding of the folded weights (tested)."""
    T = line.teacher.shape[0]
    if loop == "host":
        return ClosedLoopTask(code=code, readouts=[(coef, intercept)], bias=line.bias, range_=line.gain,
                              start=line.teacher[0], steps=T - 1, mode="single",
                              plant=JointPositionPlant(line.teacher[0]), input_map=RawJoints())
    if loop != "kernel":
        raise ValueError(f"loop={loop!r} is not allowed; choose 'kernel' or 'host'")
    J = line.bias.shape[0]
    return ClosedLoopTask(code=code, readouts=[(coef * line.gain[:, None], intercept * line.gain + line.bias)],
                          bias=np.zeros(J), range_=np.ones(J), start=line.teacher[0], steps=T - 1, mode="single")


class LineCycle:
    """The inputs and rows of the one readout's training trials: trial k is line ``order[k % L]``.

    ``inputs(rng)`` draws trial k's line input (the teacher's raw joints with chapter 3's index noise,
    randint(-1, 2) on every group) and keeps the trial's generator; ``rows(filtered)`` gives that trial's
    rows: X = the state after each step but the last, y = the next teacher sample normalised by the line's
    bias and gain, both with chapter 3's readout noise (fresh per trial, drawn from the trial's generator).
    The training loop calls inputs then rows once per trial, in order; anything else is refused."""

    def __init__(self, lines: dict[int, LineSetup], code: PopulationCode, input_noise: bool, x_noise: float,
                 y_noise: float):
        self.order = list(lines)
        self.lines = lines
        self.code = code
        self.clean = {n: code.indices(s.teacher) for n, s in lines.items()}
        self.input_noise, self.x_noise, self.y_noise = input_noise, x_noise, y_noise
        self.trial = 0
        self.pending = None

    def inputs(self, rng: np.random.Generator) -> np.ndarray:
        if self.pending is not None:
            raise RuntimeError("LineCycle.inputs called twice without rows: the training loop changed")
        n = self.order[self.trial % len(self.order)]
        self.trial += 1
        self.pending = (n, rng)
        clean = self.clean[n]
        return arm2dof_index_noise(clean, self.code, range(self.code.n_groups), rng) if self.input_noise else clean

    def rows(self, filtered: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.pending is None:
            raise RuntimeError("LineCycle.rows called before inputs: the training loop changed")
        n, rng = self.pending
        self.pending = None
        s = self.lines[n]
        T = s.teacher.shape[0]
        if filtered.shape[0] != T:
            raise RuntimeError(f"line {n}: {filtered.shape[0]} states for a {T}-sample teacher")
        X = filtered[: T - 1] + rng.normal(0.0, self.x_noise, (T - 1, filtered.shape[1]))
        y = (s.teacher[1:] - s.bias) / s.gain
        return X, y + rng.normal(0.0, self.y_noise, y.shape)


# --------------------------------------------------------------------------------------------------
# chapter 3's Set B, the reference of section 4.3's comparison


@dataclass
class Ch3Line:
    """One chapter-3 line: its teacher (lsmarm.robots.planar2dof.Teacher) and its training inputs
    (T + 1, 6) values: the destination every step, the joints silent for the delay then theta(k - delay),
    the teacher torque tau(k - 1) (0 at k = 0), and one silent step at the end."""

    number: int
    teacher: object
    values: np.ndarray

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.teacher.xy[-1] - self.teacher.xy[0]))


def chapter3_lines(config: Ch4Config) -> tuple[dict[int, Ch3Line], PopulationCode]:
    """Chapter 3's lines (section 3.2.2) at the movement time, and its code (torque grids over the four
    lines' teacher torques)."""
    from lsmarm.robots.planar2dof import teacher

    tch = {n: teacher(n, config.movement_ms, DT_MS) for n in config.lines}
    taus = np.concatenate([t.tau for t in tch.values()])
    code = arm2dof_code(taus.min(axis=0), taus.max(axis=0))
    from lsmarm.robots.planar2dof import reach_training_values

    out = {n: Ch3Line(n, t, reach_training_values(t, CH3_DELAY_STEPS)) for n, t in tch.items()}
    return out, code


def chapter3_spec(config: Ch4Config) -> LiquidSpec:
    """Set B's liquid: chapter 3's with STP, i_noise and i_offset / 10 (thesis Table 3.1)."""
    return chapter3_liquid(config.liquid_seed, scaled_params(0.1), stp=True)


# --------------------------------------------------------------------------------------------------
# the experiment


class Ch4Experiment(Experiment):
    """Chapter 4 on the experiment layer (see the module docstring)."""

    prefix = "ch4"
    seed_key = "ch4"
    desc = "ch4"

    def prepare(self) -> None:
        cfg = self.config
        self.lines = place_lines(cfg)
        self.code = joint_code(self.lines, cfg.per_joint, cfg.amplitude)
        self.spec = chapter4_liquid(cfg)
        if cfg.chapter3:
            self.ch3_lines, self.ch3_code = chapter3_lines(cfg)
            self.ch3_spec = chapter3_spec(cfg)

    def store_name(self) -> str:
        return self.config.folder_name(f"ch4-{self.config.backend}")

    def training_conditions(self) -> list[Condition]:
        out = [Condition("train", mode="cpg")]
        if self.config.chapter3:
            out.append(Condition("train", mode="ch3"))
        return out

    def training(self, condition: Condition) -> TeacherForcing:
        cfg = self.config
        est = functools.partial(RidgeAccumulator, 0.0)  # alpha 0: ordinary least squares with intercept
        if condition.mode == "ch3":
            from lsmarm.robots.planar2dof import ReachTraining

            cyc = ReachTraining({n: ln.teacher for n, ln in self.ch3_lines.items()}, self.ch3_code, CH3_DELAY_STEPS,
                                CH3_NOISY_GROUPS, cfg.x_noise, cfg.y_noise)
            return TeacherForcing(specs=[self.ch3_spec], code=self.ch3_code,
                                  trials=CH3_TRAIN_TRIALS * len(self.ch3_lines), inputs=cyc.inputs, rows=cyc.rows,
                                  estimator=est, backend=cfg.backend)
        cyc = LineCycle(self.lines, self.code, cfg.input_noise, cfg.x_noise, cfg.y_noise)
        return TeacherForcing(specs=[self.spec], code=self.code, trials=cfg.train_trials * len(self.lines),
                              inputs=cyc.inputs, rows=cyc.rows, estimator=est, backend=cfg.backend)

    def test_conditions(self) -> list[Condition]:
        out = [Condition(shape=f"line{n}", mode="cpg") for n in self.config.lines]
        if self.config.chapter3:
            out += [Condition(shape=f"line{n}", mode="ch3") for n in self.config.lines]
        return out

    def test_trials(self, condition: Condition) -> int:
        if condition.mode == "ch3":
            return int(self.config.test_trials)
        return max(self.config.test_trials, self.config.large_trials)

    def ensemble(self, condition: Condition, trial: int, seed: int) -> Ensemble:
        n = int(condition.shape[4:])
        if condition.mode == "ch3":
            from lsmarm.robots.planar2dof import ReachInputMap, TorquePlant

            ln = self.ch3_lines[n]
            T = len(ln.teacher.q)
            ro = self.readouts[Condition("train", mode="ch3")].pair()
            task = ClosedLoopTask(code=self.ch3_code, readouts=[ro], bias=np.zeros(2), range_=np.ones(2),
                                  start=np.zeros(2), steps=T, mode="single",
                                  plant=TorquePlant(ln.teacher.q[0], substeps=CH3_RK4_SUBSTEPS),
                                  input_map=ReachInputMap(np.tile(ln.teacher.xy[-1], (T, 1)), CH3_DELAY_STEPS))
            return Ensemble([self.ch3_spec], task, backend=self.config.backend)
        s = self.lines[n]
        coef, icpt = self.readouts[Condition("train", mode="cpg")].pair()
        return Ensemble([self.spec], line_task(self.code, coef, icpt, s, self.config.loop), backend=self.config.backend)

    def record(self, condition: Condition, trial: int, result) -> dict:
        if condition.mode == "ch3":
            return {"command": result.command, "state": result.state}
        from lsmarm.robots import baxter

        return {"command": result.command, "tip": baxter.pen_tip(result.command),
                "drawn": baxter.replay(result.command, model=_scene()).tip}


@functools.lru_cache(maxsize=1)
def _scene():
    """The MuJoCo scene, loaded once per process (a replay reuses it)."""
    from lsmarm.robots import baxter

    return baxter.load_scene()


def run(config: Ch4Config, out: str | Path = "results", workers: int | None = None,
        progress: bool = True) -> RunResult:
    """Run (or resume) the chapter."""
    return Ch4Experiment(config).run(out, workers, progress)


# --------------------------------------------------------------------------------------------------
# analysis


def segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance (...,) from points (..., 2) to the segment a-b (m): how far the pen is from the line."""
    ab = b - a
    t = np.clip(((points - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[..., None] * ab), axis=-1)


def joint_lags(command: np.ndarray, teacher: np.ndarray, gain: np.ndarray, max_steps: int) -> np.ndarray:
    """The lag (steps, per joint) of a (T, 4) joint curve behind its teacher: the shift tau in
    [-max_steps, max_steps] minimising the RMS of ``(command[k] - teacher[k - tau]) / gain`` over the
    samples both cover (positive: the command is late; the shift is at most half the movement)."""
    T, J = teacher.shape
    max_steps = min(int(max_steps), T // 2)
    best = np.zeros(J, dtype=np.int64)
    cost = np.full(J, np.inf)
    for tau in range(-max_steps, max_steps + 1):
        if tau >= 0:
            d = command[tau:] - teacher[: T - tau]
        else:
            d = command[: T + tau] - teacher[-tau:]
        c = np.sqrt(np.mean((d / gain) ** 2, axis=0))
        better = c < cost
        best[better], cost[better] = tau, c[better]
    return best


def jerky_moments(path_xy: np.ndarray, teacher_xy: np.ndarray, a: np.ndarray, b: np.ndarray,
                  factor: float, recover_mm: float, recover_steps: int) -> tuple[int, int]:
    """(jerky moments, recovered) of one trial's commanded pen path (T, 2): a jerky moment is a step, in
    the middle 80 % of the movement, in which the pen moves more than ``factor`` times the teacher's
    largest step (consecutive such steps are one moment); it recovers when within ``recover_steps`` after
    it the pen is back within ``recover_mm`` of the line."""
    step = np.linalg.norm(np.diff(path_xy, axis=0), axis=1)
    limit = factor * np.linalg.norm(np.diff(teacher_xy, axis=0), axis=1).max()
    T = len(path_xy)
    lo, hi = int(0.1 * T), int(0.9 * T)
    dist = segment_distance(path_xy, a, b)
    jerks = recovered = 0
    last = -2
    for k in np.flatnonzero(step > limit):
        start = k > last + 1
        last = k
        if not start or not lo <= k < hi:
            continue
        jerks += 1
        after = dist[k + 1: k + 1 + recover_steps]
        recovered += bool(after.size and 1000.0 * after.min() <= recover_mm)
    return jerks, recovered


def second_half_slope(err: np.ndarray, length: float) -> np.ndarray:
    """The least-squares slope of (..., T) error curves over the second half of the movement, in % of the
    line's length per 100 ms: positive when the error grows (accumulates) after mid-movement."""
    T = err.shape[-1]
    k = np.arange(T // 2, T)
    t = (k - k.mean()) * DT_MS / 100.0
    e = 100.0 * err[..., T // 2:] / length
    return (e - e.mean(axis=-1, keepdims=True)) @ t / (t @ t)


def analyse(result: RunResult) -> dict:
    """Per line (``lines``: {n: dict}) over every stored trial (the large run; the first ``n`` are the
    thesis-sized sample): commands (N, T, 4) rad; the pen drawn by the MuJoCo arm (``tip``) and commanded
    (``fk_tip``, forward kinematics) (N, T, 3) m; per trial: normalised RMS joint errors (N, 4), joint lags
    (N, 4) steps, the error over time (N, T) m (distance from the drawn pen to the teacher's pen at the
    same time, the thesis's "error distance"), its second-half slope, the mean errors over the first and
    last ``end_window_ms`` of generated samples, jerky moments of the commanded path and their recoveries.
    With chapter 3's reference (``ch3``: {n: dict}): its hand error over time and second-half slopes."""
    cfg = result.config
    exp = result.experiment
    B = BOUNDS
    lag_steps = int(round(B["lag_search_ms"] / DT_MS))
    w = max(1, int(round(B["end_window_ms"] / DT_MS)))
    out = {"n": int(cfg.test_trials), "lines": {}, "ch3": {}}
    for ln, s in exp.lines.items():
        cmd = result.stack("command", shape=f"line{ln}", mode="cpg")
        fk = result.stack("tip", shape=f"line{ln}", mode="cpg")
        tip = result.stack("drawn", shape=f"line{ln}", mode="cpg")
        N, T, _ = cmd.shape
        err_j = cmd - s.teacher[None]
        tip_err = np.linalg.norm(tip[:, :, :2] - s.tip[None, :, :2], axis=2)
        fk_err = np.linalg.norm(fk[:, :, :2] - s.tip[None, :, :2], axis=2)
        rec = int(round(B["recover_ms"] / DT_MS))
        jr = np.array([jerky_moments(f[:, :2], s.tip[:, :2], s.xy[0], s.xy[-1], B["jerk_factor"], B["recover_mm"],
                                     rec) for f in fk]).reshape(N, 2)
        jd = np.array([jerky_moments(f[:, :2], s.tip[:, :2], s.xy[0], s.xy[-1], B["jerk_factor"], B["recover_mm"],
                                     rec) for f in tip]).reshape(N, 2)
        out["lines"][ln] = {
            "N": N, "T": T, "length": s.length, "command": cmd, "tip": tip, "fk_tip": fk,
            "rmse_rad": np.sqrt(np.mean(err_j ** 2, axis=1)),
            "nrmse": np.sqrt(np.mean(err_j ** 2, axis=1)) / np.abs(s.gain),
            "lags": np.array([joint_lags(c, s.teacher, s.gain, lag_steps) for c in cmd]),
            "tip_err": tip_err, "fk_err": fk_err,
            "replay_dev": np.linalg.norm(tip - fk, axis=2),
            "slope": second_half_slope(tip_err, s.length),
            "start_err": tip_err[:, 1: 1 + w].mean(axis=1), "end_err": tip_err[:, T - w:].mean(axis=1),
            "fk_slope": second_half_slope(fk_err, s.length),
            "fk_start_err": fk_err[:, 1: 1 + w].mean(axis=1), "fk_end_err": fk_err[:, T - w:].mean(axis=1),
            "jerks": jr[:, 0], "recovered": jr[:, 1], "drawn_jerks": jd[:, 0], "drawn_recovered": jd[:, 1],
            "path_dist": segment_distance(tip[:, :, :2], s.xy[0], s.xy[-1]),
            "fk_path_dist": segment_distance(fk[:, :, :2], s.xy[0], s.xy[-1]),
        }
    if getattr(cfg, "chapter3", False):
        from lsmarm.robots.planar2dof import forward_kinematics

        for ln, c3 in exp.ch3_lines.items():
            states = result.stack("state", shape=f"line{ln}", mode="ch3")
            hand = forward_kinematics(states[:, 1:, :2])  # states[k + 1]: after step k (step 0 leaves the start)
            err = np.linalg.norm(hand - c3.teacher.xy[None], axis=2)
            out["ch3"][ln] = {"hand": hand, "err": err, "length": c3.length, "T": err.shape[1],
                              "slope": second_half_slope(err, c3.length), "xy": c3.teacher.xy}
    return out


def median0(x: np.ndarray) -> np.ndarray:
    """The median along axis 0 (numpy's, without its per-call overhead: the claims take it thousands of
    times)."""
    s = np.sort(x, axis=0)
    k = s.shape[0]
    return s[k // 2] if k % 2 else 0.5 * (s[k // 2 - 1] + s[k // 2])


def mean_lag_ms(a: dict, idx) -> np.ndarray:
    """The median over the trials ``idx`` of each joint's lag (ms)."""
    return median0(a["lags"][idx]) * DT_MS


def export_playback(analysis: dict, folder: str | Path) -> dict[int, tuple[int | None, Path | None]]:
    """The best trial of each line's thesis-sized sample whose joints stay inside the URDF limits as a
    Baxter SDK joint_position_file_playback.py file: {line: (trial, path)}, (None, None) when no trial
    stays inside them (a stale file of an earlier run is removed)."""
    from lsmarm.robots import baxter

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    lo, hi = baxter.LOWER[list(baxter.ACTIVE)], baxter.UPPER[list(baxter.ACTIVE)]
    out = {}
    for ln, a in analysis["lines"].items():
        n = analysis["n"]
        path = folder / f"baxter_line{ln}_playback.csv"
        cost = a["tip_err"][:n].mean(axis=1)
        inside = np.all((a["command"][:n] >= lo) & (a["command"][:n] <= hi), axis=(1, 2))
        if not inside.any():
            path.unlink(missing_ok=True)
            out[ln] = (None, None)
            continue
        best = int(np.flatnonzero(inside)[np.argmin(cost[inside])])
        out[ln] = (best, baxter.write_playback_csv(path, a["command"][best]))
    return out

