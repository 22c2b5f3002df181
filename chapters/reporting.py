"""Chapter reports: every number the thesis reports beside ours, with a verdict that can fail.

The reporting standard every chapter follows:

- **Statistics of n trials** (a mean of 10 DTW costs, a maximum over 10 trials, a count of good trials
  among 10, ...) are judged against the distribution of that statistic over n-trial samples drawn
  from our large run (N >= 100 trials of the same condition): a prediction interval by resampling
  (:func:`predictive`). The verdict says ``consistent`` when the thesis's value lies inside the 95 %
  interval, ``ours lower`` / ``ours higher`` when our distribution lies below / above it, with the
  percentile at which the thesis's value falls. The interval is made of values the statistic really
  takes, so it respects the quantity's range (a cost is never negative, a count is whole).
- Rows show our thesis-sized sample's statistic, its median and, where outcomes are bimodal, a
  success fraction with its definition.
- **Comparisons** (parallel vs serial, modular vs monolithic) report Welch's t, a rank test
  (Mann-Whitney U) and the effect (difference of means) with its bootstrap interval; the verdict is
  whether the thesis's direction and significance are reproduced.
- **Claims** (qualitative statements of the thesis) are rows decided by a computed test whose
  definition is in the row.
- Where the thesis contradicts itself, the row judges against every reading.

A verdict is computed, never typed: ``verdict_for`` and the row builders are the only places verdicts
come from, and tests/test_reporting.py checks them on hand-computed cases.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

ALPHA = 0.05
LEVEL = 0.95
N_RESAMPLES = 4000


@dataclass
class Row:
    """One reported quantity.

    thesis: the thesis's value (a number, a {reading: number} mapping where the thesis contradicts
    itself, or a text claim). ours: our value from a thesis-sized sample (n trials). median: the
    median of the per-trial values behind ``ours``. interval: the 95 % prediction interval of the
    statistic for n-trial samples of our large run (or a confidence interval, as ``note`` says).
    percentile: where the thesis's value falls in that distribution (0-100). verdict: computed.
    extra: what else the row carries (success fraction, large-run mean, the independent
    re-implementation's value, per-reading verdicts, test statistics)."""

    quantity: str
    thesis: Any
    ours: Any
    verdict: str
    median: float | None = None
    interval: tuple | None = None
    percentile: float | None = None
    unit: str = ""
    note: str = ""
    n: int | None = None
    N: int | None = None
    kind: str = "statistic"
    extra: dict = field(default_factory=dict)

    @property
    def conclusion(self) -> bool:
        """Rows that state a conclusion (a comparison or a claim), shown per root seed."""
        return self.kind in ("comparison", "claim")


# --------------------------------------------------------------------------------------------------
# statistics


def _rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([0x52455054, int(seed)]))


def predictive(large: Sequence[float], n: int, stat: Callable = np.mean, n_resamples: int = N_RESAMPLES,
               seed: int = 0) -> np.ndarray:
    """The distribution of ``stat`` over ``n``-trial samples of the large run ``large`` (N values):
    subsamples without replacement when N >= 10 n (an n-trial experiment drawn from our population of
    trials; the finite-population narrowing is then at most 5 %), else bootstrap samples with
    replacement (closer to n-trial experiments of an infinite population when N is only a few n).
    Deterministic for a given ``seed``."""
    x = np.asarray(large, dtype=np.float64)
    n = int(n)
    if n < 1 or x.size < 2:
        raise ValueError(f"predictive needs n >= 1 and at least 2 large-run values, got n={n}, N={x.size}")
    rng = _rng(seed)
    if x.size >= 10 * n:
        idx = np.argsort(rng.random((n_resamples, x.size)), axis=1)[:, :n]
    else:
        idx = rng.integers(0, x.size, (n_resamples, n))
    return np.array([stat(x[i]) for i in idx])


def percentile_of(value: float, dist: np.ndarray) -> float:
    """Where ``value`` falls in ``dist`` (0-100; ties count half)."""
    d = np.asarray(dist, dtype=np.float64)
    return float(100.0 * (np.mean(d < value) + 0.5 * np.mean(d == value)))


