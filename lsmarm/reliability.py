"""Reliability probes of the result store and the runner (``make reliability``).

``python -m lsmarm.reliability --out figures/reliability`` runs every probe and writes a table (probe,
result, detail) as ``reliability.md`` and ``reliability.json``; it exits non-zero if a probe fails.
``--only a,b`` runs some of them; ``--kills`` / ``--rounds`` set the sizes (defaults: 20 SIGKILLs, 50
rounds). The probes (each a function returning a :class:`Probe`; the slow tests call them too):

- ``concurrent_writers``: two processes open one store and save batches in a loop at the same moment,
  many times; every manifest must stay readable and every batch listed and intact.
- ``concurrent_runs``: two identical runs started together on one folder: one runs, the other is
  refused with a message naming it (or finds the work done); the results equal an uninterrupted run's.
- ``kill_resume_runner`` / ``kill_resume_chapter``: a run (the runner with a process pool; a small
  chapter through its command line, on the native kernel) is killed with SIGKILL at random moments and
  resumed each time; the final results equal an uninterrupted run's bit for bit, no temporary file is
  left and no pool worker outlives its run.
- ``code_change``: a copy of the packages runs half a run, a model default (``v_thresh``) is changed in
  the copy, and the resumed run must be refused naming the file and the default; continuing with
  ``LSMARM_RESUME_ACROSS_CODE_CHANGE=1`` must record the mix.
- ``corrupt_batch``, ``deleted_manifest``, ``bad_manifests``: a batch rewritten with zeroed values, a
  truncated one, a deleted manifest, manifests that are a JSON list, ``{}`` or truncated: each is named
  in a message (no traceback) and ``--repair`` recomputes exactly the affected trials.
- ``workers_die_with_parent``: the pool's workers end within seconds of their run's SIGKILL.

The child processes the probes start are this module's own commands (``_run``, ``_write``,
``chapter``), so a probe runs whatever code is installed.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import sysconfig
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .experiment import Chapter, ChapterConfig, Condition, Ensemble, Experiment, Outputs, param
from .results import ResultStore, StoreError, StoreLockedError
from .runner import run_trials

# --------------------------------------------------------------------------------------------------
# what the child processes run


def probe_trial(context, condition, trial, seed):
    """A runner trial: a few arrays from its seed after a short sleep; appends ``<pid> <trial>`` to the
    context's marker file (which worker ran which trial)."""
    rng = np.random.default_rng(seed)
    marker = context.get("marker")
    if marker:
        with open(marker, "a") as f:
            f.write(f"{os.getpid()} {condition.get('name', '')} {trial}\n")
    time.sleep(float(context.get("sleep", 0.0)) * rng.uniform(0.5, 1.5))
    return {"x": rng.standard_normal(32), "k": np.int64(rng.integers(1 << 40)),
            "m": rng.integers(0, 255, (3, 5), dtype=np.uint8)}


CONDITIONS = {"a": {"name": "a"}, "b": {"name": "b"}}


@dataclass(frozen=True)
class ProbeConfig(ChapterConfig):
    """A small chapter on the native kernel: two conditions of closed-loop trials of two liquids."""

    trials: int = param(6, "closed-loop trials per condition", low=1, high=1000)
    steps: int = param(200, "closed-loop steps per trial", low=1, high=100000)
    seed: int = param(0, "root seed", low=0, high=2 ** 32 - 1)


class ProbeExperiment(Experiment):
    """Closed loops of two copies of the chapter-5 square liquid with fixed random readouts."""

    prefix = "reliability"
    seed_key = "reliability"
    desc = "reliability"

    def prepare(self) -> None:
        from .encoding import baxter_code
        from .liquid import bee_liquid

        self.spec = bee_liquid([8504, 6373, 6528, 9820, 4728])
        self.code = baxter_code()
        rng = np.random.default_rng([int(self.config.seed), 15])
        self.readouts_ = [(rng.normal(0.0, 0.02, (4, self.spec.n)), rng.normal(0.0, 0.1, 4)) for _ in range(2)]

    def test_conditions(self):
        return [Condition(shape="probe", mode="parallel", tags=(("noise", s),)) for s in (0.5, 1.0)]

    def test_trials(self, condition):
        return int(self.config.trials)

    def ensemble(self, condition, trial, seed):
        from .backends import ClosedLoopTask

        task = ClosedLoopTask(code=self.code, readouts=self.readouts_, bias=np.zeros(4), range_=np.ones(4),
                              start=np.zeros(4), steps=int(self.config.steps), mode="parallel")
        return Ensemble([self.spec, self.spec], task, noise_sigma=float(condition.tag("noise")))

    def record(self, condition, trial, result):
        marker = os.environ.get("LSMARM_PROBE_MARKER")
        if marker:
            with open(marker, "a") as f:
                f.write(f"{os.getpid()} {condition.name} {trial}\n")
        return {"command": result.command}


