"""The sweep's outputs: which characteristics predict a low DTW cost (rank correlations, fitted models with
held-out error), figures of cost against each parameter, the best reservoirs beside the author's liquids,
and the wall time with its projection on N workers (``figures/sweep/report.md`` and ``.json``)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from chapters import reporting as R
from chapters.ch5.config import GOOD_DTW_M
from lsmarm.experiment import Outputs, RunResult

from .config import DEMO, PARAMETERS, SWEEP, UNITS, SweepConfig
from .experiment import AUTHOR, TIP_EVERY, mean_costs

PRESETS = {"sweep": SWEEP, "demo": DEMO}
PROJECT_WORKERS = (2, 8, 32, 128, 512)
FOLDS = 5


def folder(config: SweepConfig, preset: str, base: str | None = None) -> Path:
    """figures/sweep (figures/sweep/demo for the demo), with a sub-folder named after any other change."""
    out = Path(base or ("figures/sweep/demo" if preset == "demo" else "figures/sweep"))
    variant = config.variant(PRESETS[preset])
    return out / variant if variant and base is None else out


def _features(res) -> list[float]:
    """A reservoir's characteristics as model inputs: neurons and liquids as they are, the log-uniform
    draws as logarithms, noise as it is."""
    return [float(res.neurons), math.log(res.lam), math.log(res.c_scale), math.log(res.w_scale), float(res.noise),
            float(res.liquids)]


def table(result: RunResult) -> list[dict]:
    """One entry per drawn reservoir (and the author's): its parameters, mean / median raw DTW (m, over its
    test trials and shapes) and the fraction of good trials (chapter 5's thresholds)."""
    exp = result.parts["sweep"].experiment
    costs = mean_costs(result.parts["sweep"])
    rows = []
    for r, per in costs.items():
        res = exp.reservoirs[r]
        allc = np.concatenate([per[s] for s in sorted(per)])
        good = np.concatenate([per[s] < GOOD_DTW_M[s] for s in sorted(per)])
        rows.append({"reservoir": r, **res.params(), "mean_dtw": float(np.mean([per[s].mean() for s in per])),
                     "median_dtw": float(np.median(allc)), "good": float(good.mean()), "trials": int(allc.size)})
    return rows


def fit_models(entries: list[dict], seed: int = 0, trees: int = 300) -> dict:
    """Held-out (``FOLDS``-fold cross-validated) prediction of log mean DTW from the characteristics: the
    training folds' mean (baseline), a linear model with squared terms (ridge, standardised), and a random
    forest; per model the held-out MAE and RMSE of log cost, R^2 and Spearman rho of predicted against
    actual. Also the forest's feature importances and the linear model's coefficients fitted on all."""
    from scipy import stats
    from sklearn.ensemble import RandomForestRegressor
    from sklearn.linear_model import Ridge
    from sklearn.model_selection import KFold
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import PolynomialFeatures, StandardScaler

    X = np.array([e["x"] for e in entries], dtype=np.float64)
    y = np.log(np.array([e["mean_dtw"] for e in entries], dtype=np.float64))
    n = len(y)
    if n < 2 * FOLDS:
        return {"n": n, "note": f"fewer than {2 * FOLDS} reservoirs: no held-out fit"}
    models = {
        "baseline (training mean)": None,
        "linear with squares (ridge)": lambda: make_pipeline(StandardScaler(), PolynomialFeatures(2, include_bias=False),
                                                              StandardScaler(), Ridge(alpha=1.0)),
        "random forest": lambda: RandomForestRegressor(n_estimators=trees, min_samples_leaf=2, random_state=seed, n_jobs=1),
    }
    out = {"n": n, "folds": FOLDS, "target": "log(mean raw DTW / m)", "models": {}}
    folds = list(KFold(FOLDS, shuffle=True, random_state=seed).split(X))
    for name, make in models.items():
        pred = np.empty(n)
        for tr, te in folds:
            if make is None:
                pred[te] = y[tr].mean()
            else:
                pred[te] = make().fit(X[tr], y[tr]).predict(X[te])
        err = pred - y
        ss = float(((y - y.mean()) ** 2).sum())
        rho = stats.spearmanr(pred, y).statistic if make is not None else float("nan")
        out["models"][name] = {"mae": float(np.abs(err).mean()), "rmse": float(np.sqrt((err ** 2).mean())),
                               "r2": 1.0 - float((err ** 2).sum()) / ss if ss > 0 else float("nan"),
                               "spearman": float(rho), "predicted": pred.tolist()}
    forest = models["random forest"]().fit(X, y)
    out["importances"] = dict(zip(PARAMETERS, map(float, forest.feature_importances_)))
    lin = make_pipeline(StandardScaler(), Ridge(alpha=1.0)).fit(X, y)
    out["linear_coefficients_per_sd"] = dict(zip(PARAMETERS, map(float, lin[-1].coef_)))
    out["actual"] = y.tolist()
    return out


def correlations(entries: list[dict]) -> dict:
    """Spearman rank correlation of each characteristic with the mean raw DTW (rho, p, n)."""
    from scipy import stats

    y = np.array([e["mean_dtw"] for e in entries])
    out = {}
    for p in PARAMETERS:
        x = np.array([e[p] for e in entries], dtype=np.float64)
        if len(y) < 3 or np.ptp(x) == 0:
            out[p] = {"rho": float("nan"), "p": float("nan"), "n": len(y)}
            continue
        r = stats.spearmanr(x, y)
        out[p] = {"rho": float(r.statistic), "p": float(r.pvalue), "n": len(y)}
    return out


def _compute_seconds(store) -> tuple[float, int]:
    """(core-seconds, trials) the store's runs spent computing trials, summed over every invocation that ran
    some (the runner notes each call's trials, workers and seconds in the manifest)."""
    m = json.loads(store.manifest_path.read_text())
    core, trials = 0.0, 0
    for n in m.get("runs", []):
        if n.get("trials_run") and n.get("seconds") is not None:
            core += float(n["seconds"]) * int(n.get("workers") or 1)
            trials += int(n["trials_run"])
    return core, trials


def timing(result: RunResult) -> dict:
    """This invocation's wall time of each part; the core-seconds the stores' runs spent computing the trials
    (so a resumed run still reports them) per reservoir; and the projected time of the full sweep
    (``SWEEP.reservoirs`` at this run's counts) on N workers, assuming the trials spread evenly (the owner's
    storing is inside the measured time)."""
    sec = dict(result.extras.get("seconds", {}))
    n_res = len(result.parts["sweep"].experiment.reservoirs)  # the drawn ones and the author's
    core, trials = _compute_seconds(result.parts["sweep"].store)
    out = {"seconds": sec, "workers": int(result.extras.get("workers") or 1), "reservoirs_run": n_res,
           "trials_ran_now": bool(result.extras.get("ran")), "compute_core_seconds": {"sweep": core},
           "trials_computed": {"sweep": trials}}
    confirm = 0.0
    if "confirm" in result.parts:
        confirm, ct = _compute_seconds(result.parts["confirm"].store)
        out["compute_core_seconds"]["confirm"] = confirm
        out["trials_computed"]["confirm"] = ct
    if core > 0:
        cps = core / n_res
        full = SWEEP.reservoirs + 1
        out["core_seconds_per_reservoir"] = cps
        out["projected_seconds"] = {str(k): (full * cps + confirm) / k for k in PROJECT_WORKERS}
        out["projected_for"] = f"{SWEEP.reservoirs} reservoirs (+ the author's) at this run's trial counts"
    return out


def _scatter(entries, author, folder: Path) -> list[Path]:
    import matplotlib.pyplot as plt

    from lsmarm.plotting import save_figure

    fig, axes = plt.subplots(2, 3, figsize=(12, 7), sharey=True)
    y = np.array([e["mean_dtw"] for e in entries])
    for ax, p in zip(axes.flat, PARAMETERS):
        x = np.array([e[p] for e in entries], dtype=np.float64)
        ax.scatter(x, y, s=10, alpha=0.6, label="random reservoirs")
        if author is not None:
            ax.scatter([author[p]], [author["mean_dtw"]], marker="*", s=160, color="C3", label="author's liquids")
        ax.set_yscale("log")
        if p in ("lam", "c_scale", "w_scale"):
            from matplotlib.ticker import LogLocator, NullFormatter, ScalarFormatter

            ax.set_xscale("log")
            ax.xaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 3.0, 5.0)))
            ax.xaxis.set_major_formatter(ScalarFormatter())
            ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(f"{p} ({UNITS[p]})")
    for ax in axes[:, 0]:
        ax.set_ylabel("mean raw DTW (m)")
    axes.flat[0].legend(fontsize=8)
    fig.suptitle("Chapter-5 square: cost against each drawn characteristic")
    return save_figure(fig, folder, "sweep_cost_vs_parameters")


