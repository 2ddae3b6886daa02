"""Off-screen pictures of nets, meshes, lines and fields (VTK, EGL).

One scene builder serves every picture of hyparflow: ``export.image`` and the
README's pictures (``examples/render_pictures.py``); :func:`add_scene` fills
any ``vtkRenderer``.

The look: the bilinear surface smoothly shaded in a warm light colour, the net
polylines as thin dark lines over it, rulings and other lines in a darker tone,
a field as a colour map with a scalar bar, on a soft gradient background (or a
dark one), anti-aliased, the camera framed on the object.

The picture is drawn by VTK's own classes (``vtkmodules``): a render window
off-screen, one ``vtkPolyDataMapper`` and actor per part, VTK's light kit,
drawn at 1.5 times the size and filtered down (anti-aliasing); no plotting library
and no colour-map library is loaded (the viridis map is kept here), so a
picture's fixed cost is VTK's import and its OpenGL context, paid once a
thread: the pictures a thread draws (a run's, a sweep worker's, the studio's
evaluation thread's) share its render window and context, and draw the same
pixels as a fresh window.  VTK is imported inside the functions, so importing
this module is cheap;
``VTK_DEFAULT_OPENGL_WINDOW`` defaults to EGL before the
first import (no display is needed).

Examples
--------
>>> import numpy as np
>>> i, j = np.meshgrid(np.linspace(-1, 1, 5), np.linspace(-1, 1, 5), indexing="ij")
>>> img = render_image(net=np.stack([i, j, i * j], axis=-1), width=64, height=48)
>>> img.shape, img.dtype.name
((48, 64, 3), 'uint8')
"""
from __future__ import annotations

import atexit
import os
import threading

import numpy as np

from nodes.types import Field, Lines, Mesh, net_points

