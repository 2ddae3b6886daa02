"""bilinear_mesh against the closed forms it evaluates, operation for operation: bit-identical output."""
import numpy as np
import pytest

from nodes.geometry import bilinear_mesh
from nodes.geometry._vec import cross


def _lerp_grid(c0, c1, k, axis_len):
    """Index arithmetic of the global grid: point g = j k + b of patch j (b = k only at the end, taken as c1)."""
    g = np.arange(axis_len)
    j = np.minimum(g // k, c0.shape[1] - 1)
    b = g - j * k
    t = (b / k)[None, :, None]
    out = c0[:, j] + t * (c1[:, j] - c0[:, j])
    out[:, b == k] = c1[:, j[b == k]]
    return out


def reference_mesh(f, k):
    M, N = f.shape[:2]
    R, C = (M - 1) * k + 1, (N - 1) * k + 1
    E = _lerp_grid(f[:, :-1], f[:, 1:], k, C)  # along every net row
    V = np.swapaxes(_lerp_grid(np.swapaxes(E[:-1], 0, 1), np.swapaxes(E[1:], 0, 1), k, R), 0, 1)
    f00, f10, f11, f01 = f[:-1, :-1], f[1:, :-1], f[1:, 1:], f[:-1, 1:]
    P, Q, Rr, S = f10 - f00, f11 - f01, f01 - f00, f11 - f10
    E0 = _lerp_grid(cross(P, Rr), cross(Q, Rr), k, C)  # the sides s = 0 / s = 1 of every patch row
    E1 = _lerp_grid(cross(P, S), cross(Q, S), k, C)
    g = np.swapaxes(_lerp_grid(np.swapaxes(E0, 0, 1), np.swapaxes(E1, 0, 1), k, R), 0, 1)
    l2 = g[..., 0] * g[..., 0] + g[..., 1] * g[..., 1] + g[..., 2] * g[..., 2]
    Nn = g * (1.0 / np.sqrt(l2))[..., None]
    return V.reshape(-1, 3), Nn.reshape(-1, 3)


@pytest.mark.parametrize("M, N, k", [(2, 2, 1), (3, 5, 4), (7, 4, 8), (12, 9, 3), (6, 6, 5)])
def test_bilinear_mesh_is_its_closed_form_bit_for_bit(M, N, k):
    f = np.random.default_rng(M * 100 + N * 10 + k).normal(size=(M, N, 3)) * [3.0, 2.0, 1.0]
    V, T, Nn = bilinear_mesh(f, k)
    Vr, Nr = reference_mesh(f, k)
    assert np.array_equal(V, Vr) and np.array_equal(Nn, Nr)
    assert np.array_equal(V.reshape((M - 1) * k + 1, -1, 3)[::k, ::k], f)  # net vertices are grid points exactly
    assert not T.flags.writeable


def test_reference_notices_a_perturbed_sample():
    f = np.random.default_rng(3).normal(size=(4, 4, 3))
    V = bilinear_mesh(f, 4)[0]
    Vr = reference_mesh(f, 4)[0]
    assert np.array_equal(V, Vr)
    V = V.copy()
    V[17, 1] = np.nextafter(V[17, 1], np.inf)  # one ulp off
    assert not np.array_equal(V, Vr)
