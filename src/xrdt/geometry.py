"""Static world geometry: polygons for walls and obstacles, and their signed distance.

Signed distance is positive outside every polygon, negative inside one, in metres. `World.sdf` is
exact (distance to the nearest edge, sign by the even-odd rule); `SDFGrid` caches it on a raster
for the planner's hot path and interpolates bilinearly (error below the grid resolution; see
`SDFGrid.max_error`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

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


def polygon_sdf(points: torch.Tensor, vertices: torch.Tensor) -> torch.Tensor:
    """Signed distance from points (..., 2) to one simple polygon with vertices (V, 2).

    Negative inside (even-odd rule), positive outside; returns (...).
    """
    a = vertices
    b = torch.roll(vertices, -1, dims=0)
    p = points.unsqueeze(-2)  # (..., 1, 2)
    ab = b - a  # (V, 2)
    ap = p - a  # (..., V, 2)
    denom = (ab * ab).sum(-1).clamp_min(1e-18)
    t = ((ap * ab).sum(-1) / denom).clamp(0.0, 1.0)
    closest = a + t.unsqueeze(-1) * ab
    dist = torch.linalg.vector_norm(p - closest, dim=-1).amin(dim=-1)
    # Even-odd crossing test of a ray towards +x.
    py = p[..., 1]
    cond = (a[:, 1] > py) != (b[:, 1] > py)
    x_cross = a[:, 0] + (py - a[:, 1]) * ab[:, 0] / torch.where(
        ab[:, 1] == 0, torch.full_like(ab[:, 1], 1e-18), ab[:, 1]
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
        for poly in self.polygons:
            out = torch.minimum(out, polygon_sdf(pts, torch.as_tensor(poly, device=pts.device)))
        return out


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
        xs = torch.linspace(xmin, self.extent[0], nx, dtype=torch.float64)
        ys = torch.linspace(ymin, self.extent[1], ny, dtype=torch.float64)
        gy, gx = torch.meshgrid(ys, xs, indexing="ij")
        grid_pts = torch.stack((gx, gy), dim=-1)
        if world.polygons:
            chunks = [world.sdf(grid_pts[i : i + 256]) for i in range(0, ny, 256)]
            values = torch.cat(chunks, dim=0)
        else:
            values = torch.full((ny, nx), 1e6, dtype=torch.float64)
        self.values = values.to(device=device, dtype=dtype)[None, None]  # (1, 1, ny, nx)
        self._scale = torch.tensor(
            [2.0 / (self.extent[0] - xmin), 2.0 / (self.extent[1] - ymin)],
            device=device,
            dtype=dtype,
        )
        self._offset = torch.tensor([xmin, ymin], device=device, dtype=dtype)

    @property
    def max_error(self) -> float:
        """Bound on |bilinear - exact| away from medial axes: the SDF is 1-Lipschitz, so half
        a cell diagonal."""
        return self.resolution * 0.7072

    def __call__(self, points: torch.Tensor) -> torch.Tensor:
        """Signed distance (...,) at points (..., 2) by bilinear interpolation."""
        shape = points.shape[:-1]
        g = (points.reshape(1, 1, -1, 2) - self._offset) * self._scale - 1.0
        out = F.grid_sample(
            self.values,
            g.to(self.values.dtype),
            mode="bilinear",
            padding_mode="border",
            align_corners=True,
        )
        return out.reshape(shape)
