"""Running the thesis: every chapter command in turn, each in its own process.

A chapter runs as ``python -m chapters.<chapter> ... --out OUT --workers W`` (and ``--scheduler`` when the
thesis runs on a Dask cluster), so it resumes through its own result stores and a crash in one chapter
does not take the others down. Each step is timed; its status is ``done`` (exit 0 and a report written
during the step), ``no report`` (exit 0, no new report), ``failed`` (non-zero exit, with the end of its
error output), or ``missing`` (the chapter's package is absent or does not import). Where a step's
report goes is the chapter's own rule (its ``Chapter.folder`` for the step's arguments).
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from lsmarm.experiment import Experiment, RunResult
from lsmarm.results import ResultStore
from lsmarm.runner import current_scheduler

from .config import Step, after, start_rank, steps

TAIL_BYTES = 4000


@dataclass
class StepRecord:
    """What one chapter command did: its status, exit code, wall time, report path and error tail."""

    chapter: str
    label: str
    command: list
    status: str
    seconds: float
    report: str | None = None
    exit_code: int | None = None
    error: str = ""
    started: str = ""
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return asdict(self)


def step_report(step: Step) -> Path:
    """The report.json a step writes: its chapter's folder rule for the step's arguments (ValueError when the
    arguments are refused, ImportError when the chapter does not import)."""
    mod = importlib.import_module(f"chapters.{step.chapter}")
    chapter = mod.CHAPTER
    args = chapter.parser().parse_args(list(step.args))
    preset, cfg = chapter.config_from(args)
    return Path(chapter.folder(cfg, preset, args.figures)) / "report.json"


def _run_teed(cmd: list, env: dict) -> tuple[int, str]:
    """Run ``cmd`` with its output passed through (progress bars stay live); return (exit code, the end of
    its error output)."""
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, env=env)
    tail = b""
    try:
        fd = proc.stderr.fileno()
        while True:
            chunk = os.read(fd, 4096)
            if not chunk:
                break
            try:
                sys.stderr.buffer.write(chunk)
                sys.stderr.flush()
            except (AttributeError, ValueError):  # a captured stderr without a buffer
                sys.stderr.write(chunk.decode(errors="replace"))
            tail = (tail + chunk)[-TAIL_BYTES:]
        code = proc.wait()
    except BaseException:
        proc.kill()
        proc.wait()
        raise
    text = tail.decode(errors="replace").replace("\r", "\n")
    lines = [ln for ln in text.splitlines() if ln.strip()]
    return code, "\n".join(lines[-12:])


def run_step(step: Step, out: str | Path, workers: int | None = None, scheduler: str | None = None,
             progress: bool = True, repair: bool = False, author_data: str | Path | None = None) -> StepRecord:
    """Run one chapter command (see the module docstring); never raises for the chapter's own failure."""
    started = time.strftime("%Y-%m-%d %H:%M:%S")
    cmd = [sys.executable, "-m", f"chapters.{step.chapter}", *step.args, "--out", str(out)]
    if workers is not None:
        cmd += ["--workers", str(int(workers))]
    if scheduler:
        cmd += ["--scheduler", scheduler]
    if author_data:
        cmd += ["--author-data", str(author_data)]
    if repair:
        cmd.append("--repair")
    if not progress:
        cmd.append("--quiet")
    shown = ["python", *cmd[1:]]
    if importlib.util.find_spec(f"chapters.{step.chapter}") is None:
        return StepRecord(step.chapter, step.label, shown, "missing", 0.0, error=f"no package chapters.{step.chapter}",
                          started=started)
    try:
        report = step_report(step)
    except SystemExit as e:  # the command line refused the step's arguments
        return StepRecord(step.chapter, step.label, shown, "failed", 0.0, exit_code=int(e.code or 2),
                          error="the chapter's command line refused the step's arguments", started=started)
    except ValueError as e:  # the chapter's configuration refused them
        return StepRecord(step.chapter, step.label, shown, "failed", 0.0, exit_code=2,
                          error=f"the chapter refused the step's configuration: {e}", started=started)
    except Exception as e:  # the chapter does not import (e.g. being written)
        return StepRecord(step.chapter, step.label, shown, "missing", 0.0,
                          error=f"chapters.{step.chapter} does not import: {type(e).__name__}: {e}"[:2000],
                          started=started)
    print(f"== {step.label}: {' '.join(shown)}", file=sys.stderr, flush=True)
    t0 = time.time()
    before = report.stat().st_mtime if report.exists() else None
    env = dict(os.environ)
    # commands run at once may want a result folder another holds for a moment (chapter 6's readouts): wait
    env.setdefault("LSMARM_LOCK_WAIT", "3600")
    code, tail = _run_teed(cmd, env)
    seconds = round(time.time() - t0, 2)
    fresh = report.exists() and report.stat().st_mtime >= t0 and report.stat().st_mtime != before
    if code != 0:
        status = "failed"
    else:
        status = "done" if fresh else "no report"
    rec = StepRecord(step.chapter, step.label, shown, status, seconds, report=str(report) if fresh else None,
                     exit_code=code, error=tail if code != 0 else "", started=started)
    print(f"== {step.label}: {status} in {seconds:.1f} s", file=sys.stderr, flush=True)
    return rec


