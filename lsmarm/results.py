"""Result store: one folder per experiment, trial batches as ``.npz`` and a JSON manifest.

Layout::

    <root>/<experiment>/manifest.json          configuration, seeds, code fingerprint, batch digests, runs
    <root>/<experiment>/.lock                  the folder's lock (who holds it: pid, host, command, start)
    <root>/<experiment>/<condition>/batch_<first>_<last>.npz   one entry per trial and field

What a store guarantees:

- **One configuration.** A store opened again with a different configuration is refused (the message
  says which keys differ); so is a store written by code of another :data:`NUMERICS_VERSION`.
  :func:`experiment_name` puts both in the folder name, so a changed parameter or a new numerics
  version starts a new folder and an unchanged one resumes.
- **One code, or an explicit mix.** The manifest records the :func:`code_fingerprint` of the code that
  started the folder: a hash of every file of the ``lsmarm`` and ``spinnaker`` packages, of the
  ``chapters`` package's own modules and of every chapter the process imported (so model defaults a
  chapter's configuration does not capture, e.g. ``LIFParams.v_thresh``, are covered, and an edit of
  chapter 6 does not stop chapter 5), the compiled kernel's file, the package version, the numerics
  version, the registered backends and the versions of the numerical dependencies. A file that was only
  added or removed changes no numbers (nothing imports a new module; nothing imported a removed one) and
  is recorded without a refusal. Writing a batch with other code is refused
  (:class:`CodeChangedError`, naming the changed files and model defaults) unless the store was opened
  with ``allow_code_change=True`` or the environment sets ``LSMARM_RESUME_ACROSS_CODE_CHANGE=1``; the
  manifest then records every code that wrote (``codes``), which code wrote each batch and the change
  (``code_changes``). The git revision is recorded but not compared: the hashes compare the code
  itself, so a commit that touches only tests or documents, a fresh CI clone or an editable install
  beside a wheel of the same files resume, and an uncommitted edit of the package does not. Reading a
  finished store with changed code is allowed (its trials all came from one code).
- **Checked batches.** Every batch's SHA-256 is in the manifest and checked whenever the batch is read
  (:meth:`ResultStore.done`, :meth:`ResultStore.load`). A corrupt, missing or foreign (unlisted)
  batch, and a folder whose manifest is missing or unreadable, raise :class:`StoreIntegrityError` /
  :class:`ManifestError` naming the files; :meth:`ResultStore.repair` (``run_trials(..., repair=True)``,
  a chapter's ``--repair``) sets those files aside (renamed ``<name>.<problem>-<time>``) so that exactly
  their trials are computed again.
- **One writer.** The first write of a store takes an exclusive ``fcntl.flock`` on ``<folder>/.lock``
  and holds it until :meth:`ResultStore.close` (or the end of a ``with`` block, the store's garbage
  collection, the process's exit or death; the kernel drops the lock of a killed process). A second
  process that wants to write the folder is refused at once with a message naming the holder, or waits
  up to ``wait`` seconds (``ResultStore(..., wait=s)``, or ``LSMARM_LOCK_WAIT=s``). Readers need no
  lock. Stores of one folder inside one process share the lock.
- **Crash safety.** Files are written to unique temporary names, flushed to disk and renamed
  (``os.replace``); a batch is announced in the manifest (``pending``) before it is renamed into place
  and committed after, so a run killed at any moment leaves only whole batches, each vouched for by
  the manifest; the next writer cleans up temporary files and settles pending entries.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import hashlib
import importlib.util
import io
import json
import os
import platform
import re
import secrets
import socket
import subprocess
import sys
import threading
import time
import weakref
import zipfile
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

try:
    import fcntl
except ImportError:  # pragma: no cover - non-POSIX
    fcntl = None

MANIFEST_VERSION = 2
"""1: configuration, seeds, runs; 2: adds the code fingerprint(s) and every batch's digest."""
NUMERICS_VERSION = 8
"""Raised whenever a change to the code changes the numbers a trial gives for the same configuration
and seed (1: the first kernel; 2: its noise drawn as 32-bit ziggurat draws, two per random word;
3: the closed-loop readout summed with fused multiply-adds; 4: the membrane filter evaluated
recursively, ``x = x exp(-dt/tau) + spike``, instead of from the age of the last spike; 5: the Bee
liquids' weights from Gaussian draws rounded to float32 first, as Bee computes them; 6: chapter 3's
training pairs as the author's (step k encodes the teacher torque tau(k), its row's target is
tau(k + 1)) and its NCE's mean over the points after the start, Eq. 3.3; 7: chapter 3's test loop
encodes the joints as the author's list holds them, for a delay d > 0 the arm after step k - d; 8: the
host loop (Brian2's and the SpiNNaker emulator's closed loops, the generic stepwise path) sums its readout's
dot products as the kernel's closed loops do, so they agree bit for bit; the native kernel's own loops are
unchanged)."""
RESUME_ENV = "LSMARM_RESUME_ACROSS_CODE_CHANGE"
"""Set to 1 to let a store written by other code be resumed (the manifest records the mix)."""
LOCK_WAIT_ENV = "LSMARM_LOCK_WAIT"
"""Seconds a store waits for its folder's lock before refusing (default 0: refuse at once)."""
LOCK_NAME = ".lock"
MANIFEST_NAME = "manifest.json"
CODE_PACKAGES = ("lsmarm", "spinnaker", "chapters")
"""The packages whose files the code fingerprint hashes."""
DEPENDENCIES = ("numpy", "scipy", "scikit-learn", "brian2", "mujoco")
"""Packages whose version can change a trial's numbers (random streams, BLAS fits, plants)."""

_BATCH_RE = re.compile(r"^batch_(\d+)_(\d+)\.npz$")
_NAME_RE = re.compile(r"^[A-Za-z0-9_.\-]+$")
_REQUIRED = ("version", "numerics", "experiment", "config")
_SKIP_SUFFIXES = (".pyc", ".pyo", ".md", ".rst", ".so", ".pyd", ".dylib", ".tmp", ".swp", ".orig", ".rej", "~")


# --------------------------------------------------------------------------------------------------
# errors


class StoreError(ValueError):
    """A result folder cannot be used as asked (the message says why and what to do)."""


class StoreLockedError(StoreError):
    """Another process holds the folder's lock; ``holder`` is what it wrote into the lock file."""

    def __init__(self, message: str, holder: dict | None = None):
        super().__init__(message)
        self.holder = holder or {}


