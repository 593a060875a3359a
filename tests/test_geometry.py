import numpy as np
import pytest
import torch

from xrdt.geometry import SDFGrid, World, planar_norm, polygon_sdf


def test_polygon_sdf_square():
    sq = torch.tensor([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]], dtype=torch.float64)
    pts = torch.tensor(
        [[1.0, 1.0], [3.0, 1.0], [1.0, -0.5], [3.0, 3.0], [0.5, 1.0]], dtype=torch.float64
    )
    d = polygon_sdf(pts, sq)
    np.testing.assert_allclose(d.numpy(), [-1.0, 1.0, 0.5, np.sqrt(2), -0.5], atol=1e-12)


def test_nonconvex_polygon_sign():
    # An L shape: the notch at (1.5, 1.5) is outside.
    L = torch.tensor([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], dtype=torch.float64)
    d = polygon_sdf(torch.tensor([[0.5, 1.5], [1.5, 1.5], [1.5, 0.5]], dtype=torch.float64), L)
    assert d[0] < 0 and d[1] > 0 and d[2] < 0


def test_a_few_points_get_every_polygon_at_once_with_the_same_distances():
    # World.sdf batches all polygons for up to _SDF_BATCHED_POINTS points (the episode's contact
    # check) and loops over them for more (grids): both give the per-polygon minimum exactly,
    # for polygons of different vertex counts (a triangle, a square, a concave hexagon), at
    # random points, at the vertices and for a single (2,) point.
    import xrdt.geometry as geometry

    tri = np.array([[0.0, 0.0], [2.0, 0.0], [1.0, 1.5]])
    square = World.box((4.0, 0.5), (1.0, 1.0))
    concave = np.array([[-3, -1], [0, -1], [0, 0], [-1, 0], [-1, 1], [-3, 1]], dtype=float)
    world = World(polygons=[tri, square, concave])
    rng = np.random.default_rng(0)
    pts = torch.as_tensor(rng.uniform([-4.0, -2.0], [6.0, 2.5], (500, 2)))
    pts = torch.cat((pts, torch.as_tensor(np.concatenate(world.polygons))))

    def per_polygon(p):
        out = torch.full(p.shape[:-1], float("inf"), dtype=torch.float64)
        for poly in world.polygons:
            out = torch.minimum(out, polygon_sdf(p, torch.as_tensor(poly)))
        return out

    assert len(pts) <= geometry._SDF_BATCHED_POINTS
    assert torch.equal(world.sdf(pts), per_polygon(pts))
    assert (world.sdf(pts) < 0).any() and (world.sdf(pts) > 0).any()
    assert torch.equal(world.sdf(pts[0]), per_polygon(pts[0]))
    many = pts.repeat(3, 1)  # more than the batched path takes: the loop
    assert len(many) > geometry._SDF_BATCHED_POINTS
    assert torch.equal(world.sdf(many), per_polygon(many))
    assert float(World().sdf(pts[:1])[0]) == float("inf")


def test_corridor_and_grid_agree():
    w = World.corridor(length=10.0, width=2.5, obstacles=[World.box((4.0, 0.3), (1.0, 0.6))])
    grid = SDFGrid(w, resolution=0.02, dtype=torch.float64)
    rng = np.random.default_rng(0)
    pts = torch.tensor(rng.uniform([-2, -1.5], [8, 1.5], (5000, 2)))
    exact = w.sdf(pts)
    approx = grid(pts)
    assert float((exact - approx).abs().max()) <= grid.max_error
    # The corridor centre line is 1.25 m from either wall.
    assert float(w.sdf(torch.tensor([[0.0, 0.0]]))[0]) == pytest.approx(1.25)


def test_bad_geometry_is_a_clear_error():
    with pytest.raises(ValueError, match="polygon 0"):
        World(polygons=[np.zeros((2, 2))])
    with pytest.raises(ValueError, match="NaN"):
        World(polygons=[np.array([[0, 0], [1, 0], [np.nan, 1]])])
    with pytest.raises(ValueError, match="positive"):
        World.corridor(width=-1.0)


