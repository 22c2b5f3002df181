"""Chapter 7 report: Tables 7.1-7.4 regenerated beside the thesis's, and the chapter's claims, with
verdicts that can fail (the reporting standard of :mod:`chapters.reporting`; figures/ch7/report.{md,json}).

The thesis's convention (section 7.2.6.3; the author's IJCNN2017-2 DWT-TESTER.ipynb cell 14):
``ttest_ind(Monolithic, Modular, equal_var=False)``, so t > 0 means Modular's mean DTW is lower (better).
A table row's verdict is ``reproduced`` when our t has the thesis's sign and our p is on the thesis's
side of 0.05; every claim is a test on the per-level (t, p) (or on the costs, where the thesis gives no
t), applied to ours and, where it can be, to the thesis's own tables (``thesis_readings``).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict
from pathlib import Path

import numpy as np

from chapters import reporting as R

from lsmarm.bench import machine_line as machine

from .config import FAIL_DTW_M, TABLE, THESIS_RESULTS, UNIT
from .experiment import analyse, level, welch  # noqa: F401  (analyse: the input of every function here)

T = THESIS_RESULTS["tables"]
NAMES = {"modular": "Modular", "monolithic": "Monolithic"}
NEURONS = THESIS_RESULTS["neurons_per_column"]


def label(experiment: str, lv: float) -> str:
    """A level as the tables write it: ``2.5 %``, ``18 neurons per column`` ..."""
    if experiment == "connections":
        return f"{lv:g} % of connections"
    if experiment == "neurons":
        return f"{lv:g} neurons per column"
    if experiment == "column":
        return f"{lv:g} neurons in one column"
    return f"{lv:g} column{'s' if lv != 1 else ''}"


def thesis_tp(experiment: str, lv: float):
    """The thesis's (t, p) at a level, or None."""
    for k, v in T[experiment].items():
        if abs(float(k) - float(lv)) < 1e-9:
            return v
    return None


# --------------------------------------------------------------------------------------------------
# the verdict of a table row


def same_sign_and_significance(t: float, p: float, t_thesis: float, p_thesis: float,
                               alpha: float = R.ALPHA) -> tuple[str, dict]:
    """(verdict, details): ``reproduced`` when our t has the thesis's sign and our p lies on the same side
    of ``alpha`` as the thesis's; else ``not reproduced`` naming what differs."""
    if any(x is None or (isinstance(x, float) and math.isnan(x)) for x in (t, p, t_thesis, p_thesis)):
        return "n/a (undefined)", {}
    sign = bool(np.sign(t) == np.sign(t_thesis))
    sig, sig_thesis = bool(p < alpha), bool(p_thesis < alpha)
    details = {"same_sign": sign, "same_significance": sig == sig_thesis, "significant": sig,
               "thesis_significant": sig_thesis}
    if sign and sig == sig_thesis:
        return f"reproduced (same sign and significance at {alpha:g})", details
    why = []
    if not sign:
        why.append("the other sign")
    if sig != sig_thesis:
        why.append(f"ours {'significant' if sig else 'not significant'}, the thesis's "
                   f"{'significant' if sig_thesis else 'not'}")
    return "not reproduced (" + "; ".join(why) + ")", details


def table_row(experiment: str, lv: float, c: R.Comparison, thesis) -> R.Row:
    """One line of Tables 7.1-7.4: our Welch t and p beside the thesis's, with the rank test and the effect."""
    stats = (f"Mann-Whitney p = {c.p_rank:.2g}; Monolithic - Modular {c.diff:+.3g} m [{c.diff_low:+.3g}, "
             f"{c.diff_high:+.3g}], d = {c.cohen_d:.2f}")
    if thesis is None:
        verdict, details = "n/a (the thesis reports no value at this level)", {}
    else:
        verdict, details = same_sign_and_significance(c.t, c.p_welch, *thesis)
    return R.Row(f"Table {TABLE[experiment]}, {label(experiment, lv)}: Welch t and p, Monolithic against Modular",
                 None if thesis is None else tp_text(*thesis), tp_text(c.t, c.p_welch), f"{verdict}: {stats}",
                 interval=(c.diff_low, c.diff_high), n=c.n_a, N=c.n_b, kind="comparison",
                 note="t > 0: Modular's mean raw DTW lower; ours (n): Monolithic's trials, (N): Modular's; interval: "
                      "bootstrap 95 % of Monolithic - Modular (m)",
                 extra={"comparison": asdict(c), "experiment": experiment, "level": float(lv), "t": c.t,
                        "p": c.p_welch, "thesis_t": None if thesis is None else thesis[0],
                        "thesis_p": None if thesis is None else thesis[1], **details})