class ManifestError(StoreError):
    """The folder's manifest is missing (beside stored batches), unreadable or not a result manifest."""


class StoreIntegrityError(StoreError):
    """Stored batches that cannot be used; ``problems`` lists them (:class:`BatchProblem`)."""

    def __init__(self, message: str, problems: list):
        super().__init__(message)
        self.problems = list(problems)


class CodeChangedError(StoreError):
    """The store was written by other code; ``differences`` says what changed."""

    def __init__(self, message: str, differences: list[str]):
        super().__init__(message)
        self.differences = list(differences)


@dataclasses.dataclass(frozen=True)
class BatchProblem:
    """A stored batch that cannot be used. problem: ``corrupt`` (its bytes differ from the digest, or it
    cannot be read), ``missing`` (listed, not on disk) or ``foreign`` (on disk, not listed)."""

    condition: str
    file: str
    problem: str
    detail: str
    trials: tuple = ()

    def describe(self) -> str:
        t = ""
        if self.trials:
            t = f" (trial {self.trials[0]})" if len(self.trials) == 1 else f" (trials {_span(self.trials)})"
        return f"{self.condition}/{self.file}{t}: {self.problem}: {self.detail}"


def _span(trials) -> str:
    trials = sorted(trials)
    if trials == list(range(trials[0], trials[-1] + 1)) and len(trials) > 2:
        return f"{trials[0]}-{trials[-1]}"
    return ", ".join(map(str, trials))


# --------------------------------------------------------------------------------------------------
# names, revisions, versions, fingerprints


def experiment_name(prefix: str, config: Mapping) -> str:
    """A result folder name: ``prefix`` plus a hash of the configuration and :data:`NUMERICS_VERSION`.

    The code fingerprint is not part of the name: it is compared through the manifest, so a code change
    is refused with a message saying what changed instead of silently starting another folder."""
    key = json.dumps({"config": _jsonable(config), "numerics": NUMERICS_VERSION}, sort_keys=True)
    return f"{prefix}-{hashlib.sha256(key.encode()).hexdigest()[:8]}"


def git_revision(path: str | Path | None = None) -> str:
    """The git revision of the source tree (``<sha>`` plus ``-dirty`` if modified), or ``unknown``."""
    here = Path(path) if path else Path(__file__).resolve().parent
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True,
                             timeout=10).stdout.strip()
        if not sha:
            return "unknown"
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return sha + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


_REVISION: str | None = None


def _revision() -> str:
    """This process's :func:`git_revision` (asked once: what the manifest records, not compared)."""
    global _REVISION
    if _REVISION is None:
        _REVISION = git_revision()
    return _REVISION


