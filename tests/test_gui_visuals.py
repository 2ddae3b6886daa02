"""The visual registry (no Qt): what each value type draws, in-place updates, errors; rendered off-screen."""
from __future__ import annotations

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")

from gui import visuals as V  # noqa: E402
from gui.visuals import Visual, grid_subset, grid_take, update_dataset, visuals_for  # noqa: E402
from nodes.geometry.lelievre import lelievre_net  # noqa: E402
from nodes.geometry.surface import bilinear_mesh  # noqa: E402
from nodes.geometry.translational import thomsen_type1  # noqa: E402
from nodes.geometry.types import AffineMinimalNet, TranslationalNet  # noqa: E402
from nodes.types import Field, Glyphs, Lines, Mesh, Table  # noqa: E402


def saddle(M=4, N=5, lift=0.0):
    i, j = np.meshgrid(np.linspace(-1, 1, M), np.linspace(-1, 1, N), indexing="ij")
    return np.stack([i, j, i * j + lift], axis=-1)


def grid_mesh(f, k=2):
    v, t, n = bilinear_mesh(f, k)
    M, N = f.shape[:2]
    return Mesh(v, t, n, grid_shape=((M - 1) * k + 1, (N - 1) * k + 1))


def by_name(vis):
    return {v.name: v for v in vis}


def test_mesh_is_a_smooth_surface_with_its_normals():
    mesh = grid_mesh(saddle(), 3)
    (vis,) = visuals_for(mesh, "mesh")
    ds = vis.dataset
    assert vis.role == "surface" and isinstance(ds, pv.PolyData)
    assert ds.n_points == len(mesh.vertices) and ds.n_cells == len(mesh.triangles)
    assert np.array_equal(ds.regular_faces, mesh.triangles)
    assert np.allclose(ds.point_data["Normals"], mesh.normals)
    assert ds.point_data.active_normals_name == "Normals"
    assert vis.style["color"] == V.SURFACE_COLOR and vis.style["interpolation"] == "phong"


def test_mesh_without_normals_gets_outward_consistent_ones():
    f = saddle()
    v, t, n = bilinear_mesh(f, 2)
    for mesh in (Mesh(v, t, grid_shape=(7, 9)), Mesh(v, t)):  # grid normals, triangle normals
        got = visuals_for(mesh)[0].dataset.point_data["Normals"]
        assert np.allclose(np.linalg.norm(got, axis=1), 1.0)
        assert np.min(np.einsum("ij,ij->i", got, n)) > 0.9  # same side as the exact patch normals


def test_net_draws_both_polyline_families_and_small_nets_their_vertices():
    f = saddle(4, 5)
    for value in (f, AffineMinimalNet(f)):
        vis = by_name(visuals_for(value, "net"))
        assert set(vis) == {"net", "net.vertices"}
        lines = vis["net"].dataset
        assert lines.n_points == 20 and lines.n_lines == 4 + 5
        assert vis["net.vertices"].dataset.n_points == 20 and vis["net.vertices"].role == "points"
        assert np.allclose(lines.points, f.reshape(-1, 3))
    big = saddle(50, 40)
    assert [v.name for v in visuals_for(big, "net")] == ["net"]  # 2000 > MAX_NET_VERTICES: no dots


def test_translational_net_is_drawn_distinctly():
    n = thomsen_type1(0.6, (-1.0, 1.0), (-1.0, 1.0), 5, 6)
    vis = by_name(visuals_for(n, "normals"))
    assert set(vis) == {"normals.faces", "normals", "normals.vertices"}
    assert vis["normals"].style["color"] == V.CONORMAL_COLOR != V.NET_COLOR
    assert vis["normals.faces"].style["opacity"] < 0.5 and vis["normals.faces"].dataset.n_cells == 4 * 5
    assert np.allclose(vis["normals"].dataset.points, n.points.reshape(-1, 3))


