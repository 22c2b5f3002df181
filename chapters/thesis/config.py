"""The whole thesis's configuration: which chapters run, with or without the runs ``make chapterN`` adds,
the root seed, and the demo (each chapter's reduced preset).

What each chapter runs (:func:`steps`) follows the Makefile's chapter targets (``concurrent`` of them at a
time, :func:`after` says which wait for which): chapter 3's thesis run
and its ``--hold`` preset; chapter 4; chapter 5 (and, with the author's data, its V-REP-teacher and
author-readout runs); chapters 6 and 7 (the author's readouts first, with the author's data); the
SpiNNaker portability study. The demo (the field ``reduced``) runs every chapter's ``--demo`` preset and
the study's ``--quick``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from lsmarm.experiment import ChapterConfig, param

CHAPTERS = ("ch3", "ch4", "ch5", "ch6", "ch7", "portability")
"""Every chapter of the thesis (packages under ``chapters/``) and the portability study, in order."""

TITLES = {"ch3": "Chapter 3: the torque-controlled 2-DOF arm", "ch4": "Chapter 4: Baxter draws lines",
          "ch5": "Chapter 5: parallel vs serial ensembles", "ch6": "Chapter 6: Modular vs Monolithic under noise",
          "ch7": "Chapter 7: decimation of connections, neurons, columns",
          "portability": "SpiNNaker portability study"}


@dataclass(frozen=True)
class ThesisConfig(ChapterConfig):
    """One run of the whole thesis."""

    chapters: tuple = param(CHAPTERS, "the chapters to run, in this order", choices=CHAPTERS)
    variants: bool = param(True, "also the runs make chapterN adds: chapter 3's hold preset; with the author's "
                                 "data, chapter 5's V-REP teacher and the author's readouts in chapters 5-7")
    reduced: bool = param(False, "every chapter's reduced demo preset (the portability study's --quick) instead of "
                              "the thesis's counts")
    seed: int = param(0, "root seed passed to every chapter", low=0, high=2 ** 32 - 1)
    concurrent: int = param(2, "chapter commands run at the same time, each with the given workers (a command "
                               "starts once the commands it reads have ended: chapter 7 and the portability "
                               "study read chapter 6's result folder; one chapter's commands run in turn); "
                               "1 runs every command in turn", low=1, high=16)


THESIS = ThesisConfig()
DEMO = ThesisConfig(reduced=True, variants=False)


READS = {"ch7": ("ch6",), "portability": ("ch6",)}
"""The chapters whose result folders a chapter's commands read (they start after those chapters' commands)."""
START_ORDER = ("ch6", "portability", "ch3", "ch7", "ch5", "ch4")
"""Which ready command starts first when commands run at once: the longest first, and chapter 6 early (two
chapters wait for it), so that the short ones fill the end."""


@dataclass(frozen=True)
class Step:
    """One chapter command: ``python -m chapters.<chapter> <args>``; ``label`` names it in the report."""

    chapter: str
    label: str
    args: tuple = ()


def author_data_here(author_data: str | Path | None) -> bool:
    """Whether the author's data folder is given (``--author-data`` or LSMARM_AUTHOR_DATA) and exists."""
    import os

    path = author_data or os.environ.get("LSMARM_AUTHOR_DATA")
    return bool(path) and Path(path).is_dir()


def steps(config: ThesisConfig, author_data: str | Path | None = None) -> list[Step]:
    """The chapter commands of ``config``, in order (see the module docstring)."""
    author = config.variants and not config.reduced and author_data_here(author_data)
    seed = ("--seed", str(config.seed)) if config.seed != THESIS.seed else ()
    out: list[Step] = []
    for ch in config.chapters:
        if config.reduced:
            out.append(Step(ch, ch, ("--quick",) + seed if ch == "portability" else ("--demo",) + seed))
            continue
        if ch in ("ch6", "ch7") and author:  # the author's readouts first (chapter 7 reads chapter 6's folder)
            extra = ("--level-max", "1.0") if ch == "ch6" else ()
            out.append(Step(ch, f"{ch} author-readouts", ("--readouts", "author") + extra))
        out.append(Step(ch, ch, seed))
        if ch == "ch3" and config.variants:
            out.append(Step(ch, "ch3 hold", ("--hold",) + seed))
        if ch == "ch5" and author:
            out.append(Step(ch, "ch5 vrep-teacher", ("--teacher", "vrep") + seed))
            out.append(Step(ch, "ch5 author-readouts", ("--readouts", "author")))
    return out


def after(plan: list[Step]) -> list[set]:
    """For each step of ``plan`` the indices of the earlier steps it waits for: its own chapter's (they share
    result folders) and those of the chapters it reads (:data:`READS`)."""
    out = []
    for k, st in enumerate(plan):
        need = {st.chapter, *READS.get(st.chapter, ())}
        out.append({j for j in range(k) if plan[j].chapter in need})
    return out


def start_rank(step: Step) -> int:
    """Start priority of a ready step (lower first; :data:`START_ORDER`)."""
    return START_ORDER.index(step.chapter) if step.chapter in START_ORDER else len(START_ORDER)