def package_versions() -> dict:
    """Versions of Python and the packages a result depends on."""
    from importlib import metadata

    out = {"python": platform.python_version()}
    for name in ("lsmarm", "numpy", "scipy", "scikit-learn", "brian2", "mujoco", "matplotlib"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def _unit_files(unit: str) -> dict[str, str]:
    """{<package path>/<relative path>: sha256[:16]} of the files of one unit of code: a package
    (``lsmarm``, ``spinnaker``: every file; ``chapters``: its own modules) or one chapter
    (``chapters.ch5``: every file of it). Sources and data count; caches, documents, hidden and editor
    files do not, nor compiled extensions (the fingerprint's kernel covers the kernel)."""
    top, _, sub = unit.partition(".")
    try:
        spec = importlib.util.find_spec(top)
    except (ImportError, ValueError):
        return {}
    if spec is None:
        return {}
    out = {}
    for loc in spec.submodule_search_locations or []:
        base = Path(loc)
        files = sorted((base / sub).rglob("*")) if sub else (
            sorted(base.iterdir()) if top == "chapters" else sorted(base.rglob("*")))
        for p in files:
            rel = p.relative_to(base)
            if any(part.startswith(".") or part == "__pycache__" for part in rel.parts):
                continue
            if p.name.endswith(_SKIP_SUFFIXES):
                continue
            try:
                if not p.is_file():
                    continue
                out[f"{top}/{rel.as_posix()}"] = hashlib.sha256(p.read_bytes()).hexdigest()[:16]
            except OSError:  # vanished while we looked
                continue
    return out


def _code_units() -> tuple[str, ...]:
    """The units of code this process can run: the library packages, the chapters' shared modules and
    every chapter imported so far (a chapter that is not imported runs nothing here)."""
    chapters = sorted(n for n, m in list(sys.modules.items())
                      if n.startswith("chapters.") and n.count(".") == 1 and hasattr(m, "__path__"))
    return CODE_PACKAGES + tuple(chapters)


def _kernel_file() -> dict | None:
    try:
        spec = importlib.util.find_spec("lsmarm._kernel")
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.origin or not os.path.isfile(spec.origin):
        return None
    return {"file": os.path.basename(spec.origin), "sha256": hashlib.sha256(Path(spec.origin).read_bytes()).hexdigest()}


def _loose(x: Any) -> Any:
    try:
        return _jsonable(x)
    except TypeError:
        return repr(x)


def _model_defaults() -> dict:
    """Every default of the network description (:mod:`lsmarm.params`): its dataclasses' defaults and
    its module-level parameter sets, readable so that a refusal can say ``v_thresh 15.0 -> 16.0``."""
    try:
        from . import params
    except Exception:  # pragma: no cover - a broken package is reported by its own import
        return {}
    out = {}
    for name, v in sorted(vars(params).items()):
        if name.startswith("_") or not dataclasses.is_dataclass(v):
            continue
        if isinstance(v, type):
            if v.__module__ != params.__name__:
                continue
            try:
                v = v()
            except Exception:
                continue
        out[name] = {f.name: _loose(getattr(v, f.name)) for f in dataclasses.fields(v)}
    return out


def _backends() -> dict:
    from importlib import metadata

    out = {}
    try:
        eps = metadata.entry_points(group="lsmarm.backends")
    except Exception:  # pragma: no cover
        return out
    for ep in sorted(eps, key=lambda e: e.name):
        dist = getattr(ep, "dist", None)
        out[ep.name] = {"target": ep.value,
                        "distribution": f"{dist.name} {dist.version}" if dist is not None else None}
    return out


def _dependencies() -> dict:
    from importlib import metadata

    out = {}
    for name in DEPENDENCIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


_UNITS: dict[str, dict[str, str]] = {}
_FIXED: dict | None = None
_FINGERPRINT_GUARD = threading.Lock()


def code_fingerprint(refresh: bool = False) -> dict:
    """What makes this code's numbers: {id, package, numerics, sources, kernel, model_defaults, backends,
    dependencies} (``id`` is a hash of the rest). ``sources`` hashes the files of ``lsmarm``,
    ``spinnaker``, the ``chapters`` package's own modules and every chapter this process has imported.
    Each file is read once per process (the code a process runs does not change under it); ``refresh``
    reads them again."""
    global _FIXED
    with _FINGERPRINT_GUARD:
        if refresh:
            _UNITS.clear()
            _FIXED = None
        if _FIXED is None:
            from . import __version__

            _FIXED = {"package": __version__, "numerics": NUMERICS_VERSION, "kernel": _kernel_file(),
                      "model_defaults": _model_defaults(), "backends": _backends(), "dependencies": _dependencies()}
        sources = {}
        for unit in _code_units():
            if unit not in _UNITS:
                _UNITS[unit] = _unit_files(unit)
            sources.update(_UNITS[unit])
        fp = {**json.loads(json.dumps(_FIXED)), "sources": dict(sorted(sources.items()))}
        fp["id"] = hashlib.sha256(json.dumps(fp, sort_keys=True).encode()).hexdigest()[:16]
        return fp


def _leaf_diffs(a: Any, b: Any, prefix: str = "") -> list[str]:
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        out = []
        for k in sorted(set(a) | set(b), key=str):
            if k not in a:
                out.append(f"{prefix}{k} (new: {b[k]!r})")
            elif k not in b:
                out.append(f"{prefix}{k} (removed; was {a[k]!r})")
            else:
                out += _leaf_diffs(a[k], b[k], f"{prefix}{k}.")
        return out
    return [] if a == b else [f"{prefix[:-1]} {a!r} -> {b!r}"]


def _names(items: list[str], most: int = 8) -> str:
    return ", ".join(items[:most]) + (f" and {len(items) - most} more" if len(items) > most else "")


def code_differences(old: Mapping | None, new: Mapping, material: bool = False) -> list[str]:
    """What differs between two :func:`code_fingerprint` values, as lines a message can show.

    material: only what can change a trial's numbers. A package file that was added or removed while no
    other file changed cannot: nothing imports a new module (the packages discover none by listing their
    folders) and nothing imported a module that could be removed (e.g. a test's temporary probe module,
    a wheel's extra marker file)."""
    if not old:
        return ["the folder's manifest records no code fingerprint (written before lsmarm recorded one), so "
                "whether the code changed cannot be told"]
    out = []
    if old.get("package") != new.get("package"):
        out.append(f"lsmarm version {old.get('package')} -> {new.get('package')}")
    if old.get("numerics") != new.get("numerics"):
        out.append(f"numerics version {old.get('numerics')} -> {new.get('numerics')}")
    md = _leaf_diffs(old.get("model_defaults", {}), new.get("model_defaults", {}))
    if md:
        out.append("model defaults: " + _names(md))
    so, sn = old.get("sources", {}), new.get("sources", {})
    changed = sorted(k for k in so.keys() & sn.keys() if so[k] != sn[k])
    added, removed = sorted(sn.keys() - so.keys()), sorted(so.keys() - sn.keys())
    if changed:
        out.append("source files changed: " + _names(changed))
    if added and not material:
        out.append("source files added: " + _names(added))
    if removed and not material:
        out.append("source files removed: " + _names(removed))
    if old.get("kernel") != new.get("kernel"):
        ko, kn = old.get("kernel") or {}, new.get("kernel") or {}
        out.append(f"the compiled kernel changed ({ko.get('file')} {str(ko.get('sha256'))[:12]} -> "
                   f"{kn.get('file')} {str(kn.get('sha256'))[:12]}; rebuilt from other sources or by another "
                   "compiler)")
    bd = _leaf_diffs(old.get("backends", {}), new.get("backends", {}))
    if bd:
        out.append("registered backends: " + _names(bd))
    dd = _leaf_diffs(old.get("dependencies", {}), new.get("dependencies", {}))
    if dd:
        out.append("dependencies: " + _names(dd))
    if not out and not material and old.get("id") != new.get("id"):
        out.append(f"code fingerprint {old.get('id')} -> {new.get('id')}")
    return out


def _env_flag(name: str) -> bool:
    return os.environ.get(name, "").strip().lower() in ("1", "true", "yes", "on")


def _jsonable(x: Any) -> Any:
    """Normalise a configuration to JSON types (tuples -> lists, numpy -> python)."""
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, (str, int, float, bool)) or x is None:
        return x
    raise TypeError(f"configuration value {x!r} of type {type(x).__name__} is not JSON-serialisable")


def _diff_keys(a: Mapping, b: Mapping, prefix: str = "") -> list[str]:
    keys = []
    for k in sorted(set(a) | set(b)):
        if k not in a or k not in b:
            keys.append(prefix + k)
        elif isinstance(a[k], Mapping) and isinstance(b[k], Mapping):
            keys += _diff_keys(a[k], b[k], prefix + k + ".")
        elif a[k] != b[k]:
            keys.append(prefix + k)
    return keys


# --------------------------------------------------------------------------------------------------
# files


def _tmp_name(path: Path) -> Path:
    """A temporary name beside ``path`` that no other writer (process or thread) uses."""
    return path.with_name(f"{path.name}.{os.getpid()}-{threading.get_ident() % 100000}-{secrets.token_hex(4)}.tmp")


def _write_tmp(path: Path, data: bytes) -> Path:
    tmp = _tmp_name(path)
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    return tmp


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = _write_tmp(path, data)
    try:
        os.replace(tmp, path)
    except BaseException:
        _unlink(tmp)
        raise


def _unlink(p: Path) -> None:
    try:
        os.unlink(p)
    except OSError:
        pass


def _json_kind(x: Any) -> str:
    return {list: "a JSON list", str: "a JSON string", bool: "a JSON boolean", int: "a JSON number",
            float: "a JSON number", type(None): "JSON null"}.get(type(x), type(x).__name__)


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S")


# --------------------------------------------------------------------------------------------------
# the folder lock


