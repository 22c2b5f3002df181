"""The whole thesis (``make thesis``, chapters.thesis): the steps follow the Makefile's chapter targets, a
missing or failing chapter is reported and not fatal, and the top-level report aggregates synthetic
chapter reports: every row, its verdict's class, the conclusions that hold and those that do not, the
wall times and the machine."""

import json

import numpy as np
import pytest

from chapters import reporting as R
from chapters.thesis import CHAPTER, folder
from chapters.thesis import experiment as TE
from chapters.thesis import report as TR
from chapters.thesis.config import DEMO, THESIS, Step, steps


def test_verdict_classes_follow_the_row_builders():
    rng = np.random.default_rng(0)
    a, b = rng.normal(0, 1, 60), rng.normal(3, 1, 60)
    cases = [
        (R.claim_row("c", "t", 1, True, "d"), "holds"),
        (R.claim_row("c", "t", 1, False, "d"), "does not hold"),
        (R.claim_row("c", "t", 1, None, "d"), "no verdict"),
        (R.comparison_row("x", a, b, "a < b"), "holds"),
        (R.comparison_row("x", a, b, "a > b"), "does not hold"),
        (R.comparison_row("x", a[:3], a[:3][::-1] + 0.01, "a < b"), "partly"),
        (R.comparison_row("x", a, a + 0.001, "a = b"), "holds"),
        (R.equivalence_row("e", 1 + a ** 2, (1 + a ** 2) * 1.001), "holds"),
        (R.equivalence_row("e", 1 + a ** 2, (1 + a ** 2) * 1.5), "does not hold"),
    ]
    for lo, hi, thesis in ((0.0, 1.0, 0.5), (0.0, 1.0, 2.0), (0.0, 1.0, -1.0)):
        row = R.Row("s", thesis, 0.5, R.verdict_for(thesis, (lo, hi), 50.0))
        cases.append((row, "holds" if lo <= thesis <= hi else "does not hold"))
    for row, want in cases:
        assert TR.verdict_class(R.row_dict(row)) == want, (row.verdict, want)
    mixed = {"verdict": "text 2.1: ours lower (...); caption 0.55: consistent (...)",
             "extra": {"readings": {"text": {"verdict": "ours lower (thesis at percentile 100.0)"},
                                    "caption": {"verdict": "consistent (thesis at percentile 3.6)"}}}}
    assert TR.verdict_class(mixed) == "mixed"
    assert TR.verdict_class({"verdict": "differs by -0.042 mm"}) == TR.verdict_class({"verdict": "differs"}) == "does not hold"
    assert TR.verdict_class({"verdict": "equal to 0.01 mm"}) == "holds"
    assert TR.verdict_class({"verdict": "something new"}) == "unclassified"


def _reports(tmp_path):
    rows4 = [R.claim_row("line 2 lags", "lags", 75, True, "lag > 50 ms"),
             R.claim_row("error does not grow", "flat", 0.1, False, "slope < 0"),
             R.Row("line 1 DTW mean", 0.5, 0.4, R.verdict_for(0.5, (0.3, 0.6), 40.0), n=10, N=100)]
    rows5 = [R.comparison_row("parallel vs serial", np.arange(20.0), np.arange(20.0) + 30, "a < b"),
             R.Row("square DTW", 0.2, 0.18, R.verdict_for(0.2, (0.25, 0.4), 0.0), n=10, N=100),
             R.Row("no number", None, 1.0, "n/a (the thesis reports no value)")]
    R.write_report(tmp_path / "ch4", "Chapter 4", {}, rows4)
    R.write_report(tmp_path / "ch5", "Chapter 5", {}, rows5)
    return [{"chapter": "ch4", "label": "ch4", "status": "done", "seconds": 61.5, "report": str(tmp_path / "ch4" / "report.json")},
            {"chapter": "ch5", "label": "ch5", "status": "done", "seconds": 300.0, "report": str(tmp_path / "ch5" / "report.json")},
            {"chapter": "ch3", "label": "ch3", "status": "missing", "seconds": 0.0, "report": None,
             "error": "chapters.ch3 does not import: ImportError: x"},
            {"chapter": "ch6", "label": "ch6", "status": "failed", "seconds": 12.0, "report": None, "exit_code": 1,
             "error": "Traceback ...\nRuntimeError: boom"}]