def test_polyline_lines_and_glyphs():
    pts = np.c_[np.linspace(0, 1, 7), np.zeros(7), np.zeros(7)]
    (pl,) = visuals_for(pts, "curve")
    assert pl.dataset.n_points == 7 and pl.dataset.n_lines == 1
    seg = np.random.default_rng(0).normal(size=(9, 2, 3))
    (ln,) = visuals_for(Lines(seg, "rulings"))
    assert ln.dataset.n_points == 18 and ln.dataset.n_lines == 9
    assert np.allclose(ln.dataset.points, seg.reshape(-1, 3))
    g = Glyphs(np.zeros((3, 3)), np.eye(3) * 2.0)
    (ar,) = visuals_for(g, "axes")
    one = visuals_for(Glyphs(np.zeros((1, 3)), [[2.0, 0, 0]]))[0].dataset
    assert ar.role == "glyphs" and ar.dataset.n_points == 3 * one.n_points
    assert np.isclose(one.bounds[1] - one.bounds[0], 2.0)  # the arrow is as long as its direction


def test_values_without_a_builder_draw_nothing():
    assert visuals_for(1.5) == visuals_for("x") == visuals_for(None) == []
    assert visuals_for(np.array([1.0, 2.0, 3.0])) == []  # a vector
    assert visuals_for(Table({"a": [1, 2]})) == []
    assert visuals_for(Lines(np.zeros((0, 2, 3)))) == []


def test_lookup_follows_the_mro_and_lists_draw_each_item():
    class MyNet(AffineMinimalNet):
        pass

    assert [v.name for v in visuals_for(MyNet(saddle()), "n")] == ["n", "n.vertices"]
    names = [v.name for v in visuals_for([saddle(), 3.0, Lines(np.zeros((2, 2, 3)))], "out")]
    assert names == ["out[0]", "out[0].vertices", "out[2]"]


@pytest.mark.parametrize("location, shape, n_lines", [("edge_u", (3, 5), 15), ("edge_v", (4, 4), 16)])
def test_edge_fields_colour_every_edge(location, shape, n_lines):
    f = saddle(4, 5)
    values = np.arange(np.prod(shape), dtype=float).reshape(shape)
    (vis,) = visuals_for(Field(f, values, location, "c1_angle", "rad"), "c1")
    ds = vis.dataset
    assert ds.n_lines == n_lines and vis.role == "lines"
    assert vis.style["scalars"] == "c1_angle [rad]" == vis.style["scalar_bar_args"]["title"]
    # each edge's two end points carry the edge's value; the ends are the net's points
    assert np.array_equal(ds.point_data["c1_angle [rad]"], np.repeat(values.ravel(), 2))
    a = f[:-1, :] if location == "edge_u" else f[:, :-1]
    b = f[1:, :] if location == "edge_u" else f[:, 1:]
    assert np.allclose(ds.points[0::2], a.reshape(-1, 3)) and np.allclose(ds.points[1::2], b.reshape(-1, 3))
    assert vis.style["clim"] == [0.0, float(values.max())]


def test_vertex_field_lies_on_the_bilinear_surface_and_interpolates():
    f = saddle(4, 5)
    k = V.FIELD_SAMPLES
    values = f[..., 0] + 2 * f[..., 1]  # bilinear in the grid, so its interpolant is exact
    (vis,) = visuals_for(Field(f, values, "vertex", "height"), "h")
    ds = vis.dataset
    v, t, n = bilinear_mesh(f, k)
    assert np.allclose(ds.points, v)  # the same points as surface.bilinear with samples = k
    assert np.array_equal(ds.regular_faces, t)  # and the same triangles
    assert np.allclose(ds.point_data["height"], v[:, 0] + 2 * v[:, 1])
    assert vis.layer > 0  # drawn in front of the plain surface