class _FolderLock:
    """The flock of one folder in this process, shared by its stores (``holds`` counts them)."""

    def __init__(self, path: Path):
        self.path = path
        self.fd: int | None = None
        self.holds = 0
        self.pid = os.getpid()
        self.mutex = threading.RLock()
        self.fresh = False

    def acquire(self, wait: float) -> None:
        with self.mutex:
            if self.fd is None:
                self.fd = self._flock(wait)
                self.fresh = True
            self.holds += 1

    def _flock(self, wait: float) -> int:
        deadline = time.monotonic() + max(0.0, float(wait))
        delay = 0.02
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                if fcntl is not None:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                # the file we locked must still be the folder's lock file (not unlinked under us)
                if os.fstat(fd).st_ino != os.stat(self.path).st_ino:
                    os.close(fd)
                    continue
            except OSError as e:
                os.close(fd)
                if isinstance(e, FileNotFoundError):  # the lock file vanished between open and stat
                    continue
                if e.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise
                if time.monotonic() >= deadline:
                    holder = read_lock_holder(self.path.parent)
                    raise StoreLockedError(_locked_message(self.path.parent, holder, wait), holder) from None
                time.sleep(delay)
                delay = min(0.25, delay * 1.5)
                continue
            info = {"pid": os.getpid(), "host": socket.gethostname(), "command": " ".join(sys.argv),
                    "started": _now()}
            data = json.dumps(info).encode()
            os.ftruncate(fd, 0)
            os.pwrite(fd, data, 0)
            return fd

    def release(self) -> None:
        with self.mutex:
            if os.getpid() != self.pid or self.fd is None:
                return  # a forked child never releases its parent's lock
            self.holds -= 1
            if self.holds > 0:
                return
            fd, self.fd = self.fd, None
            try:
                os.ftruncate(fd, 0)
                if fcntl is not None:
                    fcntl.flock(fd, fcntl.LOCK_UN)
            finally:
                os.close(fd)


_LOCKS: dict[str, _FolderLock] = {}
_LOCKS_GUARD = threading.Lock()


def _folder_lock(folder: Path) -> _FolderLock:
    key = os.path.realpath(folder)
    with _LOCKS_GUARD:
        lk = _LOCKS.get(key)
        if lk is None or lk.pid != os.getpid():
            lk = _LOCKS[key] = _FolderLock(Path(key) / LOCK_NAME)
        return lk


def _forget_locks_in_child() -> None:
    """After a fork: the child closes its copies of the parent's lock files (never unlocking them), so a
    worker that outlives its parent cannot keep a folder locked, and forgets the registry."""
    global _LOCKS_GUARD
    for lk in list(_LOCKS.values()):
        if lk.fd is not None:
            try:
                os.close(lk.fd)
            except OSError:
                pass
            lk.fd = None
    _LOCKS.clear()
    _LOCKS_GUARD = threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_locks_in_child)


def read_lock_holder(folder: str | Path) -> dict:
    """What the process holding (or that last held) ``folder``'s lock wrote: pid, host, command, started."""
    try:
        text = (Path(folder) / LOCK_NAME).read_text()
        info = json.loads(text) if text.strip() else {}
        return info if isinstance(info, dict) else {}
    except (OSError, ValueError):
        return {}


def _locked_message(folder: Path, holder: dict, wait: float) -> str:
    if holder:
        who = (f"pid {holder.get('pid')} on host {holder.get('host')}, started {holder.get('started')}, "
               f"command: {holder.get('command')}")
    else:
        who = "a process that has not yet said who it is"
    waited = f" (waited {wait:g} s)" if wait else ""
    return (f"{folder} is in use by another run{waited}: {who}. Two runs writing one result folder would "
            "mix their batches, so this one stops: wait for that run to finish (or stop it) and run again, use "
            f"another --out folder, or wait for the lock (ResultStore(..., wait=seconds) or {LOCK_WAIT_ENV}="
            "seconds)")


# --------------------------------------------------------------------------------------------------
# the store


