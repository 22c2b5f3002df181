"""Digests of stored trials, to compare a run with results written by earlier code."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np


def digests(folder) -> dict[str, str]:
    """{<experiment without its hash>/<condition>/<t{trial}__{field}>: sha256 of dtype, shape and bytes}
    for every array stored under the result root ``folder``."""
    out = {}
    for exp in sorted(Path(folder).iterdir()):
        if not exp.is_dir():
            continue
        for f in sorted(exp.rglob("*.npz")):
            with np.load(f, allow_pickle=False) as z:
                for k in sorted(z.files):
                    a = z[k]
                    h = hashlib.sha256(a.dtype.str.encode() + str(a.shape).encode()
                                       + np.ascontiguousarray(a).tobytes()).hexdigest()
                    out[f"{exp.name.rsplit('-', 1)[0]}/{f.parent.name}/{k}"] = h
    return out


def blas_signature() -> list:
    """What the BLAS that trains readouts is here (library, version, kernel architecture):
    a fitted readout's last bits depend on it."""
    from threadpoolctl import threadpool_info

    seen = {(i.get("internal_api"), i.get("version"), i.get("architecture"))
            for i in threadpool_info() if i.get("user_api") == "blas"}  # numpy's and scipy's copies alike
    return sorted(list(x) for x in seen)
