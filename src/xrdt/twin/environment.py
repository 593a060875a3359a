"""The twin's world from the robot's sensing (environment sync): an occupancy grid on `/map`
(`nav_msgs/msg/OccupancyGrid`), or laser scans on `/scan` accumulated into one, become obstacle
polygons that join the scenario's world in the planner's signed-distance field.

* `/map`: the newest grid replaces the previous one. Cells at or above `occupied` (65, as
  map_server's default `occupied_thresh`) are obstacles.
* `/scan`: each return's end point, placed in `map` by the robot's pose when the scan arrived,
  adds a hit to its cell of a grid of `resolution` m; a cell with `min_hits` hits is an obstacle.
  Beams are not ray-traced to clear cells: an obstacle that leaves stays (a `/map` from a SLAM
  node is the way to see the world change both ways).
* Occupied cells are merged into polygons (shapely's union of the cells' squares, simplified
  by a quarter cell), and the obstacle set gets a new `version` only when the polygons change,
  so the planner is rebuilt (`twin/tick.py`) only for a real change.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from xrdt.geometry import World

OCCUPIED = 65
MIN_AREA = 1e-4  # m², polygons smaller than this are dropped


class Environment:
    def __init__(self, resolution: float = 0.1, min_hits: int = 3, occupied: int = OCCUPIED):
        self.resolution, self.min_hits, self.occupied = resolution, min_hits, occupied
        self.version = 0
        self.polygons: tuple[np.ndarray, ...] = ()
        self._map_cells: np.ndarray = np.zeros((0, 2))  # centres of occupied /map cells
        self._map_cell = resolution
        self._map_yaw = 0.0
        self._hits: dict[tuple[int, int], int] = {}
        self._key: Any = None

    # ---- inputs ------------------------------------------------------------------------
    def grid(self, msg: Any) -> bool:
        """A `/map` message (messages.OccupancyGrid); True if the obstacles changed."""
        info = msg.info
        cells = np.asarray(msg.data, dtype=np.int16).reshape(info.height, info.width)
        rows, cols = np.nonzero(cells >= self.occupied)
        yaw = info.origin.orientation.yaw()
        r = info.resolution
        local = np.stack([(cols + 0.5) * r, (rows + 0.5) * r], -1)
        c, s = math.cos(yaw), math.sin(yaw)
        o = info.origin.position
        self._map_cells = local @ np.array([[c, s], [-s, c]]) + np.array([o.x, o.y])
        self._map_cell, self._map_yaw = r, yaw
        return self._update()

    def scan(self, msg: Any, robot: np.ndarray | None) -> bool:
        """A `/scan` message (messages.LaserScan) seen from `robot` (x, y, yaw in map; None:
        no odometry yet, the scan is dropped); True if the obstacles changed."""
        if robot is None:
            return False
        rng = np.array([np.nan if v is None else v for v in msg.ranges], dtype=np.float64)
        ang = msg.angle_min + msg.angle_increment * np.arange(len(rng))
        ok = np.isfinite(rng) & (rng >= msg.range_min) & (rng <= msg.range_max)
        if not ok.any():
            return False
        a = ang[ok] + robot[2]
        pts = robot[:2] + rng[ok, None] * np.stack([np.cos(a), np.sin(a)], -1)
        keys = np.floor(pts / self.resolution).astype(np.int64)
        for k in map(tuple, np.unique(keys, axis=0)):
            self._hits[k] = self._hits.get(k, 0) + 1
        return self._update()

    # ---- output ------------------------------------------------------------------------
    def _cells(self) -> tuple[list[np.ndarray], float, float]:
        """Occupied cell centres (map), their size and orientation, from both sources."""
        out = [self._map_cells]
        hit = [k for k, n in self._hits.items() if n >= self.min_hits]
        if hit:
            out.append((np.array(hit, dtype=np.float64) + 0.5) * self.resolution)
        return out, self._map_cell, self._map_yaw

    def _update(self) -> bool:
        from shapely import box, union_all
        from shapely.affinity import rotate

        groups, map_cell, map_yaw = self._cells()
        key = tuple(g.round(6).tobytes() for g in groups)
        if key == self._key:
            return False
        self._key = key
        squares = []
        for i, g in enumerate(groups):
            size = map_cell if i == 0 else self.resolution
            yaw = map_yaw if i == 0 else 0.0
            h = size / 2
            for x, y in g:
                sq = box(x - h, y - h, x + h, y + h)
                squares.append(rotate(sq, yaw, origin=(x, y), use_radians=True) if yaw else sq)
        polys: list[np.ndarray] = []
        if squares:
            # On a 1 µm grid: neighbouring cells share exact edges, so they merge.
            merged = union_all(squares, grid_size=1e-6).simplify(self.resolution / 4)
            parts = getattr(merged, "geoms", [merged])
            for p in parts:
                if p.area < MIN_AREA:
                    continue
                # Holes (a courtyard in an obstacle) are filled: the planner keeps out anyway.
                polys.append(np.asarray(p.exterior.coords, dtype=np.float64)[:-1])
        new = tuple(polys)
        same = len(new) == len(self.polygons) and all(
            a.shape == b.shape and np.allclose(a, b)
            for a, b in zip(new, self.polygons, strict=True)
        )
        if same:
            return False
        self.polygons = new
        self.version += 1
        return True


def world_with(base: World, obstacles: tuple[np.ndarray, ...]) -> World:
    """The scenario's world plus sensed obstacle polygons (V, 2), kept within the scenario
    world's bounds, so that a planner's grid keeps its extent and only the new polygons are
    sampled (a map usually reaches past the outer walls)."""
    from shapely import box
    from shapely.geometry import Polygon

    if not obstacles:
        return base
    area = box(*base.bounds()) if base.polygons else None
    sensed = []
    for poly in obstacles:
        shape = Polygon(poly) if area is None else Polygon(poly).intersection(area)
        for part in getattr(shape, "geoms", [shape]):
            if isinstance(part, Polygon) and part.area > 1e-4:
                sensed.append(np.asarray(part.exterior.coords, dtype=np.float64)[:-1])
    return World(polygons=[*base.polygons, *sensed], name=f"{base.name}+sensed", doors=base.doors)
