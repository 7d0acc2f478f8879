"""Figures: maps, runs and (later) evaluation reports. Rendering is headless (Agg)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def save_figure(fig: Any, out: str | Path, dpi: int = 120) -> Path:
    """Lays out, writes (making the folder) and closes a figure."""
    fig.tight_layout()
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