def test_face_field_gives_each_patch_one_colour():
    f = saddle(4, 5)
    k = V.FIELD_SAMPLES
    values = np.arange(12.0).reshape(3, 4) - 5.0  # both signs: a diverging map, symmetric range
    (vis,) = visuals_for(Field(f, values, "face", "K"), "K")
    ds = vis.dataset
    per = (k + 1) ** 2
    assert ds.n_points == 12 * per and ds.n_cells == 12 * 2 * k * k
    assert np.array_equal(ds.point_data["K"], np.repeat(values.ravel(), per))
    assert vis.style["cmap"].spec == "coolwarm" and vis.style["clim"] == [-6.0, 6.0]
    # patch (1, 2)'s block of points lies on that patch
    block = ds.points[(1 * 4 + 2) * per:(1 * 4 + 3) * per]
    lo, hi = f[1:3, 2:4].reshape(-1, 3).min(0), f[1:3, 2:4].reshape(-1, 3).max(0)
    assert np.all(block >= lo - 1e-12) and np.all(block <= hi + 1e-12)


def test_bad_values_name_the_output_and_the_problem():
    f = saddle()
    with pytest.raises(ValueError, match=r"c1: field 'c1_angle' \(edge_u\): expected values of shape \(3, 5\)"):
        visuals_for(Field(f, np.zeros((4, 5)), "edge_u", "c1_angle"), "c1")
    with pytest.raises(ValueError, match="location must be one of"):
        visuals_for(Field(f, np.zeros((4, 5)), "corner", "x"), "x")
    bad = f.copy()
    bad[2, 3, 1] = np.nan
    with pytest.raises(ValueError, match=r"net: net: point \(2, 3\) is not finite"):
        visuals_for(bad, "net")
    v, t, n = bilinear_mesh(f, 1)
    with pytest.raises(ValueError, match=r"mesh triangle 1 = .* indexes outside the 20 vertices"):
        visuals_for(Mesh(v, np.vstack([t[:1], [[0, 1, 99]], t[2:]])), "mesh")
    with pytest.raises(ValueError, match="3 origins but 2 directions"):
        visuals_for(Glyphs(np.zeros((3, 3)), np.ones((2, 3))), "g")


def test_update_in_place_keeps_the_dataset_and_moves_its_points():
    f = saddle(5, 6)
    old = visuals_for(grid_mesh(f, 3), "mesh")[0].dataset
    moved = grid_mesh(f + [0.0, 0.0, 1.0], 3)
    new = visuals_for(moved, "mesh")[0]
    points_buffer = old.GetPoints().GetData()
    mtime = old.GetMTime()
    assert update_dataset(old, new) is True
    assert np.allclose(old.points, moved.vertices) and np.allclose(old.point_data["Normals"], moved.normals)
    assert old.GetPoints().GetData() is points_buffer  # the same VTK array, written in place
    assert old.GetMTime() > mtime  # marked modified: the next render shows it


@pytest.mark.parametrize("make", [
    lambda f: Field(f, f[..., 2], "vertex", "z"),
    lambda f: Field(f, f[:-1, :-1, 2], "face", "z"),
    lambda f: Field(f, f[:-1, :, 0], "edge_u", "x"),
    lambda f: f,
    lambda f: TranslationalNet(f[:, 0], f[0, :]),
    lambda f: Lines(np.stack([f[:-1, 0], f[1:, 0]], axis=1)),
    lambda f: Glyphs(f[:, 0], f[:, 1] - f[:, 0]),
])
def test_update_in_place_for_every_kind(make):
    f = saddle(4, 5)
    olds = visuals_for(make(f), "v")
    news = visuals_for(make(f * 1.5 + 0.25), "v")
    for old, new in zip(olds, news):
        assert update_dataset(old.dataset, new)
        assert np.allclose(old.dataset.points, new.dataset.points)
        for key in new.dataset.point_data.keys():
            assert np.allclose(old.dataset.point_data[key], new.dataset.point_data[key])


