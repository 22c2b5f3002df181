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

A Dask cluster can run the trials instead of the local pool (``scheduler="tcp://host:8786"``, or
:func:`using_scheduler` around a run, which is what a chapter's ``--scheduler`` / ``LSMARM_SCHEDULER``
does): each batch becomes one Dask task, the process that owns the store stores every batch once, as it
arrives, and the stored batches are those the local pool stores (same trials per batch, same seeds, same
bits). A worker that dies loses only its running tasks: the scheduler gives them to another worker (its
``distributed.scheduler.allowed-failures`` retries), and a batch whose result never arrives is not
stored, so a rerun computes it. Each worker checks, once, that it runs this process's code (the
result store's fingerprint: sources, kernel, defaults, library versions) and refuses the task otherwise.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import signal
import sys
import threading
import time
from contextlib import contextmanager
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .results import ResultStore, _unit_files, code_fingerprint, iter_batches

_CONTEXT: Any = None
_SCHEDULER: str | None = None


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


def one_blas_thread():
    """Limit BLAS to one thread (threadpoolctl; returned, for ``with`` or ``restore_original_limits()``).

    A trial runs on one core of the pool, and BLAS's own threads, woken by any small product a trial
    makes, spin on the cores the other trials need (a chapter-3 closed-loop trial spent 7 % of its CPU
    time in OpenBLAS's idle threads). The products are the same with one thread: OpenBLAS splits the output
    of a product among its threads, not the sums that make each entry."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


def _init_worker(context: Any, parent: int | None = None) -> None:
    global _CONTEXT
    if parent is not None:  # a pool worker: for its whole life
        _die_with_parent(parent)
        one_blas_thread()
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


def check_scheduler(address: str | None) -> str | None:
    """Validate a Dask scheduler address (None or "" = the local pool): ``tcp://host:port``, ``host:port``
    or another ``protocol://`` address distributed understands."""
    if address is None or address == "":
        return None
    if not isinstance(address, str) or any(c.isspace() for c in address) or (
            "://" not in address and ":" not in address):
        raise ValueError(f"scheduler={address!r} is not a Dask scheduler address; allowed 'tcp://host:port', "
                         "'host:port' or another protocol://address (empty for the local pool)")
    return address


@contextmanager
def using_scheduler(address: str | None):
    """Within this block, :func:`run_trials` calls that name no scheduler run on the Dask scheduler at
    ``address`` (None: the local pool). A chapter's ``--scheduler`` sets it for the whole chapter."""
    global _SCHEDULER
    address = check_scheduler(address)
    before = _SCHEDULER
    _SCHEDULER = address
    try:
        yield address
    finally:
        _SCHEDULER = before


def current_scheduler() -> str | None:
    """The scheduler :func:`run_trials` uses when it is given none (set by :func:`using_scheduler`)."""
    return _SCHEDULER


_WORKER_CODE: dict[str, list[str]] = {}


def _code_mismatch(expected: Mapping) -> list[str]:
    """How this process's code differs from ``expected`` (the fingerprint of the process owning the store),
    computed once per worker process: the fixed parts, and every source file the owner hashed (this
    worker's copy of each unit of code the owner's fingerprint covers)."""
    key = str(expected.get("id"))
    if key not in _WORKER_CODE:
        mine = code_fingerprint()
        diffs = [f"{k}: {expected.get(k)!r} here {mine.get(k)!r}"[:300] for k in
                 ("package", "numerics", "kernel", "model_defaults", "backends", "dependencies")
                 if expected.get(k) != mine.get(k)]
        theirs = expected.get("sources", {})
        units = {f"chapters.{f.split('/')[1]}" if f.startswith("chapters/") and f.count("/") >= 2
                 else f.split("/")[0] for f in theirs}
        ours: dict = {}
        for unit in sorted(units):
            ours.update(_unit_files(unit))
        diffs += [f"{f}: {h} here {ours.get(f)}" for f, h in theirs.items() if ours.get(f) != h]
        diffs += [f"{f}: none there, {h} here" for f, h in ours.items() if f not in theirs]
        _WORKER_CODE[key] = diffs
    return _WORKER_CODE[key]


def _dask_batch(fn: Callable, context: Any, condition: Mapping, items: Sequence[tuple[int, int]], code: Mapping):
    """One batch as a Dask task: the same trials as the local pool's :func:`_run_batch`, after checking
    that this worker runs the store owner's code."""
    diffs = _code_mismatch(code)
    if diffs:
        import socket

        raise RuntimeError(f"Dask worker on {socket.gethostname()} (pid {os.getpid()}) runs other code than the "
                           f"process that owns the result store ({len(diffs)} difference(s), e.g. "
                           f"{'; '.join(diffs[:3])}): install the same revision there")
    with one_blas_thread():
        return {t: fn(context, condition, t, seed) for t, seed in items}


