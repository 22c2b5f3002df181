"""Figure output shared by every figure writer: each figure as PNG and PDF."""

from __future__ import annotations

from pathlib import Path


def save_figure(fig, folder: str | Path, name: str, dpi: int = 150) -> list[Path]:
    """Write ``fig`` as ``<folder>/<name>.png`` (at ``dpi``) and ``.pdf``, close it, return the paths."""
    import matplotlib.pyplot as plt

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = [folder / f"{name}.png", folder / f"{name}.pdf"]
    for p in paths:
        fig.savefig(p, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return paths