def _heldout(models: dict, folder: Path) -> list[Path]:
    import matplotlib.pyplot as plt

    from lsmarm.plotting import save_figure

    y = np.exp(np.array(models["actual"]))
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5), sharey=True)
    for ax, name in zip(axes, ("linear with squares (ridge)", "random forest")):
        m = models["models"][name]
        ax.scatter(np.exp(np.array(m["predicted"])), y, s=10, alpha=0.6)
        lo, hi = y.min() * 0.8, y.max() * 1.2
        ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("held-out prediction of mean raw DTW (m)")
        ax.set_title(f"{name}: R^2 {m['r2']:.2f}, MAE {m['mae']:.2f} (log)")
    axes[0].set_ylabel("measured mean raw DTW (m)")
    return save_figure(fig, folder, "sweep_model_heldout")


def _best(result: RunResult, chosen: list, folder: Path) -> list[Path]:
    import matplotlib.pyplot as plt

    from lsmarm.plotting import save_figure

    part = result.parts.get("confirm") or result.parts["sweep"]
    exp = part.experiment
    shape = exp.config.shapes[0]
    setup = exp.setups[shape]
    show = [r for r in chosen[:3]] + [AUTHOR]
    fig, axes = plt.subplots(1, len(show), figsize=(3.6 * len(show), 3.6), squeeze=False)
    for ax, r in zip(axes[0], show):
        hits = [c for c in part.tests if c.shape == shape and str(c.tag("confirm", c.tag("r"))) == str(r)]
        recs = part.tests[hits[0]]
        ax.plot(*setup.reference.T, "k-", lw=2, label="reference")
        for t in sorted(recs)[:5]:
            tip = recs[t]["tip"].astype(np.float64)
            ax.plot(tip[:, 0] + setup.offset[0], tip[:, 1] + setup.offset[1], lw=0.8, alpha=0.8)
        costs = np.array([float(recs[t]["dtw"]) for t in sorted(recs)])
        ax.set_title(f"{'author' if r == AUTHOR else f'reservoir {r}'}: mean {costs.mean():.1f} m", fontsize=9)
        ax.set_xlabel("x (m)")
        ax.set_aspect("equal", adjustable="datalim")
    axes[0][0].set_ylabel("y (m)")
    fig.suptitle(f"The best reservoirs and the author's liquids on fresh trials ({shape}, first 5 trials, tip every "
                 f"{TIP_EVERY} steps)", fontsize=10)
    return save_figure(fig, folder, "sweep_best_vs_author")


