"""The geometry kernel: smooth surfaces from bilinear patches (discrete affine minimal nets).

Pure numpy.  Nets are (M, N, 3) float arrays, polylines (K, 3); see
:mod:`nodes.geometry.types`.  Typical use::

    from nodes import geometry as g
    n = g.thomsen_type1(0.6)               # translational co-normal net (eq. 6)
    f = g.lelievre(n)                      # affine minimal net (eq. 5)
    g.smoothness(f)                        # planar stars, conoidal strips, C1 angle
    V, T, N = g.bilinear_mesh(f, k=4)      # the hypar patchwork as triangles

Four corners (or corner heights) are always given around the boundary,
f_00, f_M0, f_MN, f_0N (:func:`corner_points`), whatever order the paper
lists them in.  Bad input raises a :class:`GeometryError` subclass naming the
quantity and the index; a co-normal net that is not star-shaped gives a
:class:`SingularFacesWarning` from :func:`lelievre`.
"""
from .affine import (
    affine_map_to_corners,
    affine_normals,
    apply_affine,
    conormals,
    corner_points,
    fit_corners,
    gauss_image,
    patch_axes,
)
from .analysis import (
    c1_defect,
    conoidal_defect,
    panel_table,
    patch_area,
    ruling_angles,
    smoothness,
    smoothness_fields,
    star_planarity,
    twist,
    warp,
)
from .curves import ellipse_arc, hyperbola, line, parabola, polyline, subdivide_4pt
from .errors import (
    DegenerateError,
    GeometryError,
    InputTypeError,
    NonFiniteError,
    RegularityError,
    ShapeError,
    SingularFacesWarning,
)
from .lelievre import conormal_determinants, lelievre, lelievre_net, shift_origin, singular_faces
from .surface import bilinear_mesh, rulings
from .translational import enneper, enneper_surface, thomsen_type1, thomsen_type1_surface, translational_net
from .types import AffineMinimalNet, TranslationalNet

__all__ = [
    # errors and types
    "GeometryError",
    "ShapeError",
    "NonFiniteError",
    "DegenerateError",
    "RegularityError",
    "InputTypeError",
    "SingularFacesWarning",
    "TranslationalNet",
    "AffineMinimalNet",
    # Lelievre transform
    "lelievre",
    "lelievre_net",
    "conormal_determinants",
    "singular_faces",
    "shift_origin",
    # curves
    "line",
    "ellipse_arc",
    "hyperbola",
    "parabola",
    "polyline",
    "subdivide_4pt",
    # translational nets
    "translational_net",
    "thomsen_type1",
    "enneper",
    "thomsen_type1_surface",
    "enneper_surface",
    # certificates and panel measures
    "star_planarity",
    "conoidal_defect",
    "c1_defect",
    "smoothness",
    "smoothness_fields",
    "ruling_angles",
    "twist",
    "warp",
    "patch_area",
    "panel_table",
    # affine notions
    "conormals",
    "affine_normals",
    "patch_axes",
    "gauss_image",
    "fit_corners",
    "affine_map_to_corners",
    "apply_affine",
    "corner_points",
    # surface output
    "bilinear_mesh",
    "rulings",
]
from .bjorling import *  # noqa: E402,F401,F403  (sec. 3.1-3.2)
from .bjorling import __all__ as _bjorling_all  # noqa: E402
from .isotropic import *  # noqa: E402,F401,F403  (sec. 4)
from .isotropic import __all__ as _isotropic_all  # noqa: E402
from .refine import *  # noqa: E402,F401,F403  (sec. 3.4)
from .refine import __all__ as _refine_all  # noqa: E402
from .zigzag import *  # noqa: E402,F401,F403  (sec. 3.3)
from .zigzag import __all__ as _zigzag_all  # noqa: E402

__all__ += _bjorling_all + _zigzag_all + _refine_all + _isotropic_all

# design to a target (nodes.geometry.fit, which needs scipy): loaded on first use, so importing the kernel stays light
_FIT_API = {"fit_net": "fit", "prepare_target": "prepare_target", "FitTarget": "FitTarget", "FitWeights": "FitWeights",
            "FitResult": "FitResult", "hypar_start": "hypar_start", "net_deviation": "net_deviation",
            "kinked_patchwork": "kinked_patchwork"}
__all__ += list(_FIT_API)


def __getattr__(name):
    if name in _FIT_API:
        from . import fit as _fit

        return getattr(_fit, _FIT_API[name])
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