class ResultStore:
    """The results of one experiment (see the module docstring).

    root: folder holding experiments. experiment: a name ([A-Za-z0-9_.-]). config: the experiment's
    configuration (JSON types); it must equal the stored one when the folder exists. wait: seconds the
    first write waits for the folder's lock before refusing (default ``LSMARM_LOCK_WAIT`` or 0).
    allow_code_change: write into a folder started by other code, recording the mix (default
    ``LSMARM_RESUME_ACROSS_CODE_CHANGE``). A store that has written holds the folder's lock until
    :meth:`close` (also as a context manager)."""

    def __init__(self, root: str | Path, experiment: str, config: Mapping, *, wait: float | None = None,
                 allow_code_change: bool | None = None):
        if not _NAME_RE.match(experiment):
            raise ValueError(f"experiment={experiment!r} must match [A-Za-z0-9_.-]+")
        if wait is None:
            try:
                wait = float(os.environ.get(LOCK_WAIT_ENV, "0") or 0)
            except ValueError:
                raise ValueError(f"{LOCK_WAIT_ENV}={os.environ.get(LOCK_WAIT_ENV)!r} must be a number of "
                                 "seconds") from None
        if not (0 <= float(wait) < float("inf")):
            raise ValueError(f"wait={wait} is out of range; allowed [0, inf) s")
        self.folder = Path(root) / experiment
        self.experiment = experiment
        self.config = _jsonable(config)
        self.manifest_path = self.folder / MANIFEST_NAME
        self.wait = float(wait)
        self.allow_code_change = allow_code_change
        self._lock: _FolderLock | None = None
        self._holder_pid: int | None = None
        self._finalizer = None
        self._problem: str | None = None
        self._known = None  # the manifest file this store last read or wrote: (inode, mtime_ns, size)
        self.manifest: dict = {}
        problem = None
        for _ in range(10):
            stored, problem = self._read_manifest()
            if stored is not None:
                self.manifest = self._accept(stored)
                return
            if problem == "missing" and not self._batch_files():
                self.folder.mkdir(parents=True, exist_ok=True)
                self.manifest = self._new_manifest()
                if self._create_manifest(self.manifest):
                    return
                continue  # another process created it first: read theirs
            # a manifest may have appeared meanwhile (its writer creates it before any batch)
            stored, problem = self._read_manifest()
            if stored is not None:
                self.manifest = self._accept(stored)
                return
            break
        self._problem = problem

    # ----- manifest
    def _new_manifest(self) -> dict:
        fp = code_fingerprint()
        return {
            "version": MANIFEST_VERSION, "numerics": NUMERICS_VERSION, "experiment": self.experiment,
            "config": self.config, "git_revision": _revision(), "packages": package_versions(),
            "command": " ".join(sys.argv), "created": _now(), "seeds": {}, "batches": {},
            "code": fp["id"], "codes": {fp["id"]: {**fp, "git_revision": _revision()}},
        }

    def _create_manifest(self, manifest: dict) -> bool:
        """Write the first manifest unless one exists (atomically: a hard link never replaces a file)."""
        data = json.dumps(manifest, indent=1, sort_keys=True).encode()
        tmp = _write_tmp(self.manifest_path, data)
        try:
            os.link(tmp, self.manifest_path)
            return True
        except (FileExistsError, FileNotFoundError):  # theirs exists / our temporary file was cleaned up
            return False
        except OSError:  # no hard links here: exclusive create (readers retry a half-written file)
            try:
                with open(self.manifest_path, "xb") as f:
                    f.write(data)
                    f.flush()
                    os.fsync(f.fileno())
                return True
            except FileExistsError:
                return False
        finally:
            _unlink(tmp)

    def _read_manifest(self) -> tuple[dict | None, str | None]:
        """(manifest, None), or (None, what is wrong with it: ``missing`` or a phrase)."""
        for attempt in range(3):
            try:
                text = self.manifest_path.read_text()
            except FileNotFoundError:
                return None, "missing"
            except (OSError, UnicodeDecodeError) as e:
                return None, f"cannot be read ({type(e).__name__}: {e})"
            try:
                m = json.loads(text)
                break
            except json.JSONDecodeError as e:
                if attempt == 2:
                    return None, f"is not valid JSON ({e}): truncated or overwritten"
                time.sleep(0.05)  # a writer without hard links may be mid-write
        if not isinstance(m, dict):
            return None, f"holds {_json_kind(m)}, not a result manifest (a JSON object)"
        missing = [k for k in _REQUIRED if k not in m]
        if missing:
            return None, (f"lacks {', '.join(repr(k) for k in missing)}: it is not a result manifest this code "
                          "wrote")
        version = m["version"]
        if not isinstance(version, int) or isinstance(version, bool) or version < 1:
            return None, f"has version {version!r}, not a manifest version"
        if m["experiment"] != self.experiment:
            return None, f"belongs to experiment {m['experiment']!r} (copied from another folder?)"
        batches = m.get("batches", {})
        if not all(isinstance(m.get(k, {}), dict) for k in ("config", "seeds", "batches", "codes")) or not all(
                isinstance(entries, dict) and all(isinstance(e, dict) and isinstance(e.get("sha256"), str)
                                                  and isinstance(e.get("trials"), list) for e in entries.values())
                for entries in batches.values()):
            return None, "has config, seeds, codes or batch entries that are not the JSON objects a manifest holds"
        return m, None

    def _accept(self, stored: dict) -> dict:
        """Check a readable manifest against this store (version, numerics, configuration)."""
        version = stored["version"]
        if version > MANIFEST_VERSION:
            raise StoreError(f"{self.folder} was written by a newer lsmarm (manifest version {version}; this code "
                             f"reads versions 1-{MANIFEST_VERSION}): use that version or another output folder")
        if stored.get("numerics", 1) != NUMERICS_VERSION:
            raise StoreError(
                f"{self.folder} holds results of numerics version {stored.get('numerics', 1)}; this code "
                f"computes version {NUMERICS_VERSION} (other numbers for the same seeds): remove the folder "
                "or use another output folder")
        if stored.get("config") != self.config:
            diff = _diff_keys(stored.get("config", {}), self.config)
            raise StoreError(
                f"{self.folder} holds results of another configuration (differs in: {', '.join(diff)}); "
                "use another output folder or remove it")
        stored.setdefault("seeds", {})
        return stored

    def _manifest_message(self, problem: str) -> str:
        files = self._batch_files()
        held = (f" beside {len(files)} stored batch file(s) ({_names([f'{c}/{n}' for c, n in files], 4)}), which "
                "nothing now vouches for, so none is used") if files else ""
        what = ("has no manifest.json" if problem == "missing" else f"has a manifest.json that {problem}")
        return (f"{self.folder} {what}{held}. Start fresh (delete {self.folder} or use another --out folder), or "
                "set the files aside and recompute their trials with --repair (run_trials(..., repair=True) / "
                "ResultStore.repair())")

    def _stat_key(self):
        try:
            st = self.manifest_path.stat()
        except OSError:
            return None
        return st.st_ino, st.st_mtime_ns, st.st_size

    def _current(self) -> dict:
        """The manifest as it is on disk now (other processes write it), checked against this store. If the
        file is the one this store last wrote or read (same inode, time and size: every write replaces the
        file), the manifest in memory is it, and is not read again (a run of thousands of batches would
        otherwise parse its growing manifest once per batch, and a resumed run twice per condition). A read
        is remembered only when the file did not change while it was read (the same key before and after)."""
        if self._known is not None and self._known == self._stat_key():
            return self.manifest
        self._known = None
        before = self._stat_key()
        stored, problem = self._read_manifest()
        if stored is None:
            self._problem = problem
            raise ManifestError(self._manifest_message(problem))
        self._problem = None
        self.manifest = self._accept(stored)
        after = self._stat_key()
        self._known = after if after == before else None
        return self.manifest

    def _write_manifest(self) -> None:
        """Write the manifest (atomically). JSON without indentation: the pure-Python indenting encoder took
        40 ms for a 500 kB manifest, the C encoder 8 ms; ``python -m json.tool`` shows it indented."""
        _atomic_write(self.manifest_path, json.dumps(self.manifest, sort_keys=True).encode())
        self._known = self._stat_key()

    def _batch_files(self) -> list[tuple[str, str]]:
        """(condition, file) of every batch file (``*.npz``) in the folder's condition folders."""
        out = []
        if self.folder.is_dir():
            for d in sorted(self.folder.iterdir()):
                if d.is_dir() and _NAME_RE.match(d.name):
                    out += [(d.name, f.name) for f in sorted(d.iterdir()) if f.name.endswith(".npz")]
        return out

    # ----- the lock
    @property
    def _holding(self) -> bool:
        return self._holder_pid == os.getpid()  # a forked child holds nothing of its parent's

    def _hold(self) -> None:
        """Hold the folder's lock from this store's first write until :meth:`close`."""
        if self._holding:
            return
        self.folder.mkdir(parents=True, exist_ok=True)
        self._lock = _folder_lock(self.folder)
        self._lock.acquire(self.wait)
        self._known = None  # read before the lock was ours: read it again
        self._holder_pid = os.getpid()
        self._finalizer = weakref.finalize(self, self._lock.release)
        with self._lock.mutex:
            if self._lock.fresh:
                self._lock.fresh = False
                self._recover()

    def acquire(self) -> "ResultStore":
        """Take the folder's lock now (a run holds it from its start); returns the store."""
        self._hold()
        return self

    def close(self) -> None:
        """Release the folder's lock (if this store holds it). The store can still be read."""
        if self._finalizer is not None:
            if self._holding:
                self._finalizer()
            else:
                self._finalizer.detach()
            self._finalizer = None
        self._holder_pid = None

    def __enter__(self) -> "ResultStore":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _recover(self) -> None:
        """First lock of a folder: remove temporary files of writers that died and settle their pending
        batches (renamed into place: committed; never renamed: forgotten)."""
        for d in [self.folder] + [p for p in self.folder.iterdir() if p.is_dir()]:
            for f in d.iterdir():
                if f.name.endswith(".tmp"):
                    _unlink(f)
        try:
            m = self._current()
        except ManifestError:
            return
        changed = False
        for cond, entries in m.get("batches", {}).items():
            for name in list(entries):
                if entries[name].get("pending"):
                    if (self.folder / cond / name).exists():
                        del entries[name]["pending"]
                    else:
                        del entries[name]
                    changed = True
        if changed:
            self._write_manifest()

    @contextlib.contextmanager
    def _writing(self):
        """Context: hold the lock, take the in-process mutex, read the manifest afresh."""
        self._hold()
        with self._lock.mutex:
            yield self._current()

    # ----- code
    def _code_allowed(self) -> bool:
        return self.allow_code_change if self.allow_code_change is not None else _env_flag(RESUME_ENV)

    def code_changes(self) -> list[str]:
        """What differs, in what can change numbers, between this code and the code(s) that wrote the
        folder ([] if it is one of them or differs from one only in added or removed files)."""
        m = self.manifest if not self._problem else {}
        return self._code_match(m, code_fingerprint())[1]

    @staticmethod
    def _code_match(m: Mapping, cur: Mapping) -> tuple[str | None, list[str]]:
        """(id of a recorded code this one is equivalent to, or None; the material differences from the
        code that wrote last)."""
        codes = m.get("codes") or {}
        if cur["id"] in codes:
            return cur["id"], []
        for cid, fp in codes.items():
            if not code_differences(fp, cur, material=True):
                return cid, []
        last = list(codes.values())[-1] if codes else None
        return None, code_differences(last, cur, material=True)

    def check_code(self) -> list[str]:
        """Before writing: refuse (:class:`CodeChangedError`) if the folder was written by other code and
        continuing was not asked for; otherwise record this code in the manifest. Returns the differences."""
        with self._writing():
            return self._check_code_locked()

    def _check_code_locked(self) -> list[str]:
        m = self.manifest
        cur = code_fingerprint()
        same, diffs = self._code_match(m, cur)
        if same is not None:
            if same != cur["id"]:  # equivalent: record it, so that its batches name a known code
                m["codes"][cur["id"]] = {**cur, "git_revision": _revision(), "equivalent_to": same,
                                         "differences": code_differences(m["codes"][same], cur)}
                self._write_manifest()
            return []
        if not self._code_allowed():
            old = (m.get("codes") or {}).get(m.get("code")) or {}
            raise CodeChangedError(
                f"{self.folder} was started by other code (created {m.get('created')}, git revision "
                f"{old.get('git_revision') or m.get('git_revision')}; this code: git revision {_revision()}), "
                "so resuming would mix trials of two codes. What changed:\n  - " + "\n  - ".join(diffs) +
                f"\nStart fresh: use another --out folder or delete {self.folder}. Or, to continue anyway and "
                f"record the mix in the manifest, set {RESUME_ENV}=1 (or pass allow_code_change=True to "
                "ResultStore).", diffs)
        m.setdefault("codes", {})[cur["id"]] = {**cur, "git_revision": _revision()}
        m["mixed_code"] = True
        m.setdefault("code_changes", []).append({"time": _now(), "to": cur["id"], "differences": diffs,
                                                 "command": " ".join(sys.argv)})
        if int(m.get("version", 1)) < 2:
            self._upgrade()
        self._write_manifest()
        return diffs

    def _upgrade(self) -> None:
        """A version-1 manifest becomes version 2: its batches are listed with the digest they have now."""
        m = self.manifest
        batches = m.setdefault("batches", {})
        for cond, name in self._batch_files():
            data = (self.folder / cond / name).read_bytes()
            try:
                with np.load(io.BytesIO(data), allow_pickle=False) as z:
                    trials = sorted({int(k.split("__")[0][1:]) for k in z.files})
            except Exception:
                continue  # unreadable: left unlisted, so it is reported (foreign) and can be repaired
            batches.setdefault(cond, {})[name] = {"sha256": hashlib.sha256(data).hexdigest(), "trials": trials,
                                                  "bytes": len(data), "code": None,
                                                  "adopted": "listed when a version-1 manifest was upgraded"}
        m["version"] = MANIFEST_VERSION

    # ----- writing
    def record_seeds(self, condition: str, seeds: Mapping[int, int]) -> None:
        """Store the seed of every trial of ``condition`` in the manifest; a trial whose stored seed
        differs (the seed derivation changed) is refused."""
        self._cond_dir(condition)
        with self._writing() as m:
            cur = m["seeds"].setdefault(condition, {})
            new = {str(k): int(v) for k, v in seeds.items()}
            clash = sorted((int(k) for k in new if k in cur and cur[k] != new[k]))
            if clash:
                raise StoreError(
                    f"{self.folder}: trial(s) {_span(clash)} of {condition!r} were stored with other seeds "
                    f"(e.g. trial {clash[0]}: {cur[str(clash[0])]} stored, {new[str(clash[0])]} now): the root "
                    "seed or seed key changed; use another output folder")
            if any(k not in cur for k in new):
                cur.update(new)
                self._write_manifest()

    def note(self, **info: Any) -> None:
        """Add run information (e.g. wall time, backend) to the manifest."""
        with self._writing() as m:
            m.setdefault("runs", []).append({**_jsonable(info), "code": code_fingerprint()["id"], "time": _now()})
            self._write_manifest()

    def _cond_dir(self, condition: str) -> Path:
        if not _NAME_RE.match(condition):
            raise ValueError(f"condition={condition!r} must match [A-Za-z0-9_.-]+")
        return self.folder / condition

    def save_batch(self, condition: str, results: Mapping[int, Mapping[str, Any]]) -> Path:
        """Write the results of some trials ({trial: {field: array}}) as one batch file."""
        if not results:
            raise ValueError("save_batch needs at least one trial")
        d = self._cond_dir(condition)
        trials = sorted(int(t) for t in results)
        arrays = {}
        for t in trials:
            for name, value in results[t].items():
                if "__" in name:
                    raise ValueError(f"field name {name!r} must not contain '__'")
                arrays[f"t{t}__{name}"] = np.asarray(value)
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        data = buf.getvalue()
        with self._writing() as m:
            self._check_code_locked()
            d.mkdir(parents=True, exist_ok=True)
            entries = m.setdefault("batches", {}).setdefault(condition, {})
            path = d / f"batch_{trials[0]:06d}_{trials[-1]:06d}.npz"
            if path.exists() or path.name in entries:
                path = d / f"batch_{trials[0]:06d}_{trials[-1]:06d}_{time.time_ns()}.npz"
            tmp = _write_tmp(path, data)
            try:
                entries[path.name] = {"sha256": hashlib.sha256(data).hexdigest(), "trials": trials,
                                      "bytes": len(data), "code": code_fingerprint()["id"], "pending": True}
                self._write_manifest()  # announced: a crash from here on leaves a batch the manifest knows
                os.replace(tmp, path)
            except BaseException:
                _unlink(tmp)
                raise
            del entries[path.name]["pending"]
            self._write_manifest()
        return path

    # ----- reading and checking
    def _check(self, condition: str, keep: bool = False):
        """({file: (trials, bytes or None)} of the usable batches, [BatchProblem]) of ``condition``.

        Lock-free readers: the manifest is read before and after listing the folder, so a batch another
        process is writing is never taken for a foreign or missing one."""
        d = self._cond_dir(condition)
        for attempt in range(4):
            m1 = self._current()
            names = sorted(f.name for f in d.iterdir() if f.name.endswith(".npz")) if d.is_dir() else []
            m2 = self._current()
            ok, problems = self._classify(condition, d, m1, names, m2, keep)
            if not problems or self._holding:
                break
            time.sleep(0.05 * (attempt + 1))  # maybe mid-repair by another process: look again
        return ok, problems

    def _classify(self, condition, d, m1, names, m2, keep):
        ok: dict[str, tuple] = {}
        problems: list[BatchProblem] = []
        legacy = int(m2.get("version", 1)) < 2
        entries = m2.get("batches", {}).get(condition, {})
        for name in names:
            e = entries.get(name)
            try:
                data = (d / name).read_bytes()
            except FileNotFoundError:
                continue  # set aside meanwhile
            except OSError as ex:
                problems.append(BatchProblem(condition, name, "corrupt", f"cannot be read ({ex})",
                                             tuple(e["trials"]) if e else ()))
                continue
            if e is None and not legacy:
                problems.append(BatchProblem(condition, name, "foreign",
                                             "not listed in the manifest (not written by this store's runs, or "
                                             "listed in a manifest that was replaced)", tuple(_trials_in(data))))
                continue
            if e is not None:
                digest = hashlib.sha256(data).hexdigest()
                if digest != e.get("sha256"):
                    problems.append(BatchProblem(condition, name, "corrupt",
                                                 f"its contents differ from what was written (sha256 {digest[:12]}, "
                                                 f"the manifest says {str(e.get('sha256'))[:12]})",
                                                 tuple(e.get("trials", ()))))
                    continue
            try:
                # bytes whose digest is the one written hold the arrays that were written: their trials are read
                # from the archive's index alone (every array is parsed only for a batch without a digest)
                trials = _trials_in(data, strict=e is None or "sha256" not in e)
            except Exception as ex:
                problems.append(BatchProblem(condition, name, "corrupt", f"cannot be read as a batch "
                                             f"({type(ex).__name__}: {ex})", tuple(e["trials"]) if e else ()))
                continue
            if e is not None and sorted(trials) != sorted(e.get("trials", ())):
                problems.append(BatchProblem(condition, name, "corrupt", f"holds trials {_span(trials)}, the "
                                             f"manifest says {_span(e.get('trials', ()))}", tuple(trials)))
                continue
            ok[name] = (sorted(trials), data if keep else None)
        old = m1.get("batches", {}).get(condition, {})
        for name, e in sorted(old.items()):
            if name not in names and not e.get("pending"):
                problems.append(BatchProblem(condition, name, "missing", "listed in the manifest but not on disk "
                                             "(deleted or moved)", tuple(e.get("trials", ()))))
        return ok, problems

    def _integrity_error(self, problems: list[BatchProblem]) -> StoreIntegrityError:
        lines = "\n  - ".join(p.describe() for p in problems)
        return StoreIntegrityError(
            f"{self.folder}: {len(problems)} stored batch(es) cannot be used:\n  - {lines}\nRecompute exactly "
            "their trials with --repair (run_trials(..., repair=True) / ResultStore.repair(): the files are set "
            f"aside as <name>.<problem>-<time>), or start fresh (delete {self.folder} or use another --out folder).",
            problems)

    def verify(self, conditions: Iterable[str] | None = None) -> list[BatchProblem]:
        """Every stored batch that cannot be used (corrupt, missing, foreign), of ``conditions`` (default
        all); raises :class:`ManifestError` when the manifest itself is missing or unreadable."""
        self._current()
        out = []
        for c in (self._all_conditions() if conditions is None else conditions):
            out += self._check(c)[1]
        return out

    def _all_conditions(self) -> list[str]:
        names = set(self.manifest.get("batches", {})) | set(self.conditions())
        return sorted(n for n in names if _NAME_RE.match(n))

    def repair(self, conditions: Iterable[str] | None = None) -> list[BatchProblem]:
        """Set aside every batch that cannot be used (renamed ``<name>.<problem>-<time>``) and forget the
        missing ones, so that a run computes exactly their trials again; a missing or unreadable manifest
        is set aside too and a new one written (then every stored batch is foreign). Returns what was
        repaired (also recorded in the manifest's ``repairs``)."""
        self._hold()
        with self._lock.mutex:
            stamp = time.time_ns()
            try:
                self._current()
                problems = []
                for c in (self._all_conditions() if conditions is None else list(conditions)):
                    problems += self._check(c)[1]
                reason = None
            except ManifestError:
                reason = self._problem
                problems = [BatchProblem(c, n, "foreign", f"no readable manifest vouches for it (manifest.json "
                                         f"{'is missing' if reason == 'missing' else reason})",
                                         tuple(_trials_in_file(self.folder / c / n)))
                            for c, n in self._batch_files()]
                if self.manifest_path.exists():
                    os.replace(self.manifest_path, self.manifest_path.with_name(f"{MANIFEST_NAME}.unreadable-{stamp}"))
                self.manifest = self._new_manifest()
            if not problems and reason is None:
                return []
            for p in problems:
                f = self.folder / p.condition / p.file
                if f.exists():
                    os.replace(f, f.with_name(f"{p.file}.{p.problem}-{stamp}"))
                self.manifest.get("batches", {}).get(p.condition, {}).pop(p.file, None)
            self.manifest.setdefault("repairs", []).append(
                {"time": _now(), "command": " ".join(sys.argv), "manifest": reason,
                 "batches": [dataclasses.asdict(p) | {"trials": list(p.trials)} for p in problems]})
            self._write_manifest()
            self._problem = None
            return problems

    def done(self, condition: str) -> set[int]:
        """Trial indices of ``condition`` already stored (in batches that pass their checks); raises
        :class:`StoreIntegrityError` naming any batch that does not."""
        ok, problems = self._check(condition)
        if problems:
            raise self._integrity_error(problems)
        return {t for trials, _ in ok.values() for t in trials}

    def load(self, condition: str) -> dict[int, dict[str, np.ndarray]]:
        """{trial: {field: array}} for every stored trial of ``condition`` (each batch checked against its
        digest first; :class:`StoreIntegrityError` names any that fails)."""
        ok, problems = self._check(condition, keep=True)
        if problems:
            raise self._integrity_error(problems)
        out: dict[int, dict[str, np.ndarray]] = {}
        for name in sorted(ok):
            try:
                for k, arr in _batch_arrays(ok[name][1]).items():
                    t, field = k.split("__", 1)
                    out.setdefault(int(t[1:]), {})[field] = arr
            except Exception as ex:
                raise self._integrity_error([BatchProblem(condition, name, "corrupt", f"cannot be read as a batch "
                                                          f"({type(ex).__name__}: {ex})", tuple(ok[name][0]))]) from ex
        return dict(sorted(out.items()))

    def conditions(self) -> list[str]:
        """Conditions with stored trials."""
        if not self.folder.exists():
            return []
        return sorted(p.name for p in self.folder.iterdir() if p.is_dir())

    def stack(self, condition: str, field_name: str) -> np.ndarray:
        """One field of every stored trial of ``condition``, stacked in trial order."""
        rows = self.load(condition)
        return np.stack([r[field_name] for r in rows.values()]) if rows else np.empty((0,))


