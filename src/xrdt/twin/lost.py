"""People the twin has lost: a tracked person whose stream stopped is not forgotten.

Where they could be is kept as a set of cells of a grid over the world's free space (`LostRegion`):
at first the disc they could have walked since they were last seen, then grown at walking speed
through free space (a person does not walk through walls), and carved by what is observed empty
since: the robot's own `/scan` (the cells its beams cross before their return), another
headset that sees nobody (its camera's field of view out to `view_range`, stopped by walls), and
a tracker that says what area it covers (`TrackedPersonArray.coverage`, less a margin round each
person it reports). A person leaves the twin only when their region is empty or an operator
clears them (`/xrdt/clear_lost`), never on a timer.

The planner sees a lost person like any other (twin/tick.py): a prediction at the point of their
region nearest to the robot, walking at the robot at `speed` over the horizon, so the chance
constraint keeps the robot away from wherever they could be; and the watchdog slows the robot to
`creep_speed` while a region is within `clearance` of it (twin/watchdog.py).

Written here rather than taken from a library: this is the twin's own safety rule; the grid
operations are scipy.ndimage's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from xrdt.geometry import World

MAX_CELLS = 1_000_000  # per region grid (8 MB of booleans with its free mask)


class LostConfig(BaseModel):
    """How the twin keeps lost people (ours: the paper has no rule for them)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    speed: float = Field(
        1.5,
        gt=0,
        le=10,
        description="how fast a lost person could walk, m/s (their region grows so)",
    )
    resolution: float = Field(0.1, ge=0.02, le=1.0, description="cell size of the region grid, m")
    clearance: float = Field(
        1.0, ge=0, le=20, description="the robot creeps while a region is this close to its edge, m"
    )
    creep_speed: float = Field(
        0.2, ge=0, le=1.0, description="the robot's speed limit near a lost person's region, m/s"
    )
    open_extent: float = Field(
        25.0, gt=0, le=500, description="half-size of the grid in a world without walls, m"
    )
    max_lost: int = Field(64, ge=1, le=4096, description="lost people kept at most")
    view_range: float = Field(
        5.0, ge=0, le=50,
        description="how far a headset that sees nobody vouches that its view is empty, m",
    )  # fmt: skip
    keep_radius: float = Field(
        0.6, ge=0, le=5, description="a tracker's reported person keeps this much of a region, m"
    )


@dataclass(frozen=True)
class LostView:
    """A lost person at one snapshot: where last seen, since when, and their region."""

    source: str
    since: float  # hub time they were last seen, s
    last: np.ndarray  # (2,) where, m
    cells: int  # cells of the region (0: observed empty)
    nearest: np.ndarray | None  # (2,) the region's point nearest to the robot (None: no robot)
    distance: float  # from the robot's centre to that point, m (inf: no robot or empty)
    outline: np.ndarray  # (V, 2) convex hull of the region, for drawing, m


