"""Value types of the kernel: translational nets and affine minimal nets.

A net is an (M, N, 3) float64 array indexed ``[i, j]`` = f_ij; a polyline is (K, 3).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import as_polyline

__all__ = ["TranslationalNet", "AffineMinimalNet"]


@dataclass(frozen=True, eq=False)
class TranslationalNet:
    """n_ij = u_i + v_j (paper eq. 4), kept as its two generating polylines.

    Parameters
    ----------
    u : (M, 3) array
        The first generating polyline n^1_i.
    v : (N, 3) array
        The second generating polyline n^2_j.

    Examples
    --------
    >>> n = TranslationalNet([[0, 0, 1], [1, 0, 1]], [[0, 0, 0], [0, 1, 0], [0, 2, 0]])
    >>> n.shape, n.points[1, 2].tolist()
    ((2, 3), [1.0, 2.0, 1.0])
    """

    u: np.ndarray
    v: np.ndarray

    def __post_init__(self):
        u = as_polyline("translational net: u", self.u)
        v = as_polyline("translational net: v", self.v)
        u.flags.writeable = False
        v.flags.writeable = False
        object.__setattr__(self, "u", u)
        object.__setattr__(self, "v", v)

    @property
    def shape(self) -> tuple[int, int]:
        return (self.u.shape[0], self.v.shape[0])

    @property
    def points(self) -> np.ndarray:
        """The (M, N, 3) vertices n_ij = u_i + v_j (a new contiguous array)."""
        return self.u[:, None, :] + self.v[None, :, :]

    def shifted(self, vector) -> TranslationalNet:
        """n + vector (moving the origin by -vector; paper sec. 3, fig. 8)."""
        return TranslationalNet(self.u + np.asarray(vector, dtype=float), self.v)


@dataclass(frozen=True, eq=False)
class AffineMinimalNet:
    """A discrete affine minimal net f together with its co-normal net n (if known).

    ``points`` is the (M, N, 3) net f; ``conormals`` the translational net n with
    f obtained from n by the Lelievre equations (eq. 5), or None.
    """

    points: np.ndarray
    conormals: TranslationalNet | None = None

    @property
    def shape(self) -> tuple[int, int]:
        return self.points.shape[:2]
