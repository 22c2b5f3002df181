"""Figure output shared by every figure writer: each figure as PNG and PDF, and independent figures drawn
by several processes."""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Sequence


def tight_bbox(fig, dpi: float):
    """The bounding box (inches) ``savefig(..., dpi=dpi, bbox_inches="tight")`` crops a raster image of ``fig`` to:
    its artists' extent after a layout pass at ``dpi``, padded by ``savefig.pad_inches``."""
    import matplotlib

    old = fig.dpi
    try:
        fig.set_dpi(dpi)
        renderer = fig.canvas.get_renderer()
        fig.draw_without_rendering()
        box = fig.get_tightbbox(renderer)
    finally:
        fig.set_dpi(old)
    pad = matplotlib.rcParams["savefig.pad_inches"]
    return box.padded(pad, pad)


def save_figure(fig, folder: str | Path, name: str, dpi: int = 150) -> list[Path]:
    """Write ``fig`` as ``<folder>/<name>.png`` (at ``dpi``) and ``.pdf``, close it, return the paths. Both are
    cropped to the one tight box of :func:`tight_bbox` (``bbox_inches="tight"`` per file would lay the figure
    out once more for each)."""
    import matplotlib.pyplot as plt

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = [folder / f"{name}.png", folder / f"{name}.pdf"]
    box = tight_bbox(fig, dpi)
    for p in paths:
        fig.savefig(p, dpi=dpi, bbox_inches=box)
    plt.close(fig)
    return paths


_JOBS: Sequence[Callable[[], list]] | None = None


def _draw(i: int) -> list:
    return list(_JOBS[i]())


def draw_all(jobs: Sequence[Callable[[], list]], processes: int | None = None) -> list:
    """Run every figure job (a callable returning the paths it wrote) and return all their paths, in the
    jobs' order. Where the platform forks, ``processes`` forked processes (None = the cores this process may
    use) share the jobs: the children inherit the jobs and their data, so nothing is pickled but the job's
    index and the returned paths. matplotlib's text layout and PDF writing dominate a chapter's output time,
    and the figures are independent of each other. A job that raises stops the whole call with its error."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from .runner import default_workers

    global _JOBS
    jobs = list(jobs)
    processes = default_workers() if processes is None else int(processes)
    if processes < 1:
        raise ValueError(f"processes={processes} is out of range; allowed [1, inf)")
    if processes == 1 or len(jobs) < 2 or "fork" not in multiprocessing.get_all_start_methods():
        return [p for job in jobs for p in job()]
    _JOBS = jobs
    try:
        with ProcessPoolExecutor(min(processes, len(jobs)), mp_context=multiprocessing.get_context("fork")) as pool:
            done = list(pool.map(_draw, range(len(jobs))))
    finally:
        _JOBS = None
    return [p for paths in done for p in paths]