def tp_text(t: float, p: float) -> str:
    """``t = 1.9750, p = 0.0497`` (the tables' four decimals; a p under 5e-5 as the thesis prints it, 0.0000,
    with its value beside it)."""
    ps = f"{p:.4f}" if p >= 5e-5 else f"0.0000 ({p:.1e})" if p > 0 else "0.0000"
    return f"t = {t:.4f}, p = {ps}"


def tp_of(analysis: dict, experiment: str, seed: int = 0) -> dict:
    """{level: (t, p)} of one experiment's Welch tests (ours)."""
    out = {}
    for lv in analysis["levels"].get(experiment, ()):
        c = welch(analysis, experiment, lv, seed)
        out[float(lv)] = (c.t, c.p_welch)
    return out


def thesis_tps(experiment: str) -> dict:
    return {float(k): v for k, v in T[experiment].items()}


# --------------------------------------------------------------------------------------------------
# the tests behind the claims: each takes {level: (t, p)} and returns (value, holds or None)


def modular_better(tp) -> bool:
    """Modular significantly better: t > 0 and p < 0.05."""
    return bool(tp[0] > 0 and tp[1] < R.ALPHA)


def monolithic_better(tp) -> bool:
    """Monolithic significantly better: t < 0 and p < 0.05."""
    return bool(tp[0] < 0 and tp[1] < R.ALPHA)


def _fmt_tp(tp) -> str:
    return f"t {tp[0]:.2f}, p {tp[1]:.2g}"


def _pick(tps: dict, levels) -> dict | None:
    """The (t, p) of ``levels`` (every one must have run), or None."""
    want = [float(x) for x in levels]
    if not want or any(w not in tps for w in want):
        return None
    return {w: tps[w] for w in want}


def better_at_every(tps: dict, levels, which=modular_better):
    """``which`` holds at every level of ``levels``."""
    sel = _pick(tps, levels)
    if sel is None:
        return None, None
    return {f"{k:g}": _fmt_tp(v) for k, v in sel.items()}, bool(all(which(v) for v in sel.values()))


def better_at_none(tps: dict, levels, which=modular_better):
    """``which`` holds at no level of ``levels`` (value: the levels where it does)."""
    sel = _pick(tps, levels)
    if sel is None:
        return None, None
    hits = [f"{k:g}" for k, v in sel.items() if which(v)]
    return {"levels where it does": hits or "none"}, not hits


def no_difference_at(tps: dict, levels):
    """Welch's p >= 0.05 at every level of ``levels`` (value: the levels with p < 0.05)."""
    sel = _pick(tps, levels)
    if sel is None:
        return None, None
    hits = {f"{k:g}": _fmt_tp(v) for k, v in sel.items() if v[1] < R.ALPHA}
    return {"levels with p < 0.05": hits or "none"}, not hits


def first_level_without_advantage(tps: dict):
    """The lowest level at which Modular is not significantly better (None: better at every level)."""
    for k in sorted(tps):
        if not modular_better(tps[k]):
            return k
    return None


