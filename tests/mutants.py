"""``make mutants``: a curated mutation check. Each mutation changes one critical formula in a scratch
copy of the project; the tests that should catch it run against that copy; the table says caught or
survived. Every mutation on the list must be caught; a new formula adds a line.

Python sources only (the scratch copy reuses the built kernel): the kernel's C++ is checked through the
Python-side definitions it is compared with (the reference simulator's constants, the step order).
A mutation whose text is no longer found in its file is reported as ``stale`` (update the list).

    python -m tests.mutants [--only NAME] [--keep]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Mutation:
    name: str
    path: str
    old: str
    new: str
    tests: tuple


MUTATIONS = [
    Mutation("bee synaptic decay: Euler -> exponential", "lsmarm/backends/native.py",
             "return np.array([1.0 - dt / te, 1.0 - dt / ti, dt / cm, dt / tm, 0.0, 0.0])",
             "return np.array([math.exp(-dt / te), math.exp(-dt / ti), dt / cm, dt / tm, 0.0, 0.0])",
             ("tests/test_kernel.py::test_bee_matches_reference_1000_steps",)),
    Mutation("bee gains: tau_m and cm swapped", "lsmarm/backends/native.py",
             "return np.array([1.0 - dt / te, 1.0 - dt / ti, dt / cm, dt / tm, 0.0, 0.0])",
             "return np.array([1.0 - dt / te, 1.0 - dt / ti, dt / tm, dt / cm, 0.0, 0.0])",
             ("tests/test_kernel.py::test_varied_parameters_match_reference",)),
    Mutation("exact propagator: the current gain without (1 - Pmm)", "lsmarm/backends/native.py",
             "tm / cm * (1.0 - pmm)", "tm / cm",
             ("tests/test_kernel.py::test_exact_propagators_solve_the_linear_system",)),
    Mutation("spinnaker ring-buffer init without tau/dt", "lsmarm/backends/native.py",
             "te / dt * (1.0 - de)", "(1.0 - de)",
             ("tests/test_kernel.py::test_step_constants_against_hand_values_at_2ms",)),
    Mutation("reference clamp removed (bee)", "lsmarm/backends/reference.py",
             "vv = np.where(vv < -self.v_thresh, -self.v_thresh, vv)", "vv = vv",
             ("tests/test_kernel.py::test_bee_matches_reference_1000_steps",)),
    Mutation("reference threshold: >= becomes > (bee)", "lsmarm/backends/reference.py",
             "spk = al & (v0 >= self.v_thresh)", "spk = al & (v0 > self.v_thresh)",
             ("tests/test_kernel.py::test_bee_matches_reference_1000_steps",
              "tests/test_kernel.py::test_varied_parameters_match_reference")),
    Mutation("spinnaker refractory: ceil -> floor", "lsmarm/backends/reference.py",
             "return np.ceil(tref / float(spec.params.dt))", "return np.floor(tref / float(spec.params.dt))",
             ("tests/test_kernel.py",)),
    Mutation("readout filter decay: exp -> 1 - dt/tau", "lsmarm/readout.py",
             "return float(np.exp(-dt / tau))", "return float(1.0 - dt / tau)",
             ("tests/test_encoding_readout.py::test_filter_against_closed_form",)),
    Mutation("DTW step pattern without the diagonal", "lsmarm/metrics.py",
             "best = min(acc[i - 1, j - 1] if i and j else np.inf, acc[i - 1, j] if i else np.inf,",
             "best = min(np.inf, acc[i - 1, j] if i else np.inf,",
             ("tests/test_tasks_metrics.py",)),
    Mutation("s16.15 rounding: nearest -> floor", "spinnaker/description.py",
             "out = np.rint(scaled)", "out = np.floor(scaled)",
             ("tests/test_spinnaker_description.py",)),
    Mutation("pen offset: tip at the flange", "lsmarm/robots/baxter.py",
             "tip = p + (FLANGE + PEN_LENGTH) * z", "tip = p + FLANGE * z",
             ("tests/test_robots.py::test_world_frame_matches_thesis",)),
    Mutation("seed derivation: condition and trial swapped", "lsmarm/runner.py",
             "_name_key(condition), int(trial)])", "int(trial), _name_key(condition)])",
             ("tests/test_experiment.py::test_chapter5_gives_the_results_written_before_the_experiment_layer",
              "tests/test_runner.py")),
    Mutation("verdict always consistent", "chapters/reporting.py",
             "    if lo <= thesis <= hi:\n        word = \"consistent\"",
             "    if True:\n        word = \"consistent\"",
             ("tests/test_reporting.py",)),
    Mutation("confidence interval with a normal quantile", "lsmarm/metrics.py",
             "h = float(stats.t.ppf(0.5 + confidence / 2, x.size - 1) * sem)",
             "h = float(stats.norm.ppf(0.5 + confidence / 2) * sem)",
             ("tests/test_tasks_metrics.py::test_stats",)),
    Mutation("prediction interval from the sample instead of the large run", "chapters/reporting.py",
             "return judge(row, predictive(big, n, stat, seed=seed))",
             "return judge(row, predictive(x, n, stat, seed=seed))",
             ("tests/test_reporting.py",)),
]

_BOOT = r"""
import os, sys
sys.meta_path[:] = [f for f in sys.meta_path
                    if "Redirect" not in type(f).__name__ and "editable" not in type(f).__module__.lower()]
