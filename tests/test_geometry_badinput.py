"""Every public kernel function refuses bad input with a GeometryError, never a numpy warning or a NaN result.

A sweep over the public API with NaN, inf, overflowing magnitudes, wrong shapes,
too few points, zero-length edges, strings, None and out-of-range counts; numpy
warnings are errors here, so an overflow that slips through fails the test.
"""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from nodes import geometry as g
from nodes.geometry import GeometryError, InputTypeError, NonFiniteError, ShapeError

NAN, INF = float("nan"), float("inf")
N_ = g.thomsen_type1(0.6, u_count=5, v_count=5)
F = g.lelievre(N_)
NET = g.lelievre_net(N_)
HELIX = np.array([[2 * np.cos(t), 2 * np.sin(t), 0.2 * t] for t in np.linspace(0, 1.2, 5)])
ZIGZAG = g.zigzag_polygon(lambda t: [0.3 * t, 0.0, (0.3 * t) ** 2], [0, -0.05, 0], 5)
CORNERS = [[0, 0, 0], [2, 0, 0], [2, 2, 1], [0, 2, 0]]


def _set(a, idx, value):
    a = np.array(a, dtype=float)
    a[idx] = value
    return a


BAD_NETS = {
    "nan": _set(F, (1, 2, 0), NAN),
    "inf": _set(F, (2, 1, 1), INF),
    "overflow": F * 1e200,
    "2d": F[..., :2],
    "one row": F[:1],
    "one column": F[:, :1],
    "flat array": F.reshape(-1, 3),
    "zero edge": _set(F, (2, 2), F[2, 1]),
    "all zero": np.zeros((4, 4, 3)),
    "string": "abc",
    "None": None,
    "empty": np.zeros((0, 0, 3)),
    "ragged": [[1, 2], [3]],
}
POLY = g.parabola([0, 0, 0], [1, 0, 0], [0, 0, 1], -1, 1, 5)
BAD_POLYS = {
    "nan": _set(POLY, (2, 1), NAN),
    "inf": _set(POLY, (1, 0), INF),
    "overflow": POLY * 1e200,
    "2d": POLY[:, :2],
    "one point": POLY[:1],
    "no point": POLY[:0],
    "repeated point": _set(POLY, 2, POLY[1]),
    "string": "abc",
    "None": None,
    "scalar": 3.0,
    "ragged": [[1, 2, 3], [1, 2]],
}
BAD_SCALARS = [NAN, INF, -1, 0, 1e308, 10**9, "x", None, 2.5]

NET_FUNCTIONS = [
    "star_planarity", "conoidal_defect", "c1_defect", "smoothness", "ruling_angles", "twist", "warp", "patch_area",
    "panel_table", "patch_axes", "conormals", "bilinear_mesh", "rulings", "tangent_planes", "isotropic_torsion",
    "relative_curvature", "gauss_image",
]
POLY_CALLS = {
    "polyline": lambda p: g.polyline(p),
    "subdivide_4pt": lambda p: g.subdivide_4pt(p, 2),
    "translational_net": lambda p: g.translational_net(p, N_.v),
    "TranslationalNet": lambda p: g.TranslationalNet(N_.u, p),
    "bjorling points": lambda p: g.bjorling(p, np.tile([0, 0, 1.0], (4, 1))),
    "bjorling axes": lambda p: g.bjorling(HELIX, p),
    "initial_diagonal_normals": lambda p: g.initial_diagonal_normals(p),
    "diagonal_strip": lambda p: g.diagonal_strip(p),
    "initial_axes": lambda p: g.initial_axes(p),
    "offset_normals": lambda p: g.offset_normals(p, HELIX, 0.1),
    "offset_axes": lambda p: g.offset_axes(p, HELIX, 0.1),
    "zigzag_polygon": lambda p: g.zigzag_polygon(p, [0, 0, 1]),
    "zigzag_net": lambda p: g.zigzag_net(p),
    "zigzag_parameter_window": lambda p: g.zigzag_parameter_window(p),
    "vertical_axis_net": lambda p: g.vertical_axis_net(p, [[0, 0], [0, 1], [0.1, 2]], [0, 0, 1, 0]),
    "clifford_sweep generator": lambda p: g.clifford_sweep(p, [[0.1, 1], [0, 1]], 0.5),
    "clifford_sweep translations": lambda p: g.clifford_sweep([[0, 0], [1, 0.1], [2, 0.4]], p, 0.5),
    "i_distance": lambda p: g.i_distance(p, p),
    "i_angle": lambda p: g.i_angle(p, p),
    "duality_plane": lambda p: g.duality_plane(p),
    "fit_corners": lambda p: g.fit_corners(p, p),
    "affine_map_to_corners": lambda p: g.affine_map_to_corners(F, p),
    "net_from_corners_and_normals corners": lambda p: g.net_from_corners_and_normals(p, np.eye(3)),
    "net_from_corners_and_normals normals": lambda p: g.net_from_corners_and_normals(CORNERS, p),
    "apply_affine": lambda p: g.apply_affine(p, np.eye(3)),
    "clifford_translation": lambda p: g.clifford_translation(p, 0.1, 0.2, 0.3),
}
POINTWISE = {"apply_affine", "clifford_translation", "duality_plane", "i_angle", "i_distance"}  # empty in, empty out
OPTIONAL = {"diagonal_strip axis offsets", "diagonal_strip normal offsets", "initial_diagonal_normals scale",
            "zigzag_net parameter", "patch_area order"}  # None is the default
