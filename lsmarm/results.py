"""Result store: one folder per experiment, trial batches as ``.npz`` and a JSON manifest.

Layout::

    <root>/<experiment>/manifest.json          configuration, seeds, git revision, package versions
    <root>/<experiment>/<condition>/batch_<first>_<last>.npz   one entry per trial and field

A store opened again with a different configuration is refused (the message says which keys
differ), so a resumed run can never mix results of two configurations; so is a store written by
code of another :data:`NUMERICS_VERSION` (simulators that give other numbers for the same
configuration and seed). :func:`experiment_name` puts both in the folder name, so a changed
parameter or a new numerics version starts a new folder and an unchanged one resumes. Batches are
written to a temporary file and renamed, so an interrupted run leaves only whole batches behind.
"""

from __future__ import annotations

import json
import os
import platform
import re
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

MANIFEST_VERSION = 1
NUMERICS_VERSION = 4
"""Raised whenever a change to the code changes the numbers a trial gives for the same configuration
and seed (1: the first kernel; 2: its noise drawn as 32-bit ziggurat draws, two per random word;
3: the closed-loop readout summed with fused multiply-adds; 4: the membrane filter evaluated
recursively, ``x = x exp(-dt/tau) + spike``, instead of from the age of the last spike)."""
_BATCH_RE = re.compile(r"^batch_(\d+)_(\d+)\.npz$")
_NAME_RE = re.compile(r"^[A-Za-z0-9_.\-]+$")


def experiment_name(prefix: str, config: Mapping) -> str:
    """A result folder name: ``prefix`` plus a hash of the configuration and :data:`NUMERICS_VERSION`."""
    import hashlib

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


class ResultStore:
    """The results of one experiment (see the module docstring).

    root: folder holding experiments. experiment: a name ([A-Za-z0-9_.-]). config: the experiment's
    configuration (JSON types); it must equal the stored one when the folder exists.
    """

    def __init__(self, root: str | Path, experiment: str, config: Mapping):
        if not _NAME_RE.match(experiment):
            raise ValueError(f"experiment={experiment!r} must match [A-Za-z0-9_.-]+")
        self.folder = Path(root) / experiment
        self.experiment = experiment
        self.config = _jsonable(config)
        self.manifest_path = self.folder / "manifest.json"
        if self.manifest_path.exists():
            try:
                stored = json.loads(self.manifest_path.read_text())
            except json.JSONDecodeError as e:
                raise ValueError(f"{self.manifest_path} is corrupted: {e}") from e
            if stored.get("numerics", 1) != NUMERICS_VERSION:
                raise ValueError(
                    f"{self.folder} holds results of numerics version {stored.get('numerics', 1)}; this code "
                    f"computes version {NUMERICS_VERSION} (other numbers for the same seeds): remove the folder "
                    "or use another output folder")
            if stored.get("config") != self.config:
                diff = _diff_keys(stored.get("config", {}), self.config)
                raise ValueError(
                    f"{self.folder} holds results of another configuration (differs in: {', '.join(diff)}); "
                    "use another output folder or remove it")
            self.manifest = stored
        else:
            self.folder.mkdir(parents=True, exist_ok=True)
            self.manifest = {
                "version": MANIFEST_VERSION, "numerics": NUMERICS_VERSION, "experiment": experiment,
                "config": self.config,
                "git_revision": git_revision(), "packages": package_versions(),
                "command": " ".join(sys.argv), "created": time.strftime("%Y-%m-%dT%H:%M:%S"),
                "seeds": {},
            }
            self._write_manifest()

    def _write_manifest(self) -> None:
        tmp = self.manifest_path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(self.manifest, indent=1, sort_keys=True))
        os.replace(tmp, self.manifest_path)

    def record_seeds(self, condition: str, seeds: Mapping[int, int]) -> None:
        """Store the seed of every trial of ``condition`` in the manifest."""
        cur = self.manifest["seeds"].setdefault(condition, {})
        cur.update({str(k): int(v) for k, v in seeds.items()})
        self._write_manifest()

    def note(self, **info: Any) -> None:
        """Add run information (e.g. wall time, backend) to the manifest."""
        self.manifest.setdefault("runs", []).append(_jsonable(info))
        self._write_manifest()

    def _cond_dir(self, condition: str) -> Path:
        if not _NAME_RE.match(condition):
            raise ValueError(f"condition={condition!r} must match [A-Za-z0-9_.-]+")
        return self.folder / condition

    def done(self, condition: str) -> set[int]:
        """Trial indices of ``condition`` already stored."""
        d = self._cond_dir(condition)
        out: set[int] = set()
        if d.exists():
            for f in d.iterdir():
                if _BATCH_RE.match(f.name):
                    with np.load(f) as z:
                        out |= {int(k.split("__")[0][1:]) for k in z.files}
        return out

    def save_batch(self, condition: str, results: Mapping[int, Mapping[str, Any]]) -> Path:
        """Write the results of some trials ({trial: {field: array}}) as one batch file."""
        if not results:
            raise ValueError("save_batch needs at least one trial")
        d = self._cond_dir(condition)
        d.mkdir(parents=True, exist_ok=True)
        trials = sorted(int(t) for t in results)
        arrays = {}
        for t in trials:
            for name, value in results[t].items():
                if "__" in name:
                    raise ValueError(f"field name {name!r} must not contain '__'")
                arrays[f"t{t}__{name}"] = np.asarray(value)
        path = d / f"batch_{trials[0]:06d}_{trials[-1]:06d}.npz"
        if path.exists():
            path = d / f"batch_{trials[0]:06d}_{trials[-1]:06d}_{time.time_ns()}.npz"
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)
        os.replace(tmp, path)
        return path

    def load(self, condition: str) -> dict[int, dict[str, np.ndarray]]:
        """{trial: {field: array}} for every stored trial of ``condition``."""
        d = self._cond_dir(condition)
        out: dict[int, dict[str, np.ndarray]] = {}
        if not d.exists():
            return out
        for f in sorted(d.iterdir()):
            if not f.name.endswith(".npz"):
                continue
            with np.load(f) as z:
                for k in z.files:
                    t, name = k.split("__", 1)
                    out.setdefault(int(t[1:]), {})[name] = z[k]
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
