"""Metrics the thesis reports: NCE (Eq. 3.2-3.4), error distance over time, DTW (thesis section
2.3.7; the author's C DTW, github ricardodeazambuja/DTW, dtw_python/src/dtw_python.c),
Welch's t-test, Z max-delta and summary statistics with confidence intervals. Lengths in metres."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _kernel


def _as_path(name: str, p) -> np.ndarray:
    p = np.asarray(p, dtype=np.float64)
    if p.ndim == 1:
        p = p[:, None]
    if p.ndim != 2 or p.shape[0] < 1:
        raise ValueError(f"{name} must be shaped (n, d) with n >= 1, got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{name} contains NaN or infinity")
    return p


def error_distance(ideal, test) -> np.ndarray:
    """(n,) Euclidean distance between corresponding points of two (n, d) paths (m)."""
    a, b = _as_path("ideal", ideal), _as_path("test", test)
    if a.shape != b.shape:
        raise ValueError(f"ideal and test must have the same shape, got {a.shape} and {b.shape}")
    return np.linalg.norm(a - b, axis=1)


def path_length(path) -> float:
    """Total length of a polyline (m): sum of ||P(n) - P(n-1)|| (thesis Eq. 3.4)."""
    p = _as_path("path", path)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def nce(ideal, test) -> float:
    """Normalised curve error (thesis Eq. 3.2-3.4, unitless): the mean distance between corresponding points
    P_ideal(n), P_test(n) for n = 1 .. N (Eq. 3.3) over the ideal's length sum ||P_ideal(n) - P_ideal(n - 1)||
    (Eq. 3.4), of two paths of the N + 1 points n = 0 .. N (the start, n = 0, is in the length, not the mean)."""
    length = path_length(ideal)
    if length <= 0:
        raise ValueError("ideal path has zero length; NCE is undefined")
    return float(error_distance(ideal, test)[1:].mean() / length)


def dtw(a, b) -> float:
    """DTW cost (thesis section 2.3.7; the author's DTW repository): sum of Euclidean distances along the
    optimal warping path between two (n, d) and (m, d) paths, unnormalised (m). Runs in the native kernel."""
    return float(_kernel.dtw(_as_path("a", a), _as_path("b", b)))


def dtw_many(reference, paths, threads: int | None = None) -> np.ndarray:
    """``dtw(reference, p)`` for every ``p`` in ``paths`` (m), on ``threads`` threads (None = the cores this
    process may use): the kernel's DTW releases the GIL, and each cost is independent of the others, so the
    result does not depend on ``threads``."""
    from concurrent.futures import ThreadPoolExecutor

    from .runner import default_workers

    ref = _as_path("reference", reference)
    paths = [_as_path(f"paths[{i}]", p) for i, p in enumerate(paths)]
    threads = default_workers() if threads is None else int(threads)
    if threads < 1:
        raise ValueError(f"threads={threads} is out of range; allowed [1, inf)")
    if threads == 1 or len(paths) < 2:
        return np.array([float(_kernel.dtw(ref, p)) for p in paths], dtype=np.float64)
    with ThreadPoolExecutor(min(threads, len(paths))) as pool:
        return np.fromiter(pool.map(lambda p: float(_kernel.dtw(ref, p)), paths), dtype=np.float64,
                           count=len(paths))


def dtw_reference(a, b) -> float:
    """Pure-numpy DTW with the same recurrence, O(n m) memory; for tests."""
    a, b = _as_path("a", a), _as_path("b", b)
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    n, m = d.shape
    acc = np.full((n, m), np.inf)
    acc[0, 0] = d[0, 0]
    for i in range(n):
        for j in range(m):
            if i == 0 and j == 0:
                continue
            best = min(acc[i - 1, j - 1] if i and j else np.inf, acc[i - 1, j] if i else np.inf,
                       acc[i, j - 1] if j else np.inf)
            acc[i, j] = d[i, j] + best
    return float(acc[-1, -1])


def z_max_delta(z, reference: float) -> float:
    """Largest |z - reference| over a trajectory of heights (same units as z)."""
    z = np.asarray(z, dtype=np.float64)
    return float(np.max(np.abs(z - reference)))


@dataclass(frozen=True)
class WelchResult:
    """Welch's unequal-variance t-test (scipy ttest_ind, equal_var=False)."""

    t: float
    p: float
    df: float


def welch(a, b) -> WelchResult:
    """Welch's t-test of two samples."""
    from scipy import stats

    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.size < 2 or b.size < 2:
        raise ValueError(f"welch needs at least 2 values per sample, got {a.size} and {b.size}")
    r = stats.ttest_ind(a, b, equal_var=False)
    df = getattr(r, "df", np.nan)
    return WelchResult(float(r.statistic), float(r.pvalue), float(df))


@dataclass(frozen=True)
class Summary:
    """Mean, standard error, median and a 95 % t interval of the mean."""

    n: int
    mean: float
    sem: float
    median: float
    ci_low: float
    ci_high: float


def summarise(x, confidence: float = 0.95) -> Summary:
    """Mean with its t-based confidence interval (and median) of a sample."""
    from scipy import stats

    x = np.asarray(x, dtype=np.float64)
    if x.size < 1:
        raise ValueError("summarise needs at least one value")
    mean = float(x.mean())
    if x.size < 2:
        return Summary(1, mean, float("nan"), mean, float("nan"), float("nan"))
    sem = float(x.std(ddof=1) / np.sqrt(x.size))
    h = float(stats.t.ppf(0.5 + confidence / 2, x.size - 1) * sem)
    return Summary(int(x.size), mean, sem, float(np.median(x)), mean - h, mean + h)