root = sys.argv[1]
sys.path.insert(0, root)
os.chdir(root)
import lsmarm
assert lsmarm.__file__.startswith(root), lsmarm.__file__
import pytest
sys.exit(pytest.main(["-q", "-x", "-p", "no:cacheprovider", "--no-header", "-m", "not slow"] + sys.argv[2:]))
"""


def _scratch() -> Path:
    """A copy of the tracked files plus the built kernel module."""
    tmp = Path(tempfile.mkdtemp(prefix="lsmarm-mutants-"))
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    for f in files:
        src = ROOT / f
        if src.is_file():
            dst = tmp / f
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst)
    import lsmarm._kernel as k

    shutil.copy2(k.__file__, tmp / "lsmarm" / Path(k.__file__).name)
    return tmp


def _run(root: Path, tests) -> tuple[int, float, str]:
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", _BOOT, str(root), *tests], capture_output=True, text=True)
    return r.returncode, time.perf_counter() - t0, (r.stdout + r.stderr)[-2000:]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tests.mutants", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", default=None, help="run the mutations whose name contains this text")
    ap.add_argument("--keep", action="store_true", help="keep the scratch copy")
    a = ap.parse_args(argv)
    todo = [m for m in MUTATIONS if a.only is None or a.only in m.name]
    root = _scratch()
    rows, bad = [], 0
    try:
        for m in todo:
            path = root / m.path
            text = path.read_text()
            if text.count(m.old) != 1:
                rows.append((m.name, "stale (the text is not found once)", 0.0))
                bad += 1
                continue
            rc0, _, out = _run(root, m.tests)
            if rc0 != 0:
                rows.append((m.name, f"not run: its tests fail unmutated (exit {rc0})", 0.0))
                print(f"not run  {m.name}: its tests fail unmutated:\n{out}", flush=True)
                bad += 1
                continue
            path.write_text(text.replace(m.old, m.new))
            try:
                rc, sec, _ = _run(root, m.tests)
            finally:
                path.write_text(text)
            caught = rc != 0
            rows.append((m.name, "caught" if caught else "SURVIVED", sec))
            bad += not caught
            print(f"{'caught  ' if caught else 'SURVIVED'} {m.name} ({sec:.0f} s)", flush=True)
    finally:
        if not a.keep:
            shutil.rmtree(root, ignore_errors=True)
    print("\n| mutation | result | seconds |\n|---|---|---|")
    for name, res, sec in rows:
        print(f"| {name} | {res} | {sec:.0f} |")
    print(f"\n{len(rows) - bad} of {len(rows)} mutations caught")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