def test_topology_changes_are_refused():
    old = visuals_for(grid_mesh(saddle(4, 5), 2))[0].dataset
    before = old.points.copy()
    assert not update_dataset(old, visuals_for(grid_mesh(saddle(5, 4), 2))[0])  # same counts, other faces
    assert not update_dataset(old, visuals_for(grid_mesh(saddle(4, 5), 3))[0])  # more points
    assert not update_dataset(old, visuals_for(saddle(4, 5))[0])  # lines, not triangles
    net = visuals_for(saddle(4, 5))[0].dataset
    assert not update_dataset(net, Visual("n", pv.PolyData(np.zeros((20, 3)))))  # no lines
    f = saddle(4, 5)
    face = visuals_for(Field(f, f[:-1, :-1, 0], "face", "a"))[0].dataset
    assert not update_dataset(face, visuals_for(Field(f, f[:-1, :-1, 0], "face", "b"))[0])  # another array
    assert np.array_equal(old.points, before)  # refused updates leave the dataset alone


def test_a_thomsen_scene_renders_off_screen():
    n = thomsen_type1(0.6, (-1.2, 1.2), (-0.8, 0.8), 9, 9)
    f = lelievre_net(n)
    plotter = pv.Plotter(off_screen=True, window_size=(320, 240))
    try:
        plotter.set_background("#1b1e23")
        shown = visuals_for(grid_mesh(f.points, 3), "mesh") + visuals_for(f, "net")
        shown += visuals_for(Field(f.points, f.points[:-1, :-1, 2], "face", "z", "m"), "z")
        for vis in shown:
            plotter.add_mesh(vis.dataset, **vis.style)
        assert "z [m]" in plotter.scalar_bars
        img = plotter.screenshot(return_img=True)
    finally:
        plotter.close()
    assert img.shape == (240, 320, 3)
    background = np.array([0x1B, 0x1E, 0x23])
    covered = np.any(np.abs(img.astype(int) - background) > 12, axis=-1).mean()
    assert 0.05 < covered < 0.95


@pytest.mark.parametrize("make", [
    lambda f: grid_mesh(f, 2),
    lambda f: f,
    lambda f: AffineMinimalNet(f),
    lambda f: f[0],
    lambda f: Lines(np.stack([f[:-1, 0], f[1:, 0]], axis=1)),
    lambda f: Field(f, f[..., 2].copy(), "vertex", "z"),
])
def test_in_place_updates_never_write_into_the_value_drawn_first(make):
    # an evaluator caches its results: the viewport must own its datasets' buffers
    f = saddle(4, 5)
    first = make(f)
    keep = {k: np.array(v, copy=True) for k, v in vars(first).items() if isinstance(v, np.ndarray)} \
        if not isinstance(first, np.ndarray) else {"array": first.copy()}
    olds = visuals_for(first, "v")
    for old, new in zip(olds, visuals_for(make(f * 2.0 + 1.0), "v")):
        assert update_dataset(old.dataset, new)
    now = {k: v for k, v in vars(first).items() if isinstance(v, np.ndarray)} \
        if not isinstance(first, np.ndarray) else {"array": first}
    for k in keep:
        assert np.array_equal(now[k], keep[k]), k


def test_docstring_examples():
    import doctest

    result = doctest.testmod(V, optionflags=doctest.ELLIPSIS)
    assert result.attempted >= 5 and result.failed == 0


@pytest.mark.parametrize("noise", [np.array([0.0, 6.5e-16, 1.95e-15, 1e-15]), np.array([-3e-16, 2e-15, 0.0, 1e-16])])
def test_a_field_that_is_zero_up_to_round_off_is_coloured_as_a_constant(noise):
    # a smoothness certificate of an exact construction: every value is round-off; the colour map must not
    # spread that noise from one end to the other (it would read as a real variation)
    f = saddle(3, 3)
    values = np.resize(noise, (2, 2))
    (vis,) = visuals_for(Field(f, values, "face", "star_planarity"), "s")
    lo, hi = vis.style["clim"]
    assert lo < 0.0 < hi and hi - lo >= 0.5          # every value sits in the middle of the map
    assert np.ptp(values) / (hi - lo) < 1e-12
    # a real variation keeps its own range, however small its numbers
    small = np.array([[1e-6, 2e-6], [3e-6, 4e-6]])
    (vis,) = visuals_for(Field(f, small, "face", "twist"), "t")
    assert vis.style["clim"] == [1e-6, 4e-6]


