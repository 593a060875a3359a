"""Drawing the static world."""

from __future__ import annotations

from typing import Any

from matplotlib.patches import Polygon

from xrdt.geometry import World


def draw_world(ax: Any, world: World) -> None:
    for poly in world.polygons:
        ax.add_patch(Polygon(poly, closed=True, color="0.35"))
    xmin, ymin, xmax, ymax = world.bounds()
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin - 0.1, ymax + 0.1)
    ax.set_aspect("equal")
