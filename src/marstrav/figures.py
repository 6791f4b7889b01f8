"""Figures as PNG files, one way for every stage: headless pyplot, atomic write, same bytes.

plt = pyplot()
fig, ax = plt.subplots(...)
...
save_png(fig, path, dpi=110)
"""

from __future__ import annotations

import sys
from pathlib import Path

from marstrav.io.files import atomic_path


def pyplot():
    """matplotlib.pyplot on the Agg backend: no display needed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_png(fig, path: str | Path, dpi: float | None = None) -> Path:
    """Writes `fig` to `path` as PNG (temporary name, then rename) and closes it.

    No Software tag (matplotlib's version string): the same figure gives the same bytes.
    `dpi` None: the figure's own.
    """
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi="figure" if dpi is None else dpi, format="png", metadata={"Software": None})
    finally:
        plt = sys.modules.get("matplotlib.pyplot")  # a figure made without pyplot has nothing to close
        if plt is not None:
            plt.close(fig)
    return Path(path)