# ----------------------------------------------------------------------------- budget and decimation

def test_a_net_over_budget_is_drawn_by_every_sth_row_and_column_and_says_so():
    f = saddle(1001, 801)
    (lines,) = [v for v in visuals_for(f, "f", budget=40_000) if v.name == "f"]
    assert lines.dataset.n_points <= 40_000
    assert lines.note.startswith("drawn") and "of 1001 × 801" in lines.note
    pts = lines.dataset.points.reshape(-1, 3)
    corners = f[[0, 0, -1, -1], [0, -1, 0, -1]]
    for c in corners:                                  # the boundary is kept: the decimated net spans the net
        assert np.min(np.linalg.norm(pts - c, axis=1)) < 1e-12
    assert len(visuals_for(f, "f", budget=2_000_000)[0].dataset.points) == 1001 * 801   # within: everything
    assert f.shape == (1001, 801, 3)


def test_block_extremes_keep_the_worst_value_of_each_block():
    rng = np.random.default_rng(3)
    v = rng.normal(size=(300, 300)) * 1e-15
    v[123, 77] = -5e-9                                   # one defect among round-off
    f = saddle(300, 300)
    (vis,) = visuals_for(Field(f, v, "vertex", "star"), "s", budget=5_000)
    colours = vis.dataset.point_data["star"]
    assert vis.dataset.n_points <= 5_000 and "extreme value" in vis.note
    assert colours.min() == -5e-9                        # still in the picture, at its magnitude
    # a plain subsample would have lost it (the negative control)
    rows = V.grid_take(300, V.net_stride(300, 300, 5_000))
    assert v[np.ix_(rows, rows)].min() > -1e-12


def test_a_large_tessellated_mesh_keeps_its_grid_and_a_free_mesh_is_clustered():
    f = saddle(120, 120)
    mesh = grid_mesh(f, 4)                               # 477 x 477 vertices
    (vis,) = visuals_for(mesh, "m", budget=20_000)
    assert vis.dataset.n_points <= 20_000 and "vertex grid" in vis.note
    assert np.allclose(vis.dataset.points[0], mesh.vertices[0]) and np.allclose(vis.dataset.points[-1],
                                                                               mesh.vertices[-1])
    free = Mesh(mesh.vertices, mesh.triangles, mesh.normals)          # no grid_shape
    (vis,) = visuals_for(free, "m", budget=20_000)
    assert vis.dataset.n_points <= 40_000 and "clustered" in vis.note
    b0, b1 = np.asarray(vis.dataset.bounds), np.asarray(pv.PolyData(mesh.vertices).bounds)
    assert np.allclose(b0, b1, atol=0.05)


def test_lines_glyphs_and_polylines_over_budget_are_strided():
    seg = np.zeros((50_000, 2, 3))
    seg[:, 1, 0] = 1.0
    seg[:, :, 1] = np.arange(50_000)[:, None]
    (vis,) = visuals_for(Lines(seg, "rulings"), "r", budget=10_000)
    assert vis.dataset.n_points <= 10_000 and "of 50,000 segments" in vis.note
    g = Glyphs(np.zeros((5_000, 3)) + np.arange(5_000)[:, None], np.ones((5_000, 3)))
    (vis,) = visuals_for(g, "g", budget=20_000)
    assert vis.construction and vis.dataset.n_points <= 20_000 and "arrows" in vis.note
    poly = np.stack([np.arange(30_000.0), np.zeros(30_000), np.zeros(30_000)], axis=1)
    (vis,) = visuals_for(poly, "p", budget=1_000)
    assert vis.dataset.n_points <= 1_000 and np.allclose(vis.dataset.points[-1], poly[-1])


