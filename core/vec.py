"""Row-vector helpers for (…, 3) arrays.  A reduction over the short last axis is written by
components: numpy's ``np.sum(a * b, axis=-1)`` and even ``np.einsum`` loop over it once per
output, several times slower than three elementwise operations on every hot path here.

No product of per-sample (or per-edge, per-triangle) arrays is written with ``@``: numpy hands
it to BLAS, which from a few thousand rows on runs it on BLAS's own threads (OpenBLAS: a
matrix-vector product from ~3 000 rows of 3, a (N,3)@(3,3) from ~29 000), and those threads
then spin for a while and take the cores from the thread pool (:mod:`core.parallel`).  Measured
(issue 13): the boundary term on 2 threads ran 1.0–1.3× its 1-thread speed with ``@``,
1.6–1.7× without.  :func:`dot` against one vector and :func:`apply` (``@`` in small calls) are the
replacements."""
import numpy as np


def dot(a, b):
    """``⟨a, b⟩`` over the last axis (broadcasting), by components for a last axis of at most 4:
    ``a₀b₀ + a₁b₁ + a₂b₂`` in three multiplies and two in-place adds is 2.5× faster than
    ``einsum`` on (16 k, 3) rows (45 against 114 µs), which loops over the short axis per output.
    The same arithmetic at every batch size (no ``einsum`` for small ones): a row's product never
    depends on the rows beside it, so terms evaluated at every point equal those gathered."""
    a, b = np.asarray(a), np.asarray(b)
    n = a.shape[-1]
    if n > 4 or n != b.shape[-1]:
        return np.einsum("...i,...i->...", a, b)
    out = a[..., 0] * b[..., 0]
    for i in range(1, n):
        out += a[..., i] * b[..., i]
    return out


#: output values per BLAS call in :func:`apply`: far below where OpenBLAS starts its own threads
BLAS_CALL = 1 << 16


def apply(a, M):
    """``a @ M`` for rows ``a`` (…, 3) and a matrix ``M`` (3, k): the same products, bit for bit,
    as one ``@``, cut into calls of at most :data:`BLAS_CALL` output values so that BLAS stays
    on the calling thread (see the module docstring)."""
    M = np.asarray(M, dtype=np.float64)
    flat = np.ascontiguousarray(a, dtype=np.float64).reshape(-1, a.shape[-1])
    out = np.empty((len(flat), M.shape[1]))
    rows = max(1, BLAS_CALL // M.shape[1])
    for c in range(0, len(flat), rows):
        np.matmul(flat[c:c + rows], M, out=out[c:c + rows])
    return out.reshape(a.shape[:-1] + M.shape[1:])


def dot_each(d, a):
    """``⟨d_k, a⟩`` (K, M) for tangents ``d`` (K, M, 3) against rows ``a`` (M, 3), by components:
    about 1.8× faster than ``einsum`` with the tangent axis in front."""
    out = d[..., 0] * a[:, 0]
    out += d[..., 1] * a[:, 1]
    out += d[..., 2] * a[:, 2]
    return out


def norm(a):
    return np.sqrt(dot(a, a))


def cross(a, b):
    """``a × b`` over the last axis (broadcasting), by components: about 3× faster than
    ``np.cross``, which moves axes and makes several temporaries."""
    out = np.empty(np.broadcast(a, b).shape)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    o = out[..., 0]
    np.multiply(a1, b2, out=o)
    o -= a2 * b1
    o = out[..., 1]
    np.multiply(a2, b0, out=o)
    o -= a0 * b2
    o = out[..., 2]
    np.multiply(a0, b1, out=o)
    o -= a1 * b0
    return out


def rows(a, idx):
    """The rows ``idx`` of ``a`` (an array, by ``np.take``, or anything indexable such as a
    dual), ``a`` itself for ``idx`` None (every row, no copy) and None for ``a`` None."""
    if idx is None or a is None:
        return a
    return np.take(a, idx, axis=0) if type(a) is np.ndarray else a[idx]


def scale(a, s, out=None):
    """``a * s[..., None]`` for vectors ``a`` (…,n), n ≤ 4, and scalars ``s`` (…), by components
    (numpy's broadcast of a trailing axis of 1 costs 2–3× these n multiplies)."""
    n = a.shape[-1]
    out = np.empty(np.broadcast_shapes(a.shape, np.shape(s) + (n,))) if out is None else out
    for c in range(n):
        np.multiply(a[..., c], s, out=out[..., c])
    return out


def max_abs(a):
    """``max_i |a_i|`` over a last axis of length 3, by components (a reduction over a short
    last axis costs numpy several times more than two elementwise maxima)."""
    m = np.abs(a[..., 0])
    np.maximum(m, np.abs(a[..., 1]), out=m)
    np.maximum(m, np.abs(a[..., 2]), out=m)
    return m


def any_positive(a):
    """``any(a_i > 0)`` over the last axis, by components when it is short (see :func:`max_abs`)."""
    if a.shape[-1] > 3:
        return np.any(a > 0, axis=-1)
    out = a[..., 0] > 0
    for i in range(1, a.shape[-1]):
        out |= a[..., i] > 0
    return out


def any_nonzero(a):
    """``any(a_i != 0)`` over the last axis, by components when it is short."""
    if a.shape[-1] > 3:
        return np.any(a != 0, axis=-1)
    out = a[..., 0] != 0
    for i in range(1, a.shape[-1]):
        out |= a[..., i] != 0
    return out