def thresholds(conn: dict, neur: dict, expect_conn: float = 5.0, expect_neurons: int = 18):
    """Where each decimation first removes Modular's advantage: ``expect_conn`` % of the connections and
    ``expect_neurons`` neurons per column (3 % of 600)."""
    if not conn or not neur:
        return None, None
    fc, fn = first_level_without_advantage(conn), first_level_without_advantage(neur)
    value = {"connections (%)": "none" if fc is None else f"{fc:g}",
             "neurons per column": "none" if fn is None else f"{fn:g} ({100 * fn / NEURONS:g} %)"}
    return value, bool(fc == expect_conn and fn == expect_neurons)


def t_within(tps: dict, levels, lo: float, hi: float):
    """Every t of ``levels`` in [lo, hi]."""
    sel = _pick(tps, levels)
    if sel is None:
        return None, None
    return {f"{k:g}": round(v[0], 2) for k, v in sel.items()}, bool(all(lo <= v[0] <= hi for v in sel.values()))


def monolithic_fails(analysis: dict):
    """Monolithic fails once a column is removed: at every columns level its median raw DTW is at least
    FAIL_DTW_M (most of its trials do not draw the square), and (when the baseline ran) the intact
    Monolithic's median is below it."""
    lv = analysis["levels"].get("columns")
    if not lv:
        return None, None
    med = {f"{a:g}": round(float(np.median(level(analysis, "columns", "monolithic", a).dtw)), 1) for a in lv}
    failed = {f"{a:g}": int(level(analysis, "columns", "monolithic", a).failed.sum()) for a in lv}
    value = {"median raw DTW (m)": med, "failed trials": failed}
    holds = all(m >= FAIL_DTW_M for m in med.values())
    base = analysis["intact"].get("monolithic")
    if base is not None:
        value["intact median (m)"] = round(float(np.median(base.dtw)), 1)
        holds = holds and float(np.median(base.dtw)) < FAIL_DTW_M
    return value, bool(holds)


def baseline_extras(analysis: dict, experiment: str, seed: int = 0) -> dict:
    """For each system, the lowest level whose costs are significantly above the intact baseline's (Welch
    one-sided p < 0.05): the other reading of "hurts from" (the thesis has no intact values to apply it to)."""
    from scipy import stats

    out = {}
    for s in analysis["systems"]:
        base = analysis["intact"].get(s)
        if base is None:
            return {}
        first = None
        for a in analysis["levels"].get(experiment, ()):
            x = level(analysis, experiment, s, a).dtw
            if stats.ttest_ind(x, base.dtw, equal_var=False, alternative="greater").pvalue < R.ALPHA:
                first = a
                break
        out[NAMES[s]] = "none" if first is None else f"{first:g}"
    return out


# --------------------------------------------------------------------------------------------------
# rows


def table_rows(result, analysis: dict) -> list[R.Row]:
    """Every line of Tables 7.1-7.4 that ran (and any other level, without a thesis value)."""
    if set(analysis["systems"]) != {"modular", "monolithic"}:
        return []
    rows = []
    for e in analysis["experiments"]:
        for lv in analysis["levels"][e]:
            rows.append(table_row(e, lv, welch(analysis, e, lv, result.config.seed), thesis_tp(e, lv)))
    return rows