def prediction_interval(dist: np.ndarray, level: float = LEVEL) -> tuple[float, float]:
    """The central ``level`` interval of a resampled distribution (its own values' quantiles)."""
    a = (1.0 - level) / 2.0
    return (float(np.quantile(dist, a, method="inverted_cdf")), float(np.quantile(dist, 1 - a, method="inverted_cdf")))


def verdict_for(thesis: float, interval: tuple[float, float], percentile: float) -> str:
    """``consistent`` when ``thesis`` lies in ``interval`` (inclusive), else ``ours lower`` (the thesis's
    value is above our interval) or ``ours higher``; the thesis's percentile in our distribution follows."""
    lo, hi = interval
    if any(v is None or (isinstance(v, float) and math.isnan(v)) for v in (thesis, lo, hi)):
        return "n/a (undefined)"
    if lo <= thesis <= hi:
        word = "consistent"
    elif thesis > hi:
        word = "ours lower"
    else:
        word = "ours higher"
    return f"{word} (thesis at percentile {percentile:.1f})"


def _readings(thesis) -> dict:
    return dict(thesis) if isinstance(thesis, Mapping) else {"": thesis}


def statistic_row(quantity: str, thesis, sample: Sequence[float], large: Sequence[float] | None,
                  stat: Callable = np.mean, unit: str = "", note: str = "", success: tuple | None = None,
                  seed: int = 0) -> Row:
    """A thesis number that is ``stat`` of n trials, against our n-trial sample and the distribution of
    ``stat`` over n-trial samples of our large run.

    sample: our n per-trial values (the thesis-sized run). large: our N per-trial values (None: no
    verdict). success: (threshold, definition) adds the fraction of large-run trials below the
    threshold. thesis: a number, or {reading: number} when the thesis contradicts itself."""
    x = np.asarray(sample, dtype=np.float64)
    n = int(x.size)
    row = Row(quantity, thesis, float(stat(x)), "", median=float(np.median(x)), unit=unit, note=note, n=n)
    if success is not None:
        thr, definition = success
        ref = x if large is None else np.asarray(large, dtype=np.float64)
        row.extra["success_fraction"] = float(np.mean(ref < thr))
        row.extra["success_definition"] = definition
    if large is None or np.asarray(large).size < 2:
        row.verdict = "n/a (no large run)"
        return row
    big = np.asarray(large, dtype=np.float64)
    row.N = int(big.size)
    row.extra["large_mean"] = float(big.mean())
    row.extra["large_median"] = float(np.median(big))
    return judge(row, predictive(big, n, stat, seed=seed))


def predictive_pair(a: Sequence[float], b: Sequence[float], n: int, stat: Callable, n_resamples: int = N_RESAMPLES,
                    seed: int = 0) -> np.ndarray:
    """The distribution of ``stat(sample_a, sample_b)`` over independent n-trial samples of two large runs
    (as :func:`predictive`), for statistics that tie two conditions together (e.g. a mean normalised by
    the largest cost of both)."""
    x, y = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    ia = predictive(np.arange(x.size, dtype=np.float64), n, lambda v: v, n_resamples, seed).astype(int)
    ib = predictive(np.arange(y.size, dtype=np.float64), n, lambda v: v, n_resamples, seed + 7919).astype(int)
    return np.array([stat(x[i], y[j]) for i, j in zip(ia, ib)])


def judge(row: Row, dist: np.ndarray) -> Row:
    """Set ``row``'s interval, percentile and verdict from the resampled distribution ``dist`` of its
    statistic (every reading of a self-contradicting thesis value is judged)."""
    thesis = row.thesis
    row.interval = prediction_interval(dist)
    verdicts = {}
    for reading, value in _readings(thesis).items():
        if value is None:
            continue
        p = percentile_of(float(value), dist)
        verdicts[reading] = (p, verdict_for(float(value), row.interval, p))
    if not verdicts:
        row.verdict = "n/a (the thesis reports no value)"
    elif len(verdicts) == 1:
        (row.percentile, row.verdict), = verdicts.values()
    else:
        row.percentile = None
        row.verdict = "; ".join(f"{r} {_fmt(_readings(thesis)[r])}: {v}" for r, (p, v) in verdicts.items())
        row.extra["readings"] = {r: {"percentile": p, "verdict": v} for r, (p, v) in verdicts.items()}
        row.note = (row.note + "; " if row.note else "") + "the thesis gives more than one value: judged against each"
    return row


