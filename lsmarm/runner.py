"""Trials, seeds and the worker pool.

A trial is a pure function ``fn(context, condition, trial, seed) -> {field: array}`` of its
configuration (``context`` shared by all trials, ``condition`` the condition's own settings, the
trial's index within its condition) and its seed. Seeds
derive from (experiment, condition, trial) with :class:`numpy.random.SeedSequence`, so a result does
not depend on the number of workers or on the order trials run in. :func:`run_trials` runs the
missing trials of every condition on a process pool (``workers`` defaults to the cores), shows a
progress bar, stores finished batches as they complete (:class:`lsmarm.results.ResultStore`) and,
run again, skips the trials already stored.

A run holds its store's folder lock from its start (a second run on the folder is refused, naming the
first, or waits: :class:`~lsmarm.results.ResultStore`'s ``wait``), checks every stored batch before
trusting it (``repair=True`` sets the bad ones aside and computes exactly their trials again) and
refuses to add trials computed by other code than the folder's (the store's ``allow_code_change`` or
``LSMARM_RESUME_ACROSS_CODE_CHANGE=1`` allow it, recorded in the manifest). Pool workers die with the
run's process (Linux ``PR_SET_PDEATHSIG``; elsewhere a watchdog thread), so a killed run leaves no
worker computing for nobody.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import signal
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .results import ResultStore, iter_batches

_CONTEXT: Any = None


def _name_key(name: str) -> int:
    return int.from_bytes(hashlib.sha256(name.encode()).digest()[:4], "little")


def trial_seed(experiment: str, condition: str, trial: int, root: int = 0) -> int:
    """The seed (uint32) of one trial, from (root, experiment, condition, trial) via SeedSequence."""
    if int(trial) < 0:
        raise ValueError(f"trial={trial} is out of range; allowed [0, inf)")
    ss = np.random.SeedSequence([int(root), _name_key(experiment), _name_key(condition), int(trial)])
    return int(ss.generate_state(1, dtype=np.uint32)[0])


def child_seeds(seed: int, n: int) -> list[int]:
    """``n`` independent uint32 seeds derived from ``seed`` (``SeedSequence(seed).spawn(n)``, one word
    each): how a trial splits its seed among its liquids, its training trials and its noise."""
    if int(n) < 0:
        raise ValueError(f"n={n} is out of range; allowed [0, inf)")
    return [int(s.generate_state(1, dtype=np.uint32)[0]) for s in np.random.SeedSequence(int(seed)).spawn(int(n))]


def spawn_generators(entropy, n: int) -> list[np.random.Generator]:
    """``n`` independent generators from ``entropy`` (an int or a sequence of ints):
    ``default_rng(g)`` for ``g`` in ``SeedSequence(entropy).spawn(n)`` (e.g. fresh random liquids)."""
    if int(n) < 0:
        raise ValueError(f"n={n} is out of range; allowed [0, inf)")
    return [np.random.default_rng(g) for g in np.random.SeedSequence(entropy).spawn(int(n))]


def default_workers() -> int:
    """The number of cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - non-Linux
        return max(1, os.cpu_count() or 1)


def check_workers(workers: int | None) -> int:
    """Validate ``workers`` (None = all cores)."""
    if workers is None:
        return default_workers()
    if int(workers) < 1 or int(workers) > 256:
        raise ValueError(f"workers={workers} is out of range; allowed [1, 256]")
    return int(workers)


def _die_with_parent(parent: int) -> None:
    """Make this worker process end when the process ``parent`` (the run) ends, however it ends."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(1, int(signal.SIGKILL), 0, 0, 0) == 0:  # PR_SET_PDEATHSIG
                if os.getppid() != parent:  # the run died before the request took effect
                    os._exit(1)
                return
        except (OSError, AttributeError):
            pass

    def watch() -> None:  # no prctl: look for the parent every half second
        while True:
            if os.getppid() != parent:
                os._exit(1)
            time.sleep(0.5)

    threading.Thread(target=watch, name="lsmarm-parent-watch", daemon=True).start()


def _init_worker(context: Any, parent: int | None = None) -> None:
    global _CONTEXT
    if parent is not None:
        _die_with_parent(parent)
    _CONTEXT = context


def _run_batch(fn: Callable, condition: Mapping, items: Sequence[tuple[int, int]]):
    return {t: fn(_CONTEXT, condition, t, seed) for t, seed in items}


def _abandon(pool: ProcessPoolExecutor) -> None:
    """Stop a pool now: drop its queued work and end its workers."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        try:
            p.kill()
        except (OSError, ValueError, AttributeError):
            pass
    for p in procs:
        try:
            p.join(timeout=5)
        except (OSError, ValueError, AttributeError, AssertionError):
            pass


