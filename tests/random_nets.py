"""Random translational co-normal nets for the property tests (Björling, zigzag, C¹)."""
from __future__ import annotations

import numpy as np

from nodes.geometry.types import TranslationalNet


def random_conormals(p, q, r, t, shift, N: int) -> TranslationalNet:
    """The translational net of the polylines u_i, v_j on N samples of s in [-0.3, 0.3].

    u(s) = (s, p s², s² - 1/4 + q s³) + shift / 10 and v(s) = (r s, s, s² + t s³): the
    coefficients (drawn in about [-0.5, 0.5]) bend two parabolas, out of their planes.
    """
    s = np.linspace(-0.3, 0.3, N)
    u = np.stack([s, p * s**2, s**2 - 0.25 + q * s**3], 1) + 0.1 * np.array(shift)
    v = np.stack([r * s, s, s**2 + t * s**3], 1)
    return TranslationalNet(u, v)
