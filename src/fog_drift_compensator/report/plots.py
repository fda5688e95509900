"""Shared figure code: headless matplotlib, atomic PNG output, the axis colours."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from fog_drift_compensator.fileio import atomic_path

__all__ = ['AXIS_COLORS', 'pyplot', 'save_fig']

#: One colour per sensor axis (x, y, z), the same in every plot.
AXIS_COLORS = ('C0', 'C1', 'C2')


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the non-interactive Agg backend (imported lazily: keeps
    ``fogdc --help`` fast and works without a display)."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt


def save_fig(fig: Any, path: str | os.PathLike[str], dpi: float | None = None,
             what: str = 'plot') -> Path:
    """Save ``fig`` as PNG to ``path`` atomically (temp file + ``os.replace``), close it.

    ``dpi`` None keeps the figure's own dpi.
    """
    plt = pyplot()
    try:
        with atomic_path(path, what) as tmp:
            fig.savefig(tmp, format='png', **({} if dpi is None else {'dpi': dpi}))
    finally:
        plt.close(fig)
    return Path(path)
