"""The top-level report (figures/thesis/report.md and .json): every chapter's verdict rows in one place.

Each chapter's report.json holds rows (``chapters.reporting.Row``: quantity, thesis, ours, verdict, kind,
...). Each row's verdict is sorted into one class by the words the row builders write
(:func:`verdict_class`): ``holds`` (``consistent``, ``reproduced``, ``holds``, ``equal``, ``equivalent
within``), ``partly`` (``direction only``: the thesis's direction without significance), ``does not
hold`` (``ours lower`` / ``ours higher``, ``not reproduced``, ``does not hold``, ``differs`` (by), ``not
shown equivalent``), ``no verdict`` (``n/a``), ``mixed`` (a row judged against several readings of a
self-contradicting thesis, some holding and some not), or ``unclassified`` (words no builder writes,
shown as they are). Rows of kind ``comparison`` or ``claim`` are the thesis's conclusions; the report lists
those that hold and those that do not, chapter by chapter.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Mapping, Sequence

from chapters import reporting as R
from lsmarm.experiment import Outputs

from .config import TITLES

CLASSES = ("holds", "partly", "does not hold", "mixed", "no verdict", "unclassified")

# checked in order: the negative forms contain the positive words
_WORDS = (("n/a", "no verdict"), ("not reproduced", "does not hold"), ("not shown equivalent", "does not hold"),
          ("does not hold", "does not hold"), ("ours lower", "does not hold"), ("ours higher", "does not hold"),
          ("differs", "does not hold"), ("direction only", "partly"), ("consistent", "holds"),
          ("reproduced", "holds"), ("holds", "holds"), ("equal", "holds"), ("equivalent within", "holds"))


def _word_class(verdict: str) -> str:
    v = str(verdict).strip().lower()
    for word, cls in _WORDS:
        if v.startswith(word):
            return cls
    return "unclassified"


def verdict_class(row: Mapping) -> str:
    """The class of one report row's verdict (see the module docstring)."""
    readings = (row.get("extra") or {}).get("readings")
    if isinstance(readings, Mapping) and readings:
        classes = {_word_class(r.get("verdict", "")) for r in readings.values()}
        if len(classes) == 1:
            return classes.pop()
        return "mixed" if "holds" in classes else sorted(classes)[0]
    return _word_class(row.get("verdict", ""))


def is_conclusion(row: Mapping) -> bool:
    return row.get("kind") in ("comparison", "claim")


def read_report(path: str | Path) -> dict:
    """A chapter's report.json: {title, header, rows}; ValueError naming the file when it is not one."""
    p = Path(path)
    try:
        data = json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"{p}: not a readable report.json ({e})") from None
    if not isinstance(data, dict) or not isinstance(data.get("rows"), list):
        raise ValueError(f"{p}: a report.json holds {{'title', 'header', 'rows': [...]}}")
    return data


def aggregate(steps: Sequence[Mapping], machine: Mapping, seconds: float | None = None,
              context: Mapping | None = None) -> dict:
    """The top-level report's data from the steps' records (``StepRecord.to_dict()``: chapter, label,
    status, seconds, report path or None, ...) and the machine: per step its status, time and verdict
    counts, every row with its class, and the conclusions that hold and those that do not."""
    out_steps, rows = [], []
    for s in steps:
        entry = {k: s.get(k) for k in ("chapter", "label", "status", "seconds", "report", "exit_code", "error",
                                       "command", "started")}
        counts = {c: 0 for c in CLASSES}
        if s.get("status") == "done" and s.get("report"):
            try:
                data = read_report(s["report"])
            except ValueError as e:
                entry["status"], entry["error"] = "unreadable report", str(e)
                data = None
            if data is not None:
                entry["title"] = data.get("title")
                for r in data["rows"]:
                    cls = verdict_class(r)
                    counts[cls] += 1
                    rows.append({"step": s["label"], "chapter": s["chapter"], "class": cls,
                                 "conclusion": is_conclusion(r), **{k: r.get(k) for k in (
                                     "quantity", "thesis", "ours", "unit", "verdict", "kind", "n", "N")}})
        entry["counts"] = counts
        entry["rows"] = sum(counts.values())
        out_steps.append(entry)
    total = float(seconds) if seconds is not None else float(sum(float(s.get("seconds") or 0) for s in steps))
    per_chapter: dict = {}
    for e in out_steps:
        c = per_chapter.setdefault(e["chapter"], {"seconds": 0.0, "steps": [], "statuses": []})
        c["seconds"] = round(c["seconds"] + float(e.get("seconds") or 0), 2)
        c["steps"].append(e["label"])
        c["statuses"].append(e["status"])
    conclusions = [r for r in rows if r["conclusion"]]
    return {
        "title": "The thesis: every chapter's verdicts",
        "machine": dict(machine), "context": dict(context or {}),
        "wall_seconds": round(total, 2), "chapters": per_chapter, "steps": out_steps,
        "totals": {c: sum(e["counts"][c] for e in out_steps) for c in CLASSES},
        "conclusions_hold": [r for r in conclusions if r["class"] == "holds"],
        "conclusions_do_not_hold": [r for r in conclusions if r["class"] in ("does not hold", "partly", "mixed")],
        "conclusions_undecided": [r for r in conclusions if r["class"] in ("no verdict", "unclassified")],
        "rows": rows,
        "written": time.strftime("%Y-%m-%d %H:%M:%S"),
    }


def _cell(x) -> str:
    return R._fmt(x).replace("|", "/").replace("\n", " ")


def _minutes(s) -> str:
    s = float(s or 0)
    return f"{s:.1f} s" if s < 120 else f"{s / 60:.1f} min"