SCALAR_CALLS = {
    "line samples": lambda s: g.line([0, 0, 0], [1, 0, 0], s),
    "ellipse_arc t_max": lambda s: g.ellipse_arc([0, 0, 0], [1, 0, 0], [0, 1, 0], 0, s),
    "hyperbola t_max": lambda s: g.hyperbola([0, 0, 0], [1, 0, 0], [0, 1, 0], -1, s),
    "parabola samples": lambda s: g.parabola([0, 0, 0], [1, 0, 0], [0, 1, 0], -1, 1, s),
    "thomsen alpha": lambda s: g.thomsen_type1(s),
    "thomsen range": lambda s: g.thomsen_type1(0.6, (0, s)),
    "thomsen count": lambda s: g.thomsen_type1(0.6, u_count=s),
    "enneper range": lambda s: g.enneper((0, s)),
    "thomsen_type1_surface": lambda s: g.thomsen_type1_surface(0.6, s, 1e3 if s == 0 else 0.0),
    "enneper_surface": lambda s: g.enneper_surface(s, 1e7 if s == 0 else 0.0),
    "subdivide_4pt levels": lambda s: g.subdivide_4pt(POLY, s),
    "subdivide_4pt w": lambda s: g.subdivide_4pt(POLY, 1, s),
    "c1_defect samples": lambda s: g.c1_defect(F, s),
    "smoothness samples": lambda s: g.smoothness(F, s),
    "patch_area order": lambda s: g.patch_area(F, s),
    "bilinear_mesh k": lambda s: g.bilinear_mesh(F, s),
    "rulings count": lambda s: g.rulings(F, s),
    "refine levels": lambda s: g.refine(NET, s),
    "refine w": lambda s: g.refine(NET, 1, s),
    "zigzag_net parameter": lambda s: g.zigzag_net(ZIGZAG, None, None, s),
    "zigzag_polygon count": lambda s: g.zigzag_polygon(lambda t: [t, 0, t * t], [0, 0, 1], s),
    "clifford_sweep tau": lambda s: g.clifford_sweep([[0, 0], [1, 0.1], [2, 0.4]], [[0.1, 1], [0, 1]], s),
    "clifford_translation a": lambda s: g.clifford_translation([[0, 0, 0]], s, 0, 0),
    "clifford_translation epsilon": lambda s: g.clifford_translation([[0, 0, 0]], 0, 0, 0, s),
    "initial_diagonal_normals scale": lambda s: g.initial_diagonal_normals(HELIX, scale=s),
    "diagonal_strip normal offsets": lambda s: g.diagonal_strip(HELIX, s),
    "diagonal_strip axis offsets": lambda s: g.diagonal_strip(HELIX, None, s),
    "shift_origin": lambda s: g.shift_origin(N_, [s, 0, 0]),
    "lelievre origin": lambda s: g.lelievre(N_, [s, 0, 0]),
    "vertical_axis_net heights": lambda s: g.vertical_axis_net([[0, 0], [1, 0], [2, 0.2]], [[0, 0], [0, 1], [0.1, 2]],
                                                               [0, 0, s, 0]),
    "bjorling first_normal": lambda s: g.bjorling(HELIX, g.initial_axes(g.initial_diagonal_normals(HELIX)),
                                                  first_normal=[s, 0, 1]),
    "apply_affine A": lambda s: g.apply_affine(F, [[s, 0, 0], [0, 1, 0], [0, 0, 1]]),
    "fit_corners target": lambda s: g.fit_corners(CORNERS, [[s, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 1]]),
}