def count_row(quantity: str, thesis: int, sample: Sequence[bool], large: Sequence[bool] | None,
              definition: str, note: str = "", seed: int = 0) -> Row:
    """A thesis count of trials with a property among n (e.g. "resembles the triangle in 1 of 10"),
    against the distribution of that count over n-trial samples of our large run."""
    row = statistic_row(quantity, thesis, np.asarray(sample, dtype=np.float64),
                        None if large is None else np.asarray(large, dtype=np.float64), stat=np.sum,
                        note=note, seed=seed)
    row.kind = "claim"
    row.median = None
    row.extra["definition"] = definition
    if large is not None:
        row.extra["large_fraction"] = float(np.mean(np.asarray(large, dtype=bool)))
    return row


@dataclass(frozen=True)
class Comparison:
    """Two samples compared: Welch's t (a - b), its p, the Mann-Whitney U p (two-sided), the difference
    of means (a - b) with its bootstrap 95 % interval, and Cohen's d (pooled SD)."""

    t: float
    p_welch: float
    df: float
    p_rank: float
    diff: float
    diff_low: float
    diff_high: float
    cohen_d: float
    n_a: int
    n_b: int


def compare(a: Sequence[float], b: Sequence[float], seed: int = 0, n_resamples: int = N_RESAMPLES) -> Comparison:
    """Welch, Mann-Whitney and the effect size of ``a`` against ``b``."""
    from scipy import stats

    x, y = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if x.size < 2 or y.size < 2:
        raise ValueError(f"compare needs at least 2 values per sample, got {x.size} and {y.size}")
    w = stats.ttest_ind(x, y, equal_var=False)
    u = stats.mannwhitneyu(x, y, alternative="two-sided")
    rng = _rng(seed + 1)
    bx = x[rng.integers(0, x.size, (n_resamples, x.size))].mean(1)
    by = y[rng.integers(0, y.size, (n_resamples, y.size))].mean(1)
    lo, hi = np.quantile(bx - by, [(1 - LEVEL) / 2, 1 - (1 - LEVEL) / 2])
    sp = math.sqrt(((x.size - 1) * x.var(ddof=1) + (y.size - 1) * y.var(ddof=1)) / (x.size + y.size - 2))
    d = float((x.mean() - y.mean()) / sp) if sp > 0 else float("nan")
    return Comparison(float(w.statistic), float(w.pvalue), float(getattr(w, "df", np.nan)), float(u.pvalue),
                      float(x.mean() - y.mean()), float(lo), float(hi), d, int(x.size), int(y.size))


def comparison_row(quantity: str, a: Sequence[float], b: Sequence[float], thesis_direction: str = "a < b",
                   thesis_text: str = "", alpha: float = ALPHA, unit: str = "", seed: int = 0,
                   thesis_significant: bool = True) -> Row:
    """Whether the thesis's direction (``"a < b"`` or ``"a > b"``) and significance are reproduced:
    ``reproduced`` when our means point the thesis's way and Welch's and the rank test's p are both
    below ``alpha``; ``direction only`` when the means point its way without both tests significant;
    ``not reproduced`` when they point the other way. (``thesis_significant=False``: the thesis states
    no difference, so ``reproduced`` means neither test significant.)"""
    if thesis_direction not in ("a < b", "a > b", "a = b"):
        raise ValueError(f"thesis_direction={thesis_direction!r} is not allowed; choose 'a < b', 'a > b' or 'a = b'")
    c = compare(a, b, seed=seed)
    sig = c.p_welch < alpha and c.p_rank < alpha
    if thesis_direction == "a = b" or not thesis_significant:
        verdict = "reproduced (no significant difference)" if not (c.p_welch < alpha or c.p_rank < alpha) \
            else "not reproduced (a significant difference)"
    else:
        right = c.diff < 0 if thesis_direction == "a < b" else c.diff > 0
        verdict = ("reproduced" if sig else "direction only (not significant)") if right else "not reproduced"
    stats_text = (f"t = {c.t:.2f}, p = {c.p_welch:.2g} (Welch); p = {c.p_rank:.2g} (Mann-Whitney); "
                  f"difference {c.diff:+.3g}{(' ' + unit) if unit else ''} [{c.diff_low:+.3g}, {c.diff_high:+.3g}], "
                  f"d = {c.cohen_d:.2f}")
    return Row(quantity, thesis_text or thesis_direction, c.diff, f"{verdict}: {stats_text}",
               interval=(c.diff_low, c.diff_high), unit=unit, n=c.n_a, N=c.n_b, kind="comparison",
               note="ours: difference of means a - b; interval: bootstrap 95 % of that difference",
               extra={"comparison": asdict(c), "alpha": alpha})