def test_doors_are_visual_only_and_validated():
    w = World(polygons=[World.box((0, 0), (1, 1))], doors=[np.array([[0.0, 0.5], [0.5, 0.5]])])
    assert float(w.sdf(torch.tensor([[0.0, 2.0]]))[0]) == pytest.approx(1.5)  # doors do not collide
    with pytest.raises(ValueError, match="door 0"):
        World(doors=[np.zeros(3)])


def test_shortest_free_path_goes_around_obstacles():
    import math

    from xrdt.geometry import shortest_free_path

    empty = World()
    assert shortest_free_path(empty, [0, 0], [3, 4], 0.5) == pytest.approx(5.0)
    corridor = World.corridor(length=12.0, width=2.5)
    # Straight along the corridor's centre: exact up to the grid snapping of the end points.
    assert shortest_free_path(corridor, [0, 0], [8, 0], 0.5) == pytest.approx(8.0, abs=0.05)
    # A 1 m box on the centre line of a 4 m corridor: the path bends round it, keeping 0.5 m
    # from it. Straight lines to the top of its 0.5 m-inflated outline at (3.5, 1) and (4.5, 1)
    # clear it and are within a few mm of the true shortest path (which cuts the rounded corner).
    boxed = World.corridor(length=12.0, width=4.0, obstacles=[World.box((4.0, 0.0), (1.0, 1.0))])
    d = shortest_free_path(boxed, [0, 0], [8, 0], 0.5)
    ref = 2 * math.hypot(3.5, 1.0) + 1.0
    assert ref - 0.02 <= d <= ref * 1.027 + 0.1
    # A path never leaves the mapped area (round the outside of the corridor's walls).
    narrow = World.corridor(length=12.0, width=2.5, obstacles=[World.box((4.0, 0.0), (1.0, 1.0))])
    with pytest.raises(ValueError, match="no path"):
        shortest_free_path(narrow, [0, 0], [8, 0], 0.5)
    # Blocked: a wall across the corridor.
    blocked = World.corridor(length=12.0, width=2.5, obstacles=[World.box((4.0, 0.0), (0.4, 3.0))])
    with pytest.raises(ValueError, match="no path"):
        shortest_free_path(blocked, [0, 0], [8, 0], 0.5)


def test_geodesic_fields_are_shared_per_world_and_goal():
    from xrdt.geometry import geodesic_field

    a = World.corridor(length=8.0, width=3.0)
    b = World.corridor(length=8.0, width=3.0)
    f = geodesic_field(a, [6.0, 0.0], 0.5)
    assert geodesic_field(a, np.array([6.0, 0.0, 0.3]), 0.5) is f  # a yaw does not matter
    assert geodesic_field(a, [5.0, 0.0], 0.5) is not f
    assert geodesic_field(a, [6.0, 0.0], 0.4) is not f
    assert geodesic_field(b, [6.0, 0.0], 0.5) is not f  # an equal world is another world


def test_cells_in_sight_of_the_goal():
    """Behind a box the goal is out of sight, beside it and past it in sight; the check is on
    the free cells of the robot's disc, so a ray grazing the box within its radius is blocked."""
    from xrdt.geometry import FreeGrid, _in_sight

    world = World.corridor(length=14.0, width=4.0, x0=-2.0, obstacles=[World.box((4, 0), (1, 1.2))])
    goal = np.array([8.0, 0.0])
    grid = FreeGrid.build(world, 0.5, 0.1, (goal,))
    seen = _in_sight(grid, goal, 0.1)

    def at(x: float, y: float) -> bool:
        i = int(np.argmin(np.abs(grid.xs - x)))
        j = int(np.argmin(np.abs(grid.ys - y)))
        assert grid.free[i, j], (x, y)
        return bool(seen[i, j])

    assert not at(1.0, 0.0) and not at(2.5, 0.3)  # straight behind the box
    assert at(1.0, -1.4) is False  # past the box corner by less than the disc radius
    assert at(5.2, 1.4) and at(6.0, -1.0) and at(7.5, 0.0)  # past it
    assert not seen[~grid.free].any()  # occupied cells are never in sight


