"""Figures without a display: matplotlib's pyplot on the Agg backend and a figure as PNG bytes
(one way of drawing for every study and command that writes pictures)."""

from __future__ import annotations

import io

__all__ = ["headless_pyplot", "png_bytes"]


def headless_pyplot():
    """``matplotlib.pyplot`` on the Agg backend: figures go to files, never to a window (a
    headless campaign has none). Imported when called: matplotlib costs start-up time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def png_bytes(fig, dpi: int = 110, close: bool = True) -> bytes:
    """``fig`` as a PNG file's bytes at ``dpi`` dots per inch; ``close``: free the figure."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    if close:
        headless_pyplot().close(fig)
    return buffer.getvalue()