def claim_rows(result, analysis: dict) -> list[R.Row]:
    """The claims of sections 7.3-7.4, each a computed test on ours and, beside it, on the thesis's tables."""
    if set(analysis["systems"]) != {"modular", "monolithic"}:
        return []
    seed = result.config.seed
    ours = {e: tp_of(analysis, e, seed) for e in analysis["experiments"]}
    rows: list[R.Row] = []

    def add(quantity, text, test, args_ours, args_thesis, definition, **extra):
        v, h = test(*args_ours)
        tv, th = test(*args_thesis) if args_thesis is not None else (None, None)
        rows.append(R.claim_row(quantity, text, v, h, definition,
                                thesis_readings={"value": tv, "holds": th} if args_thesis is not None else
                                "the thesis gives no values to test", **extra))

    conn = ours.get("connections", {})
    neur = ours.get("neurons", {})
    col = ours.get("column", {})
    cols = ours.get("columns", {})
    tc, tn, tcol, tcols = (thesis_tps(e) for e in ("connections", "neurons", "column", "columns"))
    sig = "t > 0 and Welch p < 0.05 (Modular significantly better)"
    if conn:
        low = [a for a in sorted(tc) if a < 5.0]
        high = [a for a in sorted(tc) if a >= 5.0]
        add("connections: Modular less affected below 5 %", "when the percentage of randomly decimated connections "
            "was below 5%, the Modular configuration was less affected by decimation (7.3.1.1)", better_at_every,
            (conn, low), (tc, low), f"at 1 % and 2.5 %: {sig}", **{"baseline: first level above intact":
                                                                    baseline_extras(analysis, "connections", seed)})
        add("connections: the two converging from 5 %", "Clearly, from 5% both systems start converging to the same "
            "curve (7.3.1.1)", better_at_none, (conn, high), (tc, high), f"at no level from 5 % to 100 %: {sig}")
        add("connections: Monolithic significantly better at 25, 75 and 100 %", "Table 7.1's own t values: -2.52, "
            "-2.10 and -7.52 (p 0.0125, 0.0370, 0.0000)", better_at_every,
            (conn, (25.0, 75.0, 100.0), monolithic_better),
            (tc, (25.0, 75.0, 100.0), monolithic_better),
            "at 25, 75 and 100 %: t < 0 and Welch p < 0.05 (Monolithic significantly better)")
    if neur:
        add("neurons: Modular better up to 12 neurons per column", "up to that point [18 neurons] the Modular one "
            "suffered fewer effects from the damages (7.3.1.2)", better_at_every, (neur, (6, 12)), (tn, (6, 12)),
            f"at 6 and 12 neurons per column: {sig}",
            **{"baseline: first level above intact": baseline_extras(analysis, "neurons", seed)})
        rest = [a for a in sorted(tn) if a >= 18]
        add("neurons: roughly equal from 18 neurons per column", "The two configurations ... had approximately the "
            "same behaviour after 18 neurons (or 3% of the neurons) were randomly decimated (7.3.1.2)",
            no_difference_at, (neur, rest), (tn, rest), "from 18 to 60 neurons per column: Welch p >= 0.05 at every "
            "level (neither system significantly better)")
    if conn and neur:
        add("losing neurons hurts from 3 %, losing connections only from 5 %", "the decimation of connections "
            "generated a stronger reaction only when it reached 5% and the decimation of neurons had a stronger "
            "destructive effect already at 3% (7.3.1.2)", thresholds, (conn, neur), (tc, tn),
            f"the lowest level without {sig} is 5 % for connections and 18 neurons per column (3 % of 600) for "
            "neurons")
    if col:
        upto = [a for a in sorted(tcol) if a <= 150]
        add("one column: Modular better up to about 150 neurons", "The results from Figure 7.5 and Table 7.3 ... "
            "the Modular one was able to better withstand decimation concentrated on a single column (7.3.1.3, "
            "7.4)", better_at_every, (col, upto), (tcol, upto), f"at 30, 60, 90, 120 and 150 neurons: {sig}")
    if cols:
        add("columns: Monolithic failing once one whole column is removed", "it fails even when only one column is "
            "disconnected (7.3.1.4); the Monolithic catastrophic failed after only one column was completely "
            "removed (7.4)", monolithic_fails, (analysis,), None,
            f"at every number of removed columns the Monolithic's median raw DTW is >= {FAIL_DTW_M:g} m (most trials "
            "do not draw the square) and the intact Monolithic's median is below it")
        every = sorted(tcols)
        add("columns: Modular winning every column scenario", "beats the Monolithic case in all tested scenarios "
            "(7.3.1.4, Table 7.4)", better_at_every, (cols, every), (tcols, every), f"at 1, 2, 3 and 4 columns: {sig}")
        lo, hi = min(v[0] for v in tcols.values()), max(v[0] for v in tcols.values())
        add("columns: t between 21.9 and 38.7", "Table 7.4: t = 38.71, 28.34, 29.93, 21.92", t_within,
            (cols, every, lo, hi), (tcols, every, lo, hi), f"every t at 1-4 columns within the thesis's range "
            f"[{lo:g}, {hi:g}]")
    return rows