def claim_row(quantity: str, thesis_text: str, value, holds: bool | None, definition: str, unit: str = "",
              note: str = "", **extra) -> Row:
    """A qualitative claim decided by a computed test (``holds``); ``definition`` says the test."""
    verdict = "n/a (undefined)" if holds is None else ("holds" if holds else "does not hold")
    return Row(quantity, thesis_text, value, verdict, unit=unit, note=note, kind="claim",
               extra={"definition": definition, **extra})


def hodges_lehmann(x: Sequence[float]) -> float:
    """The Hodges-Lehmann location of a sample: the median of its Walsh averages (x_i + x_j) / 2, i <= j."""
    v = np.asarray(x, dtype=np.float64)
    if v.size == 0:
        raise ValueError("hodges_lehmann needs at least one value")
    i, j = np.triu_indices(v.size)
    return float(np.median((v[i] + v[j]) / 2.0))


def wilson_interval(k: int, n: int, level: float = LEVEL) -> tuple[float, float]:
    """The Wilson score interval of a proportion k / n."""
    from scipy import stats

    if n < 1 or not 0 <= k <= n:
        raise ValueError(f"wilson_interval needs 0 <= k <= n and n >= 1, got k={k}, n={n}")
    z = float(stats.norm.ppf(1 - (1 - level) / 2))
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, mid - half), min(1.0, mid + half))


@dataclass(frozen=True)
class Equivalence:
    """A paired equivalence test of ``new`` against ``ref`` on the per-pair log ratio r = ln(new / ref):
    two one-sided Wilcoxon signed-rank tests (TOST) of the location of r against ln(1 - margin) and
    ln(1 + margin), p = the larger one-sided p; the Hodges-Lehmann location of r as the ratio
    exp(HL) with its bootstrap 90 % interval (the interval TOST at 0.05 corresponds to), and the
    two-sided signed-rank p of r = 0 (a difference at all)."""

    ratio: float
    ratio_low: float
    ratio_high: float
    p_tost: float
    p_lower: float
    p_upper: float
    p_difference: float
    margin: float
    n: int
    equivalent: bool


