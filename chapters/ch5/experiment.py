"""Chapter 5 experiment: teacher, liquids, training, parallel and serial tests, costs.

Every step is a trial of :mod:`lsmarm.runner` (a pure function of configuration and seed) stored
in one :class:`lsmarm.results.ResultStore`, so an interrupted run resumes:

- condition ``train-<shape>-L<k>`` (1 trial): ``train_trials`` teacher-forced trials of liquid k,
  input index noise, Ridge(alpha) on the next-joint targets (FACTS section 3); stores the readout
  and its training fit.
- conditions ``<shape>-parallel`` / ``<shape>-serial`` (``test_trials`` each): closed-loop trials of
  ``steps`` steps from the first teacher sample; stores the commanded joints and the pen tip (FK).

:func:`analyse` turns the stored trials into the chapter's costs (DTW of FACTS section 6, Z
max-delta, Welch's t-test).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lsmarm import backends
from lsmarm.backends import ClosedLoopTask, TrialSetup
from lsmarm.encoding import baxter_code, baxter_index_noise, normalisation, normalise
from lsmarm.liquid import bee_liquid, maass_liquid
from lsmarm.metrics import dtw, welch
from lsmarm.readout import RidgeAccumulator, baxter_training_rows
from lsmarm.results import ResultStore
from lsmarm.runner import run_trials
from lsmarm.tasks import shape_path

from .config import LIQUID_SEEDS, SERIAL_LIQUID, Ch5Config

MODES = ("parallel", "serial")


def _child_seeds(seed: int, n: int) -> list[int]:
    return [int(s.generate_state(1, dtype=np.uint32)[0]) for s in np.random.SeedSequence(seed).spawn(n)]


# --------------------------------------------------------------------------------------------------
# preparation


@dataclass
class ShapeSetup:
    """What every trial of one shape reads: teacher joints (T, 4) rad, bias / range (4,), the shape's
    XY reference (n, 2) m, the liquids, and (for the author's readouts) their stored weights."""

    shape: str
    teacher: np.ndarray
    bias: np.ndarray
    range_: np.ndarray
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
            bias, rng_ = art.bias, art.range_
            seeds = [s[:5] for s in art.seeds]
            author = art.readouts
        else:
            if config.teacher == "vrep":
                from lsmarm.thesis_data import load_shape

                teacher = load_shape(shape, author_data).joints[: config.train_steps]
            else:
                teacher = teacher_joints(shape, config.train_steps, config.ik)
            bias, rng_ = normalisation(teacher)
            seeds = LIQUID_SEEDS[shape]
            author = None
        if config.liquids == "thesis":
            specs = [bee_liquid(s) for s in seeds[: config.n_liquids]]
        else:
            gen = np.random.SeedSequence([config.seed, sum(map(ord, shape))]).spawn(config.n_liquids)
            specs = [maass_liquid(rng=np.random.default_rng(g)) for g in gen]
        out[shape] = ShapeSetup(shape, teacher, np.asarray(bias), np.asarray(rng_), shape_path(shape), specs, author)
    return out


# --------------------------------------------------------------------------------------------------
# trials (top-level functions: they run in worker processes)


def train_trial(context: dict, condition: dict, trial: int, seed: int) -> dict:
    """Teacher-force one liquid ``train_trials`` times and fit its Ridge readout."""
    cfg: Ch5Config = context["config"]
    setup: ShapeSetup = context["shapes"][condition["shape"]]
    spec = setup.specs[condition["liquid"]]
    code = baxter_code()
    sim = backends.get(cfg.backend)(spec, code, threads=1)
    clean = code.indices(normalise(setup.teacher, setup.bias, setup.range_))
    acc = RidgeAccumulator(cfg.alpha)
    for s in _child_seeds(seed, cfg.train_trials):
        net_seed, noise_seed = _child_seeds(s, 2)
        active = baxter_index_noise(clean, code, np.random.default_rng(noise_seed))
        sim.reset(TrialSetup(seed=net_seed, noise_sigma=cfg.noise_sigma))
        res = sim.run(active, filtered=True)
        acc.partial_fit(*baxter_training_rows(res.filtered, setup.teacher, setup.bias, setup.range_))
    readout, fit = acc.readout()
    return {"coef": readout.coef_, "intercept": readout.intercept_, "r2": fit["r2"], "rmse": fit["rmse"],
            "n_rows": np.int64(fit["n_rows"])}


def closed_loop_trial(context: dict, condition: dict, trial: int, seed: int) -> dict:
    """One parallel or serial test trial; returns commanded joints and the pen tip (FK)."""
    from lsmarm.robots.baxter import pen_tip

    cfg: Ch5Config = context["config"]
    shape, mode = condition["shape"], condition["mode"]
    setup: ShapeSetup = context["shapes"][shape]
    readouts = context["readouts"][shape]
    L = len(setup.specs)
    if mode == "parallel":
        specs, outs = list(setup.specs), list(readouts)
    else:
        k = SERIAL_LIQUID[trial % len(SERIAL_LIQUID)] % L
        specs, outs = [setup.specs[k]] * L, [readouts[k]] * L
    task = ClosedLoopTask(code=baxter_code(), readouts=outs, bias=setup.bias, range_=setup.range_,
                          start=setup.teacher[0], steps=cfg.steps, mode=mode)
    setups = [TrialSetup(seed=s, noise_sigma=cfg.noise_sigma) for s in _child_seeds(seed, L)]
    res = backends.get(cfg.backend).closed_loop(specs, task, setups, threads=1)
    return {"command": res.command, "tip": pen_tip(res.command)}


# --------------------------------------------------------------------------------------------------
# the whole experiment


def experiment_name(config: Ch5Config) -> str:
    """The result folder's name for a configuration: readable parts plus a hash of the whole
    configuration (and the numerics version), so a changed parameter gets its own folder and the
    same one resumes."""
    from lsmarm.results import experiment_name as named

    shapes = "-".join(config.shapes)
    return named(f"ch5-{shapes}-{config.backend}-{config.liquids}-{config.readouts}", config.to_dict())


def run(config: Ch5Config, out: str | Path = "results", workers: int | None = None, progress: bool = True,
        author_data: str | Path | None = None) -> dict[str, Any]:
    """Run (or resume) the chapter; return {config, store, shapes, readouts, fits, tests, seconds}."""
    t0 = time.perf_counter()
    shapes = prepare(config, author_data)
    store = ResultStore(out, experiment_name(config), config.to_dict())
    context = {"config": config, "shapes": shapes}
    fits: dict = {}
    if config.readouts == "ours":
        conds = {f"train-{s}-L{k}": {"shape": s, "liquid": k} for s in config.shapes for k in range(config.n_liquids)}
        trained = run_trials(train_trial, store, context, conds, 1, workers=workers, batch_size=1,
                             progress=progress, root_seed=config.seed, desc="ch5 training", seed_key="ch5")
        readouts = {s: [(trained[f"train-{s}-L{k}"][0]["coef"], trained[f"train-{s}-L{k}"][0]["intercept"])
                        for k in range(config.n_liquids)] for s in config.shapes}
        fits = {s: [trained[f"train-{s}-L{k}"][0] for k in range(config.n_liquids)] for s in config.shapes}
    else:
        readouts = {s: shapes[s].author_readouts for s in config.shapes}
    context["readouts"] = readouts
    conds = {f"{s}-{m}": {"shape": s, "mode": m} for s in config.shapes for m in MODES}
    tests = run_trials(closed_loop_trial, store, context, conds, config.test_trials, workers=workers, batch_size=1,
                       progress=progress, root_seed=config.seed, desc="ch5 tests", seed_key="ch5")
    seconds = time.perf_counter() - t0
    store.note(wall_seconds=round(seconds, 2), workers=workers)
    return {"config": config, "store": store, "shapes": shapes, "readouts": readouts, "fits": fits,
            "tests": tests, "seconds": seconds}


# --------------------------------------------------------------------------------------------------
# analysis


def start_tip(setup: ShapeSetup) -> np.ndarray:
    """World position (m) of the pen tip at the teacher's first sample."""
    from lsmarm.robots.baxter import pen_tip

    return np.asarray(pen_tip(setup.teacher[0]), dtype=np.float64)


def analyse(result: dict) -> dict[str, dict]:
    """Per shape: tips (translated), raw and normalised DTW, Z max-deltas (mm) per mode, Welch test."""
    out = {}
    for shape, setup in result["shapes"].items():
        tips = {m: np.stack([r["tip"] for r in result["tests"][f"{shape}-{m}"].values()]) for m in MODES}
        offset = setup.reference[0] - tips["parallel"][0, 0, :2]
        z0 = start_tip(setup)[2]
        raw = {m: np.array([dtw(setup.reference, t[:, :2] + offset) for t in tips[m]]) for m in MODES}
        top = max(raw[m].max() for m in MODES)
        zdelta = {m: 1000.0 * np.abs(tips[m][:, :, 2] - z0).max(axis=1) for m in MODES}
        out[shape] = {
            "tips": tips, "offset": offset, "z0": z0, "raw": raw,
            "norm": {m: raw[m] / top for m in MODES}, "z_max_delta_mm": zdelta,
            "welch": welch(raw["parallel"], raw["serial"]),
        }
    return out


def extra_outputs(result: dict, analysis: dict, folder: str | Path, author_data: str | Path | None = None) -> dict:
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
        setup = result["shapes"][shape]
        for m in MODES:
            cmds = [r["command"] for r in result["tests"][f"{shape}-{m}"].values()]
            reps = [baxter.replay(c) for c in cmds]
            costs = np.array([dtw(setup.reference, r.tip[:, :2] + a["offset"]) for r in reps])
            err = np.concatenate([r.tip_error for r in reps])
            replay_dtw[(shape, m)] = costs
            lines.append(f"| {shape} | {m} | {a['raw'][m].mean():.2f} | {costs.mean():.2f} | "
                         f"{1000 * err.max():.2f} / {1000 * np.sqrt(np.mean(err ** 2)):.2f} |")
    sections.append(("MuJoCo replay", "\n".join(lines)))
    cfg = result["config"]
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
        cmd = list(result["tests"]["square-parallel"].values())[best]["command"]
        csv = folder / "baxter_square_parallel_playback.csv"
        baxter.write_playback_csv(csv, cmd)
        sections.append(("Real robot", f"The best parallel square (trial {best}) as a Baxter SDK "
                         f"joint_position_file_playback.py file: `{csv}`."))
    return {"sections": sections, "replay_dtw": replay_dtw}
