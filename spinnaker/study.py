"""The portability study (``make spinnaker``) and the export of the square controller (``make export``).

For the chapter-5 square with its five liquids, ``test_trials`` (20) parallel closed-loop trials of:

(a) native float kernel, ``bee`` semantics, readouts trained on it (the thesis);
(b) native float kernel, ``spinnaker`` semantics (sPyNNaker's tick in float64), readouts retrained on it;
(c) the emulator (fixed point, chip arithmetic) with (b)'s readouts;
(d) the emulator with readouts retrained on emulator spikes.

(a) -> (b) measures the semantics (Euler vs exponential, the threshold delay, the clamp, ...), (b) -> (c)
the quantisation alone, (d) what retraining on the chip recovers. Reported: raw DTW (m) mean, 95 %
interval, Welch tests between rows, the drawn squares, the largest membrane error of (c) against (b)
over a teacher-forced trial with identical inputs, noise and constants, and the emulator's counters.
The goal: (c) within 10 % of (b) in mean DTW.

Training and tests are chapter 5's (:mod:`chapters.ch5.experiment`: teacher, training rows, Ridge,
seeds), stored per row in a :class:`lsmarm.results.ResultStore` under ``--out`` (resumable).

Command line: ``python -m spinnaker.study [--quick] [--out results] [--figures figures/spinnaker]``
and ``python -m spinnaker.study export [--out ...] [--folder figures/spinnaker/export]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

ROWS = {
    "a": {"backend": "native", "semantics": "bee", "train": True,
          "label": "(a) native float, bee semantics (thesis)"},
    "b": {"backend": "native", "semantics": "spinnaker", "train": True,
          "label": "(b) native float, spinnaker semantics, retrained"},
    "c": {"backend": "spinnaker", "semantics": "spinnaker", "train": False, "readouts_of": "b",
          "label": "(c) emulator, (b)'s readouts"},
    "d": {"backend": "spinnaker", "semantics": "spinnaker", "train": True,
          "label": "(d) emulator, retrained on emulator spikes"},
}
GOAL = 0.10


def _config(row: str, quick: bool, seed: int):
    from chapters.ch5.config import Ch5Config

    r = ROWS[row]
    return Ch5Config(shapes=("square",), train_trials=10 if quick else 100, test_trials=4 if quick else 20,
                     steps=2000, backend=r["backend"], seed=seed)


def _shapes(cfg, semantics: str):
    from chapters.ch5.experiment import prepare

    shapes = prepare(cfg)
    return {k: dataclasses.replace(v, specs=[s.replace(semantics=semantics) for s in v.specs])
            for k, v in shapes.items()}


def study_trial(context: dict, condition: dict, trial: int, seed: int) -> dict:
    """One parallel closed-loop trial of the square (chapter 5's seeds); adds the emulator counters."""
    from chapters.ch5.experiment import _child_seeds
    from lsmarm import backends
    from lsmarm.backends import ClosedLoopTask, TrialSetup
    from lsmarm.encoding import baxter_code
    from lsmarm.robots.baxter import pen_tip

    cfg = context["config"]
    setup = context["shapes"]["square"]
    task = ClosedLoopTask(code=baxter_code(), readouts=list(context["readouts"]), bias=setup.bias,
                          range_=setup.range_, start=setup.teacher[0], steps=cfg.steps, mode="parallel")
    setups = [TrialSetup(seed=s, noise_sigma=cfg.noise_sigma) for s in _child_seeds(seed, len(setup.specs))]
    res = backends.get(cfg.backend).closed_loop(setup.specs, task, setups, threads=1)
    out = {"command": res.command, "tip": pen_tip(res.command)}
    counters = getattr(res, "counters", None)
    if counters is not None:
        for k in ("saturations", "wraps", "spikes"):
            out[k] = np.stack([c[k] for c in counters])
    return out


def _store(out: Path, row: str, quick: bool, cfg):
    """The result store of one row (its folder name carries a hash of the configuration)."""
    from lsmarm.results import ResultStore, experiment_name

    config = {**cfg.to_dict(), "row": row}
    return ResultStore(out, experiment_name(f"spinnaker-study-{row}{'-quick' if quick else ''}", config), config)


def _train(row: str, quick: bool, seed: int, out: Path, workers, progress: bool):
    from chapters.ch5.experiment import train_trial
    from lsmarm.runner import run_trials

    cfg = _config(row, quick, seed)
    shapes = _shapes(cfg, ROWS[row]["semantics"])
    store = _store(out, row, quick, cfg)
    conds = {f"train-square-L{k}": {"shape": "square", "liquid": k} for k in range(cfg.n_liquids)}
    tr = run_trials(train_trial, store, {"config": cfg, "shapes": shapes}, conds, 1, workers=workers, batch_size=1,
                    progress=progress, root_seed=seed, desc=f"study ({row}) training")
    ros = [(tr[f"train-square-L{k}"][0]["coef"], tr[f"train-square-L{k}"][0]["intercept"]) for k in range(cfg.n_liquids)]
    fits = [tr[f"train-square-L{k}"][0] for k in range(cfg.n_liquids)]
    return cfg, shapes, store, ros, fits


def run(quick: bool = False, seed: int = 0, out: str | Path = "results", workers: int | None = None,
        progress: bool = True) -> dict:
    """Train and test rows (a)-(d); return {row: {dtw, tips, counters, fits}, shapes, membrane, seconds}."""
    from lsmarm.metrics import dtw
    from lsmarm.robots.baxter import pen_tip
    from lsmarm.runner import run_trials

    out = Path(out)
    t0 = time.perf_counter()
    trained = {}
    rows = {}
    for row in ("a", "b", "c", "d"):
        r = ROWS[row]
        if r["train"]:
            cfg, shapes, store, ros, fits = _train(row, quick, seed, out, workers, progress)
            trained[row] = (ros, fits)
        else:
            cfg = _config(row, quick, seed)
            shapes = _shapes(cfg, r["semantics"])
            store = _store(out, row, quick, cfg)
            ros, fits = trained[r["readouts_of"]]
        ctx = {"config": cfg, "shapes": shapes, "readouts": ros}
        tests = run_trials(study_trial, store, ctx, {"square-parallel": {"shape": "square", "mode": "parallel"}},
                           cfg.test_trials, workers=workers, batch_size=1, progress=progress, root_seed=seed,
                           desc=f"study ({row}) tests")["square-parallel"]
        setup = shapes["square"]
        offset = setup.reference[0] - np.asarray(pen_tip(setup.teacher[0]))[:2]
        tips = np.stack([tests[t]["tip"] for t in sorted(tests)])
        costs = np.array([dtw(setup.reference, tip[:, :2] + offset) for tip in tips])
        counters = None
        if "spikes" in tests[0]:
            counters = {k: np.stack([tests[t][k] for t in sorted(tests)]).sum(0) for k in ("saturations", "wraps", "spikes")}
        rows[row] = {"dtw": costs, "tips": tips, "offset": offset, "counters": counters,
                     "r2": [np.asarray(f["r2"]).tolist() for f in fits], "readouts": ros}
    mem = membrane_error(shapes["square"], trained["b"][0], seed)
    return {"rows": rows, "shapes": shapes, "membrane": mem, "quick": quick, "seconds": time.perf_counter() - t0}


def membrane_error(setup, readouts, seed: int = 0, steps: int = 1000) -> dict:
    """Largest |v_c - v_b| (mV) of liquid 0 over one teacher-forced trial with identical inputs, supplied
    noise and constants: (b) the float ``spinnaker`` semantics, (c) the emulator. Also the tick of the
    first spike-raster difference and the error before it."""
    from lsmarm import backends
    from lsmarm.backends import TrialSetup
    from lsmarm.encoding import baxter_code, normalise
    from lsmarm.liquid import trial_constants

    spec = setup.specs[0].replace(semantics="spinnaker")
    code = baxter_code()
    act = code.indices(normalise(setup.teacher[:steps], setup.bias, setup.range_))
    rng = np.random.default_rng([seed, 77])
    st = TrialSetup(seed=seed, noise=rng.normal(0.0, 1.0, (act.shape[0], spec.n)),
                    constants=trial_constants(spec, np.random.default_rng(seed)))
    nb = backends.get("native")(spec, code, semantics="spinnaker")
    nb.reset(st)
    rb = nb.run(act, record_v=True)
    eb = backends.get("spinnaker")(spec, code)
    eb.reset(st)
    rc = eb.run(act, record_v=True)
    err = np.abs(rb.v - rc.v).max(axis=1)
    diff = (rb.spikes != rc.spikes).any(axis=1)
    first = int(np.argmax(diff)) if diff.any() else None
    return {"max_abs_mV": float(err.max()), "first_spike_difference_tick": first,
            "max_abs_mV_before_first_difference": float(err[:first].max()) if first else float(err.max()),
            "error_first_ticks_mV": err[:10].tolist(), "spike_agreement": float((rb.spikes == rc.spikes).mean()),
            "rate_b_Hz": float(rb.spikes.mean() / (spec.params.dt / 1000)),
            "rate_c_Hz": float(rc.spikes.mean() / (spec.params.dt / 1000)), "counters": eb.counters()}


def analyse(result: dict) -> dict:
    """Summaries (mean, 95 % interval), Welch tests between rows and the 10 % goal for (c) vs (b)."""
    from lsmarm.metrics import summarise, welch

    rows = result["rows"]
    summ = {r: dataclasses.asdict(summarise(v["dtw"])) for r, v in rows.items()}
    tests = {}
    for a, b in (("a", "b"), ("b", "c"), ("c", "d"), ("b", "d"), ("a", "d")):
        w = welch(rows[a]["dtw"], rows[b]["dtw"])
        tests[f"{a}-{b}"] = dataclasses.asdict(w)
    mb, mc = summ["b"]["mean"], summ["c"]["mean"]
    rel = (mc - mb) / mb
    return {"summary": summ, "welch": tests, "goal": {"c_vs_b_relative": rel, "within_10_percent": bool(abs(rel) <= GOAL)}}


def write_report(result: dict, folder: str | Path) -> tuple[Path, Path]:
    """report.md, report.json and squares.png (and .pdf) into ``folder``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lsmarm.plotting import save_figure

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    an = analyse(result)
    rows = result["rows"]
    ref = result["shapes"]["square"].reference
    fig, axs = plt.subplots(1, 4, figsize=(16, 4.4), sharex=True, sharey=True)
    for ax, (r, v) in zip(axs, rows.items()):
        for tip in v["tips"]:
            xy = tip[:, :2] + v["offset"]
            ax.plot(xy[:, 0], xy[:, 1], lw=0.6, alpha=0.6)
        ax.plot(ref[:, 0], ref[:, 1], "k--", lw=1.2, label="reference")
        s = an["summary"][r]
        ax.set_title(f"{ROWS[r]['label']}\nDTW {s['mean']:.1f} m [{s['ci_low']:.1f}, {s['ci_high']:.1f}]", fontsize=8)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
    axs[0].set_ylabel("y (m)")
    fig.tight_layout()
    save_figure(fig, folder, "squares", dpi=120)
    js = {"analysis": an, "membrane_error_c_vs_b": result["membrane"],
          "dtw": {r: v["dtw"].tolist() for r, v in rows.items()},
          "counters": {r: (None if v["counters"] is None else {k: np.asarray(x).tolist() for k, x in v["counters"].items()})
                       for r, v in rows.items()},
          "training_r2": {r: v["r2"] for r, v in rows.items()}, "quick": result["quick"],
          "seconds": result["seconds"]}
    jpath = folder / "report.json"
    jpath.write_text(json.dumps(js, indent=1, default=lambda o: np.asarray(o).tolist()) + "\n")
    from .description import BEE_DIFFERENCES

    L = ["# SpiNNaker portability study: the chapter-5 square, five liquids, parallel mode", ""]
    if result["quick"]:
        L += ["**Quick run** (reduced training and trial counts): not the study's numbers.", ""]
    n = len(next(iter(rows.values()))["dtw"])
    L += [f"{n} closed-loop trials of 2000 steps per row; raw DTW in metres (FACTS section 6).", "",
          "| row | mean DTW (m) | 95 % interval | median |", "|---|---|---|---|"]
    for r in rows:
        s = an["summary"][r]
        L.append(f"| {ROWS[r]['label']} | {s['mean']:.2f} | [{s['ci_low']:.2f}, {s['ci_high']:.2f}] | {s['median']:.2f} |")
    L += ["", "Welch tests (t, p):", ""]
    for k, w in an["welch"].items():
        L.append(f"- {k}: t = {w['t']:.2f}, p = {w['p']:.3g}")
    g = an["goal"]
    L += ["", f"**Goal** (c) within 10 % of (b) in mean DTW: (c) - (b) = {100 * g['c_vs_b_relative']:+.1f} % -> "
          f"{'met' if g['within_10_percent'] else 'NOT met'}.", ""]
    m = result["membrane"]
    L += ["## Membrane error of (c) against (b)", "",
          f"One teacher-forced trial of liquid 0 with identical inputs, noise and constants: largest |dv| before "
          f"the first spike difference (tick {m['first_spike_difference_tick']}) {m['max_abs_mV_before_first_difference']:.4f} mV; "
          f"over the whole trial {m['max_abs_mV']:.2f} mV (after the rasters diverge a spike in one and not the "
          f"other differs by a reset); spike agreement {100 * m['spike_agreement']:.2f} %; rates (b) {m['rate_b_Hz']:.1f} Hz, "
          f"(c) {m['rate_c_Hz']:.1f} Hz.", ""]
    L += ["## Emulator counters (summed over trials and liquids, per core)", ""]
    for r, v in rows.items():
        if v["counters"] is not None:
            L.append(f"- {ROWS[r]['label']}: saturations {np.asarray(v['counters']['saturations']).sum(0).tolist()}, "
                     f"wraps {np.asarray(v['counters']['wraps']).sum(0).tolist()}, spikes {np.asarray(v['counters']['spikes']).sum(0).tolist()}")
    L += ["", "![squares](squares.png)", "", "## Bee -> SpiNNaker differences", ""]
    L += [f"- {s}" for s in BEE_DIFFERENCES]
    mpath = folder / "report.md"
    mpath.write_text("\n".join(L) + "\n")
    return mpath, jpath


def export_controller(folder: str | Path = "figures/spinnaker/export", out: str | Path = "results", quick: bool = False,
                      seed: int = 0, workers=None, progress: bool = True) -> Path:
    """``make export``: the square controller with readouts trained on emulator spikes (row d) as a
    description (manifest + arrays + quantisation report) and a PyNN script with one recorded trial."""
    from chapters.ch5.experiment import _child_seeds
    from lsmarm.backends import ClosedLoopTask, TrialSetup
    from lsmarm.encoding import baxter_code

    from .emulator import SpinnakerBackend
    from .export import export
    from .pynn_export import write_pynn_script

    cfg, shapes, store, ros, fits = _train("d", quick, seed, Path(out), workers, progress)
    setup = shapes["square"]
    code = baxter_code()
    task = ClosedLoopTask(code=code, readouts=ros, bias=setup.bias, range_=setup.range_, start=setup.teacher[0],
                          steps=cfg.steps, mode="parallel")
    seeds = _child_seeds(seed, len(setup.specs))
    res = SpinnakerBackend.closed_loop(setup.specs, task, [TrialSetup(seed=s, noise_sigma=cfg.noise_sigma) for s in seeds],
                                       record_inputs=True)
    from lsmarm.liquid import trial_constants

    consts = [trial_constants(s, np.random.default_rng(x)) for s, x in zip(setup.specs, seeds)]
    folder = Path(folder)
    desc = export(setup.specs, code, ros, setup.bias, setup.range_, folder, constants=consts, start=setup.teacher[0],
                  mode="parallel", noise_sigma=cfg.noise_sigma,
                  meta={"controller": "chapter-5 square, parallel, readouts trained on emulator spikes",
                        "trial_seeds": seeds})
    write_pynn_script(desc, folder, [res.inputs[:, k] for k in range(len(setup.specs))], steps=cfg.steps)
    np.save(folder / "recorded_command.npy", res.command)
    return folder


def main(argv=None) -> int:
    """Command line (see the module docstring)."""
    ap = argparse.ArgumentParser(prog="python -m spinnaker.study", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", nargs="?", default="study", choices=("study", "export"))
    ap.add_argument("--quick", action="store_true", help="10 training trials, 4 tests per row (a smoke run)")
    ap.add_argument("--out", default="results", help="result stores (default results/)")
    ap.add_argument("--figures", default="figures/spinnaker", help="report folder (default figures/spinnaker)")
    ap.add_argument("--folder", default=None, help="export folder (default <figures>/export)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    try:
        if a.what == "export":
            f = export_controller(a.folder or Path(a.figures) / "export", a.out, a.quick, a.seed, a.workers, not a.quiet)
            print(f"description, report and PyNN script in {f}/")
            return 0
        result = run(a.quick, a.seed, a.out, a.workers, not a.quiet)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    md, js = write_report(result, a.figures)
    an = analyse(result)
    for r, s in an["summary"].items():
        print(f"{ROWS[r]['label']:50s} DTW {s['mean']:7.2f} m [{s['ci_low']:.2f}, {s['ci_high']:.2f}]")
    print(f"(c) vs (b): {100 * an['goal']['c_vs_b_relative']:+.1f} %; report {md}; {result['seconds']:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
