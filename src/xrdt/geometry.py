"""Static world geometry: polygons for walls and obstacles, and their signed distance.

Signed distance is positive outside every polygon, negative inside one, in metres. `World.sdf` is
exact (distance to the nearest edge, sign by the even-odd rule); `SDFGrid` caches it on a raster
for the planner's hot path and interpolates bilinearly (error below the grid resolution; see
`SDFGrid.max_error`).
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F


def _as_vertices(vertices: np.ndarray | Sequence, name: str) -> np.ndarray:
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 3:
        raise ValueError(f"{name} must be a (V>=3, 2) array of vertices, got shape {v.shape}")
    if not np.isfinite(v).all():
        raise ValueError(f"{name} contains NaN or inf")
    return v


_SDF_BATCHED_POINTS = 1024  # World.sdf batches all polygons at once up to this many points


def polygon_sdf(points: torch.Tensor, vertices: torch.Tensor) -> torch.Tensor:
    """Signed distance from points (..., 2) to one simple polygon with vertices (V, 2), or to
    each of P polygons with vertices (P, V, 2) (returns (..., P)).

    Negative inside (even-odd rule), positive outside; returns (...) for one polygon.
    """
    a = vertices
    b = torch.roll(vertices, -1, dims=-2)
    p = points.unsqueeze(-2)  # (..., 1, 2)
    if vertices.dim() == 3:
        p = p.unsqueeze(-2)  # (..., 1, 1, 2) against (P, V, 2)
    ab = b - a  # ([P,] V, 2)
    ap = p - a  # (..., [P,] V, 2)
    denom = (ab * ab).sum(-1).clamp_min(1e-18)
    t = ((ap * ab).sum(-1) / denom).clamp(0.0, 1.0)
    closest = a + t.unsqueeze(-1) * ab
    dist = planar_norm(p - closest).amin(dim=-1)
    # Even-odd crossing test of a ray towards +x.
    py = p[..., 1]
    cond = (a[..., 1] > py) != (b[..., 1] > py)
    x_cross = a[..., 0] + (py - a[..., 1]) * ab[..., 0] / torch.where(
        ab[..., 1] == 0, torch.full_like(ab[..., 1], 1e-18), ab[..., 1]
    )
    crossings = (cond & (p[..., 0] < x_cross)).sum(-1)
    inside = (crossings % 2) == 1
    return torch.where(inside, -dist, dist)


@dataclass
class World:
    """Static obstacles as polygons (walls are polygons too), in the world frame.

    polygons: list of (V, 2) vertex arrays in metres.
    """

    polygons: list[np.ndarray] = field(default_factory=list)
    name: str = "world"
    #: Closed doors on wall surfaces, as (2, 2) segments: seen by cameras, not obstacles.
    doors: list[np.ndarray] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.polygons = [_as_vertices(p, f"polygon {i}") for i, p in enumerate(self.polygons)]
        doors = []
        for i, d in enumerate(self.doors):
            seg = np.asarray(d, dtype=np.float64)
            if seg.shape != (2, 2) or not np.isfinite(seg).all():
                raise ValueError(f"door {i} must be a finite (2, 2) segment, got shape {seg.shape}")
            doors.append(seg)
        self.doors = doors

    @staticmethod
    def corridor(
        length: float = 20.0,
        width: float = 2.5,
        wall_thickness: float = 0.2,
        x0: float = -2.0,
        obstacles: Sequence[np.ndarray | Sequence] = (),
    ) -> World:
        """A straight corridor along +x from x0 to x0 + length, centred on y = 0.

        The free width between the walls is `width`; walls are rectangles `wall_thickness` thick.
        """
        if width <= 0 or length <= 0 or wall_thickness <= 0:
            raise ValueError("corridor length, width and wall_thickness must be positive")
        x1 = x0 + length
        h = width / 2
        top = [[x0, h], [x1, h], [x1, h + wall_thickness], [x0, h + wall_thickness]]
        bottom = [[x0, -h - wall_thickness], [x1, -h - wall_thickness], [x1, -h], [x0, -h]]
        extra = [np.asarray(o, dtype=float) for o in obstacles]
        return World(polygons=[np.array(top), np.array(bottom), *extra], name="corridor")

    @staticmethod
    def box(center: Sequence[float], size: Sequence[float]) -> np.ndarray:
        """Vertices (4, 2) of an axis-aligned box obstacle."""
        cx, cy = center
        sx, sy = size[0] / 2, size[1] / 2
        return np.array(
            [[cx - sx, cy - sy], [cx + sx, cy - sy], [cx + sx, cy + sy], [cx - sx, cy + sy]]
        )

    def bounds(self, margin: float = 0.0) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of all polygons, grown by `margin`."""
        if not self.polygons:
            return (-margin, -margin, margin, margin)
        allv = np.concatenate(self.polygons)
        lo, hi = allv.min(0) - margin, allv.max(0) + margin
        return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))

    def sdf(self, points: torch.Tensor | np.ndarray) -> torch.Tensor:
        """Exact signed distance (...,) from points (..., 2) to the nearest polygon (inf: none)."""
        pts = torch.as_tensor(points, dtype=torch.float64)
        out = torch.full(pts.shape[:-1], float("inf"), dtype=pts.dtype, device=pts.device)
        if self.polygons and out.numel() <= _SDF_BATCHED_POINTS:
            # A few points (the episode's contact check, every world step): all polygons in one
            # batch, the same arithmetic as polygon_sdf, as the per-polygon loop's ~14 small
            # operations per polygon were 17% of a closed-loop episode at a doorway.
            return polygon_sdf(pts, self._padded_vertices(pts.device)).amin(dim=-1)
        for poly in self.polygons:
            out = torch.minimum(out, polygon_sdf(pts, torch.as_tensor(poly, device=pts.device)))
        return out

    def _padded_vertices(self, device: torch.device) -> torch.Tensor:
        """(P, V_max, 2) every polygon's vertices, padded by repeating its last vertex: the
        degenerate edges that adds cross no ray and are no nearer than the polygon's own."""
        n = max(len(p) for p in self.polygons)
        padded = [np.concatenate([p, np.repeat(p[-1:], n - len(p), 0)]) for p in self.polygons]
        return torch.as_tensor(np.stack(padded), device=device)


