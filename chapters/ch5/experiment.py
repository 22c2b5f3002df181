"""Chapter 5 experiment: teacher, liquids, training, parallel and serial tests (thesis section 5.2).

Written on :mod:`lsmarm.experiment`:

- training conditions ``train-<shape>-L<k>`` (one trial each): ``train_trials`` teacher-forced trials
  of liquid k with input-index noise, Ridge(alpha) on the next-joint targets (thesis section 5.2.3;
  the author's IJCNN2016 code); the readout and its fit are stored.
- test conditions ``<shape>-parallel`` / ``<shape>-serial`` (``test_trials`` each): closed-loop trials of
  ``steps`` steps from the first teacher sample; the commanded joints and the pen tip (forward
  kinematics) are stored.

:func:`analyse` turns the stored trials into the chapter's costs (DTW, Z max-delta, Welch's t-test).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lsmarm.backends import ClosedLoopTask
from lsmarm.encoding import baxter_code, baxter_index_noise, normalisation, normalise
from lsmarm.experiment import Condition, Ensemble, Experiment, Readout, RunResult, TeacherForcing
from lsmarm.liquid import bee_liquid, maass_liquid
from lsmarm.metrics import dtw_many, welch
from lsmarm.readout import RidgeAccumulator, baxter_training_rows
from lsmarm.runner import spawn_generators
from lsmarm.tasks import shape_path

from .config import COVERAGE_MM, LIQUID_SEEDS, SERIAL_LIQUID, Ch5Config

MODES = ("parallel", "serial")


# --------------------------------------------------------------------------------------------------
# preparation


@dataclass
class ShapeSetup:
    """What every trial of one shape reads: teacher joints (T, 4) rad, the normalisation's bias and
    span (4,) rad, the shape's XY reference (n, 2) m, the liquids, and (for the author's readouts)
    their stored weights."""

    shape: str
    teacher: np.ndarray
    bias: np.ndarray
    span: np.ndarray
    reference: np.ndarray
    specs: list
    author_readouts: list | None = None


def teacher_joints(shape: str, n: int = 1000, orientation: str = "start") -> np.ndarray:
    """Our teacher: the shape's tip path through our Baxter IK, first ``n`` samples (rad)."""
    from lsmarm.robots.baxter import shape_joints

    return np.asarray(shape_joints(shape, orientation), dtype=np.float64)[:n]


def prepare(config: Ch5Config, author_data: str | Path | None = None) -> dict[str, ShapeSetup]:
    """Teacher, normalisation and liquids of every shape of ``config``."""
    out = {}
    for shape in config.shapes:
        if config.readouts == "author":
            from lsmarm.thesis_data import load_shape

            art = load_shape(shape, author_data)
            teacher = art.joints[: config.train_steps]
            bias, span = art.bias, art.range_
            seeds = [s[:5] for s in art.seeds]
            author = art.readouts
        else:
            if config.teacher == "vrep":
                from lsmarm.thesis_data import load_shape

                teacher = load_shape(shape, author_data).joints[: config.train_steps]
            else:
                teacher = teacher_joints(shape, config.train_steps, config.ik)
            bias, span = normalisation(teacher)
            seeds = LIQUID_SEEDS[shape]
            author = None
        if config.liquids == "thesis":
            specs = [bee_liquid(s) for s in seeds[: config.n_liquids]]
        else:
            gens = spawn_generators([config.seed, sum(map(ord, shape))], config.n_liquids)
            specs = [maass_liquid(rng=g) for g in gens]
        out[shape] = ShapeSetup(shape, teacher, np.asarray(bias), np.asarray(span), shape_path(shape), specs, author)
    return out


def _noisy_inputs(clean: np.ndarray, code, rng: np.random.Generator) -> np.ndarray:
    return baxter_index_noise(clean, code, rng)


def _rows(setup: ShapeSetup, filtered: np.ndarray) -> tuple:
    return baxter_training_rows(filtered, setup.teacher, setup.bias, setup.span, overwrite=True)


