"""The figure helpers every report shares (experiments, study): matplotlib on the Agg backend
(no display needed), imported only when a figure is made."""

from __future__ import annotations

from pathlib import Path

__all__ = ["pyplot", "new_figure", "save_figure"]


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def new_figure(title: str, ylabel: str, xlabel: str = "time [s]"):
    """A matplotlib figure and axes on the Agg backend."""
    fig, ax = pyplot().subplots(figsize=(7.0, 4.2), dpi=110)
    ax.set_title(title, fontsize=10)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    return fig, ax


def save_figure(fig, path: str | Path) -> Path:
    """Write ``fig`` to ``path`` (folders made), room kept for a footnote, and close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout(rect=(0, 0.035 if fig.texts else 0, 1, 1))
    fig.savefig(path)
    pyplot().close(fig)
    return path