def markdown(data: Mapping) -> str:
    m = data["machine"]
    lines = [f"# {data['title']}", ""]
    lines.append(f"- **machine**: {m.get('cpu')}, {m.get('cores')} cores ({m.get('usable_cores')} usable), kernel ISA "
                 f"{m.get('isa')}, {m.get('platform')}, Python {m.get('python')}; load average (1, 5, 15 min) "
                 f"at the end: {', '.join(f'{x:.1f}' for x in (m.get('load_average') or []))}")
    ctx = data.get("context") or {}
    for k, v in ctx.items():
        lines.append(f"- **{k}**: {v}")
    lines.append(f"- **wall time of the whole**: {_minutes(data['wall_seconds'])} ({data['wall_seconds']:.0f} s; a "
                 "resumed run only computes missing trials, then redraws every figure and report)")
    t = data["totals"]
    lines.append("- **verdicts**: " + ", ".join(f"{t[c]} {c}" for c in CLASSES if t[c]) +
                 f" ({sum(t.values())} rows); conclusions: {len(data['conclusions_hold'])} hold, "
                 f"{len(data['conclusions_do_not_hold'])} do not (or only partly), "
                 f"{len(data['conclusions_undecided'])} undecided")
    lines += ["", "How to read it: every row below is one of a chapter's report rows (its report.md says how each "
              "verdict was computed); `class` sorts the verdict's words: " + "; ".join(
                  f"`{w}` -> {c}" for w, c in _WORDS) + "; several readings of the thesis: `mixed` when some hold.", ""]
    lines += ["## Chapters", "", "| step | status | wall time | rows | holds | partly | does not hold | mixed | "
              "no verdict | report |", "|---|---|---|---|---|---|---|---|---|---|"]
    for e in data["steps"]:
        c = e["counts"]
        lines.append(f"| {e['label']} | {e['status']} | {_minutes(e.get('seconds'))} | {e['rows']} | {c['holds']} | "
                     f"{c['partly']} | {c['does not hold']} | {c['mixed']} | {c['no verdict']} | "
                     f"{e.get('report') or ''} |")
    bad = [e for e in data["steps"] if e["status"] != "done"]
    if bad:
        lines += ["", "Steps that did not give a report:", ""]
        for e in bad:
            err = (e.get("error") or "").strip().replace("\n", " / ")
            lines.append(f"- **{e['label']}** ({e['status']}{'' if e.get('exit_code') in (None, 0) else ', exit ' + str(e['exit_code'])}): "
                         f"`{' '.join(e.get('command') or [])}`" + (f": {err[-600:]}" if err else ""))
    for head, key in (("Conclusions that hold", "conclusions_hold"),
                      ("Conclusions that do not hold (or only partly)", "conclusions_do_not_hold"),
                      ("Conclusions without a verdict", "conclusions_undecided")):
        lines += ["", f"## {head}", ""]
        rs = data[key]
        if not rs:
            lines.append("(none)")
            continue
        lines += ["| step | conclusion | thesis | verdict |", "|---|---|---|---|"]
        for r in rs:
            lines.append(f"| {r['step']} | {_cell(r['quantity'])} | {_cell(r['thesis'])} | {_cell(r['verdict'])} |")
    lines += ["", "## Every verdict", "", "| step | quantity | thesis | ours (n) | verdict | class |",
              "|---|---|---|---|---|---|"]
    for r in data["rows"]:
        unit = f" {r['unit']}" if r.get("unit") else ""
        ours = f"{_cell(r['ours'])}{unit}" + (f" ({r['n']})" if r.get("n") else "")
        lines.append(f"| {r['step']} | {_cell(r['quantity'])} | {_cell(r['thesis'])} | {ours} | {_cell(r['verdict'])} | "
                     f"{r['class']} |")
    return "\n".join(lines) + "\n"


def write(data: Mapping, folder: str | Path) -> tuple[Path, Path]:
    """report.md and report.json of ``data`` (:func:`aggregate`) into ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    md, js = folder / "report.md", folder / "report.json"
    md.write_text(markdown(data))
    js.write_text(json.dumps(R._clean(dict(data)), indent=1) + "\n")
    return md, js


def outputs(result, folder: Path, figures: bool = True) -> Outputs:
    """The top-level report of a thesis run (the chapters drew their own figures)."""
    recs = [r.to_dict() for r in result.extras["steps"]]
    ctx = {"command": "python -m chapters.thesis", "chapters": ", ".join(TITLES.get(c, c) for c in result.config.chapters),
           "configuration": json.dumps(result.config.to_dict()),
           "workers": result.extras.get("workers"), "scheduler": result.extras.get("scheduler") or "local pool",
           "commands at once": (f"{result.extras.get('concurrent', 1)} (a step's wall time includes the time it shared the cores "
                                "with the steps beside it)"
                                if int(result.extras.get("concurrent", 1) or 1) > 1 else "1 (one after another)"),
           "author data": "used" if any("author" in r["label"] or "vrep" in r["label"] for r in recs) else "not used"}
    data = aggregate(recs, result.extras["machine"], result.seconds, ctx)
    md, js = write(data, folder)
    res = Outputs(files=[md, js])
    for e in data["steps"]:
        res.lines.append(f"{e['label']:22s} {e['status']:10s} {_minutes(e.get('seconds')):>9s}  {e['rows']:3d} rows: "
                         f"{e['counts']['holds']} hold, {e['counts']['does not hold']} do not")
    t = data["totals"]
    res.lines.append(f"the whole: {_minutes(data['wall_seconds'])}; {t['holds']} rows hold, {t['does not hold']} do not, "
                     f"{len(data['conclusions_hold'])} conclusions hold, {len(data['conclusions_do_not_hold'])} do not")
    res.lines.append(f"report: {md} (and {js.name})")
    return res