def test_construction_geometry_is_ghosted_and_a_target_mesh_is_see_through():
    n = thomsen_type1(0.6, (-1.2, 1.2), (-0.8, 0.8), 9, 9)
    vis = by_name(visuals_for(n, "n"))
    assert all(v.construction for v in vis.values())
    assert vis["n"].style["line_width"] <= 1.0 and vis["n"].style["opacity"] < 1.0
    assert not any(v.construction for v in visuals_for(lelievre_net(n), "f"))

    target = grid_mesh(saddle(), 2)
    object.__setattr__(target, "role", "target")   # what an imported reference mesh carries
    (vis,) = visuals_for(target, "t")
    assert vis.style["opacity"] < 0.5 and vis.style["color"] == V.TARGET_COLOR
    (plain,) = visuals_for(grid_mesh(saddle(), 2), "t")
    assert plain.style.get("opacity", 1.0) == 1.0


def test_a_round_off_field_is_marked_exact_and_one_coloured():
    f = saddle(5, 5)
    (vis,) = visuals_for(Field(f, np.full((5, 5), 1e-16), "vertex", "star"), "s")
    assert vis.exact == pytest.approx(1e-16) and vis.style["cmap"].spec[0] == vis.style["cmap"].spec[1]
    (vis,) = visuals_for(Field(f, np.arange(25.0).reshape(5, 5), "vertex", "height"), "h")
    assert vis.exact is None and vis.style["cmap"].spec == "viridis"


def test_a_mesh_preview_keeps_the_kernels_32_bit_triangles_without_a_64_bit_copy():
    import tracemalloc

    f = saddle(60, 50, lift=0.2)
    mesh = grid_mesh(f, 4)
    assert mesh.triangles.dtype == np.int32
    (vis,) = visuals_for(mesh, "mesh")
    tracemalloc.start()
    try:
        ds = vis.dataset
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    polys = ds.GetPolys()
    assert polys.GetConnectivityArray().GetDataTypeSize() == 4 and polys.IsHomogeneous() == 3
    # the points and normals are copied (the viewport writes into them); no copy of the triangles was made
    assert peak < mesh.vertices.nbytes + mesh.normals.nbytes + mesh.triangles.nbytes // 4
    # the same preview as 64-bit cells give: the same cells, points, normals and picture
    old = pv.PolyData.from_regular_faces(np.array(mesh.vertices, dtype=float), np.array(mesh.triangles, np.int64))
    old.point_data["Normals"] = mesh.normals
    old.point_data.active_normals_name = "Normals"
    assert old.GetPolys().GetConnectivityArray().GetDataTypeSize() == 8
    assert np.array_equal(ds.regular_faces, old.regular_faces) and np.array_equal(ds.points, old.points)
    assert np.array_equal(ds.point_data["Normals"], old.point_data["Normals"])
    pictures = []
    for dataset in (ds, old):
        plotter = pv.Plotter(off_screen=True, window_size=(240, 180))
        try:
            plotter.add_mesh(dataset, **vis.style)
            plotter.view_isometric()
            pictures.append(plotter.screenshot(return_img=True))
        finally:
            plotter.close()
    assert pictures[0].std() > 5 and np.array_equal(pictures[0], pictures[1])
    # a field over the tessellated net and a clustered free mesh get 32-bit cells too
    field = visuals_for(Field(f, f[..., 2].copy(), "vertex", "z"), "z")[0].dataset
    assert field.GetPolys().GetConnectivityArray().GetDataTypeSize() == 4
    free = Mesh(mesh.vertices, mesh.triangles, mesh.normals)
    (clustered,) = visuals_for(free, "free", budget=2_000)
    assert clustered.note and clustered.dataset.n_points < len(mesh.vertices)
    # and the in-place update still recognises the topology
    (again,) = visuals_for(grid_mesh(f * 1.5, 4), "mesh")
    assert update_dataset(ds, again) and np.allclose(ds.points, again.points)


