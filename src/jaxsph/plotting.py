"""Figures drawn without pyplot: no matplotlib backend is chosen or switched, so the PNGs that
`jaxsph calibrate`, `sweep` and `reproduce` write leave a notebook's inline plotting alone."""

from __future__ import annotations

import matplotlib
from matplotlib.figure import Figure
from matplotlib.patches import Circle

__all__ = ["Circle", "close", "colormap", "subplots"]


def subplots(*args, figsize=None, **kwargs):
    """(figure, axes) like ``pyplot.subplots``, on a figure that no pyplot window manages."""
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(*args, **kwargs)


def colormap(name: str):
    """The registered colormap ``name`` (e.g. "viridis")."""
    return matplotlib.colormaps[name]


def close(fig) -> None:
    """Release the figure's artists (nothing else holds it)."""
    fig.clear()