class SDFGrid:
    """The world's signed distance sampled on a regular grid, for fast batched lookups.

    Lookups outside the grid use the nearest border value (the grid spans the world's bounds plus
    `margin`, so that only happens far from every obstacle).
    """

    def __init__(
        self,
        world: World,
        resolution: float = 0.02,
        margin: float = 3.0,
        device: torch.device | str = "cpu",
        dtype: torch.dtype = torch.float32,
    ) -> None:
        if resolution <= 0:
            raise ValueError(f"resolution must be positive, got {resolution}")
        self.world = world
        self.resolution = resolution
        xmin, ymin, xmax, ymax = world.bounds(margin)
        nx = max(2, round((xmax - xmin) / resolution) + 1)
        ny = max(2, round((ymax - ymin) / resolution) + 1)
        if nx * ny > 40_000_000:
            raise ValueError(
                f"SDF grid of {nx}x{ny} cells is too large; use a coarser resolution "
                f"(now {resolution} m)"
            )
        self.origin = (xmin, ymin)
        self.extent = (xmin + (nx - 1) * resolution, ymin + (ny - 1) * resolution)
        values = _grid_values(world, (xmin, ymin), self.extent, nx, ny)
        # A copy: the cached float64 grid is shared by every planner in the same world.
        self.values = values.to(device=device, dtype=dtype, copy=True)[None, None]  # (1,1,ny,nx)
        self._scale = torch.tensor(
            [2.0 / (self.extent[0] - xmin), 2.0 / (self.extent[1] - ymin)],
            device=device,
            dtype=dtype,
        )
        self._offset = torch.tensor([xmin, ymin], device=device, dtype=dtype)
        self._gradient: torch.Tensor | None = None

    @property
    def max_error(self) -> float:
        """Bound on |bilinear - exact| away from medial axes: the SDF is 1-Lipschitz, so half
        a cell diagonal."""
        return self.resolution * 0.7072

    def __call__(self, points: torch.Tensor) -> torch.Tensor:
        """Signed distance (...,) at points (..., 2) by bilinear interpolation."""
        return _bilinear(self.values, self._offset, self._scale, points)

    def normal(self, points: torch.Tensor) -> torch.Tensor:
        """Unit gradient of the signed distance (..., 2) at points (..., 2): the direction away
        from the nearest wall (central differences on the grid, built on first use)."""
        if self._gradient is None:
            gy, gx = torch.gradient(self.values[0, 0], spacing=self.resolution)
            self._gradient = torch.stack((gx, gy))[None]  # (1, 2, ny, nx)
        g = _bilinear(self._gradient, self._offset, self._scale, points)
        return g / planar_norm(g).clamp_min(1e-6)[..., None]


