"""Figures: episodes, benchmarks, sessions and ATLAS (matplotlib).

Every figure is a `matplotlib.figure.Figure` made by `subplots` here and written with `savefig`,
without pyplot: no GUI backend is selected or needed (headless machines, CI, worker processes),
and importing xrdt never changes the backend or the global figure state of a user's notebook.
"""

from __future__ import annotations

from typing import Any

from matplotlib.figure import Figure


def subplots(
    *args: Any, figsize: tuple[float, float] | None = None, **kw: Any
) -> tuple[Figure, Any]:
    """`pyplot.subplots` without pyplot: (figure, axes)."""
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(*args, **kw)
