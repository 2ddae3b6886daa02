"""bilinear_mesh against the closed forms it evaluates, operation for operation (bit-identical output),
and its normals against the analytic normal x_s x x_t of each patch, computed independently."""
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
    N00, N10, N01, N11 = cross(P, Rr), cross(P, S), cross(Q, Rr), cross(Q, S)
    E0 = _lerp_grid(N00, N01, k, C)  # the side s = 0 of every patch row
    D = _lerp_grid(N10 - N00, N11 - N01, k, C)  # the derivative in s there, linear along the row too
    r = np.arange(R)
    i = np.minimum(r // k, M - 2)  # the patch row of grid row r (the last row: s = 1 of the last patch row)
    g = E0[i] + ((r - i * k) / k)[:, None, None] * D[i]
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


def analytic_normals(f, k):
    """x_s x x_t / |x_s x x_t| of the patch holding each grid point (the larger index at borders), point by point."""
    M, N = f.shape[:2]
    R, C = (M - 1) * k + 1, (N - 1) * k + 1
    out = np.empty((R, C, 3))
    for r in range(R):
        i = min(r // k, M - 2)
        s = (r - i * k) / k
        for c in range(C):
            j = min(c // k, N - 2)
            t = (c - j * k) / k
            x00, x10, x01, x11 = f[i, j], f[i + 1, j], f[i, j + 1], f[i + 1, j + 1]
            xs = (1 - t) * (x10 - x00) + t * (x11 - x01)
            xt = (1 - s) * (x01 - x00) + s * (x11 - x10)
            n = np.cross(xs, xt)
            out[r, c] = n / np.linalg.norm(n)
    return out.reshape(-1, 3)


@pytest.mark.parametrize("M, N, k", [(3, 4, 5), (6, 5, 3)])
def test_bilinear_mesh_normals_are_the_analytic_normals(M, N, k):
    i, j = np.meshgrid(np.linspace(0, 2, M), np.linspace(-1, 1.5, N), indexing="ij")
    f = np.stack([i, j, 0.4 * i * i - 0.3 * j * j + 0.2 * i * j], -1)
    f += np.random.default_rng(M * N + k).normal(scale=0.05, size=f.shape)
    Nn = bilinear_mesh(f, k)[2]
    assert np.abs(Nn - analytic_normals(f, k)).max() <= 1e-12
    bent = f.copy()
    bent[1, 1, 2] += 1e-9  # a corner moved by 1e-9 turns the normals of its four patches by about that much
    assert np.abs(bilinear_mesh(bent, k)[2] - analytic_normals(f, k)).max() > 1e-11


@pytest.mark.parametrize("k", [3, 8])
def test_bilinear_mesh_in_many_chunks_is_its_closed_form_bit_for_bit(monkeypatch, k):
    """Chunks of one patch row (both ways along the rows: k strided passes below k = 8, repeated rows from 8 on)."""
    from nodes.geometry import _vec

    monkeypatch.setattr(_vec, "CHUNK_ELEMENTS", 128)
    f = np.random.default_rng(k).normal(size=(9, 7, 3))
    V, _, Nn = bilinear_mesh(f, k)
    Vr, Nr = reference_mesh(f, k)
    assert np.array_equal(V, Vr) and np.array_equal(Nn, Nr)


def _saddle(M, N):
    i, j = np.meshgrid(np.arange(M, dtype=float), np.arange(N, dtype=float), indexing="ij")
    return np.stack([i, j, 0.1 * i * j], axis=-1)


@pytest.mark.parametrize("where, label, index", [
    ((2, 1, 1, 1), r"f\[i\+1,j\] - f\[i,j\]", (1, 1)),  # an inner edge along i (a patch's P)
    ((3, 5, 2, 5), r"f\[i\+1,j\] - f\[i,j\]", (2, 5)),  # along i in the last column (only a Q of the last patches)
    ((1, 3, 1, 2), r"f\[i,j\+1\] - f\[i,j\]", (1, 2)),  # an inner edge along j (a patch's Rr)
    ((4, 4, 4, 3), r"f\[i,j\+1\] - f\[i,j\]", (4, 3)),  # along j in the last row (only an S of the last patches)
])
def test_bilinear_mesh_names_every_zero_length_edge(where, label, index):
    """The zero-length edge check runs on the patch edges the normals are made of: every edge of the net is among
    them, the last column's and the last row's included; the message is that of the other kernels."""
    from nodes.geometry.errors import DegenerateError

    f = _saddle(5, 6)
    a, b, c, d = where
    f[a, b] = f[c, d]
    with pytest.raises(DegenerateError, match=label + rf" at index \(i, j\) = \({index[0]}, {index[1]}\)"):
        bilinear_mesh(f, 3)
    g = _saddle(5, 6)
    g[a, b] = g[c, d] + 1e-9 * (np.asarray(g[a, b]) - g[c, d])  # negative control: short, but not zero
    assert np.isfinite(bilinear_mesh(g, 3)[2]).all()


def test_bilinear_mesh_checks_before_sampling_and_names_a_nan():
    from nodes.geometry.errors import NonFiniteError

    calls = []

    def check():
        calls.append(1)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        bilinear_mesh(_saddle(4, 4), 2, check=check)
    assert calls == [1]
    f = _saddle(4, 4)
    f[3, 2, 0] = np.nan
    with pytest.raises(NonFiniteError, match=r"net.*\(3, 2, 0\)"):
        bilinear_mesh(f, 2)