def figure_rows(result, analysis: dict) -> list[R.Row]:
    """Figure 7.5's means per level (read off the author's plot) against ours: the distribution of the mean
    of 100-trial samples is a bootstrap of the level's trials."""
    if "column" not in analysis["experiments"]:
        return []
    rows = []
    for s in analysis["systems"]:
        fig = THESIS_RESULTS["figure_7_5"][s]
        for lv in analysis["levels"]["column"]:
            th = next((v for k, v in fig.items() if abs(k - lv) < 1e-9), None)
            x = level(analysis, "column", s, lv).dtw
            r = R.statistic_row(f"Figure 7.5, {NAMES[s]}: mean raw DTW at {label('column', lv)}", th, x, x, unit="m",
                                success=(FAIL_DTW_M, f"drawing: raw DTW under {FAIL_DTW_M:g} m"),
                                seed=result.config.seed,
                                note="thesis: read off the author's plot (DWT-TESTER cell 13), +-0.5 m; interval: "
                                     "bootstrap of the n trials")
            rows.append(r)
    return rows


def rows(result, analysis: dict) -> list[R.Row]:
    """Every row of the report: Tables 7.1-7.4, the claims, then Figure 7.5's means."""
    return table_rows(result, analysis) + claim_rows(result, analysis) + figure_rows(result, analysis)


# --------------------------------------------------------------------------------------------------
# sections


def tables_section(result, analysis: dict) -> str:
    """Tables 7.1-7.4 side by side: the thesis's t and p, ours, the rank test, the effect, the verdict."""
    if set(analysis["systems"]) != {"modular", "monolithic"}:
        return "Only one system ran: no table."
    out = []
    for e in analysis["experiments"]:
        out += [f"**Table {TABLE[e]}** ({UNIT[e]}; Welch's t-test, Monolithic against Modular, "
                f"{analysis['n']} trials each):", "",
                "| level | thesis t | thesis p | ours t | ours p | Mann-Whitney p | Monolithic - Modular (m) "
                "[95 %] | d | verdict |", "|---|---|---|---|---|---|---|---|---|"]
        for lv in analysis["levels"][e]:
            c = welch(analysis, e, lv, result.config.seed)
            th = thesis_tp(e, lv)
            v = "n/a" if th is None else same_sign_and_significance(c.t, c.p_welch, *th)[0].split(" (")[0]
            tt = "" if th is None else f"{th[0]:.4f}"
            tp = "" if th is None else f"{th[1]:.4f}"
            out.append(f"| {lv:g} | {tt} | {tp} | {c.t:.4f} | {c.p_welch:.4f} | {c.p_rank:.2g} | {c.diff:+.2f} "
                       f"[{c.diff_low:+.2f}, {c.diff_high:+.2f}] | {c.cohen_d:.2f} | {v} |")
        out.append("")
    return "\n".join(out).rstrip()


def level_section(analysis: dict) -> str:
    """Per experiment, level and system: mean +- standard error, median, trials that fail."""
    lines = ["| experiment | level | system | mean +- SE (m) | median (m) | failed (raw DTW >= "
             f"{FAIL_DTW_M:g} m) |", "|---|---|---|---|---|---|"]
    for s in analysis["systems"]:
        b = analysis["intact"].get(s)
        if b is not None:
            sm = b.summary()
            lines.append(f"| intact | 0 | {NAMES[s]} | {sm['mean']:.2f} +- {sm['sem']:.2f} | {sm['median']:.2f} | "
                         f"{sm['failed']} |")
    for e in analysis["experiments"]:
        for lv in analysis["levels"][e]:
            for s in analysis["systems"]:
                sm = level(analysis, e, s, lv).summary()
                lines.append(f"| {e} | {lv:g} | {NAMES[s]} | {sm['mean']:.2f} +- {sm['sem']:.2f} | {sm['median']:.2f} "
                             f"| {sm['failed']} |")
    return "\n".join(lines)


