"""Figures, saved as PNG files. Every module selects the non-interactive Agg backend."""

from __future__ import annotations

import logging
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

logger = logging.getLogger(__name__)


def save_figure(figure: plt.Figure, path: str | Path, dpi: int = 120) -> Path:
    """Lay out, write and close ``figure``; the folder is created when missing."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.tight_layout()
    figure.savefig(path, dpi=dpi)
    plt.close(figure)
    logger.info("wrote %s", path)
    return path