_NPY_HEADER = re.compile(r"\{'descr': '([<>|=][a-zA-Z]\d*)', 'fortran_order': False, 'shape': \(((?:\d+, ?)*\d*)\), \}\s*$")


def _batch_arrays(data: bytes) -> dict[str, np.ndarray]:
    """{name: array} of a batch's bytes (an uncompressed .npz as ``np.savez`` writes it), read straight from the
    archive's bytes (each array a copy): numpy's reader parses every array's header with ``ast.literal_eval``,
    which was most of a resumed chapter's reading (113,000 arrays). Anything else (a compressed member, another
    header form) is read by ``np.load``. The batch's bytes were checked against their digest before."""
    out: dict[str, np.ndarray] = {}
    buf = memoryview(data)
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        for info in zf.infolist():
            arr = None
            local = info.header_offset
            if info.compress_type == zipfile.ZIP_STORED and data[local:local + 4] == b"PK\x03\x04":
                start = local + 30 + int.from_bytes(data[local + 26:local + 28], "little") + \
                    int.from_bytes(data[local + 28:local + 30], "little")
                raw = buf[start:start + info.file_size]
                if bytes(raw[:6]) == b"\x93NUMPY" and raw[6] in (1, 2, 3):
                    at = 10 if raw[6] == 1 else 12
                    hlen = int.from_bytes(raw[8:at], "little")
                    m = _NPY_HEADER.match(bytes(raw[at:at + hlen]).decode("latin1"))
                    if m:
                        dtype = np.dtype(m.group(1))
                        shape = tuple(int(x) for x in m.group(2).replace(" ", "").split(",") if x)
                        count = int(np.prod(shape, dtype=np.int64)) if shape else 1
                        if not dtype.hasobject and at + hlen + count * dtype.itemsize == info.file_size:
                            arr = np.frombuffer(raw, dtype=dtype, count=count, offset=at + hlen).reshape(shape).copy()
            if arr is None:
                with zf.open(info) as f:
                    arr = np.lib.format.read_array(f, allow_pickle=False)
            out[info.filename[:-4] if info.filename.endswith(".npy") else info.filename] = arr
    return out


def _trials_in(data: bytes, strict: bool = False) -> list[int]:
    """The trials a batch's bytes hold (every array read when ``strict``)."""
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            trials = set()
            for k in z.files:
                t, sep, _ = k.partition("__")
                if not sep or not t.startswith("t") or not t[1:].isdigit():
                    raise ValueError(f"entry {k!r} is not t<trial>__<field>")
                trials.add(int(t[1:]))
                if strict:
                    z[k]
            return sorted(trials)
    except Exception:
        if strict:
            raise
        return []


def _trials_in_file(path: Path) -> list[int]:
    try:
        return _trials_in(path.read_bytes())
    except OSError:
        return []


def iter_batches(items: Iterable, size: int):
    """Split an iterable into lists of at most ``size`` items."""
    batch = []
    for x in items:
        batch.append(x)
        if len(batch) >= size:
            yield batch
            batch = []
    if batch:
        yield batch