def damage_section(result, analysis: dict) -> str:
    """What a connection level removes per column under either rule (from the liquids' synapse lists) and
    what the trials drew (from the records), and the other experiments' draws."""
    from .experiment import removed_count

    specs = result.experiment.setup.specs
    cfg = result.config
    lines = []
    if "connections" in analysis["experiments"]:
        heads = []
        for k, sp in enumerate(specs):
            fi = sp.inhibitory[sp.pre]
            heads.append((int((~fi).sum()), int(fi.sum())))
        lines += [f"Connections: each column's excitatory-pre (E) and inhibitory-pre (I) synapses removed, E/I per "
                  "column 0-4 (the liquids hold " + ", ".join(f"{e}/{i}" for e, i in heads) + "); this run's rule: "
                  f"`{cfg.connection_rule}`. Stored: the removals every trial drew, checked against the rule.", "",
                  "| level (%) | truncate, int(n x f) | round(n x f) | drawn by the trials (min-max of the sum over "
                  "columns, E/I) |", "|---|---|---|---|"]
        for lv in analysis["levels"]["connections"]:
            f = lv / 100.0
            tr = " ".join(f"{removed_count(e, f)}/{removed_count(i, f)}" for e, i in heads)
            ro = " ".join(f"{removed_count(e, f, 'round')}/{removed_count(i, f, 'round')}" for e, i in heads)
            drawn = []
            for s in analysis["systems"]:
                r = level(analysis, "connections", s, lv).synapses_removed
                want = np.array([[removed_count(e, f, cfg.connection_rule), removed_count(i, f, cfg.connection_rule)]
                                 for e, i in heads])
                if not np.array_equal(r, np.broadcast_to(want, r.shape)):
                    raise ValueError(f"connections {lv:g} %, {s}: stored removals differ from the rule")
                tot = r.sum(axis=1)
                drawn.append(f"{NAMES[s]} {tot[:, 0].min()}-{tot[:, 0].max()}/{tot[:, 1].min()}-{tot[:, 1].max()}")
            lines.append(f"| {lv:g} | {tr} | {ro} | {'; '.join(drawn)} |")
        lines.append("")
    if "column" in analysis["experiments"]:
        counts = {}
        for s in analysis["systems"]:
            hit = np.concatenate([(level(analysis, "column", s, lv).neurons_killed > 0).argmax(axis=1)
                                  for lv in analysis["levels"]["column"]])
            counts[NAMES[s]] = np.bincount(hit, minlength=len(specs)).tolist()
        lines.append("One column: how often each column 0-4 was the damaged one, over every level: " +
                     "; ".join(f"{k} {v}" for k, v in counts.items()) + ".")
    if "columns" in analysis["experiments"]:
        counts = {}
        for s in analysis["systems"]:
            dead = np.concatenate([~level(analysis, "columns", s, lv).column_alive
                                   for lv in analysis["levels"]["columns"]])
            counts[NAMES[s]] = dead.sum(axis=0).tolist()
        lines.append("Whole columns: how often each column 0-4 was removed, over every level: " +
                     "; ".join(f"{k} {v}" for k, v in counts.items()) + ".")
    return "\n".join(lines) if lines else "No damage drawn."