def test_a_host_only_field_answers_as_the_full_one():
    """`GeodesicField(host_only=True)` (a person's detour) traces the line of sight only for
    the cells looked up, and gives the same host lookups as the field built with every cell,
    round a box and in the open; `lookup` (the planner's) gives the path length with it."""
    from xrdt.geometry import GeodesicField

    world = World([World.box((4.0, 0.0), (1.0, 1.0)), *World.corridor(length=10.0).polygons])
    full = GeodesicField(world, [8.0, 0.0], 0.3)
    lazy = GeodesicField(world, [8.0, 0.0], 0.3, host_only=True)
    rng = np.random.default_rng(0)
    pts = np.column_stack((rng.uniform(0.0, 9.5, 200), rng.uniform(-1.0, 1.0, 200)))
    for chunk in np.array_split(pts, 7):  # a few points at a time, as the detours ask
        assert np.array_equal(lazy.in_sight_at(chunk), full.in_sight_at(chunk))
        np.testing.assert_allclose(lazy.direction_at(chunk), full.direction_at(chunk), atol=1e-12)
    assert (
        lazy.in_sight_at(np.array([[7.0, 0.0]]))[0]
        and not lazy.in_sight_at(np.array([[2.0, 0.0]]))[0]
    )  # behind the box
    dist, unit = full.lookup(torch.tensor([[2.0, 0.0], [7.0, 0.0]]))
    assert torch.allclose(dist, full(torch.tensor([[2.0, 0.0], [7.0, 0.0]])))
    assert unit.shape == (2, 2) and torch.allclose(unit[:, 1], torch.tensor([1.0, 0.0]), atol=0.05)


def test_field_lookups_name_a_bad_point_shape():
    from xrdt.geometry import GeodesicField

    world = World.corridor(length=8.0, width=3.0)
    field = GeodesicField(world, [6.0, 0.0], 0.5)
    for lookup in (field, field.direction, SDFGrid(world)):
        with pytest.raises(ValueError, match=r"shape \(\.\.\., 2\)"):
            lookup(torch.zeros(4, 3))


def test_grids_of_the_same_world_share_samples_and_not_storage():
    """The exact samples are cached per geometry (`geometry._grid_values`): a second grid of the
    same polygons is the same field, another world's is not, and neither grid's tensor is
    the other's."""
    a = SDFGrid(World.corridor(width=2.5), dtype=torch.float64)
    b = SDFGrid(World.corridor(width=2.5), dtype=torch.float64)
    c = SDFGrid(World.corridor(width=3.0), dtype=torch.float64)
    assert torch.equal(a.values, b.values) and a.values.data_ptr() != b.values.data_ptr()
    assert a.values.shape != c.values.shape or not torch.equal(a.values, c.values)
    a.values.fill_(0.0)
    assert torch.equal(b.values, SDFGrid(World.corridor(width=2.5), dtype=torch.float64).values)
    pts = torch.tensor([[1.0, 0.3], [5.0, -0.9]], dtype=torch.float64)
    assert torch.allclose(b(pts), World.corridor(width=2.5).sdf(pts), atol=b.max_error)


def test_planar_norm_is_the_euclidean_norm_and_names_a_bad_shape():
    v = torch.tensor([[3.0, 4.0], [-1.0, 0.0]], dtype=torch.float64)
    assert torch.equal(planar_norm(v), torch.tensor([5.0, 1.0], dtype=torch.float64))
    strided = torch.randn(2, 50).T  # (50, 2) with stride (1, 50), as a grid lookup returns
    assert torch.allclose(planar_norm(strided), torch.linalg.vector_norm(strided, dim=-1))
    with pytest.raises(ValueError, match=r"\(\.\.\., 2\), got \(4, 3\)"):
        planar_norm(torch.zeros(4, 3))