# Exact SDF samples of recently used worlds, keyed on their polygons and the grid: sampling a
# corridor at 2 cm takes 1-2 s, which every planner of an episode, trial or test paid again.
_GRID_CACHE: OrderedDict[tuple, torch.Tensor] = OrderedDict()
_GRID_CACHE_CELLS = 20_000_000  # float64 cells kept (160 MB at most)
_GRID_LOCK = threading.Lock()


def _grid_values(
    world: World, lo: tuple[float, float], hi: tuple[float, float], nx: int, ny: int
) -> torch.Tensor:
    """(ny, nx) float64 exact signed distance at the grid's points, from the cache when the same
    polygons were sampled on the same grid before."""
    polys = tuple((p.shape, p.tobytes()) for p in world.polygons)
    key = (polys, lo, hi, nx, ny)
    base: torch.Tensor | None = None
    done = 0
    with _GRID_LOCK:
        if key in _GRID_CACHE:
            _GRID_CACHE.move_to_end(key)
            return _GRID_CACHE[key]
        # The same grid of a world with the first polygons of this one (the twin's world plus
        # sensed obstacles): the signed distance is a minimum over polygons, so only the new
        # polygons need sampling.
        for (cpolys, *cgrid), values in _GRID_CACHE.items():
            if tuple(cgrid) == (lo, hi, nx, ny) and done < len(cpolys) < len(polys):
                if polys[: len(cpolys)] == cpolys:
                    base, done = values, len(cpolys)
    if base is not None:
        rest = World(polygons=list(world.polygons[done:]))
        return _store(key, torch.minimum(base, _sample(rest, lo, hi, nx, ny)))
    return _store(key, _sample(world, lo, hi, nx, ny))


def _sample(
    world: World, lo: tuple[float, float], hi: tuple[float, float], nx: int, ny: int
) -> torch.Tensor:
    if world.polygons:
        xs = torch.linspace(lo[0], hi[0], nx, dtype=torch.float64)
        ys = torch.linspace(lo[1], hi[1], ny, dtype=torch.float64)
        gy, gx = torch.meshgrid(ys, xs, indexing="ij")
        grid_pts = torch.stack((gx, gy), dim=-1)
        chunks = [world.sdf(grid_pts[i : i + 256]) for i in range(0, ny, 256)]
        values = torch.cat(chunks, dim=0)
    else:
        values = torch.full((ny, nx), 1e6, dtype=torch.float64)
    return values


def _store(key: tuple, values: torch.Tensor) -> torch.Tensor:
    if values.numel() <= _GRID_CACHE_CELLS:
        with _GRID_LOCK:
            _GRID_CACHE[key] = values
            while sum(v.numel() for v in _GRID_CACHE.values()) > _GRID_CACHE_CELLS:
                _GRID_CACHE.popitem(last=False)
    return values


def planar_norm(v: torch.Tensor) -> torch.Tensor:
    """Euclidean norm (...,) of planar vectors (..., 2), with torch.hypot on the components:
    on CPU, torch.linalg.vector_norm over a last dimension of size 2 took 6× as long for a
    contiguous (1064, 40, 2) batch and 40× for a strided one (a grid lookup's), in the planner's
    hot path (measured with torch 2.13.0+cpu)."""
    if v.shape[-1:] != (2,):
        raise ValueError(f"planar_norm needs vectors of shape (..., 2), got {tuple(v.shape)}")
    return torch.hypot(v[..., 0], v[..., 1])


