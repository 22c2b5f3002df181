"""The author's published chapter-5 and chapter-6 artifacts, read from a path at run time.

The files come from the author's repositories github ricardodeazambuja/IJCNN2016 and ICONIP2016
(their BaxterArm_VREP_simulation_data/ folders), laid out as ``IJCNN2016/{shape}/`` and
``ICONIP2016/square/``; they are Python-2 pickles and ``.npy`` arrays. They are never copied into
this repository: give their folder with ``--author-data PATH`` or the environment variable
``LSMARM_AUTHOR_DATA``. Pickles are read with a restricted unpickler that accepts only numpy arrays,
numpy scalars, lists, tuples and numbers, and refuses anything else.
"""

from __future__ import annotations

import gzip
import io
import os
import pickle
from dataclasses import dataclass
from pathlib import Path

import numpy as np

JOINTS = ("s0", "s1", "e1", "w1")
ENV_VAR = "LSMARM_AUTHOR_DATA"

_ALLOWED_GLOBALS = {
    ("numpy.core.multiarray", "_reconstruct"), ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"), ("numpy._core.multiarray", "scalar"),
    ("numpy", "ndarray"), ("numpy", "dtype"),
    ("_codecs", "encode"),  # how protocol-2 pickles written by Python 3 store raw bytes; harmless
}


class RestrictedUnpickler(pickle.Unpickler):
    """An unpickler that can build only numpy arrays/scalars and plain containers and numbers."""

    def find_class(self, module: str, name: str):
        if (module, name) in _ALLOWED_GLOBALS:
            return super().find_class(module, name)
        raise pickle.UnpicklingError(
            f"refusing to load {module}.{name}: only numpy arrays, lists and numbers are accepted")


def _check_value(x, where: str):
    if isinstance(x, (list, tuple)):
        for v in x:
            _check_value(v, where)
    elif isinstance(x, np.ndarray):
        if x.dtype.kind not in "biuf":
            raise pickle.UnpicklingError(f"{where}: array of dtype {x.dtype} is not numeric")
    elif not isinstance(x, (int, float, np.number)):
        raise pickle.UnpicklingError(f"{where}: {type(x).__name__} is not an array, list or number")


def load_pickle(path: str | Path):
    """Load one of the author's pickles (gzip if it ends in .gzpickle) with the restricted unpickler."""
    path = Path(path)
    raw = path.read_bytes()
    if path.suffix == ".gzpickle":
        raw = gzip.decompress(raw)
    value = RestrictedUnpickler(io.BytesIO(raw), encoding="latin1").load()
    _check_value(value, str(path))
    return value


def data_root(path: str | Path | None = None) -> Path:
    """The author-data folder from ``path`` or ``$LSMARM_AUTHOR_DATA``; raises if neither exists."""
    p = path or os.environ.get(ENV_VAR)
    if not p:
        raise FileNotFoundError(f"no author data folder: pass --author-data PATH or set {ENV_VAR}")
    p = Path(p)
    if not (p / "IJCNN2016").is_dir():
        raise FileNotFoundError(f"{p} is not the author-data folder (no IJCNN2016/ inside)")
    return p


@dataclass
class ShapeArtifacts:
    """One chapter-5 shape: tip path (n, 2) m, V-REP teacher joints (n, 4) rad, start joints (4,),
    bias and range (4,), liquid seeds (5 x [R0..R4, input noise]), readouts per liquid as
    (coef (4, 600), intercept (4,))."""

    shape: str
    path: np.ndarray
    joints: np.ndarray
    start: np.ndarray
    bias: np.ndarray
    range_: np.ndarray
    seeds: list
    readouts: list


def load_shape(shape: str, root: str | Path | None = None) -> ShapeArtifacts:
    """Read the author's IJCNN2016 (chapter 5) files of ``shape``."""
    from .tasks import SHAPES

    if shape not in SHAPES:
        raise ValueError(f"shape={shape!r} is not allowed; choose one of {SHAPES}")
    d = data_root(root) / "IJCNN2016" / shape
    seeds = [np.asarray(s).astype(np.int64).tolist() for s in load_pickle(d / "liqseeds.gzpickle")]
    readouts = []
    for k in range(len(seeds)):
        rows = [load_pickle(d / f"coefficients_residues_{j}_linear{k}.pickle") for j in JOINTS]
        readouts.append((np.stack([np.asarray(r[0], dtype=np.float64) for r in rows]),
                         np.array([float(r[1]) for r in rows])))
    return ShapeArtifacts(
        shape=shape, path=np.asarray(load_pickle(d / f"{shape}.pickle"), dtype=np.float64),
        joints=np.load(d / f"XY_movement_{shape}.npy", allow_pickle=False).astype(np.float64),
        start=np.load(d / "starting_joint_pos.npy", allow_pickle=False).astype(np.float64),
        bias=np.asarray(load_pickle(d / "bias_0.pickle"), dtype=np.float64),
        range_=np.asarray(load_pickle(d / "ranges_0.pickle"), dtype=np.float64),
        seeds=seeds, readouts=readouts)


def load_iconip(root: str | Path | None = None) -> dict:
    """Read the author's ICONIP2016 (chapter 6) square readouts: {'modular': [(coef (4, 600),
    intercept (4,))] * 5, 'monolithic': (coef (4, 3000), intercept (4,)), 'seeds', 'joints'}."""
    d = data_root(root) / "ICONIP2016" / "square"
    modular = []
    for k in range(5):
        rows = [load_pickle(d / f"coefficients_residues_{j}_linear{k}_Modular.pickle") for j in JOINTS]
        modular.append((np.stack([np.asarray(r[0], dtype=np.float64) for r in rows]),
                        np.array([float(r[1]) for r in rows])))
    rows = [load_pickle(d / f"coefficients_residues_{j}_linear_Monolithic.pickle") for j in JOINTS]
    mono = (np.stack([np.asarray(r[0], dtype=np.float64) for r in rows]), np.array([float(r[1]) for r in rows]))
    seeds = [np.asarray(s).astype(np.int64).tolist() for s in load_pickle(d / "liqseeds.gzpickle")]
    return {"modular": modular, "monolithic": mono, "seeds": seeds,
            "joints": np.load(d / "XY_movement_square.npy", allow_pickle=False).astype(np.float64)}