def test_aggregate_on_synthetic_reports(tmp_path):
    recs = _reports(tmp_path)
    machine = {"cpu": "Test CPU", "cores": 2, "usable_cores": 2, "isa": "avx2", "platform": "Linux", "python": "3.11",
               "load_average": [1.0, 2.0, 3.0]}
    data = TR.aggregate(recs, machine)
    assert data["wall_seconds"] == 373.5 and data["machine"]["cpu"] == "Test CPU"
    assert data["totals"] == {"holds": 3, "partly": 0, "does not hold": 2, "mixed": 0, "no verdict": 1, "unclassified": 0}
    by = {e["label"]: e for e in data["steps"]}
    assert by["ch4"]["rows"] == 3 and by["ch4"]["counts"]["holds"] == 2 and by["ch5"]["counts"]["does not hold"] == 1
    assert by["ch3"]["rows"] == 0 and by["ch3"]["status"] == "missing" and by["ch6"]["status"] == "failed"
    assert [r["quantity"] for r in data["conclusions_hold"]] == ["line 2 lags", "parallel vs serial"]
    assert [r["quantity"] for r in data["conclusions_do_not_hold"]] == ["error does not grow"]
    assert len(data["rows"]) == 6 and data["chapters"]["ch5"]["seconds"] == 300.0
    md, js = TR.write(data, tmp_path / "thesis")
    text = md.read_text()
    for q in ("line 2 lags", "error does not grow", "line 1 DTW mean", "parallel vs serial", "square DTW", "no number"):
        assert q in text
    assert "Test CPU" in text and "avx2" in text and "RuntimeError: boom" in text and "6.2 min" in text
    assert text.index("## Conclusions that hold") < text.index("| ch4 | line 2 lags") < text.index(
        "## Conclusions that do not hold") < text.index("| ch4 | error does not grow")
    assert json.loads(js.read_text())["totals"]["holds"] == 3
    # a step that says done but whose report is not a report is named, not trusted
    (tmp_path / "bad.json").write_text("{")
    bad = TR.aggregate([{"chapter": "ch7", "label": "ch7", "status": "done", "seconds": 1, "report": str(tmp_path / "bad.json")}],
                       machine)
    assert bad["steps"][0]["status"] == "unreadable report" and bad["rows"] == []


def test_steps_follow_the_makefile(tmp_path, monkeypatch):
    monkeypatch.delenv("LSMARM_AUTHOR_DATA", raising=False)  # without the author's data (CI sets it)
    assert [s.label for s in steps(THESIS)] == ["ch3", "ch3 hold", "ch4", "ch5", "ch6", "ch7", "portability"]
    with_author = steps(THESIS, tmp_path)
    assert [s.label for s in with_author] == ["ch3", "ch3 hold", "ch4", "ch5", "ch5 vrep-teacher", "ch5 author-readouts",
                                              "ch6 author-readouts", "ch6", "ch7 author-readouts", "ch7", "portability"]
    assert with_author[6].args == ("--readouts", "author", "--level-max", "1.0")
    assert [s.args for s in steps(DEMO)] == [("--demo",)] * 5 + [("--quick",)]
    assert steps(THESIS.replace(seed=3, chapters=("ch4",))) == [Step("ch4", "ch4", ("--seed", "3"))]
    assert TE.step_report(Step("ch5", "ch5", ("--demo",))).as_posix() == "figures/demo/report.json"
    assert TE.step_report(Step("ch5", "ch5", ("--teacher", "vrep"))).as_posix() == "figures/ch5/vrep-teacher/report.json"
    assert str(folder(THESIS, "thesis")) == "figures/thesis" and str(folder(DEMO, "demo")) == "figures/thesis/demo"
    with pytest.raises(ValueError, match="chapters=.*unknown"):
        THESIS.replace(chapters=("ch9",))