def _bilinear(
    values: torch.Tensor,
    offset: torch.Tensor,
    scale: torch.Tensor,
    points: torch.Tensor,
    channels_first: bool = False,
) -> torch.Tensor:
    """Bilinear lookup at points (..., 2) in a (1, C, Y, X) grid whose first cell centre is
    `offset` and whose extent maps to [−1, 1] by `scale`; the border value outside. Returns
    (...,) for C = 1, else (..., C), or (C, ...) with each channel contiguous when
    `channels_first`."""
    if points.shape[-1:] != (2,):
        raise ValueError(f"points must have shape (..., 2), got {tuple(points.shape)}")
    shape = points.shape[:-1]
    # (p − offset)·scale − 1 as one fused op: this runs for every cost term's lookup
    g = torch.addcmul(-1.0 - offset * scale, points.reshape(1, 1, -1, 2), scale)
    out = F.grid_sample(
        values, g.to(values.dtype), mode="bilinear", padding_mode="border", align_corners=True
    )  # (1, C, 1, P)
    c = values.shape[1]
    if channels_first:
        return out.reshape(c, *shape)
    return out.reshape(shape) if c == 1 else out[0, :, 0].T.reshape(*shape, c)


# 16-connected moves (the 8 neighbours and the knight moves), with the cells each move crosses:
# its worst-case excess over the Euclidean length is 2.7% (8-connected: 8.2%).
_MOVES = (
    ((1, 0), ()),
    ((0, 1), ()),
    ((1, 1), ((1, 0), (0, 1))),
    ((1, -1), ((1, 0), (0, -1))),
    ((2, 1), ((1, 0), (1, 1))),
    ((1, 2), ((0, 1), (1, 1))),
    ((2, -1), ((1, 0), (1, -1))),
    ((1, -2), ((0, -1), (1, -1))),
)


