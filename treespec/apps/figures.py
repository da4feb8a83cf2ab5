"""matplotlib for the drawing commands (the ``plot`` extra): headless, or an error
that names the extra."""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import TreespecError
from ..files import check_output_file, printable


def pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise TreespecError("drawing needs matplotlib: pip install 'treespec[plot]'") from None
    return plt


def check_figure_name(path: str | Path) -> str:
    """The format a figure file's suffix names (png, svg, pdf, ...), or a TreespecError."""
    pyplot()
    from matplotlib.backend_bases import FigureCanvasBase

    kinds = FigureCanvasBase.get_supported_filetypes()
    kind = Path(path).suffix.lower().lstrip(".")
    if kind not in kinds:
        raise TreespecError(f"{printable(path)}: figures are written as "
                            f"{', '.join(sorted(kinds))}; end the file name with one of them")
    return kind


def save_figure(fig, path: str | Path, dpi: int = 120, inputs=()) -> Path:
    """Lay out, write in the format the suffix names (whole or not at all: a temporary
    name, then a rename) and close a figure."""
    import matplotlib.pyplot as plt

    try:
        kind = check_figure_name(path)
        out = check_output_file(path, inputs)
        fig.tight_layout()
        tmp = out.with_name(f".{out.name}.part-{os.getpid()}")
        try:
            fig.savefig(tmp, dpi=dpi, format=kind)
            os.replace(tmp, out)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
    finally:
        plt.close(fig)
    return Path(path)