CHAPTER = Chapter(
    prog="python -m lsmarm.reliability chapter", description="the reliability probes' small chapter",
    config=ProbeConfig, presets={"probe": ProbeConfig()}, experiment=lambda cfg, author_data: ProbeExperiment(cfg),
    outputs=lambda result, folder, figures=True: Outputs(lines=[f"{sum(map(len, result.tests.values()))} trials"]),
    folder=lambda cfg, preset, base: Path(base) if base else Path(tempfile.gettempdir()))


def _child_run(argv) -> int:
    """``_run``: run_trials of :func:`probe_trial` on one store (exit 0; 2 refused; 3 locked)."""
    ap = argparse.ArgumentParser(prog="_run")
    ap.add_argument("--root", required=True)
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--batch-size", type=int, default=1)
    ap.add_argument("--sleep", type=float, default=0.0)
    ap.add_argument("--marker", default=None)
    ap.add_argument("--wait", type=float, default=0.0)
    ap.add_argument("--repair", action="store_true")
    a = ap.parse_args(argv)
    try:
        store = ResultStore(a.root, "probe", {"probe": 1}, wait=a.wait)
        run_trials(probe_trial, store, {"sleep": a.sleep, "marker": a.marker}, CONDITIONS, a.trials,
                   workers=a.workers, batch_size=a.batch_size, progress=False, repair=a.repair)
    except StoreLockedError as e:
        print(f"error: {e}", file=sys.stderr)
        return 3
    except StoreError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


def _child_write(argv) -> int:
    """``_write``: in each of ``rounds`` folders, open the store and save ``batches`` batches in a loop."""
    ap = argparse.ArgumentParser(prog="_write")
    ap.add_argument("--root", required=True)
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--batches", type=int, default=10)
    ap.add_argument("--offset", type=int, default=0)
    ap.add_argument("--wait", type=float, default=60.0)
    ap.add_argument("--start", type=float, default=0.0, help="time.time() to start at")
    a = ap.parse_args(argv)
    time.sleep(max(0.0, a.start - time.time()))
    refused = 0
    for r in range(a.rounds):
        try:
            with ResultStore(a.root, f"round{r:03d}", {"probe": "writers"}, wait=a.wait) as store:
                for b in range(a.batches):
                    t = 2 * b + a.offset
                    store.save_batch("c", {t: {"v": np.full(64, t, dtype=np.int64)}})
                    store.note(writer=a.offset, batch=b)
        except StoreLockedError:
            refused += 1
    print(json.dumps({"refused": refused}))
    return 0


# --------------------------------------------------------------------------------------------------
# helpers


@dataclass
class Probe:
    """One probe's outcome: passed or not, a line of detail, seconds taken, and numbers."""

    probe: str
    passed: bool
    detail: str
    seconds: float = 0.0
    numbers: dict = field(default_factory=dict)

    @property
    def result(self) -> str:
        return ("pass: " if self.passed else "FAIL: ") + self.detail


def store_digests(root: str | Path) -> dict[str, str]:
    """{<experiment>/<condition>/<t{trial}__{field}>: sha256 of dtype, shape and bytes} under ``root``."""
    out = {}
    for exp in sorted(Path(root).iterdir()):
        if not exp.is_dir():
            continue
        for f in sorted(exp.rglob("*.npz")):
            with np.load(f, allow_pickle=False) as z:
                for k in sorted(z.files):
                    a = z[k]
                    h = hashlib.sha256(a.dtype.str.encode() + str(a.shape).encode()
                                       + np.ascontiguousarray(a).tobytes()).hexdigest()
                    out[f"{exp.name}/{f.parent.name}/{k}"] = h
    return out


def _cmd(*args) -> list[str]:
    return [sys.executable, "-m", "lsmarm.reliability", *map(str, args)]