@dataclass
class FreeGrid:
    """The free space of a world for a disc of radius `clearance`, as a graph: cell centres
    xs (X,), ys (Y,), free (X, Y) bool, idx (X, Y) node index (−1: occupied) and the sparse
    16-connected adjacency with edge lengths in m (scipy.sparse CSR)."""

    xs: np.ndarray
    ys: np.ndarray
    free: np.ndarray
    idx: np.ndarray
    graph: Any

    @staticmethod
    def build(
        world: World, clearance: float, res: float, extra: Sequence[np.ndarray] = ()
    ) -> FreeGrid:
        """Over the polygons' bounding box (a path may not leave the mapped area, or it would
        go round a corridor's walls on the outside), grown to contain the points `extra`."""
        from scipy.sparse import coo_matrix

        x0, y0, x1, y1 = world.bounds()
        for p in extra:
            x0, y0 = min(x0, p[0] - res), min(y0, p[1] - res)
            x1, y1 = max(x1, p[0] + res), max(y1, p[1] + res)
        xs, ys = np.arange(x0, x1 + res, res), np.arange(y0, y1 + res, res)
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        free = world.sdf(np.stack([gx, gy], -1)).numpy() >= clearance  # (X, Y)
        X, Y = free.shape
        n = int(free.sum())
        idx = np.full(free.shape, -1)
        idx[free] = np.arange(n)
        pad = 2  # shifted views of a padded grid: cell (i, j) + (dx, dy)
        fp = np.zeros((X + 2 * pad, Y + 2 * pad), bool)
        fp[pad:-pad, pad:-pad] = free
        ip = np.full(fp.shape, -1)
        ip[pad:-pad, pad:-pad] = idx

        def shifted(arr: np.ndarray, d: tuple[int, int]) -> np.ndarray:
            return arr[pad + d[0] : pad + d[0] + X, pad + d[1] : pad + d[1] + Y]

        rows, cols, w = [], [], []
        for move, crossed in _MOVES:
            ok = free & shifted(fp, move)
            for c in crossed:
                ok &= shifted(fp, c)
            rows.append(idx[ok])
            cols.append(shifted(ip, move)[ok])
            w.append(np.full(int(ok.sum()), res * math.hypot(*move)))
        graph = coo_matrix(
            (np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
        ).tocsr()
        return FreeGrid(xs, ys, free, idx, graph)

    def nearest(self, p: np.ndarray) -> tuple[int, float]:
        """Node index of the free cell nearest to p (2,) and its distance, m."""
        fx, fy = np.nonzero(self.free)
        if not len(fx):
            raise ValueError("the map has no free cell for this clearance")
        d = np.hypot(self.xs[fx] - p[0], self.ys[fy] - p[1])
        k = int(d.argmin())
        return int(self.idx[fx[k], fy[k]]), float(d[k])

    def distances_from(self, p: np.ndarray) -> np.ndarray:
        """(X, Y) path length from p to every cell through free space, m (inf: occupied or
        unreachable)."""
        from scipy.sparse.csgraph import dijkstra

        i, d0 = self.nearest(p)
        dist = dijkstra(self.graph, directed=False, indices=i) + d0
        out = np.full(self.free.shape, np.inf)
        out[self.free] = dist
        return out


def shortest_free_path(
    world: World,
    start: Sequence[float] | np.ndarray,
    goal: Sequence[float] | np.ndarray,
    clearance: float,
    res: float = 0.05,
) -> float:
    """Length (m) of the shortest path from start to goal (x, y) that keeps `clearance` from every
    polygon: Dijkstra (scipy.sparse.csgraph) on a 16-connected grid of spacing `res` over the
    polygons' bounding box (a path never leaves the mapped area), the end points joined to their
    nearest free cell. It overestimates the true length by at most 2.7% plus about one grid
    spacing; without polygons it is the straight-line distance. Raises ValueError when no free
    path exists."""
    a, b = np.asarray(start, dtype=np.float64)[:2], np.asarray(goal, dtype=np.float64)[:2]
    if not world.polygons:
        return float(np.linalg.norm(b - a))
    grid = FreeGrid.build(world, clearance, res, (a, b))
    ib, db = grid.nearest(b)
    dist = float(grid.distances_from(a)[grid.idx == ib][0])
    if not np.isfinite(dist):
        raise ValueError(f"no path from {a.tolist()} to {b.tolist()} keeps {clearance} m clear")
    return float(dist + db)


class GeodesicField:
    """Path length to a goal through the free space of a world (a navigation function), on a
    grid, for batched lookups: the goal cost MPPI needs to go round obstacles instead of
    stopping in front of them (a Euclidean distance has a local minimum there).

    Cells a disc of radius `clearance` cannot occupy take the value of the nearest free cell plus
    twice the distance to it, so the field still slopes towards free space. Lookups use bilinear
    interpolation (`torch.nn.functional.grid_sample`) and the border value outside the grid."""

    def __init__(
        self,
        world: World,
        goal: Sequence[float] | np.ndarray,
        clearance: float,
        res: float = 0.1,
        device: torch.device | str = "cpu",
        dtype: torch.dtype = torch.float32,
        grid: FreeGrid | None = None,
        host_only: bool = False,
    ) -> None:
        """grid: the world's `FreeGrid` for `clearance` at `res` when the caller has built it
        (it must contain the goal), else built here. host_only: for the few host lookups of
        `direction_at` and `in_sight_at` alone (a person's detour, sim/detours.py): no tensors,
        and the line of sight traced only for the cells looked up, when first looked up (the
        whole grid's took half the time of building a field)."""
        from scipy import ndimage

        g = np.asarray(goal, dtype=np.float64)[:2]
        grid = grid if grid is not None else FreeGrid.build(world, clearance, res, (g,))
        dist = grid.distances_from(g)
        reachable = np.isfinite(dist)
        if not reachable.any():
            raise ValueError(f"the goal {g.tolist()} has no free cell around it")
        # Unreachable cells: the nearest reachable cell's value + 2 × the distance to it.
        edt, (ix, iy) = ndimage.distance_transform_edt(~reachable, return_indices=True)
        filled = np.where(reachable, dist, dist[ix, iy] + 2.0 * edt * res)
        self.goal = g
        self.host_only = host_only
        x0, y0 = float(grid.xs[0]), float(grid.ys[0])
        self._origin, self._res = (x0, y0), float(res)
        # The direction of the shortest free path at every cell: the straight line where the
        # goal is in sight, else −∇D by central differences (the graph's 16 move directions bias
        # −∇D by up to ~10° even in the open).
        gx, gy = np.gradient(-filled, res)
        if host_only:
            self._grid = grid
            descent = np.stack((gx.T, gy.T))
            self._descent_host = descent / np.maximum(np.linalg.norm(descent, axis=0), 1e-6)
            X, Y = grid.free.shape
            self._seen_host: np.ndarray = np.zeros((Y, X), bool)
            self._traced: np.ndarray = np.zeros((Y, X), bool)
            return
        self.values = torch.as_tensor(filled.T, dtype=dtype, device=device)[None, None]
        seen = _in_sight(grid, g, res)
        cx, cy = np.meshgrid(grid.xs, grid.ys, indexing="ij")  # (X, Y)
        gx = np.where(seen, g[0] - cx, gx)
        gy = np.where(seen, g[1] - cy, gy)
        descent = np.stack((gx.T, gy.T))  # (2, Y, X)
        self._descent = torch.as_tensor(descent, dtype=dtype, device=device)[None]
        # Path length and descent in one grid, for the terms that need both at the same points.
        self._both = torch.cat((self.values, self._descent), dim=1)  # (1, 3, Y, X)
        # A host copy for the few sequential lookups of `direction_at` (planning/guide.py).
        self._descent_host = descent / np.maximum(np.linalg.norm(descent, axis=0), 1e-6)
        self._seen_host = seen.T  # (Y, X)
        x1, y1 = float(grid.xs[-1]), float(grid.ys[-1])
        self._offset = torch.tensor([x0, y0], dtype=dtype, device=device)
        self._scale = torch.tensor(
            [2.0 / max(x1 - x0, 1e-9), 2.0 / max(y1 - y0, 1e-9)], dtype=dtype, device=device
        )

    def __call__(self, points: torch.Tensor) -> torch.Tensor:
        """Path length to the goal (...,) at points (..., 2), m."""
        return _bilinear(self.values, self._offset, self._scale, points).to(points.dtype)

    def direction(self, points: torch.Tensor) -> torch.Tensor:
        """Unit vector (..., 2) along the shortest free path to the goal at points (..., 2): the
        bearing to the goal round obstacles (zero where the field is flat, at the goal)."""
        d = _bilinear(self._descent, self._offset, self._scale, points).to(points.dtype)
        return d / planar_norm(d).clamp_min(1e-6)[..., None]

    def lookup(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(path length (...,), `direction` as (2, ...): its x and y components, each
        contiguous) at points (..., 2), in one grid lookup: elementwise operations on strided
        components were several times slower on CPU."""
        out = _bilinear(self._both, self._offset, self._scale, points, channels_first=True)
        out = out.to(points.dtype)  # (3, ...)
        dx, dy = out[1], out[2]
        n = torch.sqrt(dx * dx + dy * dy).clamp_min(1e-6)
        return out[0], torch.stack((dx / n, dy / n))

    def _cells(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Row and column (P,) of the nearest cell to points (P, 2), clipped to the grid."""
        y, x = self._seen_host.shape
        i = np.clip(np.rint((points[:, 0] - self._origin[0]) / self._res), 0, x - 1)
        j = np.clip(np.rint((points[:, 1] - self._origin[1]) / self._res), 0, y - 1)
        return j.astype(np.intp), i.astype(np.intp)

    def _trace(self, j: np.ndarray, i: np.ndarray) -> None:
        """host_only: trace the line of sight of cells (j, i) not traced yet, and point their
        descent straight at the goal where it is in sight."""
        new = ~self._traced[j, i]
        if not new.any():
            return
        jn, inn = j[new], i[new]
        mask = np.zeros(self._grid.free.shape, bool)  # (X, Y)
        mask[inn, jn] = True
        seen = _in_sight(self._grid, self.goal, self._res, cells=mask).T  # (Y, X)
        self._traced[jn, inn] = True
        hit = seen[jn, inn]
        self._seen_host[jn[hit], inn[hit]] = True
        if hit.any():
            d = self.goal[:, None] - np.stack((self._grid.xs[inn[hit]], self._grid.ys[jn[hit]]))
            self._descent_host[:, jn[hit], inn[hit]] = d / np.maximum(
                np.linalg.norm(d, axis=0), 1e-6
            )

    def direction_at(self, points: np.ndarray) -> np.ndarray:
        """Unit vectors (P, 2) along the shortest free path at points (P, 2) m, on the host: the
        descent of the nearest cell (no interpolation), for a handful of points at a time."""
        j, i = self._cells(points)
        if self.host_only:
            self._trace(j, i)
        return self._descent_host[:, j, i].T

    def in_sight_at(self, points: np.ndarray) -> np.ndarray:
        """(P,) bool: whether the straight line from the nearest cell to the goal is free for
        the field's clearance (the shortest free path is then that line)."""
        j, i = self._cells(points)
        if self.host_only:
            self._trace(j, i)
        return self._seen_host[j, i]


def _in_sight(
    grid: FreeGrid, goal: np.ndarray, res: float, cells: np.ndarray | None = None
) -> np.ndarray:
    """(X, Y) bool: the straight segment from the cell's centre to `goal` stays in free cells
    (only the free cells of the (X, Y) mask `cells` are traced when given; the others read
    False).

    Sphere tracing on the free cells' distance transform: every ray steps by the free radius
    around it (at least half a cell), so a ray in the open takes a few steps."""
    from scipy import ndimage

    clear = ndimage.distance_transform_edt(grid.free) * res  # m to the nearest occupied cell
    X, Y = grid.free.shape
    cx, cy = np.meshgrid(grid.xs, grid.ys, indexing="ij")
    traced = grid.free if cells is None else grid.free & cells
    px, py = cx[traced], cy[traced]
    dx, dy = goal[0] - px, goal[1] - py
    left = np.hypot(dx, dy)
    ux, uy = dx / np.maximum(left, 1e-12), dy / np.maximum(left, 1e-12)
    seen = np.zeros(px.shape, bool)
    active = np.ones(px.shape, bool)
    t = np.zeros(px.shape)
    for _ in range(4 * (X + Y)):  # bounded: every step advances at least res / 2
        if not active.any():
            break
        a = np.nonzero(active)[0]
        ix = np.clip(np.rint((px[a] + t[a] * ux[a] - grid.xs[0]) / res).astype(int), 0, X - 1)
        iy = np.clip(np.rint((py[a] + t[a] * uy[a] - grid.ys[0]) / res).astype(int), 0, Y - 1)
        r = clear[ix, iy]
        blocked = r <= 0
        arrived = ~blocked & (left[a] - t[a] <= np.maximum(r - res, 0))
        seen[a[arrived]] = True
        active[a[blocked | arrived]] = False
        t[a] += np.maximum(r - res, 0.5 * res)
    out = np.zeros(grid.free.shape, bool)
    out[traced] = seen
    return out


_FIELDS: dict[tuple[Any, ...], tuple[World, GeodesicField]] = {}


def geodesic_field(
    world: World,
    goal: Sequence[float] | np.ndarray,
    clearance: float,
    device: torch.device | str = "cpu",
    dtype: torch.dtype = torch.float32,
) -> GeodesicField:
    """The `GeodesicField` of (world, goal, clearance), built once and shared by the cost terms
    that need it (the goal distance, the bearing to the goal); the last 8 are kept."""
    g = np.asarray(goal, dtype=np.float64)[:2]
    key = (id(world), float(g[0]), float(g[1]), float(clearance), str(device), dtype)
    hit = _FIELDS.get(key)
    if hit is not None and hit[0] is world:  # the id of a dead world may be reused
        return hit[1]
    built = GeodesicField(world, g, clearance, device=device, dtype=dtype)
    if len(_FIELDS) >= 8:
        _FIELDS.pop(next(iter(_FIELDS)))
    _FIELDS[key] = (world, built)
    return built