class Ch5Experiment(Experiment):
    """Chapter 5 on the experiment layer (see the module docstring)."""

    prefix = "ch5"
    seed_key = "ch5"
    desc = "ch5"
    modes = MODES
    test_batch_size = 10  # 600 trials of about 50 ms: one stored batch (and manifest write) per trial cost 12 s

    def prepare(self) -> None:
        self.shapes = prepare(self.config, self.author_data)
        self.code = baxter_code()

    def store_name(self) -> str:
        return experiment_name(self.config)

    def training_conditions(self) -> list[Condition]:
        return [Condition("train", shape=s, liquid=k) for s in self.config.shapes for k in range(self.config.n_liquids)]

    def training(self, condition: Condition) -> TeacherForcing:
        cfg = self.config
        setup = self.shapes[condition.shape]
        clean = self.code.indices(normalise(setup.teacher, setup.bias, setup.span))
        return TeacherForcing(
            specs=[setup.specs[condition.liquid]], code=self.code, trials=cfg.train_trials,
            inputs=functools.partial(_noisy_inputs, clean, self.code), rows=functools.partial(_rows, setup),
            estimator=functools.partial(RidgeAccumulator, cfg.alpha), noise_sigma=cfg.noise_sigma,
            backend=cfg.backend)

    def given_readouts(self) -> dict:
        if self.config.readouts != "author":
            return {}
        return {c: Readout(*self.shapes[c.shape].author_readouts[c.liquid]) for c in self.training_conditions()}

    def test_conditions(self) -> list[Condition]:
        return [Condition(shape=s, mode=m) for s in self.config.shapes for m in self.modes]

    def test_trials(self, condition: Condition) -> int:
        return test_trials(self.config)

    def ensemble(self, condition: Condition, trial: int, seed: int) -> Ensemble:
        cfg = self.config
        setup = self.shapes[condition.shape]
        ros = [self.readouts[Condition("train", shape=condition.shape, liquid=k)].pair() for k in range(len(setup.specs))]
        L = len(setup.specs)
        if condition.mode == "parallel":
            specs, outs = list(setup.specs), ros
        else:
            k = SERIAL_LIQUID[trial % len(SERIAL_LIQUID)] % L
            specs, outs = [setup.specs[k]] * L, [ros[k]] * L
        task = ClosedLoopTask(code=self.code, readouts=outs, bias=setup.bias, range_=setup.span,
                              start=setup.teacher[0], steps=cfg.steps, mode=condition.mode)
        return Ensemble(specs, task, noise_sigma=cfg.noise_sigma, backend=cfg.backend)

    def record(self, condition: Condition, trial: int, result) -> dict:
        from lsmarm.robots.baxter import pen_tip

        return {"command": result.command, "tip": pen_tip(result.command)}


def run(config: Ch5Config, out: str | Path = "results", workers: int | None = None, progress: bool = True,
        author_data: str | Path | None = None) -> RunResult:
    """Run (or resume) the chapter."""
    return Ch5Experiment(config, author_data).run(out, workers, progress)


def experiment_name(config: Ch5Config) -> str:
    """The result folder's name of a configuration (readable parts plus a hash of the whole)."""
    return config.folder_name(f"ch5-{'-'.join(config.shapes)}-{config.backend}-{config.liquids}-{config.readouts}")


# --------------------------------------------------------------------------------------------------
# analysis


def start_tip(setup: ShapeSetup) -> np.ndarray:
    """World position (m) of the pen tip at the teacher's first sample."""
    from lsmarm.robots.baxter import pen_tip

    return np.asarray(pen_tip(setup.teacher[0]), dtype=np.float64)


def test_trials(config: Ch5Config) -> int:
    """Trials per shape and mode: the large run (its first ``test_trials`` are the thesis-sized sample)."""
    return max(config.test_trials, config.large_trials)


def coverage(tip_xy: np.ndarray, reference: np.ndarray, tol_mm: float = COVERAGE_MM) -> float:
    """The fraction of the shape's points the pen passes within ``tol_mm`` of (XY, m)."""
    from scipy.spatial import cKDTree

    d, _ = cKDTree(tip_xy).query(reference)
    return float(np.mean(d <= tol_mm / 1000.0))


def moving_path(tip_xy: np.ndarray, min_step_mm: float = 1.0) -> np.ndarray:
    """The pen's path with its stationary samples dropped: a sample is kept when it lies at least
    ``min_step_mm`` from the last one kept (the first always is). The DTW of the shape against it is
    the cost of the path drawn, without the hold after the drawing (or a stuck phase), where every
    one of hundreds of samples at rest adds its distance to the shape's last point."""
    import math

    xs, ys = tip_xy[:, 0].tolist(), tip_xy[:, 1].tolist()
    keep = [0]
    lx, ly = xs[0], ys[0]
    step = min_step_mm / 1000.0
    for k in range(1, len(xs)):
        if math.hypot(xs[k] - lx, ys[k] - ly) >= step:
            keep.append(k)
            lx, ly = xs[k], ys[k]
    return tip_xy[keep]