def _finite(x) -> bool:
    if isinstance(x, np.ndarray):
        return x.dtype.kind != "f" or bool(np.isfinite(x).all())
    if isinstance(x, (tuple, list)):
        return all(_finite(y) for y in x)
    if isinstance(x, dict):
        return all(_finite(y) for k, y in x.items() if k != "axis")  # panel_table: NaN axis = untwisted, documented
    if hasattr(x, "points"):
        return _finite(x.points)
    if isinstance(x, float):
        return math.isfinite(x)
    return True


def _run(call, arg):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.simplefilter("ignore", g.SingularFacesWarning)  # the kernel's own report on fig. 3 nets
        try:
            out = call(arg)
        except GeometryError as exc:
            assert str(exc), "an error without a message"
            return exc
    assert _finite(out), "a non-finite result instead of an error"
    return None


@pytest.mark.parametrize("fn", NET_FUNCTIONS)
def test_net_functions_refuse_bad_nets(fn):
    for tag, bad in BAD_NETS.items():
        exc = _run(getattr(g, fn), bad)
        must = ("nan", "inf", "overflow", "2d", "flat array", "string", "None", "ragged")
        if tag in must or (tag in ("one row", "empty") and fn != "gauss_image"):  # the Gaussian image is pointwise
            assert exc is not None, f"{fn} accepted a net with {tag}"


@pytest.mark.parametrize("name", sorted(POLY_CALLS))
def test_polyline_inputs_refuse_bad_points(name):
    for tag, bad in BAD_POLYS.items():
        exc = _run(POLY_CALLS[name], bad)
        refused = tag in ("nan", "inf", "overflow", "string", "None", "ragged")
        if refused or (tag == "no point" and name not in POINTWISE):
            assert exc is not None, f"{name} accepted {tag}"


@pytest.mark.parametrize("name", sorted(SCALAR_CALLS))
def test_scalar_parameters_refuse_bad_values(name):
    for bad in BAD_SCALARS:
        exc = _run(SCALAR_CALLS[name], bad)
        not_finite = isinstance(bad, float) and not math.isfinite(bad)
        if isinstance(bad, str) or (bad is None and name not in OPTIONAL) or not_finite:
            assert exc is not None, f"{name} accepted {bad!r}"


def test_messages_name_the_quantity_and_index():
    with pytest.raises(NonFiniteError, match=r"net.*index \(1, 2, 0\)"):
        g.star_planarity(BAD_NETS["nan"])
    with pytest.raises(NonFiniteError, match=r"net: value -?[0-9.]+e\+200 at index \(\d, \d, \d\) exceeds"):
        g.smoothness(BAD_NETS["overflow"])
    with pytest.raises(ShapeError, match=r"c1_defect: samples must be an integer >= 1, got nan"):
        g.c1_defect(F, NAN)
    with pytest.raises(ShapeError, match=r"subdivide_4pt: levels must be an integer <= 64"):
        g.subdivide_4pt(POLY, 1e308)
    with pytest.raises(ShapeError, match=r"bilinear_mesh: k = 1000000000 gives more than"):
        g.bilinear_mesh(F, 10**9)
    with pytest.raises(InputTypeError, match="expected a TranslationalNet, got ndarray"):
        g.lelievre(F)
    with pytest.raises(TypeError):  # still a TypeError for callers that caught that
        g.singular_faces(None)