def test_a_missing_or_failing_chapter_is_reported_not_fatal(tmp_path, monkeypatch, capsys):
    afile = tmp_path / "a-file"
    afile.write_text("")
    plan = [Step("ch99", "ch99"), Step("ch5", "ch5 refused", ("--seed", "-1")), Step("ch5", "ch5 failing", ("--demo",))]
    monkeypatch.setattr(TE.ThesisExperiment, "steps", lambda self: plan)
    # the failing step's chapter gets --out a-file (refused by the chapter's own command, exit 2)
    real = TE.run_step
    monkeypatch.setattr(TE, "run_step", lambda step, out, *a, **k: real(step, afile if "failing" in step.label else out, *a, **k))
    code = CHAPTER.main(["--chapters", "ch5", "--out", str(tmp_path / "r"), "--figures", str(tmp_path / "fig"), "--quiet",
                         "--scheduler", "tcp://127.0.0.1:9"])
    assert code == 0
    data = json.loads((tmp_path / "fig" / "report.json").read_text())
    st = {e["label"]: e for e in data["steps"]}
    assert st["ch99"]["status"] == "missing"
    assert st["ch5 refused"]["status"] == "failed" and "seed=-1 is out of range" in st["ch5 refused"]["error"]
    assert st["ch5 failing"]["status"] == "failed" and st["ch5 failing"]["exit_code"] == 2
    assert "is a file" in st["ch5 failing"]["error"]
    # every chapter gets the thesis's scheduler and workers
    assert "--scheduler tcp://127.0.0.1:9" in " ".join(st["ch5 failing"]["command"])
    assert data["context"]["scheduler"] == "tcp://127.0.0.1:9"
    assert data["rows"] == [] and data["machine"]["cores"] >= 1
    md = (tmp_path / "fig" / "report.md").read_text()
    assert "Steps that did not give a report" in md and "ch99" in md


def test_commands_run_at_once_wait_for_what_they_read(tmp_path, monkeypatch):
    """Two commands at a time: chapter 7 and the study start after chapter 6's commands, one chapter's commands
    run in turn, never more than two at once, and the records stay in plan order."""
    import threading
    import time as _t

    from chapters.thesis.config import after

    monkeypatch.delenv("LSMARM_AUTHOR_DATA", raising=False)
    plan = steps(THESIS, tmp_path)  # with the author-data steps: several commands per chapter
    waits = after(plan)
    label = [s.label for s in plan]
    assert {label[j] for j in waits[label.index("ch7")]} == {"ch6 author-readouts", "ch6", "ch7 author-readouts"}
    assert {label[j] for j in waits[label.index("portability")]} == {"ch6 author-readouts", "ch6"}
    assert waits[label.index("ch4")] == set() and waits[label.index("ch3 hold")] == {label.index("ch3")}
    spans, lock = {}, threading.Lock()

    def fake(step, *a, **k):
        with lock:
            spans[step.label] = [_t.perf_counter(), None]
        _t.sleep(0.02 if step.chapter != "ch6" else 0.08)
        with lock:
            spans[step.label][1] = _t.perf_counter()
        return TE.StepRecord(step.chapter, step.label, [], "done", 0.01)

    monkeypatch.setattr(TE, "run_step", fake)
    exp = TE.ThesisExperiment(THESIS, tmp_path)
    recs = exp._run_plan(plan, tmp_path / "r", None, None, False, False)
    assert [r.label for r in recs] == label
    for k, st in enumerate(plan):
        for j in waits[k]:
            assert spans[label[j]][1] <= spans[st.label][0], (label[j], st.label)
    edges = sorted([(a, 1) for a, _ in spans.values()] + [(b, -1) for _, b in spans.values()], key=lambda e: (e[0], e[1]))
    depth = peak = 0
    for _, d in edges:
        depth += d
        peak = max(peak, depth)
    assert peak == 2  # two at once, never three
    one = TE.ThesisExperiment(THESIS.replace(concurrent=1), tmp_path)._run_plan(plan, tmp_path / "r", None, None, False, False)
    assert [r.label for r in one] == label