class ThesisExperiment(Experiment):
    """The thesis as an experiment: its run is every chapter's command (:func:`run_step`); its store records
    each run's steps and times (the chapters' trials are in the chapters' own stores)."""

    prefix = "thesis"
    desc = "thesis"

    def steps(self) -> list[Step]:
        return steps(self.config, self.author_data)

    def run(self, out: str | Path = "results", workers: int | None = None, progress: bool = True,
            repair: bool = False) -> RunResult:
        from lsmarm.bench import machine

        t0 = time.perf_counter()
        store = ResultStore(out, self.store_name(), self.store_config())
        store.acquire()  # one thesis run at a time on this folder (each chapter also locks its own)
        scheduler = current_scheduler()
        try:
            plan = self.steps()
            records = self._run_plan(plan, out, workers, scheduler, progress, repair)
            seconds = time.perf_counter() - t0
            store.note(thesis_steps=[{"label": r.label, "status": r.status, "seconds": r.seconds} for r in records],
                       wall_seconds=round(seconds, 2), workers=workers, scheduler=scheduler,
                       concurrent=int(self.config.concurrent))
        finally:
            store.close()
        return RunResult(self.config, store, self, {}, {}, seconds,
                         extras={"steps": records, "machine": machine(), "workers": workers, "scheduler": scheduler,
                                 "concurrent": int(self.config.concurrent)})

    def _run_plan(self, plan: list[Step], out, workers, scheduler, progress: bool, repair: bool) -> list[StepRecord]:
        """Every step of ``plan``, ``config.concurrent`` at a time, each once the steps it waits for
        (:func:`~chapters.thesis.config.after`) have ended (whatever their status); the records in plan order."""
        import threading

        waits = after(plan)
        records: list = [None] * len(plan)
        started: set = set()
        lock = threading.Condition()
        slots = max(1, int(self.config.concurrent))
        running = 0

        def work(k: int) -> None:
            nonlocal running
            try:
                rec = run_step(plan[k], out, workers, scheduler, progress, repair, self.author_data)
            except BaseException as e:  # noqa: BLE001 - recorded, the others go on
                rec = StepRecord(plan[k].chapter, plan[k].label, [], "failed", 0.0, error=f"{type(e).__name__}: {e}")
            with lock:
                records[k] = rec
                running -= 1
                lock.notify_all()

        threads = []
        with lock:
            while len(started) < len(plan):
                ready = [k for k in range(len(plan)) if k not in started
                         and all(records[j] is not None for j in waits[k])]
                if running < slots and ready:
                    k = min(ready, key=lambda i: (start_rank(plan[i]), i))
                    started.add(k)
                    running += 1
                    if progress:
                        print(f"== thesis step {len(started)}/{len(plan)}", file=sys.stderr, flush=True)
                    t = threading.Thread(target=work, args=(k,), name=f"thesis-{plan[k].label}", daemon=True)
                    threads.append(t)
                    t.start()
                    continue
                lock.wait()
        for t in threads:
            t.join()
        return records