def test_grid_subset_is_the_indexed_grid_for_every_stride():

    rng = np.random.default_rng(5)
    for R, C, s in [(1, 1, 1), (7, 9, 3), (9, 7, 4), (10, 10, 3), (5, 8, 2), (6, 6, 7)]:
        a = rng.normal(size=(R, C, 3))
        assert np.array_equal(grid_subset(a, s), a[grid_take(R, s)][:, grid_take(C, s)])
        assert np.array_equal(grid_subset(a[..., 0], s), a[grid_take(R, s)][:, grid_take(C, s), 0])


def test_decimated_mesh_update_shares_cells_and_still_refuses_other_cells():

    i, j = np.meshgrid(np.arange(12.0), np.arange(10.0), indexing="ij")
    f = np.stack([i, j, 0.1 * i * j], -1)
    v, t, n = bilinear_mesh(f, 3)
    grid = (34, 28)
    vis = visuals_for(Mesh(v, t, n, grid_shape=grid), "m", 200)[0]
    ds = vis.dataset
    moved = visuals_for(Mesh(v + 1.0, t, n, grid_shape=grid), "m", 200)[0]
    assert update_dataset(ds, moved)
    assert np.array_equal(np.asarray(ds.points), moved.points) and np.array_equal(ds.points, vis.points + 1.0)
    other = Visual("m", style={}, build=lambda: None, points=moved.points,
                   triangles=np.ascontiguousarray(moved.triangles[:, ::-1]), point_arrays=moved.point_arrays)
    assert not update_dataset(ds, other)  # same size, other cells: compared, refused


def test_a_field_brings_its_colour_table_made_once_per_content(monkeypatch):
    """The colour map is made with the visual (off the GUI thread) and the mapper takes it as it is: adding
    the field's mesh makes no colour map; its colours are those of the named map; a second build of the
    same content asks matplotlib for nothing and its style is equal (the viewport updates it in place)."""
    f = saddle(4, 5, lift=0.3)
    values = np.linspace(1.0, 2.0, 20).reshape(4, 5)
    values[0, 1] = np.nan
    (vis,) = visuals_for(Field(f, values, "vertex", "height"), "h")
    table = vis.style["cmap"]
    assert isinstance(table, V.ColourTable) and table.scalar_range == (1.0, 2.0)
    made = []
    real = pv.LookupTable.apply_cmap
    monkeypatch.setattr(pv.LookupTable, "apply_cmap", lambda self, *a, **k: (made.append(a), real(self, *a, **k)))
    p = pv.Plotter(off_screen=True)
    try:
        actor = p.add_mesh(vis.dataset, render=False, **dict(vis.style, scalar_bar_args=dict(
            vis.style["scalar_bar_args"], render=False)))
        assert actor.mapper.lookup_table is table and actor.mapper.scalar_range == (1.0, 2.0)
        assert [a[0] for a in made if a[0] != p.theme.cmap] == []      # the field's map was not made here
        reference = pv.LookupTable()
        real(reference, "viridis", 256)
        rgba = [0.0] * 3
        table.GetColor(1.5, rgba)
        expected = [0.0] * 3
        reference.SetRange(1.0, 2.0)
        reference.GetColor(1.5, expected)
        assert rgba == pytest.approx(expected)
        assert table.GetNanColor()[:3] == pytest.approx((1.0, 0.0, 1.0))
    finally:
        p.close()
    made.clear()
    (again,) = visuals_for(Field(f, values * 2.0, "vertex", "height"), "h")
    assert made == [] and again.style["cmap"] is not table and again.style["cmap"] == table
    assert {k: v for k, v in again.style.items() if k != "clim"} == {k: v for k, v in vis.style.items() if k != "clim"}
    (other,) = visuals_for(Field(f, values - 1.5, "vertex", "height"), "h")  # a diverging field: another map
    assert other.style["cmap"] != table and other.style["cmap"].spec == "coolwarm"
