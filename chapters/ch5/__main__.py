"""Command line of chapter 5: ``python -m chapters.ch5 [options]`` (``--help`` lists them)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .config import BACKENDS, DEMO, LIQUIDS, READOUTS, THESIS, Ch5Config


def parse(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m chapters.ch5", description=__doc__)
    p.add_argument("--demo", action="store_true", help="the quick demo: square only, 20 training trials, 5 tests")
    p.add_argument("--shapes", nargs="+", help="shapes to run (square triangle circle)")
    p.add_argument("--train-trials", type=int, help="teacher-forced trials per liquid (thesis 100)")
    p.add_argument("--trials", type=int, help="parallel and serial test trials per shape (thesis 10)")
    p.add_argument("--steps", type=int, help="closed-loop steps per test trial (thesis 2000)")
    p.add_argument("--noise", type=float, help="noise current sigma in nA (thesis 1.0)")
    p.add_argument("--backend", choices=BACKENDS, help="simulator (default native)")
    p.add_argument("--liquids", choices=LIQUIDS, help="the author's liquid seeds or fresh random liquids")
    p.add_argument("--readouts", choices=READOUTS,
                   help="train our readouts, or run the author's stored readouts on our re-created liquids")
    p.add_argument("--author-data", help="folder of the author's data (or set LSMARM_AUTHOR_DATA)")
    p.add_argument("--seed", type=int, help="root seed (default 0)")
    p.add_argument("--ik", choices=("start", "vertical"), help="teacher pen orientation (default start)")
    p.add_argument("--teacher", choices=("ik", "vrep"),
                   help="train on our IK joints (default) or the author's V-REP joints (needs the author's data)")
    p.add_argument("--workers", type=int, help="worker processes (default: all cores)")
    p.add_argument("--out", default="results", help="results folder (default results/)")
    p.add_argument("--figures", default=None, help="figures/report folder (default figures/ch5, demo figures/demo)")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    return p.parse_args(argv)


def config_from(args: argparse.Namespace) -> Ch5Config:
    base = DEMO if args.demo else THESIS
    changes = {k: v for k, v in {
        "shapes": tuple(args.shapes) if args.shapes else None, "train_trials": args.train_trials,
        "test_trials": args.trials, "steps": args.steps, "noise_sigma": args.noise, "backend": args.backend,
        "liquids": args.liquids, "readouts": args.readouts, "seed": args.seed, "ik": args.ik,
        "teacher": args.teacher}.items() if v is not None}
    return base.replace(**changes)


def main(argv=None) -> int:
    args = parse(argv)
    try:
        cfg = config_from(args)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    from . import experiment, figures, report

    t0 = time.perf_counter()
    try:
        result = experiment.run(cfg, out=args.out, workers=args.workers, progress=not args.quiet,
                                author_data=args.author_data)
    except (ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    analysis = experiment.analyse(result)
    folder = Path(args.figures or ("figures/demo" if args.demo else "figures/ch5"))
    if cfg.readouts == "author":
        folder = folder / "author-readouts"
    elif cfg.teacher == "vrep":
        folder = folder / "vrep-teacher"
    extra = experiment.extra_outputs(result, analysis, folder, args.author_data)
    sections = list(extra.get("sections", []))
    if not args.no_figures:
        paths, warnings = figures.make_all(result, analysis, folder)
        if warnings:
            sections.append(("Warnings", "\n".join(f"- {w}" for w in warnings)))
        print(f"{len(paths)} figure files in {folder}/")
    md, js = report.write(result, analysis, folder, sections)
    for shape, a in analysis.items():
        for m in ("parallel", "serial"):
            print(f"{shape:9s} {m:8s}: raw DTW mean {a['raw'][m].mean():7.2f} m, normalised "
                  f"{a['norm'][m].mean():.2f}, Z max-delta {a['z_max_delta_mm'][m].max():.2f} mm")
    print(f"report: {md} (and {js.name}); results: {result['store'].folder}; "
          f"{time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