def outputs(result: RunResult, folder: Path, figures: bool = True) -> Outputs:
    """Analyse the sweep, write the figures (unless ``figures`` is False) and the report."""
    from lsmarm.bench import machine

    cfg = result.config
    entries = table(result)
    drawn = [e for e in entries if e["reservoir"] != AUTHOR]
    author = next((e for e in entries if e["reservoir"] == AUTHOR), None)
    exp = result.parts["sweep"].experiment
    for e in drawn:
        e["x"] = _features(exp.reservoirs[e["reservoir"]])
    corr = correlations(drawn)
    models = fit_models(drawn, cfg.seed)
    tim = timing(result)
    rows = []
    bonferroni = 0.05 / len(PARAMETERS)
    for p, c in corr.items():
        holds = None if math.isnan(c["p"]) else bool(c["p"] < bonferroni)
        rows.append(R.claim_row(f"{p} ({UNITS[p]}) predicts the cost", "section 8.3: the liquid's parameters matter",
                                c["rho"], holds, f"Spearman rho of {p} against each reservoir's mean raw DTW over "
                                f"{c['n']} reservoirs; holds when p < 0.05/{len(PARAMETERS)} (p = {c['p']:.2g})"))
    if "models" in models:
        base = models["models"]["baseline (training mean)"]
        for name in ("linear with squares (ridge)", "random forest"):
            m = models["models"][name]
            rows.append(R.claim_row(f"{name} predicts held-out cost", "section 8.3", m["r2"], bool(m["mae"] < base["mae"] and m["r2"] > 0),
                                    f"{FOLDS}-fold held-out R^2 of log mean DTW (MAE {m['mae']:.3f} against the baseline's "
                                    f"{base['mae']:.3f}); holds when R^2 > 0 and MAE below the baseline's"))
    chosen, confirm = [], {}
    if "confirm" in result.parts:
        confirm = mean_costs(result.parts["confirm"])
        chosen = [r for r in result.parts["confirm"].experiment.chosen]
        a = np.concatenate([confirm[AUTHOR][s] for s in sorted(confirm[AUTHOR])])
        for r in chosen:
            b = np.concatenate([confirm[r][s] for s in sorted(confirm[r])])
            c = R.compare(b, a, seed=cfg.seed)
            holds = bool(c.diff < 0 and c.p_welch < 0.05 and c.p_rank < 0.05)
            rows.append(R.claim_row(f"reservoir {r} draws with a lower cost than the author's liquids",
                                    "(the best found against the author's)", c.diff, holds,
                                    f"fresh trials ({c.n_a} each): difference of mean raw DTW {c.diff:+.1f} m "
                                    f"[{c.diff_low:+.1f}, {c.diff_high:+.1f}]; Welch p = {c.p_welch:.2g}, Mann-Whitney "
                                    f"p = {c.p_rank:.2g}; holds when lower with both p < 0.05",
                                    unit="m", reservoir=str(r), mean=float(b.mean()), author_mean=float(a.mean())))
    files = []
    if figures and len(drawn) >= 2:
        files += _scatter(drawn, author, folder)
        if "models" in models:
            files += _heldout(models, folder)
        if chosen:
            files += _best(result, chosen, folder)
    m = machine()
    header = {"reservoirs": f"{len(drawn)} drawn (seed {cfg.seed}) + the author's", "shapes": ", ".join(cfg.shapes),
              "trials": f"{cfg.train_trials} training trials per liquid, {cfg.test_trials} test trials per reservoir, "
                        f"{cfg.steps} steps; the best {cfg.confirm_top} again on {cfg.confirm_trials} fresh trials",
              "ranges": ", ".join(f"{p} [{getattr(cfg, p + '_min'):g}, {getattr(cfg, p + '_max'):g}]" for p in PARAMETERS),
              "machine": f"{m['cpu']}, {m['cores']} cores, ISA {m['isa']}, load average "
                         f"{', '.join(f'{x:.1f}' for x in (m['load_average'] or []))}",
              "wall time": ", ".join(f"{k} {v:.0f} s" for k, v in tim["seconds"].items()) + f" on {tim['workers']} workers"
                           + ("" if tim["trials_ran_now"] else " (resumed: no trial ran now)") + "; computing the "
                           "trials took " + ", ".join(f"{k} {v:.0f} core-s" for k, v in tim["compute_core_seconds"].items())
                           + " (the runner's notes, summed over the runs that computed them)"}
    sections = [("Reservoirs ranked by mean cost", _ranked(entries, confirm))]
    if "projected_seconds" in tim:
        sections.append(("Projected wall time", f"{tim['core_seconds_per_reservoir']:.1f} core-seconds per reservoir "
                         f"measured here (the sweep's trials); the full sweep ({tim['projected_for']}): " + ", ".join(
                             f"{k} workers {_duration(v)}" for k, v in tim["projected_seconds"].items()) +
                         ". Assumes the trials spread evenly over the workers and the per-trial cost measured under this "
                         "run's load; the owner stores every batch (one manifest write each), which a larger cluster "
                         "does not speed up."))
    if "models" in models:
        sections.append(("Models", "\n".join(f"- {k}: held-out MAE {v['mae']:.3f}, RMSE {v['rmse']:.3f} (log cost), "
                                             f"R^2 {v['r2']:.3f}" for k, v in models["models"].items()) +
                         "\n- random-forest importances: " + ", ".join(f"{k} {v:.2f}" for k, v in models["importances"].items()) +
                         "\n- linear coefficients per SD (log cost): " + ", ".join(
                             f"{k} {v:+.2f}" for k, v in models["linear_coefficients_per_sd"].items())))
    md, js = R.write_report(folder, "Section 8.3's future work: random reservoirs on the chapter-5 square", header, rows,
                            sections)
    data = json.loads(js.read_text())
    data.update(R._clean({"reservoirs": [{k: v for k, v in e.items() if k != "x"} for e in entries],
                          "correlations": corr, "models": {k: v for k, v in models.items()}, "timing": tim,
                          "confirmation": {str(r): {s: v.tolist() for s, v in per.items()} for r, per in confirm.items()},
                          "machine": m}))
    js.write_text(json.dumps(data, indent=1) + "\n")
    res = Outputs(files=files + [md, js], rows=rows)
    res.lines += [f"{len(drawn)} reservoirs; " + ", ".join(f"{p} rho {c['rho']:+.2f}" for p, c in corr.items())]
    if "models" in models:
        res.lines.append("held-out R^2: " + ", ".join(f"{k} {v['r2']:.2f}" for k, v in models["models"].items()))
    if author is not None:
        res.lines.append(f"author's liquids: mean raw DTW {author['mean_dtw']:.1f} m; best drawn: "
                         f"{min(e['mean_dtw'] for e in drawn):.1f} m")
    if "projected_seconds" in tim:
        res.lines.append(f"{tim['core_seconds_per_reservoir']:.1f} core-s per reservoir; full sweep projected " +
                         ", ".join(f"{k} workers {_duration(v)}" for k, v in tim["projected_seconds"].items()))
    res.lines.append(f"report: {md} (and {js.name})")
    return res


def _duration(seconds: float) -> str:
    return f"{seconds / 3600:.1f} h" if seconds >= 3600 else f"{seconds / 60:.1f} min"


def _ranked(entries: list[dict], confirm: dict, most: int = 15) -> str:
    ranked = sorted(entries, key=lambda e: e["mean_dtw"])
    lines = ["| rank | reservoir | " + " | ".join(PARAMETERS) + " | mean raw DTW (m) | good | fresh-trial mean (m) |",
             "|---|---|" + "---|" * len(PARAMETERS) + "---|---|---|"]
    for k, e in enumerate(ranked):
        if k >= most and e["reservoir"] != AUTHOR:
            continue
        fresh = confirm.get(e["reservoir"])
        fm = f"{np.mean([v.mean() for v in fresh.values()]):.1f}" if fresh else ""
        cells = [R._fmt(e[p]) for p in PARAMETERS]
        lines.append(f"| {k + 1} | {e['reservoir']} | " + " | ".join(cells) +
                     f" | {e['mean_dtw']:.1f} | {100 * e['good']:.0f} % | {fm} |")
    return "\n".join(lines)