__all__ = [
    "VIEWS",
    "BACKGROUNDS",
    "SSAA_MAX_SIZE",
    "SURFACE_COLOR",
    "NET_COLOR",
    "LINES_COLOR",
    "import_vtk",
    "import_pyvista",
    "net_mesh",
    "mesh_polydata",
    "picture_mesh",
    "quad_faces",
    "quad_polydata",
    "polyline_polydata",
    "segments_polydata",
    "add_scene",
    "FIELD_REGION",
    "frame_camera",
    "SUPERSAMPLING",
    "LINE_THINNING",
    "frame_size",
    "KEEP_WINDOW_PIXELS",
    "PIXELS_PER_CELL",
    "render_image",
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
"""Widest picture side rendered with super-sampling: at :data:`SUPERSAMPLING` times the size, the render window
reaches the graphics driver's largest framebuffer (8192 x 2 already fails off-screen with EGL, and the picture comes
back blank). Pictures this large have pixels small enough to go without it."""
SURFACE_COLOR = "#e2cfae"
NET_COLOR = "#2a2d33"
LINES_COLOR = "#8a3b12"
_DARK_NET_COLOR = "#d8dde4"
_DARK_LINES_COLOR = "#f0a35e"


_VIRIDIS = (  # matplotlib's viridis, 256 colours as hex triples (CC0: N. Smith, S. van der Walt, E. Firing)
    "44015444025544035745055845065a45085b46095c460b5e460c5f460e61470f62471163471265471466471567471669"
    "47186a48196b481a6c481c6e481d6f481e70482071482172482273482374472575472676472777472878472a79472b7a"
    "472c7b462d7c462f7c46307d46317e45327f45347f453580453681443781443982433a83433b83433c84423d84423e85"
    "4240854141864142864043874044873f45873f47883e48883e49893d4a893d4b893d4c893c4d8a3c4e8a3b508a3b518a"
    "3a528b3a538b39548b39558b38568b38578c37588c37598c365a8c365b8c355c8c355d8c345e8d345f8d33608d33618d"
    "32628d32638d31648d31658d31668d30678d30688d2f698d2f6a8d2e6b8e2e6c8e2e6d8e2d6e8e2d6f8e2c708e2c718e"
    "2c728e2b738e2b748e2a758e2a768e2a778e29788e29798e287a8e287a8e287b8e277c8e277d8e277e8e267f8e26808e"
    "26818e25828e25838d24848d24858d24868d23878d23888d23898d22898d228a8d228b8d218c8d218d8c218e8c208f8c"
    "20908c20918c1f928c1f938b1f948b1f958b1f968b1e978a1e988a1e998a1e998a1e9a891e9b891e9c891e9d881e9e88"
    "1e9f881ea0871fa1871fa2861fa38620a48520a58521a68521a78422a78423a88323a98224aa8225ab8126ac8127ad80"
    "28ae7f29af7f2ab07e2bb17d2cb17d2eb27c2fb37b30b47a32b57a33b67935b77836b87738b97639b9763bba753dbb74"
    "3ebc7340bd7242be7144be7045bf6f47c06e49c16d4bc26c4dc26b4fc36951c46853c56755c66657c66559c7645bc862"
    "5ec96160c96062ca5f64cb5d67cc5c69cc5b6bcd596dce5870ce5672cf5574d05477d05279d1517cd24f7ed24e81d34c"
    "83d34b86d44988d5478bd5468dd64490d64392d74195d73f97d83e9ad83c9dd93a9fd938a2da37a5da35a7db33aadb32"
    "addc30afdc2eb2dd2cb5dd2bb7dd29bade27bdde26bfdf24c2df22c5df21c7e01fcae01ecde01dcfe11cd2e11bd4e11a"
    "d7e219dae218dce218dfe318e1e318e4e318e7e419e9e419ece41aeee51bf1e51cf3e51ef6e61ff8e621fae622fde724"
)


def import_vtk():
    """The VTK modules a picture needs, as a namespace (imported on first use; EGL unless the environment chose).

    VTK's scalar bar (``vtkRenderingAnnotation``) is imported by :func:`_scalar_bar` alone: a picture without a
    field does not load it (VTK's text, FreeType, comes with its OpenGL module anyway).
    """
    global _VTK
    if _VTK is not None:
        return _VTK
    with _IMPORT_LOCK:
        if _VTK is None:
            os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
            import types

            with _quick_vtk_imports():
                from vtkmodules import (
                    vtkCommonCore,
                    vtkCommonDataModel,
                    vtkRenderingCore,
                    vtkRenderingOpenGL2,  # the OpenGL render window and mappers
                )
                from vtkmodules.util import numpy_support

                ns = types.SimpleNamespace(numpy_support=numpy_support)
                for mod in (vtkCommonCore, vtkCommonDataModel, vtkRenderingCore, vtkRenderingOpenGL2):
                    for name in dir(mod):
                        if name.startswith("vtk"):
                            setattr(ns, name, getattr(mod, name))
            _VTK = ns
    return _VTK


_VTK = None
_IMPORT_LOCK = threading.RLock()  # one import at a time: the lookup below is swapped in and back by one thread


class _quick_vtk_imports:
    """While VTK's modules are imported: its library lookup from one listing of its folder, and no cyclic GC.

    ``vtkmodules`` finds each compiled module (the four asked for bring fifteen more) by globbing its folder, about
    550 files, once for each of its library suffixes and resolving every match: 1.5 ms a module, 25-30 ms of the
    picture's 130-160 ms import.  :func:`_listed_lib_path` gives the same answer from one ``os.listdir`` of the
    folder.  The modules' initialisation makes thousands of type objects, none of them garbage, and sets off the
    cyclic collector about a hundred times (once over the whole heap): 20 ms of a fresh process's import.  Both are
    put back afterwards (VTK's lookup unless something else replaced the listing's meanwhile, the collector only if
    it was on; it is paused on the main thread only), so any later ``vtkmodules`` import (pyvista's, the
    studio's) goes through VTK's own code.
    """

    def __enter__(self):
        import gc

        # the collector is the process's: paused only from the main thread, where nothing else can manage it
        # meanwhile (the studio's windows switch automatic collection off and on from there)
        self._gc = gc.isenabled() and threading.current_thread() is threading.main_thread()
        if self._gc:
            gc.disable()
        self._vtkmodules = self._find = self._listed = None
        try:
            import vtkmodules
        except ImportError:
            return self  # the import below raises it where it is expected
        find = getattr(vtkmodules, "find_lib_path", None)
        exts = getattr(vtkmodules, "LIB_EXTS", None)
        if callable(find) and isinstance(exts, list):
            listed = _listed_lib_path(tuple(exts))

            def lookup(*args, **kwargs):  # VTK's own lookup for any call it does not make today
                if len(args) == 2 and not kwargs:
                    try:
                        return listed(*args)
                    except Exception:
                        pass
                return find(*args, **kwargs)

            self._vtkmodules, self._find = vtkmodules, find
            self._listed = vtkmodules.find_lib_path = lookup
        return self

    def __exit__(self, *exc):
        import gc

        if self._vtkmodules is not None and getattr(self._vtkmodules, "find_lib_path", None) is self._listed:
            self._vtkmodules.find_lib_path = self._find
        if self._gc:
            gc.enable()
        return False


def _listed_lib_path(exts: tuple[str, ...]):
    """``vtkmodules.find_lib_path`` (its ``glob(name + "[.-]*")`` over each folder, the first match by suffix order
    that resolves to a file with that suffix) from one listing of each folder.

    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> for n in ("vtkIOXML.so", "vtkIOXML.pyi", "vtkIOXMLParser.so", "vtkCommonCore-9.so"):
    ...     _ = (d / n).write_text("")
    >>> find = _listed_lib_path((".pyd", ".so"))
    >>> [pathlib.Path(find([str(d)], m)).name for m in ("vtkIOXML", "vtkIOXMLParser", "vtkCommonCore")]
    ['vtkIOXML.so', 'vtkIOXMLParser.so', 'vtkCommonCore-9.so']
    >>> find([str(d)], "vtkIO") is None
    True
    """
    from pathlib import Path

    listings: dict[str, list[str]] = {}

    def find_lib_path(paths, vtk_module_name):
        for ext in exts:
            for base in paths:
                if base not in listings:
                    try:
                        listings[base] = sorted(os.listdir(base))
                    except OSError:
                        listings[base] = []
                n = len(vtk_module_name)
                for name in listings[base]:
                    if len(name) > n and name.startswith(vtk_module_name) and name[n] in ".-":
                        resolved = Path(base, name).resolve()
                        if resolved.is_file() and ext in resolved.suffixes:
                            return str(resolved)
        return None

    return find_lib_path


def import_pyvista():
    """Import pyvista (its readers: ``import.mesh``), EGL unless the environment chose otherwise; pictures do not.

    Its first import goes as VTK's for a picture does (:class:`_quick_vtk_imports`): 0.26-0.28 -> 0.22-0.24 s.
    """
    import sys

    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    if "pyvista" in sys.modules:
        return sys.modules["pyvista"]
    with _IMPORT_LOCK, _quick_vtk_imports():
        import pyvista
    return pyvista


def _rgb(color: str) -> tuple[float, float, float]:
    """'#rrggbb' as floats in [0, 1]."""
    c = color.lstrip("#")
    return tuple(int(c[k : k + 2], 16) / 255.0 for k in (0, 2, 4))


def _viridis() -> np.ndarray:
    """(256, 3) floats of the viridis colour map."""
    h = "".join(_VIRIDIS)
    return np.array([[int(h[6 * i + 2 * k : 6 * i + 2 * k + 2], 16) / 255.0 for k in range(3)] for i in range(256)])


def net_mesh(net, samples: int = 4) -> Mesh:
    """The bilinear surface of a net as a :class:`Mesh` (``samples`` cells per patch side)."""
    from nodes.geometry.surface import bilinear_mesh

    f = net_points(net)
    vertices, triangles, normals = bilinear_mesh(f, samples)
    M, N = f.shape[:2]
    k = int(samples)
    return Mesh(vertices, triangles, normals, grid_shape=((M - 1) * k + 1, (N - 1) * k + 1))


def _cell_arrays(ns, offsets: np.ndarray, conn: np.ndarray, keep: list | None):
    """VTK arrays of a cell array's offsets and connectivity: 32-bit where the indices fit (half the memory).

    With ``keep`` (a list the caller holds until the picture is drawn) VTK shares the numpy arrays, which are
    appended to it, instead of copying them.
    """
    small = conn.size < 2**31 and (conn.dtype == np.int32 or conn.size == 0 or int(conn.max()) < 2**31)
    dtype = np.int32 if small else np.int64
    offsets = np.ascontiguousarray(offsets, dtype=dtype)
    conn = np.ascontiguousarray(conn, dtype=dtype).ravel()
    if keep is not None:
        keep += [offsets, conn]
    return ns.numpy_to_vtk(offsets, deep=keep is None), ns.numpy_to_vtk(conn, deep=keep is None)


def _polydata(points: np.ndarray, *, polys: np.ndarray | None = None, lines=None, keep: list | None = None):
    """A ``vtkPolyData`` of (V, 3) points and (F, n) polygons or line cells (offsets, connectivity).

    ``keep``: share the arrays with VTK instead of copying them (see :func:`_cell_arrays`).
    """
    vtk = import_vtk()
    ns = vtk.numpy_support
    pts = vtk.vtkPoints()
    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    if keep is not None:
        keep.append(points)
    pts.SetData(ns.numpy_to_vtk(points, deep=keep is None))
    poly = vtk.vtkPolyData()
    poly.SetPoints(pts)
    if polys is not None:
        faces = np.asarray(polys)
        cells = vtk.vtkCellArray()
        cells.SetData(*_cell_arrays(ns, np.arange(0, faces.size + 1, max(faces.shape[1], 1)), faces, keep))
        poly.SetPolys(cells)
    if lines is not None:
        offsets, conn = lines
        cells = vtk.vtkCellArray()
        cells.SetData(*_cell_arrays(ns, np.asarray(offsets), np.asarray(conn), keep))
        poly.SetLines(cells)
    return poly


def _point_array(poly, name: str, values: np.ndarray, *, cells: bool = False, normals: bool = False,
                 keep: list | None = None):
    vtk = import_vtk()
    values = np.asarray(values)
    values = np.ascontiguousarray(values, dtype=np.float32 if normals and values.dtype == np.float32 else np.float64)
    if keep is not None:
        keep.append(values)
    arr = vtk.numpy_support.numpy_to_vtk(values, deep=keep is None)
    arr.SetName(name)
    data = poly.GetCellData() if cells else poly.GetPointData()
    if normals:
        data.SetNormals(arr)
    else:
        data.AddArray(arr)
    return arr


def mesh_polydata(mesh: Mesh, *, keep: list | None = None):
    """A ``vtkPolyData`` of a :class:`Mesh` (its normals as the active normals, scalars as point data).

    ``keep``: a list the caller holds while the polydata is in use; VTK then shares the mesh's arrays (appended to
    it) instead of copying them.
    """
    poly = _polydata(mesh.vertices, polys=mesh.triangles, keep=keep)
    if mesh.normals is not None:
        _point_array(poly, "Normals", mesh.normals, normals=True, keep=keep)
    for name, values in (mesh.scalars or {}).items():
        _point_array(poly, str(name), np.asarray(values), keep=keep)
    return poly


PIXELS_PER_CELL = 2
"""A tessellated net is drawn with grid cells at least this many picture pixels wide: the exact surface points and
normals at the cell corners shade the pixels between them as the finer grid would (within a grey level), and the
render window's scene holds a quarter of the points of one cell per pixel."""


def picture_mesh(mesh: Mesh, width: int, height: int) -> Mesh:
    """``mesh``, or for a tessellated net finer than the picture its every s-th grid row and column (and the last).

    Grid cells narrower than :data:`PIXELS_PER_CELL` picture pixels along the
    longer side show nothing more; the sub-grid keeps exact surface points
    (with their normals and scalars), so the shaded surface is the same within
    about a grey level (its silhouette within a pixel) while its render and
    its render window's copy of the scene cost a fraction (a 257 x 257 net at
    k = 8 is a 2049 x 2049 grid: drawn 513 x 513 in a 1200 x 900 picture).
    Net lines drawn on the surface may win or lose the depth test at other
    pixels than over the finer grid.

    >>> from nodes.geometry import bilinear_mesh
    >>> i, j = np.meshgrid(np.linspace(-1, 1, 5), np.linspace(-1, 1, 5), indexing="ij")
    >>> v, t, n = bilinear_mesh(np.stack([i, j, i * j], axis=-1), 8)
    >>> picture_mesh(Mesh(v, t, n, grid_shape=(33, 33)), 32, 24).grid_shape
    (17, 17)
    """
    if mesh.grid_shape is None:
        return mesh
    R, C = mesh.grid_shape
    side = max(max(int(width), int(height)) // PIXELS_PER_CELL, 2)
    step = max(1, -(-(max(R, C) - 1) // side))
    if step == 1:
        return mesh
    rows = np.unique(np.r_[np.arange(0, R, step), R - 1])
    cols = np.unique(np.r_[np.arange(0, C, step), C - 1])
    keep = (rows[:, None] * C + cols[None, :]).ravel()
    q = quad_faces((len(rows), len(cols)))
    if q.size < 2**31:  # 32-bit indices, as VTK is given them (half the memory)
        q = q.astype(np.int32)
    tri = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]], axis=1).reshape(-1, 3)  # as bilinear_mesh orients them
    pick = (lambda a: None if a is None else np.asarray(a)[keep])
    # the normals as the float32 VTK draws them from anyway (the same rounding: the same pixels, half the memory)
    normals = None if mesh.normals is None else np.asarray(mesh.normals)[keep].astype(np.float32)
    return Mesh(np.asarray(mesh.vertices)[keep], tri, normals, grid_shape=(len(rows), len(cols)),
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
    """The quads of an (M, N, 3) net as a ``vtkPolyData`` (vertices row-major)."""
    f = np.asarray(points, dtype=np.float64)
    return _polydata(f.reshape(-1, 3), polys=quad_faces(f.shape[:2]))


def polyline_polydata(points: np.ndarray):
    """The row polylines f_i. and column polylines f_.j of an (M, N, 3) net as line cells."""
    f = np.asarray(points, dtype=np.float64)
    M, N = f.shape[:2]
    idx = np.arange(M * N).reshape(M, N)
    conn = np.concatenate([idx.ravel(), idx.T.ravel()])
    offsets = np.concatenate([np.arange(0, M * N + 1, N), M * N + np.arange(M, M * N + 1, M)])
    return _polydata(f.reshape(-1, 3), lines=(offsets, conn))


def segments_polydata(segments: np.ndarray):
    """(L, 2, 3) line segments as a ``vtkPolyData`` of L lines."""
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 2, 3)
    L = seg.shape[0]
    return _polydata(seg.reshape(-1, 3), lines=(np.arange(0, 2 * L + 1, 2), np.arange(2 * L)))


def _field_polydata(field: Field, samples: int = 4):
    """The field's values on its net: the coloured bilinear surface (vertex, face fields) or coloured edges.

    A vertex field is interpolated bilinearly over each patch; a face field is
    constant on each patch (each triangle of the tessellation takes the value
    of the patch it lies in).  Returns (polydata, array name, drawn as lines,
    values on the cells).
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
            I, J = np.meshgrid(i, j, indexing="ij")
            grid = ((1 - a) * (1 - b) * vals[I, J] + a * (1 - b) * vals[I + 1, J]
                    + (1 - a) * b * vals[I, J + 1] + a * b * vals[I + 1, J + 1])
            _point_array(poly, name, grid.ravel())
        else:
            tri = np.asarray(mesh.triangles)
            rows, cols = tri // C, tri % C
            pi = np.minimum(rows.min(axis=1) // k, M - 2)
            pj = np.minimum(cols.min(axis=1) // k, N - 2)
            _point_array(poly, name, values.reshape(M - 1, N - 1)[pi, pj], cells=True)
        return poly, name, False, field.location == "face"
    if field.location == "edge_u":
        seg = np.stack([f[:-1, :], f[1:, :]], axis=2).reshape(-1, 2, 3)
    elif field.location == "edge_v":
        seg = np.stack([f[:, :-1], f[:, 1:]], axis=2).reshape(-1, 2, 3)
    else:
        raise ValueError(f"field {field.name!r}: unknown location {field.location!r}")
    poly = segments_polydata(seg)
    _point_array(poly, name, values.reshape(-1), cells=True)
    return poly, name, True, True


_SURFACE_LOOK = dict(ambient=0.26, diffuse=0.72, specular=0.22, specular_power=24.0)
_FIELD_SURFACE_COLOR = "#add8e6"  # the prop colour under a colour map: only its specular highlights show it
_BAR_FONT_SIZE = 18


def _lookup_table(vtk, clim):
    """The viridis lookup table over ``clim``, NaN in magenta."""
    lut = vtk.vtkLookupTable()
    lut.SetNumberOfTableValues(256)
    for i, (r, g, b) in enumerate(_viridis()):
        lut.SetTableValue(i, r, g, b, 1.0)
    lut.SetTableRange(*clim)
    lut.SetNanColor(1.0, 0.0, 1.0, 1.0)
    return lut


def _actor(vtk, poly, *, color: str, smooth: bool = False, lighting: bool = True, line_width: float | None = None,
           scalars: str | None = None, lut=None, clim=None, cells: bool = False):
    """An actor with its mapper; surfaces pushed back in depth, so that lines on them are drawn without z-fighting."""
    mapper = vtk.vtkPolyDataMapper()
    mapper.SetInputData(poly)
    mapper.SetInterpolateScalarsBeforeMapping(True)
    if scalars is None:
        mapper.ScalarVisibilityOff()
    else:
        mapper.SetLookupTable(lut)
        mapper.SetScalarRange(*clim)
        mapper.UseLookupTableScalarRangeOff()
        mapper.SetColorModeToMapScalars()
        if cells:
            mapper.SetScalarModeToUseCellFieldData()
        else:
            mapper.SetScalarModeToUsePointFieldData()
        mapper.SelectColorArray(scalars)
        mapper.ScalarVisibilityOn()
    mapper.SetResolveCoincidentTopologyToPolygonOffset()
    mapper.SetRelativeCoincidentTopologyPolygonOffsetParameters(2.0, 4.0)
    mapper.SetRelativeCoincidentTopologyLineOffsetParameters(-1.0, -2.0)
    actor = vtk.vtkActor()
    actor.SetMapper(mapper)
    prop = actor.GetProperty()
    prop.SetColor(*_rgb(color))  # ambient, diffuse and specular colour
    if smooth:
        prop.SetInterpolationToPhong()
        prop.SetAmbient(_SURFACE_LOOK["ambient"])
        prop.SetDiffuse(_SURFACE_LOOK["diffuse"])
        prop.SetSpecular(_SURFACE_LOOK["specular"])
        prop.SetSpecularPower(_SURFACE_LOOK["specular_power"])
    else:
        prop.SetInterpolationToFlat()
        prop.SetAmbient(0.0)
        prop.SetDiffuse(1.0)
        prop.SetSpecular(0.0)
        prop.SetSpecularPower(100.0)
    prop.SetLighting(lighting)
    if line_width is not None:
        prop.SetLineWidth(line_width)
    return actor


def _scalar_bar(vtk, lut, title: str, color: str):
    """A vertical scalar bar at the right of the picture, labelled in Arial."""
    import vtkmodules.vtkRenderingFreeType  # noqa: F401  (VTK's text)
    from vtkmodules.vtkRenderingAnnotation import vtkScalarBarActor

    bar = vtkScalarBarActor()
    bar.SetLookupTable(lut)
    bar.SetMaximumNumberOfColors(256)
    bar.SetDrawTickLabels(True)
    bar.SetNumberOfLabels(5)
    bar.SetHeight(0.7)
    bar.SetWidth(0.06)
    bar.SetPosition(0.88, 0.12)
    bar.SetLabelFormat("%.3g")
    bar.SetOrientationToVertical()
    bar.SetUnconstrainedFontSize(True)
    bar.SetAnnotationTextScaling(False)
    bar.SetUseOpacity(True)
    bar.SetDrawFrame(False)
    bar.SetTitle(title)
    rgb = _rgb(color)
    for text in (bar.GetLabelTextProperty(), bar.GetAnnotationTextProperty(), bar.GetTitleTextProperty()):
        text.SetColor(*rgb)
        text.SetShadow(False)
        text.SetFontFamilyToArial()
        text.SetItalic(False)
        text.SetBold(False)
        text.SetFontSize(_BAR_FONT_SIZE)
    bar.GetTitleTextProperty().SetJustificationToCentered()
    return bar


def add_scene(
    renderer,
    *,
    mesh: Mesh | None = None,
    net=None,
    lines: Lines | None = None,
    field: Field | None = None,
    dark: bool = False,
    line_scale: float = 1.0,
    surface_samples: int = 4,
    keep: list | None = None,
) -> list:
    """Add the actors of a scene to a ``vtkRenderer``; returns them.

    ``mesh`` is drawn as a smooth surface; a ``net`` adds its polylines (and,
    without a ``mesh``, its bilinear surface, ``surface_samples`` cells per
    patch side); ``lines`` are drawn as thin lines; a vertex or face ``field`` colours
    its net's quads (taking the place of the plain surface), an edge field
    colours the edges; both with a scalar bar.  ``line_scale`` thickens lines
    for large pictures.  ``keep``: a list the caller holds until the scene is
    drawn; the surface's arrays are then shared with VTK, not copied.
    """
    vtk = import_vtk()
    actors = []
    net_color = _DARK_NET_COLOR if dark else NET_COLOR
    lines_color = _DARK_LINES_COLOR if dark else LINES_COLOR
    covers_surface = field is not None and field.location in ("vertex", "face")
    if mesh is None and net is not None and not covers_surface:
        mesh = net_mesh(net, surface_samples)
    if mesh is not None and not covers_surface:
        actors.append(_actor(vtk, mesh_polydata(mesh, keep=keep), color=SURFACE_COLOR, smooth=True))
    if field is not None:
        poly, name, is_lines, cells = _field_polydata(field, surface_samples)
        finite = np.asarray(field.values, dtype=float)
        finite = finite[np.isfinite(finite)]
        clim = [float(finite.min()), float(finite.max())] if finite.size else [0.0, 1.0]
        if clim[0] == clim[1]:
            clim = [clim[0] - 0.5, clim[1] + 0.5]
        lut = _lookup_table(vtk, clim)
        if is_lines:
            actors.append(_actor(vtk, poly, color=_FIELD_SURFACE_COLOR, line_width=3.0 * line_scale, scalars=name,
                                 lut=lut, clim=clim, cells=cells))
        else:
            actors.append(_actor(vtk, poly, color=_FIELD_SURFACE_COLOR, smooth=True, scalars=name, lut=lut,
                                 clim=clim, cells=cells))
        renderer.AddViewProp(_scalar_bar(vtk, lut, name, "#e8e8e8" if dark else "#222222"))
    if net is not None:
        actors.append(_actor(vtk, polyline_polydata(net_points(net)), color=net_color, lighting=False,
                             line_width=1.2 * line_scale))
    if lines is not None and len(lines.segments):
        actors.append(_actor(vtk, segments_polydata(lines.segments), color=lines_color, lighting=False,
                             line_width=0.9 * line_scale))
    for actor in actors:
        renderer.AddActor(actor)
    return actors


FIELD_REGION = (0.0, 0.86)
"""The share of a picture's width its scene is framed into when a scalar bar stands at its right (0.88 .. 0.94,
its labels beyond): the surface does not run under the bar."""


def frame_camera(renderer, size: tuple[int, int], view: str = "iso", points=None, margin: float = 1.12,
                 region: tuple[float, float] = (0.0, 1.0)) -> None:
    """Point the renderer's camera along ``view`` ("iso", "top", "front") and frame ``points`` tightly.

    ``size``: the picture's (width, height).  ``points`` ((K, 3); default: the
    eight corners of the actors' bounds) are centred in the picture and fill it
    up to ``margin`` (1.12: a 12 % border on the tighter side), measured in the
    perspective projection itself: the camera is moved across and along the
    view direction a few times until the projected extent settles.
    ``region`` (x0, x1): the share of the picture's width they are framed into
    (``FIELD_REGION`` leaves a scalar bar its own).
    """
    if view not in VIEWS:
        raise ValueError(f"view: expected one of {sorted(VIEWS)}, got {view!r}")
    direction, up = VIEWS[view]
    if points is None:
        b = np.asarray(renderer.ComputeVisiblePropBounds(), dtype=float)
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
    width, height = size
    cam = renderer.GetActiveCamera()
    tan_v = np.tan(np.radians(cam.GetViewAngle()) / 2.0)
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
    cam.SetFocalPoint(*focal.tolist())
    cam.SetPosition(*(focal + back * dist).tolist())
    cam.SetViewUp(*true_up.tolist())
    renderer.ResetCameraClippingRange()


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


SUPERSAMPLING = 1.5
"""An anti-aliased picture is rendered at this many times its width and height (2.25 samples a pixel) and filtered
down (a triangle filter 1.5 of its pixels wide): the look of VTK's own SSAA pass, at a fraction of its cost on a
software renderer.  Lines are drawn as thin as at twice the size (see :data:`LINE_THINNING`).  At twice the size
(4 samples a pixel) the 1200 x 900 picture's render took 0.42 s against 0.28-0.30 s for a fresh process's first
picture (its render window's framebuffers, five of the window's size, are most of that) and 0.22 s against
0.15-0.17 s for the next; the pictures are alike within a grey level on average."""

LINE_THINNING = 2 / SUPERSAMPLING
"""Line widths are divided by this in the supersampled frame: they come out as thin as they did when pictures were
drawn at twice their size (lines drawn as many pixels wide in that frame as in the picture)."""


KEEP_WINDOW_PIXELS = 1800 * 1350
"""The largest render window (in pixels, supersampling counted) kept for the thread's next picture: the default
1200 x 900 picture's (drawn at 1800 x 1350; a process's RSS stays about 270 MB above what it was before its first
picture, 70 MB of it VTK's modules, the rest the window's framebuffers, its context, Mesa's driver and the heap they
leave).
A larger one is released after its picture (its render outweighs the window's making), so that a long-lived process
(the studio, a sweep's workers) does not hold hundreds of MB of idle framebuffers."""

def frame_size(width: int, height: int, anti_aliasing: bool = True) -> tuple[float, int, int]:
    """(k, k width, k height): the supersampling of a ``width`` x ``height`` picture and the frame it is drawn in.

    >>> frame_size(1200, 900)
    (1.5, 1800, 1350)
    >>> frame_size(5000, 100), frame_size(64, 48, anti_aliasing=False)
    ((1, 5000, 100), (1, 64, 48))
    """
    k = SUPERSAMPLING if anti_aliasing and max(width, height) <= SSAA_MAX_SIZE else 1
    return k, round(k * width), round(k * height)


WINDOWS_MADE = 0
"""How many off-screen render windows this process has made (one per thread that draws pictures, more after a large
picture or a fork)."""

_LOCAL = threading.local()
_EGL_LOCK = threading.Lock()  # VTK counts the users of EGL's display in a plain map: made and released one at a time


class _Window:
    """An off-screen render window and the thread and process it belongs to.

    Its OpenGL context (EGL) is made on the thread that made the window and is
    drawn with and released there only.  Released (``Finalize``) when its
    thread ends (a thread's locals go with it, on that thread), at the
    interpreter's exit for the main thread, and before this process forks (a
    child gets no live context: Mesa's threads do not survive a fork).  One
    found anywhere else (another thread's, in the interpreter's teardown, or
    the parent's in a forked child) is never finalized: that would run OpenGL
    calls without its context.  It is left to the OS at the process's end.
    """

    __slots__ = ("window", "thread", "pid", "new", "_keep")

    def __init__(self, vtk):
        import ctypes

        global WINDOWS_MADE
        self.window, self.new = _new_window(vtk)  # new: its context is made by its first render
        self.thread = threading.get_ident()
        self.pid = os.getpid()
        self._keep = lambda obj, incref=ctypes.pythonapi.Py_IncRef, py=ctypes.py_object: incref(py(obj))
        WINDOWS_MADE += 1

    def release(self, _ident=threading.get_ident, _pid=os.getpid) -> None:  # bound now: safe in the teardown
        window, self.window = self.window, None
        if window is None:
            return
        if self.thread == _ident() and self.pid == _pid():
            window.MakeCurrent()  # released after each picture: its resources go in its own context
            with _EGL_LOCK:
                window.Finalize()  # its context and surface, and EGL's display with the last window
        else:
            self._keep(window)  # never freed

    __del__ = release


def _set_up(window):
    window.SetOffScreenRendering(1)
    window.SetMultiSamples(0)
    window.SetAlphaBitPlanes(1)
    return window


def _new_window(vtk):
    """An off-screen render window and whether its context is still to be made (by its first render).

    When the environment asks for EGL (:func:`import_vtk`'s default), the EGL
    window is made directly and its context at once: VTK's factory
    (``vtkRenderWindow()``) would first make and tear down a whole EGL display
    of its own to test that EGL works (Mesa's driver loaded and started twice,
    about 50 ms of a fresh process's first picture).  If that context cannot be
    made, the factory's window is used after all, with whatever fallback VTK
    finds.
    """
    if os.environ.get("VTK_DEFAULT_OPENGL_WINDOW") == "vtkEGLRenderWindow" and hasattr(vtk, "vtkEGLRenderWindow"):
        window = _set_up(vtk.vtkEGLRenderWindow())
        window.SetSize(*_EGL_SURFACE)  # its own surface: neither drawn in nor read (see _size_frame)
        with _EGL_LOCK:
            window.Initialize()
        if window.GetInitialized():
            return window, False
        del window
    return _set_up(vtk.vtkRenderWindow()), True


_EGL_SURFACE = (16, 16)
"""The size of an EGL window's own (pbuffer) surface."""


def _size_frame(vtk, window, width: int, height: int) -> None:
    """Give ``window`` the frame size ``width`` x ``height``; an EGL window's own surface stays as it was made.

    VTK draws an off-screen picture in framebuffers of its own (a render and a display framebuffer, five buffers of
    the window's size) and reads it back from them; the EGL window's own surface (a pbuffer, colour and depth) is
    neither drawn in nor read.  Its ``SetSize`` would make that surface afresh at the frame's size (two more buffers,
    17 MB for the 1200 x 900 picture, allocated and cleared by Mesa as it is made current: 6-10 ms of a first
    picture); the size is set as ``vtkOpenGLRenderWindow`` sets it instead (VTK's wrapping calls a class's own
    method when it is called through the class), which sizes VTK's framebuffers alike.  The pixels are the same to
    the bit (``tests/test_render_pictures.py``).
    """
    if window.IsA("vtkEGLRenderWindow"):
        vtk.vtkOpenGLRenderWindow.SetSize(window, width, height)
    else:
        window.SetSize(width, height)


def _thread_window() -> _Window:
    """This thread's off-screen render window, made on its first picture."""
    kept = getattr(_LOCAL, "window", None)
    if kept is None or kept.window is None or kept.pid != os.getpid():
        kept = _LOCAL.window = _Window(import_vtk())
    return kept


def _release_thread_window() -> None:
    """Release this thread's render window (the next picture makes a new one)."""
    kept = getattr(_LOCAL, "window", None)
    _LOCAL.window = None
    if kept is not None:
        kept.release()


atexit.register(_release_thread_window)  # atexit runs on the main thread: its window
os.register_at_fork(before=_release_thread_window)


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
    :data:`BACKGROUNDS`, ``view`` one of :data:`VIEWS`.  Anti-aliased (up to
    :data:`SSAA_MAX_SIZE`): drawn at :data:`SUPERSAMPLING` times the size, lines
    :data:`LINE_THINNING` times thinner there (so they come out thin) and text
    at as many times the resolution, then filtered down.  Pictures on one thread
    share its off-screen render window (see :func:`_thread_window`).
    """
    if mesh is None and net is None and lines is None and field is None:
        raise ValueError("render_image: nothing to draw (give a mesh, net, lines or field)")
    if background not in BACKGROUNDS:
        raise ValueError(f"background: expected one of {sorted(BACKGROUNDS)}, got {background!r}")
    if view not in VIEWS:
        raise ValueError(f"view: expected one of {sorted(VIEWS)}, got {view!r}")
    if mesh is not None:
        mesh = picture_mesh(mesh, width, height)
    width, height = int(width), int(height)
    k, kw, kh = frame_size(width, height, anti_aliasing)
    vtk = import_vtk()
    kept = _thread_window()
    window = kept.window
    _size_frame(vtk, window, kw, kh)
    window.SetDPI(round(72 * k))  # text at k times the resolution, the same size in the picture
    shared: list = []  # the arrays VTK draws from, alive until the renderer leaves the window
    renderer = vtk.vtkRenderer()
    drawn = False
    try:
        window.AddRenderer(renderer)
        bottom, top = BACKGROUNDS[background]
        renderer.SetBackground(*_rgb(bottom))
        renderer.SetBackground2(*_rgb(top))
        renderer.GradientBackgroundOn()
        renderer.AutomaticLightCreationOff()
        vtk.vtkLightKit().AddLightsToRenderer(renderer)  # a key, fill, head and two back lights
        renderer.LightFollowCameraOn()
        scale = max(1.0, min(width, height) / 700.0) / (LINE_THINNING if k > 1 else 1.0)
        add_scene(renderer, mesh=mesh, net=net, lines=lines, field=field, dark=background == "dark",
                  line_scale=scale, surface_samples=surface_samples, keep=shared)
        frame_camera(renderer, (width, height), view, points=_scene_points(mesh, net, lines, field),
                     region=FIELD_REGION if field is not None else (0.0, 1.0))
        if kept.new:  # the context and EGL's display made here
            with _EGL_LOCK:
                window.Render()
            kept.new = False
        else:
            window.Render()
        pixels = vtk.vtkUnsignedCharArray()  # the frame just rendered, RGB from the back buffer
        window.GetPixelData(0, 0, kw - 1, kh - 1, 0, pixels, 0)
        img = vtk.numpy_support.vtk_to_numpy(pixels).reshape(kh, kw, 3)
        if k > 1:
            img = _downsample(img, width, height)
        img = img[::-1]  # VTK's rows run bottom to top
        drawn = True
    finally:
        window.RemoveRenderer(renderer)  # its actors' buffers and textures released in the window's context
        del renderer
        shared.clear()
        if drawn and kw * kh <= KEEP_WINDOW_PIXELS:
            window.ReleaseCurrent()  # the context off this thread until its next picture (other OpenGL users)
        else:  # a failed render, or a window too large to keep idle: made afresh for the next picture
            _release_thread_window()
    return np.ascontiguousarray(img, dtype=np.uint8)


def _downsample(img: np.ndarray, width: int, height: int) -> np.ndarray:
    """An (k h, k w, 3) uint8 picture filtered down to (h, w, 3) by a triangle filter (Pillow's bilinear reduction).

    >>> a = np.zeros((8, 8, 3), np.uint8); a[:, 4:] = 255
    >>> _downsample(a, 4, 4)[0, :, 0].tolist()  # the edge between two pixels, each side 1/8 across it
    [0, 32, 223, 255]
    """
    from PIL import Image

    return np.asarray(Image.fromarray(np.ascontiguousarray(img)).resize((width, height), Image.BILINEAR))