def analyse(result: RunResult) -> dict[str, dict]:
    """Per shape and mode, over every stored trial (the large run; ``n`` = the thesis-sized sample):
    the tips translated by the shape's offset, raw DTW (m), the path cost (DTW against the pen's path
    without its stationary samples, :func:`moving_path`, m), Z max-delta, maximum and minimum (mm),
    coverage; the thesis-sized
    sample's normalised DTW and Welch test."""
    cfg = result.config
    n = cfg.test_trials
    out = {}
    for shape, setup in result.experiment.shapes.items():
        tips = {m: result.stack("tip", shape=shape, mode=m) for m in MODES}
        offset = setup.reference[0] - tips["parallel"][0, 0, :2]
        z0 = start_tip(setup)[2]
        ref = setup.reference
        raw = {m: dtw_many(ref, [t[:, :2] + offset for t in tips[m]]) for m in MODES}
        draw = {m: dtw_many(ref, [moving_path(t[:, :2]) + offset for t in tips[m]]) for m in MODES}
        top = max(raw[m][:n].max() for m in MODES)
        zdelta = {m: 1000.0 * np.abs(tips[m][:, :, 2] - z0).max(axis=1) for m in MODES}
        out[shape] = {
            "n": n, "N": int(tips["parallel"].shape[0]), "tips": {m: tips[m][:n] for m in MODES},
            "tips_all": tips, "offset": offset, "z0": z0,
            "raw_all": raw, "raw": {m: raw[m][:n] for m in MODES}, "draw_all": draw,
            "norm": {m: raw[m][:n] / top for m in MODES},
            "z_max_delta_mm_all": zdelta, "z_max_delta_mm": {m: zdelta[m][:n] for m in MODES},
            "z_max_mm_all": {m: 1000.0 * tips[m][:, :, 2].max(axis=1) for m in MODES},
            "z_min_mm_all": {m: 1000.0 * tips[m][:, :, 2].min(axis=1) for m in MODES},
            "coverage_all": {m: np.array([coverage(t[:, :2] + offset, ref) for t in tips[m]]) for m in MODES},
            "welch": welch(raw["parallel"][:n], raw["serial"][:n]),
        }
    return out


def extra_outputs(result: RunResult, analysis: dict, folder: str | Path, author_data: str | Path | None = None) -> dict:
    """MuJoCo replay of every test trial (DTW by replayed tip beside FK), our teacher against the
    author's V-REP joints, and the best parallel square as a Baxter playback CSV."""
    from lsmarm.robots import baxter

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    sections = []
    lines = ["| shape | mode | raw DTW mean, FK tip (m) | raw DTW mean, MuJoCo replay (m) | "
             "replay tip error max / RMS (mm) |", "|---|---|---|---|---|"]
    replay_dtw = {}
    for shape, a in analysis.items():
        setup = result.experiment.shapes[shape]
        for m in MODES:
            cmds = list(result.stack("command", shape=shape, mode=m)[: a["n"]])
            reps = [baxter.replay(c) for c in cmds]
            costs = dtw_many(setup.reference, [r.tip[:, :2] + a["offset"] for r in reps])
            err = np.concatenate([r.tip_error for r in reps])
            replay_dtw[(shape, m)] = costs
            lines.append(f"| {shape} | {m} | {a['raw'][m].mean():.2f} | {costs.mean():.2f} | "
                         f"{1000 * err.max():.2f} / {1000 * np.sqrt(np.mean(err ** 2)):.2f} |")
    sections.append(("MuJoCo replay", "\n".join(lines)))
    cfg = result.config
    if cfg.readouts == "ours" and cfg.teacher == "ik":
        try:
            vlines = ["| shape | joint | max |ours - V-REP| (rad) | RMS (rad) |", "|---|---|---|---|"]
            for shape in analysis:
                c = baxter.compare_with_vrep(shape, author_data, orientation=cfg.ik)
                for j, name in enumerate(c["joints"]):
                    vlines.append(f"| {shape} | {name} | {c['max_abs_rad'][j]:.4f} | {c['rms_rad'][j]:.4f} |")
            sections.append((f"Our teacher (IK, pen orientation '{cfg.ik}') against the author's V-REP joints "
                             "(one-sample lag aligned)", "\n".join(vlines)))
        except FileNotFoundError as e:
            sections.append(("Teacher against V-REP", f"not compared: {e}"))
    if "square" in analysis:
        best = int(np.argmin(analysis["square"]["raw"]["parallel"]))
        cmd = result.stack("command", shape="square", mode="parallel")[best]
        csv = folder / "baxter_square_parallel_playback.csv"
        baxter.write_playback_csv(csv, cmd)
        sections.append(("Real robot", f"The best parallel square (trial {best}) as a Baxter SDK "
                         f"joint_position_file_playback.py file: `{csv}`."))
    return {"sections": sections, "replay_dtw": replay_dtw}
