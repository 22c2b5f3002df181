"""Chapter reports: every number the thesis reports beside ours, with a verdict.

A :class:`Row` holds the thesis's value, ours, our 95 % interval and the verdict: ``agrees`` when
the thesis's value lies inside our interval, else ``differs`` with the difference (absolute and
relative). Rows without a numeric thesis value (qualitative claims) carry their own verdict.
``write_report`` writes ``report.md`` and ``report.json`` (a header and a list of rows).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from lsmarm.metrics import summarise


@dataclass
class Row:
    """One reported quantity. thesis / ours in the row's unit; ci_low / ci_high our 95 % interval."""

    quantity: str
    thesis: Any
    ours: float
    ci_low: float
    ci_high: float
    verdict: str
    unit: str = ""
    note: str = ""


def _fmt(x: Any, digits: int = 3) -> str:
    if isinstance(x, (float, np.floating)):
        if math.isnan(x):
            return "n/a"
        return f"{x:.{digits}g}" if abs(x) < 1e-3 or abs(x) >= 1e4 else f"{x:.{digits}f}".rstrip("0").rstrip(".")
    return str(x)


def verdict(thesis: float, lo: float, hi: float, ours: float) -> str:
    """``agrees`` if ``thesis`` is inside [lo, hi]; else ``differs by <ours - thesis> (<rel> %)``."""
    if any(math.isnan(v) for v in (lo, hi)):
        return "n/a (too few trials for an interval)"
    if lo <= thesis <= hi:
        return "agrees"
    diff = ours - thesis
    rel = f", {100 * diff / thesis:+.0f} %" if thesis else ""
    return f"differs by {diff:+.3g}{rel}"


def mean_row(quantity: str, thesis: float, values: Sequence[float], unit: str = "", note: str = "") -> Row:
    """A row comparing the thesis's mean with ours and our t-based 95 % interval of the mean."""
    s = summarise(values)
    return Row(quantity, thesis, s.mean, s.ci_low, s.ci_high, verdict(thesis, s.ci_low, s.ci_high, s.mean),
               unit, note)


def bootstrap_ci(values: Sequence[float], stat=np.max, n_boot: int = 2000, seed: int = 0) -> tuple[float, float]:
    """Percentile 95 % bootstrap interval of ``stat`` over the trials (deterministic seed)."""
    x = np.asarray(values, dtype=np.float64)
    if x.size < 2:
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    boots = np.array([stat(x[rng.integers(0, x.size, x.size)]) for _ in range(n_boot)])
    return float(np.percentile(boots, 2.5)), float(np.percentile(boots, 97.5))


def stat_row(quantity: str, thesis: float, values: Sequence[float], stat=np.max, unit: str = "",
             note: str = "") -> Row:
    """A row for a statistic other than the mean (e.g. a maximum over trials), bootstrap interval."""
    ours = float(stat(np.asarray(values, dtype=np.float64)))
    lo, hi = bootstrap_ci(values, stat)
    return Row(quantity, thesis, ours, lo, hi, verdict(thesis, lo, hi, ours), unit, note)


def write_report(folder: str | Path, title: str, header: dict, rows: Sequence[Row],
                 sections: Sequence[tuple[str, str]] = ()) -> tuple[Path, Path]:
    """Write ``report.md`` and ``report.json`` into ``folder``; return both paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    lines = [f"# {title}", ""]
    for k, v in header.items():
        lines.append(f"- **{k}**: {v}")
    lines += ["", "| quantity | thesis | ours | 95 % interval | verdict |", "|---|---|---|---|---|"]
    for r in rows:
        unit = f" {r.unit}" if r.unit else ""
        ci = f"[{_fmt(r.ci_low)}, {_fmt(r.ci_high)}]"
        q = r.quantity + (f" ({r.note})" if r.note else "")
        lines.append(f"| {q} | {_fmt(r.thesis)}{unit} | {_fmt(r.ours)}{unit} | {ci} | {r.verdict} |")
    for head, text in sections:
        lines += ["", f"## {head}", "", text]
    md = folder / "report.md"
    md.write_text("\n".join(lines) + "\n")
    js = folder / "report.json"

    def clean(x):
        if isinstance(x, (np.floating, float)):
            return None if math.isnan(float(x)) else float(x)
        if isinstance(x, np.integer):
            return int(x)
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        return x

    js.write_text(json.dumps({"title": title, "header": clean(header), "rows": [clean(asdict(r)) for r in rows]},
                             indent=1))
    return md, js
