"""The pyvista renderer as first written: the reference the VTK renderer of nodes/render.py is compared with.

Kept verbatim (the module docstring aside) from nodes/render.py before pictures were drawn through vtkmodules
directly; tests/test_render_pictures.py renders the same scenes with both and compares the pictures.
"""
from __future__ import annotations

import os

import numpy as np

from nodes.types import Field, Lines, Mesh, net_points

__all__ = [
    "VIEWS",
    "BACKGROUNDS",
    "SSAA_MAX_SIZE",
    "SURFACE_COLOR",
    "NET_COLOR",
    "LINES_COLOR",
    "import_pyvista",
    "net_mesh",
    "mesh_polydata",
    "picture_mesh",
    "quad_faces",
    "quad_polydata",
    "polyline_polydata",
    "segments_polydata",
    "add_scene",
    "frame_camera",
    "render_image",
    "write_png",
]

#: View directions (from the object towards the camera) and up vectors.
VIEWS = {
    "iso": ((-1.0, -1.35, 0.55), (0.0, 0.0, 1.0)),  # from the south-west, 22 degrees up
    "top": ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
    "front": ((0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),
}
#: Background name -> (bottom colour, top colour) of a vertical gradient.
BACKGROUNDS = {
    "light": ("#f7f8fa", "#c9d3df"),
    "dark": ("#1b1e23", "#3b424c"),
    "white": ("#ffffff", "#ffffff"),
}
SSAA_MAX_SIZE = 4096
FIELD_REGION = (0.0, 0.86)  # the share of the width a picture with a scalar bar frames its scene into
"""Widest picture side rendered with super-sampling: VTK's SSAA pass renders at twice the size, and beyond
the graphics driver's largest framebuffer (8192 x 2 already fails off-screen with EGL) the picture comes back
blank. Pictures this large have pixels small enough to go without it."""
SURFACE_COLOR = "#e2cfae"
NET_COLOR = "#2a2d33"
LINES_COLOR = "#8a3b12"
_DARK_NET_COLOR = "#d8dde4"
_DARK_LINES_COLOR = "#f0a35e"


def import_pyvista():
    """Import pyvista for off-screen rendering (EGL unless the environment chose otherwise)."""
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import pyvista

    return pyvista


def net_mesh(net, samples: int = 4) -> Mesh:
    """The bilinear surface of a net as a :class:`Mesh` (``samples`` cells per patch side)."""
    from nodes.geometry.surface import bilinear_mesh

    f = net_points(net)
    vertices, triangles, normals = bilinear_mesh(f, samples)
    M, N = f.shape[:2]
    k = int(samples)
    return Mesh(vertices, triangles, normals, grid_shape=((M - 1) * k + 1, (N - 1) * k + 1))


def _polydata_faces(faces: np.ndarray) -> np.ndarray:
    """VTK's flat cell array [n, i0, ..., n, ...] of an (F, n) int array."""
    faces = np.asarray(faces, dtype=np.int64)
    cells = np.empty((faces.shape[0], faces.shape[1] + 1), dtype=np.int64)
    cells[:, 0] = faces.shape[1]
    cells[:, 1:] = faces
    return cells.ravel()


def mesh_polydata(mesh: Mesh):
    """A pyvista ``PolyData`` of a :class:`Mesh` (its normals as the active normals, scalars as point data)."""
    pv = import_pyvista()
    poly = pv.PolyData(np.asarray(mesh.vertices, dtype=np.float64), _polydata_faces(mesh.triangles))
    if mesh.normals is not None:
        poly.point_data["Normals"] = np.asarray(mesh.normals, dtype=np.float64)
        poly.point_data.active_normals_name = "Normals"
    for name, values in (mesh.scalars or {}).items():
        poly.point_data[str(name)] = np.asarray(values)
    return poly


def picture_mesh(mesh: Mesh, width: int, height: int) -> Mesh:
    """``mesh``, or for a tessellated net finer than the picture its every s-th grid row and column (and the last).

    A grid of more rows or columns than the picture has pixels along its
    longer side cannot show them; the sub-grid keeps exact surface points
    (with their normals and scalars), so the picture is the same to the pixel
    while its render costs a fraction (a 257 x 257 net at k = 8 is a
    2049 x 2049 grid: drawn 1025 x 1025 in a 1200 x 900 picture).

    >>> from nodes.geometry import bilinear_mesh
    >>> i, j = np.meshgrid(np.linspace(-1, 1, 5), np.linspace(-1, 1, 5), indexing="ij")
    >>> v, t, n = bilinear_mesh(np.stack([i, j, i * j], axis=-1), 8)
    >>> picture_mesh(Mesh(v, t, n, grid_shape=(33, 33)), 16, 12).grid_shape
    (17, 17)
    """
    if mesh.grid_shape is None:
        return mesh
    R, C = mesh.grid_shape
    side = max(int(width), int(height), 2)
    step = max(1, -(-(max(R, C) - 1) // side))
    if step == 1:
        return mesh
    rows = np.unique(np.r_[np.arange(0, R, step), R - 1])
    cols = np.unique(np.r_[np.arange(0, C, step), C - 1])
    keep = (rows[:, None] * C + cols[None, :]).ravel()
    q = quad_faces((len(rows), len(cols)))
    tri = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]], axis=1).reshape(-1, 3)  # as bilinear_mesh orients them
    pick = (lambda a: None if a is None else np.asarray(a)[keep])
    return Mesh(np.asarray(mesh.vertices)[keep], tri, pick(mesh.normals), grid_shape=(len(rows), len(cols)),
                scalars={k: pick(v) for k, v in (mesh.scalars or {}).items()})