def _identity(x: Any) -> Any:
    return x


def _run_on_dask(address: str, fn: Callable, store: ResultStore, context: Any, conditions: Mapping,
                 todo: list, bar) -> int:
    """Run the batches ``todo`` as Dask tasks on the scheduler at ``address``; store each as it arrives.
    Returns the number of workers the cluster had at the start."""
    try:
        from distributed import Client, as_completed as dask_completed
    except ImportError:  # pragma: no cover - the distributed extra is not installed
        raise ValueError(f"scheduler={address!r} needs the Dask cluster executor: pip install "
                         "'lsmarm[distributed]'") from None
    timeout = float(os.environ.get("LSMARM_SCHEDULER_TIMEOUT", 20))
    try:
        client = Client(address, set_as_default=False, timeout=timeout)
    except (OSError, TimeoutError) as e:
        raise ValueError(f"scheduler={address!r}: no Dask scheduler answers there ({e})") from None
    futures: dict = {}
    try:
        if not client.scheduler_info().get("workers"):
            try:
                client.wait_for_workers(1, timeout=timeout)
            except (TimeoutError, OSError):
                raise ValueError(f"scheduler={address!r} has no workers (waited {timeout:g} s, "
                                 "LSMARM_SCHEDULER_TIMEOUT): start some with 'dask worker "
                                 f"{address} --nthreads 1'") from None
        n_workers = len(client.scheduler_info().get("workers", {}))
        code = code_fingerprint()
        # the context as a task (not scattered data): if every worker holding it dies, it is computed again
        ctx = client.submit(_identity, context, key=f"lsmarm-context-{store.experiment}-{time.time_ns()}", pure=False)
        for name, items in todo:
            f = client.submit(_dask_batch, fn, ctx, conditions[name], items, code, pure=False,
                              key=f"lsmarm-{store.experiment}-{name}-{items[0][0]}-{items[-1][0]}-{time.time_ns()}")
            futures[f] = (name, items)
        stored: set = set()
        for fut in dask_completed(list(futures), loop=client.loop):
            name, items = futures[fut]
            results = fut.result()
            tag = (name, tuple(t for t, _ in items))
            if tag in stored:  # pragma: no cover - as_completed yields a future once; guard regardless
                continue
            store.save_batch(name, results)
            stored.add(tag)
            fut.release()
            if bar:
                bar.update(len(items))
        return n_workers
    except BaseException:
        client.cancel(list(futures))  # an error or Ctrl-C: do not leave the cluster computing for nobody
        raise
    finally:
        client.close()


def run_trials(fn: Callable[[Any, Mapping, int, int], Mapping[str, Any]], store: ResultStore, context: Any,
               conditions: Mapping[str, Mapping], n_trials: int | Mapping[str, int], workers: int | None = None,
               batch_size: int = 4, progress: bool = True, root_seed: int = 0,
               desc: str | None = None, seed_key: str | None = None,
               repair: bool = False, scheduler: str | None = None) -> dict[str, dict[int, dict[str, np.ndarray]]]:
    """Run ``n_trials`` trials of every condition, resuming from ``store``; return all stored results.

    fn: a top-level (picklable) function ``fn(context, condition, trial, seed)``. context: data every trial
    reads (sent once to each worker). conditions: {name: settings}. n_trials: per condition, or one
    number for all. workers: processes (1 runs in this process). batch_size: trials per stored batch.
    root_seed, seed_key: seeds derive from (root_seed, seed_key or the store's experiment name,
    condition, trial); a fixed ``seed_key`` keeps trial k's seed when other settings change.
    repair: set aside the stored batches of these conditions that fail their checks (corrupt, missing,
    foreign; or all, when the manifest is missing or unreadable) and compute exactly their trials again;
    without it such batches raise :class:`~lsmarm.results.StoreIntegrityError` naming them.
    scheduler: a Dask scheduler's address to run the batches on instead of the local pool (default: the
    one :func:`using_scheduler` set, or none); ``workers`` is then the cluster's.
    """
    workers = check_workers(workers)
    scheduler = check_scheduler(scheduler) or _SCHEDULER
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
        if scheduler is not None and todo:
            workers = _run_on_dask(scheduler, fn, store, context, conditions, todo, bar)
        elif workers == 1 or len(todo) <= 1:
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
        if scheduler is not None and total:
            info["scheduler"] = scheduler
        if repaired:
            info["repaired"] = [p.describe() for p in repaired]
        store.note(**info)
    return {name: store.load(name) for name in conditions}
