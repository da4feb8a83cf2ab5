"""matplotlib for the drawing commands (the ``plot`` extra): headless, or an error
that names the extra."""

from __future__ import annotations

from pathlib import Path

from ..errors import TreespecError


def pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise TreespecError("drawing needs matplotlib: pip install 'treespec[plot]'") from None
    return plt


def save_figure(fig, path: str | Path, dpi: int = 120) -> Path:
    """Lay out, write as PNG and close a figure."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