def quad_faces(shape: tuple[int, int]) -> np.ndarray:
    """(F, 4) vertex indices of the quads (f_ij, f_i+1,j, f_i+1,j+1, f_i,j+1) of an M x N grid, row-major.

    >>> quad_faces((2, 3)).tolist()
    [[0, 3, 4, 1], [1, 4, 5, 2]]
    """
    M, N = shape
    idx = np.arange(M * N).reshape(M, N)
    return np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], axis=-1).reshape(-1, 4)


def quad_polydata(points: np.ndarray):
    """The quads of an (M, N, 3) net as a pyvista ``PolyData`` (vertices row-major)."""
    pv = import_pyvista()
    f = np.asarray(points, dtype=np.float64)
    return pv.PolyData(f.reshape(-1, 3).copy(), _polydata_faces(quad_faces(f.shape[:2])))


def polyline_polydata(points: np.ndarray):
    """The row polylines f_i. and column polylines f_.j of an (M, N, 3) net as line cells."""
    pv = import_pyvista()
    f = np.asarray(points, dtype=np.float64)
    M, N = f.shape[:2]
    idx = np.arange(M * N).reshape(M, N)
    rows = np.concatenate([np.full((M, 1), N), idx], axis=1).ravel()
    cols = np.concatenate([np.full((N, 1), M), idx.T], axis=1).ravel()
    return pv.PolyData(f.reshape(-1, 3).copy(), lines=np.concatenate([rows, cols]))


def segments_polydata(segments: np.ndarray):
    """(L, 2, 3) line segments as a pyvista ``PolyData`` of L lines."""
    pv = import_pyvista()
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 2, 3)
    L = seg.shape[0]
    cells = np.column_stack([np.full(L, 2), 2 * np.arange(L), 2 * np.arange(L) + 1]).ravel()
    return pv.PolyData(seg.reshape(-1, 3).copy(), lines=cells)