def author_section(folder: Path, cfg) -> str | None:
    """The author's readouts beside ours: the tables of ``folder/author-readouts/report.json`` when it exists
    (written by ``--readouts author``)."""
    if cfg.readouts == "author":
        return None
    p = Path(folder) / "author-readouts" / "report.json"
    if not p.exists():
        return ("No author-readout run found beside this report (run `python -m chapters.ch7 --readouts author`; "
                "`make chapter7` does when the author data is there).")
    data = json.loads(p.read_text())
    lines = [f"From `{p}` (results: `{data['header'].get('results')}`), the author's ICONIP2016 readouts on our "
             "liquids:", "", "| row | thesis | author's readouts, ours | verdict |", "|---|---|---|---|"]
    for r in data["rows"]:
        lines.append(f"| {r['quantity']} | {R._fmt(r['thesis'])} | {R._fmt(r['ours'])} | "
                     f"{r['verdict'].split(':')[0]} |")
    return "\n".join(lines)


def write(result, analysis: dict, folder: str | Path, extra_sections=(), report_rows=None) -> tuple[Path, Path]:
    """Write report.md and report.json for one run (``report_rows``: the rows, if already computed)."""
    from chapters.ch6.report import training_section

    cfg = result.config
    exp = result.experiment
    ch6 = result.parts.get("ch6")
    header = {
        "backend (tests)": cfg.backend, "readouts": cfg.readouts,
        "readouts from": ("the author's ICONIP2016 files (byte-identical to IJCNN2017-2's)" if cfg.readouts == "author"
                          else f"chapter 6's result folder {exp.readout_store}"),
        "systems": list(cfg.systems), "experiments": list(cfg.experiments),
        "levels": {e: [f"{x:g}" for x in cfg.levels(e)] for e in cfg.experiments},
        "intact baseline": cfg.baseline, "connection rule": cfg.connection_rule,
        "test trials per level and system": cfg.test_trials,
        "closed-loop trials run": len(result.tests) * cfg.test_trials,
        "noise level A_noise (test sigma, nA)": f"{cfg.noise_level:g} ({cfg.noise_level * cfg.noise_sigma:g})",
        "steps": cfg.steps, "root seed": cfg.seed, "error bars in the figures": cfg.error_bars,
        "wall time of the run (chapter 6's readouts and the tests; a resumed run counts only what it computed), s":
            round(result.seconds, 1),
        "of which chapter 6's readouts, s": round(ch6.seconds, 1) if ch6 is not None else 0.0,
        "machine": machine(),
        "table verdicts": "a line of Tables 7.1-7.4 is `reproduced` when our Welch t has the thesis's sign and our p "
                          "lies on the thesis's side of 0.05 (the thesis's own test; the rank test and the effect are "
                          "shown beside it)",
        "results": str(result.store.folder), "git revision": result.store.manifest.get("git_revision"),
        "liquid seeds": [sp.meta.get("seeds") for sp in exp.setup.specs],
        "start joints (rad)": [round(float(x), 8) for x in exp.start_joints()],
    }
    sections = [("Tables 7.1-7.4 side by side", tables_section(result, analysis)),
                ("Every level", level_section(analysis)),
                ("The damage drawn", damage_section(result, analysis)),
                ("Training fit (chapter 6's readouts)", training_section(result)),
                ("How the numbers were computed",
                 "Tip by forward kinematics of the commanded joints (the author's too: IJCNN2017-2 DATA-TESTER-FK). "
                 "Raw DTW (thesis section 7.2.6.2; DWT-TESTER cell 5): the square's 1000 XY points against the "
                 "pen's 2001, each trial translated so that its start is the square's first point (every trial "
                 "starts from the same joints, so this is the author's translation by the level's trial 0; "
                 "checked). Tables: scipy's ttest_ind(Monolithic, Modular, equal_var=False) per level (section "
                 "7.2.6.3; DWT-TESTER cell 14), the Mann-Whitney U test (two-sided) and the difference of means "
                 "with its bootstrap 95 % interval and Cohen's d. Means, standard errors (ddof 1) and medians over "
                 "the trials of a level.")]
    a = author_section(Path(folder), cfg)
    if a:
        sections.append(("The author's readouts beside ours", a))
    sections += list(extra_sections)
    return R.write_report(folder, "Chapter 7: robustness of Modular and Monolithic ensembles to decimation", header,
                          report_rows if report_rows is not None else rows(result, analysis), sections)