class LostRegion:
    """Where one lost person could be: `cells` (X, Y) bool over the grid of `world`."""

    def __init__(
        self,
        world: World,
        last: np.ndarray,
        since: float,
        t: float,
        cfg: LostConfig,
        source: str = "",
    ) -> None:
        self.cfg, self.source = cfg, source
        self.since = since
        self.last = np.asarray(last, dtype=np.float64)[:2].copy()
        res = cfg.resolution
        e = cfg.open_extent
        x0, y0, x1, y1 = world.bounds() if world.polygons else (-e, -e, e, e)
        lx, ly = self.last
        if x0 - e <= lx <= x1 + e and y0 - e <= ly <= y1 + e:
            # The grid holds the last position too (a person seen just outside the map).
            x0, y0 = min(x0, lx - res), min(y0, ly - res)
            x1, y1 = max(x1, lx + res), max(y1, ly + res)
        else:  # seen far from the map: a grid around them alone, not one spanning both
            x0, y0, x1, y1 = lx - e, ly - e, lx + e, ly + e
        # At most MAX_CELLS cells: a larger map gets coarser cells (on the safe side, the
        # region's cells are as large as they are).
        res = max(res, math.sqrt((x1 - x0) * (y1 - y0) / MAX_CELLS))
        self.res = res
        self.origin = np.array([x0, y0])
        self.xs = np.arange(x0, x1 + res / 2, res) + res / 2
        self.ys = np.arange(y0, y1 + res / 2, res) + res / 2
        gx, gy = np.meshgrid(self.xs, self.ys, indexing="ij")
        # Free for a person's centre: outside every polygon. A person's radius is not taken off,
        # which keeps the region the larger (the safe side).
        sdf = world.sdf(np.stack([gx, gy], -1)).numpy() if world.polygons else None
        self.free = np.ones(gx.shape, bool) if sdf is None else sdf >= 0.0
        d = np.hypot(gx - self.last[0], gy - self.last[1])
        self.cells = self.free & (d <= max(t - since, 0.0) * cfg.speed + res)
        if not self.cells.any():  # seen inside an obstacle: their own cell
            i, j = self._index(self.last[None])
            self.cells[i[0], j[0]] = True
        self.grown_to = t
        self._budget = 0.0
        self._cache: tuple[int, np.ndarray, np.ndarray] | None = None

    def _index(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ij = np.floor((pts - self.origin) / self.res).astype(np.int64)
        i = np.clip(ij[:, 0], 0, len(self.xs) - 1)
        j = np.clip(ij[:, 1], 0, len(self.ys) - 1)
        return i, j

    def grow(self, t: float) -> None:
        """Grow the region to time t (s): one 8-connected dilation through free space for every
        cell the person could walk. A diagonal step is √2 cells, so the region grows a little
        faster than `speed` diagonally: on the safe side."""
        from scipy.ndimage import binary_dilation

        if t <= self.grown_to:
            return
        self._budget += (t - self.grown_to) * self.cfg.speed
        self.grown_to = t
        steps = int(self._budget // self.res)
        if steps <= 0 or not self.cells.any():
            return
        self._budget -= steps * self.res
        steps = min(steps, sum(self.cells.shape))  # beyond this the region fills what it can
        self.cells = binary_dilation(
            self.cells, structure=np.ones((3, 3), bool), iterations=steps, mask=self.free
        )

    def carve_scan(self, origin: np.ndarray, angles: np.ndarray, ranges: np.ndarray) -> int:
        """Remove the cells that beams from `origin` (2,) at `angles` (B,) rad (map frame)
        crossed before their return at `ranges` (B,) m (a beam with no return: its range
        maximum). The last cell before a return is kept: a person there is what it hit.
        Returns the number of cells removed."""
        if not self.cells.any() or not len(angles):
            return 0
        res = self.res
        before = int(self.cells.sum())
        step = res / 2
        reach = np.maximum(ranges - 1.5 * res, 0.0)
        n = math.ceil(float(reach.max()) / step) + 1 if len(reach) else 0
        if n <= 1:
            return 0
        s = np.arange(n) * step  # (S,)
        keep = s[None, :] <= reach[:, None]  # (B, S)
        dirs = np.stack([np.cos(angles), np.sin(angles)], -1)  # (B, 2)
        pts = origin[None, None, :] + s[None, :, None] * dirs[:, None, :]  # (B, S, 2)
        pts = pts[keep]
        inside = (
            (pts[:, 0] >= self.origin[0])
            & (pts[:, 1] >= self.origin[1])
            & (pts[:, 0] < self.xs[-1] + res / 2)
            & (pts[:, 1] < self.ys[-1] + res / 2)
        )
        i, j = self._index(pts[inside])
        self.cells[i, j] = False
        return before - int(self.cells.sum())

    def carve_view(self, origin: np.ndarray, yaw: float, fov: float, reach: float) -> int:
        """Remove the cells a camera at `origin` (2,) looking along `yaw` (rad) sees: a fan of
        `fov` rad, out to `reach` m or the first wall (cells outside free space stop a ray).
        Returns the number of cells removed."""
        if not self.cells.any():
            return 0
        n = max(2, math.ceil(math.degrees(fov)))  # a ray per degree
        angles = yaw + np.linspace(-fov / 2, fov / 2, n)
        s = np.arange(0.0, reach, self.res / 2)
        pts = (
            origin[None, None, :]
            + s[None, :, None] * np.stack([np.cos(angles), np.sin(angles)], -1)[:, None, :]
        )  # (B, S, 2)
        inside = (
            (pts[..., 0] >= self.origin[0])
            & (pts[..., 1] >= self.origin[1])
            & (pts[..., 0] < self.xs[-1] + self.res / 2)
            & (pts[..., 1] < self.ys[-1] + self.res / 2)
        )
        i, j = self._index(pts.reshape(-1, 2))
        i, j = i.reshape(pts.shape[:2]), j.reshape(pts.shape[:2])
        # A ray sees up to its first cell that is a wall (or off the grid), not beyond.
        blocked = ~(self.free[i, j] & inside)
        seen = np.cumsum(blocked, axis=1) == 0
        before = int(self.cells.sum())
        self.cells[i[seen], j[seen]] = False
        return before - int(self.cells.sum())

    def carve_area(self, polygon: np.ndarray, keep: np.ndarray, keep_radius: float) -> int:
        """Remove the cells inside `polygon` (V, 2), the area a tracker observes, except those
        within `keep_radius` m of the people it reports there, `keep` (P, 2)."""
        from matplotlib.path import Path as MplPath

        ii, jj = np.nonzero(self.cells)
        if not len(ii) or len(polygon) < 3:
            return 0
        pts = np.stack([self.xs[ii], self.ys[jj]], -1)
        gone = MplPath(polygon).contains_points(pts)
        if len(keep):
            d = np.linalg.norm(pts[:, None, :] - keep[None, :, :], axis=-1).min(1)
            gone &= d > keep_radius
        self.cells[ii[gone], jj[gone]] = False
        return int(gone.sum())

    def _points(self) -> tuple[np.ndarray, np.ndarray]:
        """The region's cell centres (M, 2) and outline (V, 2), computed again only when its
        cells changed: a snapshot is taken 30 times a second, the cells change at most 10."""
        key = hash(self.cells.tobytes())
        if self._cache is None or self._cache[0] != key:
            ii, jj = np.nonzero(self.cells)
            pts = np.stack([self.xs[ii], self.ys[jj]], -1) if len(ii) else np.zeros((0, 2))
            self._cache = (key, pts, outline(pts, self.res))
        return self._cache[1], self._cache[2]

    def view(self, robot_xy: np.ndarray | None, t: float) -> LostView:
        """The region at time t (grown conservatively since the last `grow`)."""
        pts, ring = self._points()
        cells = len(pts)
        nearest, dist = None, math.inf
        if cells and robot_xy is not None:
            d = np.hypot(pts[:, 0] - robot_xy[0], pts[:, 1] - robot_xy[1])
            k = int(d.argmin())
            # Between grows the front has moved on by up to speed·(t − grown_to) (+ the budget).
            ahead = max(t - self.grown_to, 0.0) * self.cfg.speed + self._budget
            nearest, dist = pts[k].copy(), max(float(d[k]) - ahead, 0.0)
        return LostView(
            source=self.source,
            since=self.since,
            last=self.last.copy(),
            cells=cells,
            nearest=nearest,
            distance=dist,
            outline=ring,
        )


def outline(pts: np.ndarray, res: float) -> np.ndarray:
    """(V, 2) convex hull of cell centres grown by half a cell (a square for one cell)."""
    if not len(pts):
        return np.zeros((0, 2))
    h = res / 2
    corners = (pts[:, None, :] + np.array([[-h, -h], [h, -h], [h, h], [-h, h]])[None]).reshape(
        -1, 2
    )
    try:
        from scipy.spatial import ConvexHull

        hull = ConvexHull(corners)
        return corners[hull.vertices]
    except Exception:  # degenerate (collinear) point sets: their bounding box
        lo, hi = corners.min(0), corners.max(0)
        return np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])


def lost_prediction(
    view: LostView, robot_xy: np.ndarray, horizon: int, dt: float, speed: float, std: float
) -> tuple[np.ndarray, np.ndarray]:
    """The planner's prediction of a lost person: mean (N, 2), cov (N, 2, 2).

    Outside their region the robot is kept from its nearest point as that point walks straight
    at the robot at `speed` (the worst case); inside it, from where they were last seen (the
    watchdog's creep limit is what keeps it slow there)."""
    if view.nearest is None or view.distance <= 0.0:
        mean = np.repeat(view.last[None], horizon, 0)
    else:
        toward = robot_xy - view.nearest
        d = float(np.hypot(*toward))
        u = toward / d if d > 0 else np.zeros(2)
        s = np.minimum(speed * dt * np.arange(1, horizon + 1), view.distance)
        mean = view.nearest[None] + s[:, None] * u[None]
    cov = np.repeat((std**2 * np.eye(2))[None], horizon, 0)
    return mean, cov