def run_trials(fn: Callable[[Any, Mapping, int, int], Mapping[str, Any]], store: ResultStore, context: Any,
               conditions: Mapping[str, Mapping], n_trials: int | Mapping[str, int], workers: int | None = None,
               batch_size: int = 4, progress: bool = True, root_seed: int = 0,
               desc: str | None = None, seed_key: str | None = None,
               repair: bool = False) -> dict[str, dict[int, dict[str, np.ndarray]]]:
    """Run ``n_trials`` trials of every condition, resuming from ``store``; return all stored results.

    fn: a top-level (picklable) function ``fn(context, condition, trial, seed)``. context: data every trial
    reads (sent once to each worker). conditions: {name: settings}. n_trials: per condition, or one
    number for all. workers: processes (1 runs in this process). batch_size: trials per stored batch.
    root_seed, seed_key: seeds derive from (root_seed, seed_key or the store's experiment name,
    condition, trial); a fixed ``seed_key`` keeps trial k's seed when other settings change.
    repair: set aside the stored batches of these conditions that fail their checks (corrupt, missing,
    foreign; or all, when the manifest is missing or unreadable) and compute exactly their trials again;
    without it such batches raise :class:`~lsmarm.results.StoreIntegrityError` naming them.
    """
    workers = check_workers(workers)
    if batch_size < 1:
        raise ValueError(f"batch_size={batch_size} is out of range; allowed [1, inf)")
    counts = {}
    for name in conditions:
        n = n_trials[name] if isinstance(n_trials, Mapping) else n_trials
        if int(n) < 0:
            raise ValueError(f"n_trials={n} is out of range; allowed [0, inf)")
        counts[name] = int(n)
    store.acquire()  # the run holds the folder: a second run is refused (or waits), naming this one
    repaired = store.repair(list(conditions)) if repair else []
    todo: list[tuple[str, list[tuple[int, int]]]] = []
    total = 0
    for name, cond in conditions.items():
        n = counts[name]
        seeds = {t: trial_seed(seed_key or store.experiment, name, t, root_seed) for t in range(int(n))}
        store.record_seeds(name, seeds)
        done = store.done(name)
        missing = [(t, seeds[t]) for t in range(int(n)) if t not in done]
        for b in iter_batches(missing, batch_size):
            todo.append((name, b))
        total += len(missing)
    if total:
        store.check_code()  # before any trial runs: refuse to mix codes unless asked

    bar = None
    if progress and total:
        from tqdm import tqdm

        bar = tqdm(total=total, desc=desc or store.experiment, unit="trial")
    t0 = time.perf_counter()
    try:
        if workers == 1 or len(todo) <= 1:
            _init_worker(context)
            for name, items in todo:
                store.save_batch(name, _run_batch(fn, conditions[name], items))
                if bar:
                    bar.update(len(items))
        elif todo:
            pool = ProcessPoolExecutor(max_workers=workers, initializer=_init_worker,
                                       initargs=(context, os.getpid()))
            try:
                futures = {pool.submit(_run_batch, fn, conditions[name], items): (name, items)
                           for name, items in todo}
                for fut in as_completed(futures):
                    name, items = futures[fut]
                    store.save_batch(name, fut.result())
                    if bar:
                        bar.update(len(items))
            except BaseException:
                _abandon(pool)  # an error or Ctrl-C: do not wait for the queued trials
                raise
            pool.shutdown(wait=True)
    finally:
        if bar:
            bar.close()
    if total or repaired:
        info = {"trials_run": total, "workers": workers, "seconds": round(time.perf_counter() - t0, 3)}
        if repaired:
            info["repaired"] = [p.describe() for p in repaired]
        store.note(**info)
    return {name: store.load(name) for name in conditions}