def paired_equivalence(ref: Sequence[float], new: Sequence[float], margin: float = 0.10, alpha: float = ALPHA,
                       seed: int = 0, n_resamples: int = N_RESAMPLES) -> Equivalence:
    """TOST equivalence of paired positive costs at +-``margin`` (relative), robust to a few pairs whose
    ratio is far off (ranks and the Hodges-Lehmann location, see :class:`Equivalence`)."""
    from scipy import stats

    a, b = np.asarray(ref, dtype=np.float64), np.asarray(new, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 1 or a.size < 2:
        raise ValueError(f"paired_equivalence needs two paired samples of the same length >= 2, got {a.shape}, {b.shape}")
    if not (np.all(a > 0) and np.all(b > 0)):
        raise ValueError("paired_equivalence needs positive costs (the log ratio)")
    if not 0 < margin < 1:
        raise ValueError(f"margin={margin} is out of range; allowed (0, 1)")
    r = np.log(b / a)
    lo, hi = math.log(1 - margin), math.log(1 + margin)
    p_low = float(stats.wilcoxon(r - lo, alternative="greater").pvalue)
    p_high = float(stats.wilcoxon(r - hi, alternative="less").pvalue)
    p_diff = 1.0 if np.all(r == 0) else float(stats.wilcoxon(r, alternative="two-sided").pvalue)
    hl = hodges_lehmann(r)
    rng = _rng(seed + 3)
    boot = np.array([hodges_lehmann(r[rng.integers(0, r.size, r.size)]) for _ in range(min(n_resamples, 1000))])
    q = np.quantile(boot, [alpha, 1 - alpha])
    p = max(p_low, p_high)
    return Equivalence(math.exp(hl), math.exp(q[0]), math.exp(q[1]), p, p_low, p_high, p_diff, margin, int(r.size),
                       bool(p < alpha))


def equivalence_row(quantity: str, ref: Sequence[float], new: Sequence[float], margin: float = 0.10,
                    alpha: float = ALPHA, definition: str = "", seed: int = 0, **extra) -> Row:
    """A row deciding whether ``new`` is within +-``margin`` of ``ref`` (paired, :func:`paired_equivalence`):
    ``equivalent`` when the TOST p is below ``alpha``, else ``not shown equivalent``; the ratio's interval
    and whether a difference is significant follow."""
    e = paired_equivalence(ref, new, margin, alpha, seed)
    pct = f"{100 * margin:.0f} %"
    word = f"equivalent within +-{pct}" if e.equivalent else f"not shown equivalent within +-{pct}"
    diff = "a difference is significant" if e.p_difference < alpha else "no significant difference"
    verdict = (f"{word}: ratio {e.ratio:.3f} [{e.ratio_low:.3f}, {e.ratio_high:.3f}], TOST p = {e.p_tost:.2g}; "
               f"{diff} (signed-rank p = {e.p_difference:.2g})")
    return Row(quantity, f"|ratio - 1| <= {margin:g}", e.ratio, verdict, median=float(np.median(np.asarray(new) / np.asarray(ref))),
               interval=(e.ratio_low, e.ratio_high), n=e.n, kind="comparison",
               note="ours: Hodges-Lehmann ratio new / ref of paired costs; interval: bootstrap 90 %",
               extra={"equivalence": asdict(e), "definition": definition, **extra})


# --------------------------------------------------------------------------------------------------
# writing


def _fmt(x: Any, digits: int = 3) -> str:
    if x is None:
        return ""
    if isinstance(x, (bool, np.bool_)):
        return str(bool(x))
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, (float, np.floating)):
        if math.isnan(x):
            return "n/a"
        if x == 0:
            return "0"
        return f"{x:.{digits}g}" if abs(x) < 1e-3 or abs(x) >= 1e4 else f"{x:.{digits}f}".rstrip("0").rstrip(".")
    if isinstance(x, Mapping):
        return "; ".join(f"{k} {_fmt(v)}" for k, v in x.items())
    if isinstance(x, (tuple, list)):
        return "[" + ", ".join(_fmt(v) for v in x) + "]"
    return str(x)


def _clean(x):
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (np.floating, float)):
        return None if math.isnan(float(x)) else float(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, Mapping):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    return x


def row_dict(r: Row) -> dict:
    """A row as report.json stores it: quantity, thesis, ours, median, interval, percentile, verdict, ..."""
    return _clean(asdict(r))


def table(rows: Sequence[Row], extra_column: tuple[str, str] | None = None) -> str:
    """The Markdown table of ``rows``; ``extra_column`` = (header, key of Row.extra) adds a column."""
    head = "| quantity | thesis | ours (n) | median | 95 % prediction interval (N) | thesis percentile | verdict |"
    sep = "|---|---|---|---|---|---|---|"
    if extra_column:
        head = head[:-len(" verdict |")] + f" {extra_column[0]} | verdict |"
        sep += "---|"
    lines = [head, sep]
    for r in rows:
        unit = f" {r.unit}" if r.unit else ""
        q = r.quantity + (f" ({r.note})" if r.note else "")
        if "definition" in r.extra:
            q += f"; {r.extra['definition']}"
        if "success_fraction" in r.extra:
            q += f"; {r.extra['success_definition']}: {100 * r.extra['success_fraction']:.0f} % of {r.N or r.n} trials"
        ours = f"{_fmt(r.ours)}{unit}" + (f" ({r.n})" if r.n else "")
        ci = "" if r.interval is None else f"[{_fmt(r.interval[0])}, {_fmt(r.interval[1])}]" + (f" ({r.N})" if r.N else "")
        thesis = "" if r.thesis is None else f"{_fmt(r.thesis)}{unit if not isinstance(r.thesis, str) else ''}"
        cells = [q, thesis, ours, _fmt(r.median), ci,
                 _fmt(r.percentile)]
        if extra_column:
            cells.append(_fmt(r.extra.get(extra_column[1])))
        cells.append(r.verdict)
        lines.append("| " + " | ".join(c.replace("|", "/") for c in cells) + " |")
    return "\n".join(lines)