def _field_polydata(field: Field, samples: int = 4):
    """The field's values on its net: the coloured bilinear surface (vertex, face fields) or coloured edges.

    A vertex field is interpolated bilinearly over each patch; a face field is
    constant on each patch (each triangle of the tessellation takes the value
    of the patch it lies in).
    """
    f = np.asarray(field.points, dtype=np.float64)
    values = np.asarray(field.values, dtype=np.float64)
    M, N = f.shape[:2]
    name = field.name + (f" [{field.unit}]" if field.unit else "")
    if field.location in ("vertex", "face"):
        k = int(samples)
        mesh = net_mesh(f, k)
        poly = mesh_polydata(mesh)
        R, C = mesh.grid_shape
        if field.location == "vertex":
            vals = values.reshape(M, N)
            r = np.arange(R) / k
            c = np.arange(C) / k
            i = np.minimum(r.astype(int), M - 2)
            j = np.minimum(c.astype(int), N - 2)
            a = (r - i)[:, None]
            b = (c - j)[None, :]
            I, J = np.meshgrid(i, j, indexing="ij")  # noqa: E741
            grid = ((1 - a) * (1 - b) * vals[I, J] + a * (1 - b) * vals[I + 1, J]
                    + (1 - a) * b * vals[I, J + 1] + a * b * vals[I + 1, J + 1])
            poly.point_data[name] = grid.ravel()
        else:
            tri = np.asarray(mesh.triangles)
            rows, cols = tri // C, tri % C
            pi = np.minimum(rows.min(axis=1) // k, M - 2)
            pj = np.minimum(cols.min(axis=1) // k, N - 2)
            poly.cell_data[name] = values.reshape(M - 1, N - 1)[pi, pj]
        return poly, name, False
    if field.location == "edge_u":
        seg = np.stack([f[:-1, :], f[1:, :]], axis=2).reshape(-1, 2, 3)
    elif field.location == "edge_v":
        seg = np.stack([f[:, :-1], f[:, 1:]], axis=2).reshape(-1, 2, 3)
    else:
        raise ValueError(f"field {field.name!r}: unknown location {field.location!r}")
    poly = segments_polydata(seg)
    poly.cell_data[name] = values.reshape(-1)
    return poly, name, True


def add_scene(
    plotter,
    *,
    mesh: Mesh | None = None,
    net=None,
    lines: Lines | None = None,
    field: Field | None = None,
    dark: bool = False,
    line_scale: float = 1.0,
    surface_samples: int = 4,
) -> list:
    """Add the actors of a scene to ``plotter``; returns them.

    ``mesh`` is drawn as a smooth surface; a ``net`` adds its polylines (and,
    without a ``mesh``, its bilinear surface, ``surface_samples`` cells per
    patch side); ``lines`` are drawn as thin lines; a vertex or face ``field`` colours
    its net's quads (taking the place of the plain surface), an edge field
    colours the edges; both with a scalar bar.  ``line_scale`` thickens lines
    for large pictures.
    """
    actors = []
    net_color = _DARK_NET_COLOR if dark else NET_COLOR
    lines_color = _DARK_LINES_COLOR if dark else LINES_COLOR
    surface_opts = dict(smooth_shading=True, ambient=0.26, diffuse=0.72, specular=0.22, specular_power=24)
    covers_surface = field is not None and field.location in ("vertex", "face")
    if mesh is None and net is not None and not covers_surface:
        mesh = net_mesh(net, surface_samples)
    if mesh is not None and not covers_surface:
        actors.append(plotter.add_mesh(mesh_polydata(mesh), color=SURFACE_COLOR, **surface_opts))
    if field is not None:
        poly, name, is_lines = _field_polydata(field, surface_samples)
        bar = dict(title=name, color="#e8e8e8" if dark else "#222222", vertical=True, position_x=0.88,
                   position_y=0.12, height=0.7, width=0.06, fmt="%.3g", n_labels=5)
        finite = np.asarray(field.values, dtype=float)
        finite = finite[np.isfinite(finite)]
        clim = [float(finite.min()), float(finite.max())] if finite.size else None
        if clim is not None and clim[0] == clim[1]:
            clim = [clim[0] - 0.5, clim[1] + 0.5]
        if is_lines:
            actors.append(plotter.add_mesh(poly, scalars=name, cmap="viridis", clim=clim, line_width=3.0 * line_scale,
                                           scalar_bar_args=bar, nan_color="#ff00ff"))
        else:
            actors.append(plotter.add_mesh(poly, scalars=name, cmap="viridis", clim=clim, scalar_bar_args=bar,
                                           nan_color="#ff00ff", **surface_opts))
    if net is not None:
        actors.append(plotter.add_mesh(polyline_polydata(net_points(net)), color=net_color,
                                       line_width=1.2 * line_scale, lighting=False))
    if lines is not None and len(lines.segments):
        actors.append(plotter.add_mesh(segments_polydata(lines.segments), color=lines_color,
                                       line_width=0.9 * line_scale, lighting=False))
    for actor in actors:  # surfaces pushed back in depth: lines on them are drawn without z-fighting
        mapper = getattr(actor, "mapper", None)
        if mapper is not None:
            mapper.SetResolveCoincidentTopologyToPolygonOffset()
            mapper.SetRelativeCoincidentTopologyPolygonOffsetParameters(2.0, 4.0)
            mapper.SetRelativeCoincidentTopologyLineOffsetParameters(-1.0, -2.0)
    return actors


def frame_camera(plotter, view: str = "iso", points=None, margin: float = 1.12,
                 region: tuple[float, float] = (0.0, 1.0)) -> None:
    """Point the camera along ``view`` ("iso", "top", "front") and frame ``points`` tightly.

    ``points`` ((K, 3); default: the eight corners of the actors' bounds) are
    centred in the picture and fill it up to ``margin`` (1.12: a 12 % border
    on the tighter side), measured in the perspective projection itself: the
    camera is moved across and along the view direction a few times until the
    projected extent settles.
    ``region`` (x0, x1): the share of the picture's width they are framed into
    (``FIELD_REGION`` leaves a scalar bar its own).
    """
    if view not in VIEWS:
        raise ValueError(f"view: expected one of {sorted(VIEWS)}, got {view!r}")
    direction, up = VIEWS[view]
    if points is None:
        b = np.asarray(plotter.bounds, dtype=float)
        lo, hi = b[0::2], b[1::2]
        points = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    lo, hi = points.min(axis=0), points.max(axis=0)
    focal = 0.5 * (lo + hi)
    back = np.asarray(direction, dtype=float)
    back /= np.linalg.norm(back)  # from the object towards the camera
    right = np.cross(-back, np.asarray(up, dtype=float))
    right /= np.linalg.norm(right)
    true_up = np.cross(right, -back)
    width, height = plotter.window_size
    tan_v = np.tan(np.radians(plotter.camera.view_angle) / 2.0)
    tan_h = tan_v * width / max(height, 1)
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 1e-9)
    dist = radius / tan_v * margin + radius
    x0, x1 = (float(v) for v in region)
    centre, half = x0 + x1 - 1.0, x1 - x0  # the region's middle and half-width, in the projection's -1 .. 1
    for _ in range(6):
        rel = points - (focal + back * dist)  # from the camera
        depth = np.maximum(-(rel @ back), 1e-9 * dist)
        xs = (rel @ right) / depth / tan_h
        ys = (rel @ true_up) / depth / tan_v
        cx, cy = 0.5 * (xs.max() + xs.min()) - centre, 0.5 * (ys.max() + ys.min())
        extent = max(0.5 * (xs.max() - xs.min()) / half, 0.5 * (ys.max() - ys.min()), 1e-12)
        focal = focal + cx * tan_h * dist * right + cy * tan_v * dist * true_up
        # a distance change scales the projection of the (near) object by about (dist - depth)/(dist' - depth)
        near = float(np.mean(dist - depth))
        dist = near + (dist - near) * extent * margin
        dist = max(dist, float(np.max((points - focal) @ back)) + 1e-6 * radius)
    cam = plotter.camera
    cam.focal_point = focal.tolist()
    cam.position = (focal + back * dist).tolist()
    cam.up = true_up.tolist()
    plotter.reset_camera_clipping_range()


def _scene_points(mesh, net, lines, field, limit: int = 200_000) -> np.ndarray:
    """The points to frame (at most about ``limit``, evenly subsampled)."""
    parts = []
    if mesh is not None:
        parts.append(np.asarray(mesh.vertices, dtype=float).reshape(-1, 3))
    if net is not None:
        parts.append(net_points(net).reshape(-1, 3))
    if lines is not None:
        parts.append(np.asarray(lines.segments, dtype=float).reshape(-1, 3))
    if field is not None:
        parts.append(np.asarray(field.points, dtype=float).reshape(-1, 3))
    pts = np.concatenate(parts) if parts else np.zeros((1, 3))
    step = max(1, len(pts) // limit)
    return pts[::step] if step > 1 else pts


def render_image(
    *,
    mesh: Mesh | None = None,
    net=None,
    lines: Lines | None = None,
    field: Field | None = None,
    width: int = 1200,
    height: int = 900,
    view: str = "iso",
    background: str = "light",
    anti_aliasing: bool = True,
    surface_samples: int = 4,
) -> np.ndarray:
    """Render a scene off-screen; returns the (height, width, 3) uint8 picture.

    See :func:`add_scene` for what is drawn; ``background`` is one of
    :data:`BACKGROUNDS`, ``view`` one of :data:`VIEWS`.
    """
    if mesh is None and net is None and lines is None and field is None:
        raise ValueError("render_image: nothing to draw (give a mesh, net, lines or field)")
    if background not in BACKGROUNDS:
        raise ValueError(f"background: expected one of {sorted(BACKGROUNDS)}, got {background!r}")
    if mesh is not None:
        mesh = picture_mesh(mesh, width, height)
    pv = import_pyvista()
    plotter = _shared_plotter(pv, int(width), int(height))
    try:
        bottom, top = BACKGROUNDS[background]
        plotter.set_background(bottom, top=top)
        scale = max(1.0, min(width, height) / 700.0)
        add_scene(plotter, mesh=mesh, net=net, lines=lines, field=field, dark=background == "dark",
                  line_scale=scale, surface_samples=surface_samples)
        if anti_aliasing and max(width, height) <= SSAA_MAX_SIZE:
            plotter.enable_anti_aliasing("ssaa")
        frame_camera(plotter, view, points=_scene_points(mesh, net, lines, field),
                     region=FIELD_REGION if field is not None else (0.0, 1.0))
        img = plotter.screenshot(return_img=True)
    except BaseException:
        _drop_plotter()
        raise
    finally:
        # a fresh plotter for every picture: a plotter emptied and used again draws the next scene differently
        # (the net's lines through the surface, measured up to 160 grey levels off), so none is reused
        _drop_plotter()
    return np.ascontiguousarray(np.asarray(img)[..., :3], dtype=np.uint8)


_PLOTTER: list = []  # the plotter of the picture being rendered (at most one)


def _shared_plotter(pv, width: int, height: int):
    """The off-screen plotter of the picture being made (dropped after it: see :func:`render_image`)."""
    if _PLOTTER and not getattr(_PLOTTER[0], "_closed", False):
        plotter = _PLOTTER[0]
        plotter.window_size = (width, height)
        return plotter
    plotter = pv.Plotter(off_screen=True, window_size=(width, height))
    _PLOTTER[:] = [plotter]
    return plotter


def _drop_plotter() -> None:
    if _PLOTTER:
        plotter = _PLOTTER.pop()
        try:
            plotter.close()
        except Exception:  # pragma: no cover
            pass


def write_png(file, image: np.ndarray) -> None:
    """Write an (H, W, 3) uint8 picture as PNG to a path or an open binary file."""
    from PIL import Image

    Image.fromarray(np.asarray(image, dtype=np.uint8)).save(file, format="PNG", optimize=False)