def _env(**extra) -> dict:
    env = dict(os.environ)
    env.pop("LSMARM_RESUME_ACROSS_CODE_CHANGE", None)
    env.pop("LSMARM_LOCK_WAIT", None)
    env.update({k: str(v) for k, v in extra.items()})
    return env


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False
    except OSError:
        return True


def _pids(marker: Path, exclude: int | None = None) -> set[int]:
    if not marker.exists():
        return set()
    return {int(line.split()[0]) for line in marker.read_text().splitlines() if line.strip()} - {exclude}


def _wait_gone(pids, timeout: float = 5.0) -> set[int]:
    deadline = time.time() + timeout
    alive = {p for p in pids if _alive(p)}
    while alive and time.time() < deadline:
        time.sleep(0.05)
        alive = {p for p in alive if _alive(p)}
    return alive


def _tmp_files(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*.tmp"))


def _verified(root: Path, experiment: str, config: dict) -> tuple[bool, str]:
    try:
        store = ResultStore(root, experiment, config)
        problems = store.verify()
        if problems:
            return False, "; ".join(p.describe() for p in problems)
        return True, ""
    except StoreError as e:
        return False, str(e).splitlines()[0]


# --------------------------------------------------------------------------------------------------
# the probes


def concurrent_writers(rounds: int = 50, batches: int = 10, work: Path | None = None) -> Probe:
    """Two processes write one store at once (each round a fresh folder), ``rounds`` times."""
    t0 = time.time()
    with tempfile.TemporaryDirectory(dir=work) as tmp:
        root = Path(tmp)
        start = time.time() + 1.5
        procs = [subprocess.Popen(_cmd("_write", "--root", root, "--rounds", rounds, "--batches", batches,
                                       "--offset", k, "--wait", 120, "--start", start), env=_env(),
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for k in (0, 1)]
        outs = [p.communicate(timeout=600) for p in procs]
        bad = [f"writer {k} exited {p.returncode}: {o[1].strip().splitlines()[-1:]}" for k, (p, o) in
               enumerate(zip(procs, outs)) if p.returncode != 0]
        good = 0
        for r in range(rounds):
            ok, why = _verified(root, f"round{r:03d}", {"probe": "writers"})
            if not ok:
                bad.append(f"round {r}: {why}")
                continue
            rows = ResultStore(root, f"round{r:03d}", {"probe": "writers"}).load("c")
            want = set(range(2 * batches))
            if set(rows) != want or any(not np.array_equal(rows[t]["v"], np.full(64, t)) for t in rows):
                bad.append(f"round {r}: trials {sorted(set(rows) ^ want)} wrong")
                continue
            good += 1
        tmps = _tmp_files(root)
        if tmps:
            bad.append(f"temporary files left: {tmps[:3]}")
    n = 2 * batches * rounds
    detail = (f"{rounds} rounds of 2 writers x {batches} batches started together: {good}/{rounds} manifests "
              f"readable with all {2 * batches} batches listed and intact ({n} batches in all)")
    return Probe("concurrent_writers", not bad, detail + ("" if not bad else "; " + "; ".join(bad[:3])),
                 time.time() - t0, {"rounds": rounds, "good": good})


def concurrent_runs(rounds: int = 10, work: Path | None = None) -> Probe:
    """Two identical runs started together on one folder, ``rounds`` times."""
    t0 = time.time()
    outcomes = {"one refused naming the other": 0, "both finished (one after the other)": 0}
    bad = []
    with tempfile.TemporaryDirectory(dir=work) as tmp:
        ref = Path(tmp) / "ref"
        subprocess.run(_cmd("_run", "--root", ref, "--trials", 8), env=_env(), check=True)
        want = store_digests(ref)
        for r in range(rounds):
            root = Path(tmp) / f"r{r}"
            procs = [subprocess.Popen(_cmd("_run", "--root", root, "--trials", 8, "--workers", 2, "--sleep", 0.02),
                                      env=_env(), stderr=subprocess.PIPE, text=True) for _ in range(2)]
            errs = [p.communicate(timeout=300)[1] for p in procs]
            codes = sorted(p.returncode for p in procs)
            if codes == [0, 3]:
                loser = [e for p, e in zip(procs, errs) if p.returncode == 3][0]
                winner = [p for p in procs if p.returncode == 0][0]
                if f"pid {winner.pid} " not in loser or "is in use by another run" not in loser:
                    bad.append(f"round {r}: the refusal does not name pid {winner.pid}: {loser.strip()[:200]}")
                outcomes["one refused naming the other"] += 1
            elif codes == [0, 0]:
                outcomes["both finished (one after the other)"] += 1
            else:
                bad.append(f"round {r}: exit codes {codes}: {[e.strip()[-200:] for e in errs]}")
                continue
            if store_digests(root) != want:
                bad.append(f"round {r}: results differ from the uninterrupted run")
    detail = f"{rounds} rounds: " + ", ".join(f"{v} {k}" for k, v in outcomes.items()) + \
        "; results equal the single run's"
    return Probe("concurrent_runs", not bad, detail if not bad else detail + "; " + "; ".join(bad[:3]),
                 time.time() - t0, outcomes)


def _check_folders(root: Path) -> list[str]:
    """Problems of every experiment folder under ``root`` (read-only: as a resumed run would see them)."""
    out = []
    for exp in sorted(root.iterdir()) if root.exists() else []:
        mpath = exp / "manifest.json"
        if not exp.is_dir() or not mpath.exists():
            continue
        ok, why = _verified(root, exp.name, json.loads(mpath.read_text())["config"])
        if not ok:
            out.append(f"{exp.name}: {why}")
    return out


def _stored(root: Path, field_name: str) -> int:
    return sum(1 for k in store_digests(root) if k.endswith("__" + field_name)) if root.exists() else 0


def _kill_resume(name: str, command, reference, kills: int, field_name: str, seed: int,
                 work: Path | None) -> Probe:
    """SIGKILL ``command(root, marker)`` at ``kills`` random moments, resuming each time, then let it
    finish; the results must equal ``reference(root)``'s (another worker count) bit for bit.

    A quarter of the moments fall in the run's start-up (imports, opening the store, preparing), the rest
    in a window that opens when the run's workers report their first trial and lasts twice the run's
    compute time divided by the kills, so that the kills together cover most of the run; after every kill
    the folder must pass its checks and no worker may be left alive."""
    t0 = time.time()
    rng = random.Random(seed)
    bad = []
    with tempfile.TemporaryDirectory(dir=work) as tmp:
        tmp = Path(tmp)
        reference(tmp / "ref")
        want = store_digests(tmp / "ref")
        total = sum(1 for k in want if k.endswith("__" + field_name))
        # an uninterrupted run of the command itself: its start-up and compute times, and its results
        marker = tmp / "timing.txt"
        r0 = time.time()
        proc = subprocess.Popen(command(tmp / "timing", marker), env=_env(), stdout=subprocess.DEVNULL)
        while proc.poll() is None and not marker.exists():
            time.sleep(0.005)
        startup = time.time() - r0
        proc.wait()
        compute = max(0.05, time.time() - r0 - startup)
        if proc.returncode != 0 or store_digests(tmp / "timing") != want:
            bad.append(f"the uninterrupted run (exit {proc.returncode}) differs from the reference")
        root, marker = tmp / "run", tmp / "marker.txt"
        killed, finished, in_startup, stored_at_kill = 0, 0, 0, []
        for i in range(3 * kills):
            if bad or killed >= kills:
                break
            early = rng.random() < 0.25 or _stored(root, field_name) >= total
            lines = len(marker.read_text().splitlines()) if marker.exists() else 0
            proc = subprocess.Popen(command(root, marker), env=_env(), stdout=subprocess.DEVNULL,
                                    stderr=subprocess.PIPE, text=True)
            if early:
                deadline = time.time() + rng.uniform(0.0, startup)
            else:  # once a worker reports a trial
                while proc.poll() is None and (len(marker.read_text().splitlines()) if marker.exists() else 0) <= lines:
                    time.sleep(0.002)
                deadline = time.time() + rng.uniform(0.0, 2.0 * compute / max(1, kills))
            while time.time() < deadline and proc.poll() is None:
                time.sleep(0.002)
            if proc.poll() is None:
                proc.send_signal(signal.SIGKILL)
                killed += 1
                in_startup += early
            else:
                finished += 1
            err = proc.communicate()[1]
            if proc.returncode not in (0, -signal.SIGKILL):
                bad.append(f"run {i} exited {proc.returncode}: {err.strip()[-300:]}")
                break
            left_alive = _wait_gone(_pids(marker, proc.pid))
            if left_alive:
                bad.append(f"run {i}: workers {sorted(left_alive)} outlived their killed run")
            bad += [f"after kill {i}: {p}" for p in _check_folders(root)]
            stored_at_kill.append(_stored(root, field_name))
        if not bad:
            proc = subprocess.run(command(root, marker), env=_env(), capture_output=True, text=True)
            if proc.returncode != 0:
                bad.append(f"the final run exited {proc.returncode}: {proc.stderr.strip()[-300:]}")
            got = store_digests(root)
            if got != want:
                diff = sorted(set(got.items()) ^ set(want.items()))
                bad.append(f"final results differ from the uninterrupted run in {len(diff)} arrays "
                           f"(e.g. {diff[0][0] if diff else ''})")
            tmps = _tmp_files(root)
            if tmps:
                bad.append(f"temporary files left: {tmps[:3]}")
    progress = sorted(set(stored_at_kill))
    detail = (f"{killed} SIGKILLs at random moments ({in_startup} in the start-up of ~{startup:.1f} s, "
              f"{killed - in_startup} while trials ran or were saved; {total} trials, stored after the kills: "
              f"{', '.join(map(str, progress[:12]))}{' ...' if len(progress) > 12 else ''}), {finished} runs finished "
              f"before their moment; after every kill the folder passed its checks and no worker was left; the "
              f"final results equal the uninterrupted run's bit for bit ({len(want)} arrays, another worker count)"
              ", no temporary file left")
    return Probe(name, not bad, detail if not bad else "; ".join(bad[:3]), time.time() - t0,
                 {"killed": killed, "in_startup": in_startup, "finished": finished, "stored": stored_at_kill})


def kill_resume_runner(kills: int = 20, trials: int = 30, seed: int = 1, work: Path | None = None) -> Probe:
    """The runner with a 2-process pool, killed ``kills`` times and resumed."""
    def command(root, marker):
        return _cmd("_run", "--root", root, "--trials", trials, "--workers", 2, "--sleep", 0.05, "--marker", marker)

    def reference(root):
        subprocess.run(_cmd("_run", "--root", root, "--trials", trials, "--workers", 1), env=_env(), check=True)

    return _kill_resume("kill_resume_runner", command, reference, kills, "x", seed, work)


def kill_resume_chapter(kills: int = 20, trials: int = 10, steps: int = 600, seed: int = 2,
                        work: Path | None = None) -> Probe:
    """A small chapter (native kernel, 2 workers) through its command line, killed and resumed."""
    def command(root, marker):
        return _cmd("chapter", "--out", root, "--trials", trials, "--steps", steps, "--workers", 2, "--quiet",
                    "--marker", marker)

    def reference(root):
        subprocess.run(_cmd("chapter", "--out", root, "--trials", trials, "--steps", steps, "--workers", 1,
                            "--quiet"), env=_env(), check=True, stdout=subprocess.DEVNULL)

    return _kill_resume("kill_resume_chapter", command, reference, kills, "command", seed, work)


def _copy_tree(dst: Path) -> Path:
    """The installed lsmarm / spinnaker / chapters packages (with the kernel) copied into ``dst``."""
    import importlib.util

    for pkg in ("lsmarm", "spinnaker", "chapters"):
        spec = importlib.util.find_spec(pkg)
        if spec is None:
            continue
        for loc in spec.submodule_search_locations or []:
            shutil.copytree(loc, dst / pkg, dirs_exist_ok=True,
                            ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return dst


def code_change(work: Path | None = None) -> Probe:
    """Half a run from a copy of the code, ``v_thresh`` changed in the copy, the run resumed."""
    t0 = time.time()
    bad = []
    with tempfile.TemporaryDirectory(dir=work) as tmp:
        tmp = Path(tmp)
        src = _copy_tree(tmp / "src")
        site = sysconfig.get_paths()["purelib"]
        # -S: no site hooks (an editable install's finder would import the original tree)
        env = _env(PYTHONPATH=os.pathsep.join([str(src), site]))
        cmd = [sys.executable, "-S", "-m", "lsmarm.reliability", "_run", "--root", str(tmp / "r"), "--trials", 12,
               "--batch-size", 2]
        cmd = list(map(str, cmd))
        first = subprocess.run(cmd[:cmd.index("--trials") + 1] + ["6"] + cmd[cmd.index("--trials") + 2:],
                               env=env, cwd=tmp, capture_output=True, text=True)
        if first.returncode != 0:
            bad.append(f"the first half exited {first.returncode}: {first.stderr.strip()[-300:]}")
        params = src / "lsmarm" / "params.py"
        text = params.read_text()
        if "    v_thresh: float = 15.0\n" not in text:
            bad.append("lsmarm/params.py has no 'v_thresh: float = 15.0' to change")
        params.write_text(text.replace("    v_thresh: float = 15.0\n", "    v_thresh: float = 16.0\n"))
        second = subprocess.run(cmd, env=env, cwd=tmp, capture_output=True, text=True)
        msg = second.stderr
        for want in ("source files changed: lsmarm/params.py", "LIFParams.v_thresh 15.0 -> 16.0",
                     "another --out folder", "LSMARM_RESUME_ACROSS_CODE_CHANGE=1"):
            if want not in msg:
                bad.append(f"the refusal lacks {want!r}")
        if second.returncode != 2:
            bad.append(f"the resumed run exited {second.returncode}, not 2 (refused): {msg.strip()[-300:]}")
        third = subprocess.run(cmd, env={**env, "LSMARM_RESUME_ACROSS_CODE_CHANGE": "1"}, cwd=tmp,
                               capture_output=True, text=True)
        if third.returncode != 0:
            bad.append(f"the run allowed to continue exited {third.returncode}: {third.stderr.strip()[-300:]}")
        else:
            m = json.loads((tmp / "r" / "probe" / "manifest.json").read_text())
            codes = {e["code"] for c in m["batches"].values() for e in c.values()}
            if not (m.get("mixed_code") and len(m["codes"]) == 2 and len(codes) == 2):
                bad.append("the manifest does not record the mix of two codes")
    detail = ("a run resumed after v_thresh 15 -> 16 in a copy of the code is refused naming lsmarm/params.py and "
              "LIFParams.v_thresh 15.0 -> 16.0 and saying how to start fresh or continue; continuing with "
              "LSMARM_RESUME_ACROSS_CODE_CHANGE=1 records both codes and which batch each wrote")
    return Probe("code_change", not bad, detail if not bad else "; ".join(bad[:3]), time.time() - t0)


def _rewrite_zeroed(path: Path) -> None:
    with np.load(path) as z:
        arrays = {k: np.zeros_like(z[k]) for k in z.files}
    with open(path, "wb") as f:
        np.savez(f, **arrays)


def corrupt_batch(work: Path | None = None) -> Probe:
    """A batch rewritten with zeroed values, one truncated, one deleted: named, then repaired exactly."""
    t0 = time.time()
    bad = []
    with tempfile.TemporaryDirectory(dir=work) as tmp:
        tmp = Path(tmp)
        ref, root, marker = tmp / "ref", tmp / "r", tmp / "marker.txt"
        for r in (ref, root):
            subprocess.run(_cmd("_run", "--root", r, "--trials", 8), env=_env(), check=True)
        cdir = root / "probe" / "a"
        _rewrite_zeroed(cdir / "batch_000002_000002.npz")
        data = (cdir / "batch_000005_000005.npz").read_bytes()
        (cdir / "batch_000005_000005.npz").write_bytes(data[: len(data) // 2])
        (cdir / "batch_000007_000007.npz").unlink()
        p = subprocess.run(_cmd("_run", "--root", root, "--trials", 8, "--marker", marker), env=_env(),
                           capture_output=True, text=True)
        for want in ("a/batch_000002_000002.npz (trial 2): corrupt", "a/batch_000005_000005.npz (trial 5): corrupt",
                     "a/batch_000007_000007.npz (trial 7): missing", "--repair"):
            if want not in p.stderr:
                bad.append(f"the message lacks {want!r}")
        if p.returncode != 2 or "Traceback" in p.stderr:
            bad.append(f"exit {p.returncode} (want 2, no traceback): {p.stderr.strip()[-300:]}")
        if marker.exists():
            bad.append("trials ran although the store was refused")
        p = subprocess.run(_cmd("_run", "--root", root, "--trials", 8, "--marker", marker, "--repair"), env=_env(),
                           capture_output=True, text=True)
        rerun = sorted((line.split()[1], int(line.split()[2])) for line in marker.read_text().splitlines()) \
            if marker.exists() else []
        if p.returncode != 0:
            bad.append(f"--repair exited {p.returncode}: {p.stderr.strip()[-300:]}")
        if rerun != [("a", 2), ("a", 5), ("a", 7)]:
            bad.append(f"--repair reran {rerun}, not exactly a/2, a/5, a/7")
        if store_digests(root) != store_digests(ref):
            bad.append("the repaired results differ from the untouched run's")
    detail = ("a batch rewritten with zeros, a truncated one and a deleted one are each named (file, trial, "
              "problem) without a traceback, nothing runs; --repair reruns exactly those 3 trials and the results "
              "equal the untouched run's")
    return Probe("corrupt_batch", not bad, detail if not bad else "; ".join(bad[:3]), time.time() - t0)


def deleted_manifest(work: Path | None = None) -> Probe:
    """A deleted manifest: the folder is not adopted; --repair recomputes every trial."""
    t0 = time.time()
    bad = []
    with tempfile.TemporaryDirectory(dir=work) as tmp:
        tmp = Path(tmp)
        ref, root, marker = tmp / "ref", tmp / "r", tmp / "marker.txt"
        for r in (ref, root):
            subprocess.run(_cmd("_run", "--root", r, "--trials", 4), env=_env(), check=True)
        (root / "probe" / "manifest.json").unlink()
        p = subprocess.run(_cmd("_run", "--root", root, "--trials", 4, "--marker", marker), env=_env(),
                           capture_output=True, text=True)
        if p.returncode != 2 or "has no manifest.json beside 8 stored batch file(s)" not in p.stderr:
            bad.append(f"exit {p.returncode}: {p.stderr.strip()[-300:]}")
        if marker.exists():
            bad.append("trials ran in the unmanifested folder")
        p = subprocess.run(_cmd("_run", "--root", root, "--trials", 4, "--marker", marker, "--repair"), env=_env(),
                           capture_output=True, text=True)
        n = len(marker.read_text().splitlines()) if marker.exists() else 0
        if p.returncode != 0 or n != 8:
            bad.append(f"--repair exited {p.returncode} and ran {n} trials (want 8): {p.stderr.strip()[-200:]}")
        if store_digests(root) != store_digests(ref):
            bad.append("the recomputed results differ")
    detail = ("a folder whose manifest was deleted is refused naming its batches (not adopted); --repair sets "
              "them aside and recomputes all 8 trials, equal to the untouched run's")
    return Probe("deleted_manifest", not bad, detail if not bad else "; ".join(bad[:3]), time.time() - t0)


def bad_manifests(work: Path | None = None) -> Probe:
    """Manifests that are a JSON list, ``{}``, truncated or of another experiment: clear messages."""
    t0 = time.time()
    bad = []
    cases = {"[1, 2]": "holds a JSON list, not a result manifest", "{}": "lacks 'version', 'numerics'",
             '{"version": 2, "numer': "is not valid JSON",
             '{"version": 2, "numerics": 4, "experiment": "other", "config": {}}': "belongs to experiment 'other'"}
    with tempfile.TemporaryDirectory(dir=work) as tmp:
        for i, (text, want) in enumerate(cases.items()):
            root = Path(tmp) / f"r{i}"
            subprocess.run(_cmd("_run", "--root", root, "--trials", 2), env=_env(), check=True)
            (root / "probe" / "manifest.json").write_text(text)
            p = subprocess.run(_cmd("_run", "--root", root, "--trials", 2), env=_env(), capture_output=True, text=True)
            if p.returncode != 2 or want not in p.stderr or "Traceback" in p.stderr:
                bad.append(f"{text!r}: exit {p.returncode}: {p.stderr.strip()[-200:]}")
    detail = ("manifests holding a JSON list, {}, truncated JSON or another experiment's name each give a message "
              "saying so and how to start fresh or repair (no AttributeError, no numerics-version message)")
    return Probe("bad_manifests", not bad, detail if not bad else "; ".join(bad[:3]), time.time() - t0)


def workers_die_with_parent(tries: int = 3, work: Path | None = None) -> Probe:
    """SIGKILL a run while its pool works: every worker must end within seconds."""
    t0 = time.time()
    bad = []
    gone_after = []
    with tempfile.TemporaryDirectory(dir=work) as tmp:
        for i in range(tries):
            marker = Path(tmp) / f"m{i}.txt"
            proc = subprocess.Popen(_cmd("_run", "--root", Path(tmp) / f"r{i}", "--trials", 40, "--workers", 3,
                                         "--sleep", 1.0, "--marker", marker), env=_env())
            deadline = time.time() + 60
            while len(_pids(marker)) < 3 and time.time() < deadline:
                time.sleep(0.05)
            workers = _pids(marker)
            proc.kill()
            proc.wait()
            k = time.time()
            left = _wait_gone(workers, 5.0)
            gone_after.append(time.time() - k)
            if len(workers) < 3 or left:
                bad.append(f"try {i}: workers {sorted(workers)}, still alive 5 s after the kill: {sorted(left)}")
    detail = (f"{tries} runs killed while 3 workers computed: every worker ended within "
              f"{max(gone_after) if gone_after else 0:.2f} s")
    return Probe("workers_die_with_parent", not bad, detail if not bad else "; ".join(bad[:3]), time.time() - t0)


def all_probes(kills: int = 20, rounds: int = 50) -> dict:
    """{name: callable} of every probe at the given sizes."""
    return {
        "concurrent_writers": lambda w: concurrent_writers(rounds, work=w),
        "concurrent_runs": lambda w: concurrent_runs(max(3, rounds // 5), work=w),
        "kill_resume_runner": lambda w: kill_resume_runner(kills, work=w),
        "kill_resume_chapter": lambda w: kill_resume_chapter(kills, work=w),
        "code_change": lambda w: code_change(work=w),
        "corrupt_batch": lambda w: corrupt_batch(work=w),
        "deleted_manifest": lambda w: deleted_manifest(work=w),
        "bad_manifests": lambda w: bad_manifests(work=w),
        "workers_die_with_parent": lambda w: workers_die_with_parent(work=w),
    }


def write_table(results: list[Probe], out: Path) -> list[Path]:
    """reliability.md and reliability.json in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    md = ["# Reliability of the result store and the runner", "",
          "Written by `make reliability` (`python -m lsmarm.reliability`); each probe is described in "
          "`lsmarm/reliability.py`.", "", "| probe | result | seconds |", "|---|---|---|"]
    for r in results:
        md.append(f"| {r.probe} | {r.result.replace('|', '/')} | {r.seconds:.1f} |")
    md.append("")
    passed = sum(r.passed for r in results)
    md.append(f"{passed} of {len(results)} probes pass.")
    (out / "reliability.md").write_text("\n".join(md) + "\n")
    (out / "reliability.json").write_text(json.dumps(
        {"probes": [{**asdict(r), "result": r.result} for r in results], "passed": passed, "total": len(results),
         "python": sys.version.split()[0], "time": time.strftime("%Y-%m-%dT%H:%M:%S")}, indent=1) + "\n")
    return [out / "reliability.md", out / "reliability.json"]


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "_run":
        return _child_run(argv[1:])
    if argv and argv[0] == "_write":
        return _child_write(argv[1:])
    if argv and argv[0] == "chapter":
        rest = argv[1:]
        if "--marker" in rest:  # which worker ran which trial (the kill probe looks for survivors)
            i = rest.index("--marker")
            os.environ["LSMARM_PROBE_MARKER"] = rest[i + 1]
            rest = rest[:i] + rest[i + 2:]
        return CHAPTER.main(rest)
    ap = argparse.ArgumentParser(prog="python -m lsmarm.reliability", description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="figures/reliability", help="where the table goes")
    ap.add_argument("--kills", type=int, default=20, help="SIGKILLs per kill-and-resume probe (default 20)")
    ap.add_argument("--rounds", type=int, default=50, help="rounds of the concurrent-writers probe (default 50)")
    ap.add_argument("--only", default=None, help="comma-separated probe names")
    a = ap.parse_args(argv)
    probes = all_probes(a.kills, a.rounds)
    names = list(probes) if not a.only else [n.strip() for n in a.only.split(",") if n.strip()]
    unknown = [n for n in names if n not in probes]
    if unknown:
        print(f"error: unknown probe(s) {unknown}; choose from {list(probes)}", file=sys.stderr)
        return 2
    results = []
    for n in names:
        print(f"{n} ...", flush=True)
        try:
            r = probes[n](None)
        except Exception as e:  # a probe that breaks is a failed probe, reported with the rest
            r = Probe(n, False, f"the probe raised {type(e).__name__}: {e}")
        print(f"  {r.result} ({r.seconds:.1f} s)", flush=True)
        results.append(r)
    for f in write_table(results, Path(a.out)):
        print(f"wrote {f}")
    return 0 if all(r.passed for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