def write_report(folder: str | Path, title: str, header: dict, rows: Sequence[Row],
                 sections: Sequence[tuple[str, str]] = (), extra_column: tuple[str, str] | None = None
                 ) -> tuple[Path, Path]:
    """Write ``report.md`` and ``report.json`` into ``folder``; return both paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    lines = [f"# {title}", ""]
    for k, v in header.items():
        lines.append(f"- **{k}**: {v}")
    lines += ["", "How to read the verdicts: a thesis number that is a statistic of n trials is judged against "
              "the distribution of that statistic over n-trial samples of our large run of N trials (95 % "
              "prediction interval by resampling); `consistent` when the thesis's value lies inside it, `ours "
              "lower` / `ours higher` otherwise, with the thesis value's percentile. Comparisons: `reproduced` "
              "when the thesis's direction holds with Welch and Mann-Whitney p < 0.05. Claims: a computed test, "
              "defined in the row.", ""]
    lines.append(table(rows, extra_column))
    for head, text in sections:
        lines += ["", f"## {head}", "", text]
    md = folder / "report.md"
    md.write_text("\n".join(lines) + "\n")
    js = folder / "report.json"
    js.write_text(json.dumps({"title": title, "header": _clean(header), "rows": [row_dict(r) for r in rows]},
                             indent=1))
    return md, js


def write_seed_table(folder: str | Path, title: str, per_seed: Mapping[int, Sequence[Row]]) -> tuple[Path, Path]:
    """``seeds.md`` / ``seeds.json``: every conclusion row's verdict per root seed, and whether it holds
    in all of them."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    seeds = sorted(per_seed)
    names: list[str] = []
    verdicts: dict[str, dict[int, str]] = {}
    for s in seeds:
        for r in per_seed[s]:
            if not r.conclusion:
                continue
            if r.quantity not in verdicts:
                names.append(r.quantity)
                verdicts[r.quantity] = {}
            verdicts[r.quantity][s] = r.verdict
    lines = [f"# {title}: conclusions per root seed", "",
             "| conclusion | " + " | ".join(f"seed {s}" for s in seeds) + " | in every seed |",
             "|---|" + "---|" * len(seeds) + "---|"]
    out = []
    for q in names:
        vs = [verdicts[q].get(s, "") for s in seeds]
        ok = all(v.startswith(("reproduced", "holds", "consistent")) for v in vs)
        lines.append(f"| {q} | " + " | ".join(v.split(":")[0] for v in vs) + f" | {'yes' if ok else 'no'} |")
        out.append({"conclusion": q, "verdicts": {str(s): verdicts[q].get(s) for s in seeds}, "every_seed": ok})
    md = folder / "seeds.md"
    md.write_text("\n".join(lines) + "\n")
    js = folder / "seeds.json"
    js.write_text(json.dumps({"title": title, "seeds": seeds, "conclusions": out}, indent=1))
    return md, js


def seed_combiner(title: str) -> Callable:
    """A chapter's ``combine`` for ``--seeds``: every conclusion's verdict per root seed, written by
    :func:`write_seed_table` as ``<folder>/seeds.{md,json}`` under ``title`` (e.g. "Chapter 5")."""
    from lsmarm.experiment import Outputs

    def combine(per_seed: dict, folder: Path) -> Outputs:
        md, js = write_seed_table(folder, title, {s: o.rows for s, o in per_seed.items()})
        return Outputs(lines=[f"conclusions per seed: {md} (and {js.name})"], files=[md, js])

    return combine
