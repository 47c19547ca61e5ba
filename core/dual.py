"""Forward-mode dual numbers over numpy arrays, with several tangent directions at once.

A :class:`Dual` is a value array ``v`` (shape ``S``) and tangents ``d`` (shape ``(K,) + S``):
``d[k]`` is the derivative of ``v`` along the k-th direction.  Shading is written once on duals
(DESIGN §3) and yields, in one pass, the value and e.g. ``d/dp`` following the material, the
Eulerian ``∂/∂p`` and the directional derivatives along a face frame (``∂/∂t1``, ``∂/∂t2``).

``d = None`` means "no tangents" (a constant): operations then cost what plain numpy costs, so
the plain radiance pass runs the same code.  Broadcasting follows numpy on the value shapes.
"""
from __future__ import annotations

import numpy as np

from . import vec

_F64 = np.dtype(np.float64)


def _arr(x):
    """``x`` as a float64 array, without a copy or a call when it is one already (hot path)."""
    if type(x) is np.ndarray and x.dtype is _F64:
        return x
    return np.asarray(x, dtype=np.float64)


def _val(x):
    if isinstance(x, Dual):
        return x.v
    if type(x) is float or type(x) is int:
        return float(x)            # a Python scalar broadcasts at no cost
    return _arr(x)


def _tan(x, ndim):
    """Tangents of ``x`` with axes inserted so they broadcast against values of rank ``ndim``."""
    if not isinstance(x, Dual) or x.d is None:
        return None
    d = x.d
    extra = ndim - (d.ndim - 1)
    if extra > 0:
        d = d.reshape(d.shape[:1] + (1,) * extra + d.shape[1:])
    return d


def _add(a, b):
    if a is None:
        return b
    if b is None:
        return a
    return a + b


def _add_new(a, b):
    """``a + b`` where ``a`` and ``b`` are temporaries of the caller: summed into whichever already
    has the broadcast shape (one allocation fewer)."""
    if a is None:
        return b
    if b is None:
        return a
    shape = np.broadcast(a, b).shape
    if a.shape == shape:
        a += b
        return a
    if b.shape == shape:
        b += a
        return b
    return a + b


def _sub_new(a, b):
    """``a − b`` for temporaries ``a``, ``b`` (see :func:`_add_new`)."""
    if b is None:
        return a
    if a is None:
        return np.negative(b, out=b)
    shape = np.broadcast(a, b).shape
    if a.shape == shape:
        a -= b
        return a
    if b.shape == shape:
        return np.subtract(a, b, out=b)
    return a - b


def _mul(a, b):
    """``a * b`` (numpy broadcasting); a trailing axis of 1 against one of 2–4 (a scalar field
    times a vector field: ``x.col() * y``, the commonest product here) by :func:`core.vec.scale`."""
    if type(a) is np.ndarray and type(b) is np.ndarray and a.ndim and b.ndim:
        na, nb = a.shape[-1], b.shape[-1]
        if na != nb and (na == 1 or nb == 1):
            if na == 1:
                a, b, na = b, a, nb
            if na <= 4:
                return vec.scale(a, b[..., 0])
    return a * b


def _rows(idx):
    """An integer row index for ``np.take`` (3× faster than fancy indexing of rows), or None when
    ``idx`` is not a plain index array."""
    if type(idx) is np.ndarray and idx.ndim == 1:
        if idx.dtype.kind in "iu":
            return idx
        if idx.dtype == bool:
            return np.flatnonzero(idx)
    return None


class Dual:
    __slots__ = ("v", "d")
    __array_priority__ = 1000          # so ndarray (op) Dual defers to Dual

    def __init__(self, v, d=None):
        self.v = _arr(v)
        self.d = None if d is None else _arr(d)

    @property
    def shape(self):
        return self.v.shape

    @property
    def ndim(self):
        return self.v.ndim

    def __len__(self):
        return len(self.v)

    def tangent(self, k=0):
        """``d[k]``, zeros when there are no tangents."""
        return np.zeros_like(self.v) if self.d is None else self.d[k]

    # ---------------------------------------------------------------- arithmetic
    def __add__(self, o):
        v = self.v + _val(o)
        return Dual(v, _add(_tan(self, v.ndim), _tan(o, v.ndim)))

    __radd__ = __add__

    def __neg__(self):
        return Dual(-self.v, None if self.d is None else -self.d)

    def __sub__(self, o):
        v = self.v - _val(o)
        da, db = _tan(self, v.ndim), _tan(o, v.ndim)
        if db is None:
            return Dual(v, da)
        return Dual(v, -db if da is None else da - db)

    def __rsub__(self, o):
        v = _val(o) - self.v
        da, db = _tan(o, v.ndim), _tan(self, v.ndim)
        if db is None:
            return Dual(v, da)
        return Dual(v, -db if da is None else da - db)

    def __mul__(self, o):
        ov = _val(o)
        v = _mul(self.v, ov)
        da, db = _tan(self, v.ndim), _tan(o, v.ndim)
        return Dual(v, _add_new(None if da is None else _mul(da, ov), None if db is None else _mul(db, self.v)))

    __rmul__ = __mul__

    def __truediv__(self, o):
        ov = _val(o)
        inv = 1.0 / ov
        v = _mul(self.v, inv)
        da, db = _tan(self, v.ndim), _tan(o, v.ndim)
        if da is None and db is None:
            return Dual(v)
        q = None if db is None else _mul(db, _mul(v, inv))
        return Dual(v, _sub_new(None if da is None else _mul(da, inv), q))

    def __rtruediv__(self, o):
        inv = 1.0 / self.v
        v = _mul(_val(o), inv)
        da, db = _tan(o, v.ndim), _tan(self, v.ndim)
        if da is None and db is None:
            return Dual(v)
        q = None if db is None else _mul(db, _mul(v, inv))
        return Dual(v, _sub_new(None if da is None else _mul(da, inv), q))

    def __getitem__(self, idx):
        rows = _rows(idx)
        if rows is not None:
            if _is_identity(rows, len(self.v)):
                return self                       # every row in order (nothing mutates a Dual)
            return Dual(np.take(self.v, rows, axis=0), None if self.d is None else np.take(self.d, rows, axis=1))
        if self.d is None:
            return Dual(self.v[idx])
        idx = idx if isinstance(idx, tuple) else (idx,)
        return Dual(self.v[idx], self.d[(slice(None),) + idx])

    def __repr__(self):
        return f"Dual(v={self.v!r}, d={self.d!r})"

    # ---------------------------------------------------------------- vector helpers
    def col(self):
        """``x[..., None]``: a scalar field as a column, to scale vectors."""
        return Dual(self.v[..., None], None if self.d is None else self.d[..., None])

    def sum(self, axis=-1):
        ax = axis if axis < 0 else axis + 1
        return Dual(self.v.sum(axis), None if self.d is None else self.d.sum(ax))

    def scatter(self, idx: np.ndarray, n: int) -> "Dual":
        """Rows of ``self`` (S, …) summed into ``n`` rows at ``idx`` (repeated rows add up)."""
        if _is_identity(idx, n) and len(self.v) == n:
            return self
        if _distinct_increasing(idx):
            v = np.zeros((n,) + self.v.shape[1:])
            v[idx] = self.v
            if self.d is None:
                return Dual(v)
            d = np.zeros(self.d.shape[:1] + v.shape)
            d[:, idx] = self.d
            return Dual(v, d)
        return Dual(scatter_rows(self.v, idx, n),
                    None if self.d is None else np.stack([scatter_rows(dk, idx, n) for dk in self.d]))


def _is_identity(idx, n) -> bool:
    """``idx`` is ``arange(n)``."""
    return (len(idx) == n and (n == 0 or (idx[0] == 0 and idx[-1] == n - 1))
            and _distinct_increasing(idx))


def _distinct_increasing(idx) -> bool:
    idx = np.asarray(idx)
    return idx.ndim == 1 and (len(idx) < 2 or bool(np.all(idx[1:] > idx[:-1])))


def scatter_rows(a: np.ndarray, idx: np.ndarray, n: int) -> np.ndarray:
    """``out[idx[s]] += a[s]`` into zeros of ``n`` rows (bincount per column: faster than add.at)."""
    a = np.asarray(a, dtype=np.float64)
    if a.shape[0] == n and len(idx) == n and np.array_equal(idx, np.arange(n)):
        return a.copy()
    flat = a.reshape(len(a), -1)
    out = np.empty((n, flat.shape[1]))
    for c in range(flat.shape[1]):
        out[:, c] = np.bincount(idx, weights=flat[:, c], minlength=n)
    return out.reshape((n,) + a.shape[1:])


PARAMETER_KINDS = ("material", "eulerian")


def parameter_mask(kinds) -> np.ndarray:
    """1 for the tangent directions along which ``p`` changes, 0 for spatial ones (see
    :mod:`core.surface` for the kinds)."""
    return np.array([1.0 if k in PARAMETER_KINDS else 0.0 for k in kinds])


def param(value, derivative, pk) -> "Dual":
    """A scene quantity that depends on ``p`` only: tangent ``pk[k] · derivative``; a constant
    (no tangents, so nothing downstream multiplies zeros) where the derivative is zero."""
    value = np.asarray(value, dtype=np.float64)
    if pk is None:
        return Dual(value)
    derivative = np.asarray(derivative, dtype=np.float64)
    if not derivative.any():
        return Dual(value)
    return Dual(value, np.multiply.outer(pk, derivative))


def lift(x) -> Dual:
    return x if isinstance(x, Dual) else Dual(x)


def dot(a, b) -> Dual:
    """``⟨a, b⟩`` over the last axis, tangent ``⟨ȧ, b⟩ + ⟨a, ḃ⟩`` (by components: :func:`vec.dot`)."""
    a, b = lift(a), lift(b)
    v = vec.dot(a.v, b.v)
    d = None
    if a.d is not None:
        d = vec.dot(a.d, b.v)
    if b.d is not None:
        d = _add_new(d, vec.dot(a.v, b.d))
    if d is not None and d.shape[1:] != v.shape:
        d = np.broadcast_to(d, d.shape[:1] + v.shape)
    return Dual(v, d)


cross3 = vec.cross


def cross(a, b) -> Dual:
    a, b = lift(a), lift(b)
    v = cross3(a.v, b.v)
    da, db = _tan(a, v.ndim), _tan(b, v.ndim)
    return Dual(v, _add_new(None if da is None else cross3(da, b.v), None if db is None else cross3(a.v, db)))


def sqrt(a) -> Dual:
    a = lift(a)
    v = np.sqrt(a.v)
    return Dual(v, None if a.d is None else a.d * (0.5 / np.where(v > 0, v, np.inf)))


def norm(a) -> Dual:
    return sqrt(dot(a, a))


def normalize(a) -> Dual:
    """``a / |a|`` over the last axis; tangent ``(I − u uᵀ) ȧ / |a|`` (one projection instead
    of the general quotient)."""
    a = lift(a)
    inv = 1.0 / np.sqrt(vec.dot(a.v, a.v))[..., None]
    u = a.v * inv
    if a.d is None:
        return Dual(u)
    d = a.d - vec.dot(a.d, u)[..., None] * u
    d *= inv
    return Dual(u, d)


def direction(a, b=None) -> tuple:
    """``(w/|w|, 1/|w|²)`` of ``w = a − b`` (``a`` alone when ``b`` is None) over the last axis:
    the unit direction and inverse square distance of a separation, with
    ``u̇ = (ẇ − ⟨ẇ,u⟩u)/r`` and ``(r⁻²)˙ = −2⟨ẇ,u⟩/r³`` (one projection and one reciprocal
    instead of two general quotients: every light term and bounce has one)."""
    a = lift(a)
    sign = 1.0
    if b is None:
        wv, wd = a.v, a.d
    else:
        b = lift(b)
        wv = a.v - b.v
        ndim = wv.ndim
        da, db = _tan(a, ndim), _tan(b, ndim)
        if da is None and db is not None:
            wd, sign = db, -1.0                 # ẇ = −ḃ: the projection of ḃ, negated once at the end
        else:
            wd = da if db is None else da - db
    inv_r = 1.0 / np.sqrt(vec.dot(wv, wv))
    u = vec.scale(wv, inv_r)
    inv_r2 = inv_r * inv_r
    if wd is None:
        return Dual(u), Dual(inv_r2)
    wu = vec.dot(wd, u)
    du = vec.scale(u, wu)
    np.subtract(wd, du, out=du)
    vec.scale(du, sign * inv_r, out=du)
    wu *= (-2.0 * sign) * inv_r2 * inv_r
    return Dual(u, du), Dual(inv_r2, wu)


def absolute(a) -> Dual:
    a = lift(a)
    s = np.sign(a.v)
    return Dual(np.abs(a.v), None if a.d is None else a.d * s)


def where(mask, a, b) -> Dual:
    """``mask ? a : b`` elementwise (the derivative of the chosen branch)."""
    a, b = lift(a), lift(b)
    v = np.where(mask, a.v, b.v)
    da, db = _tan(a, v.ndim), _tan(b, v.ndim)
    if da is None and db is None:
        return Dual(v)
    K = (da if da is not None else db).shape[0]
    zero = np.zeros((K,) + (1,) * v.ndim)
    return Dual(v, np.broadcast_to(np.where(mask, zero if da is None else da, zero if db is None else db),
                                   (K,) + v.shape))


def positive_part(a) -> Dual:
    """``max(0, a)``; its derivative is taken as 0 where ``a ≤ 0`` (the tangents masked by a
    product, not a select: the mask is along the value axes only)."""
    a = lift(a)
    m = a.v > 0
    return Dual(np.where(m, a.v, 0.0), None if a.d is None else a.d * m)


def matvec_rows(X, M) -> Dual:
    """Row vectors ``X`` (N,3) times matrix ``M`` (3,3): ``X @ M``, either may be dual."""
    X, M = lift(X), lift(M)
    v = vec.apply(X.v, M.v)
    d = None
    if X.d is not None:
        d = vec.apply(X.d, M.v)
    if M.d is not None:
        dm = np.einsum("nj,kji->kni", X.v, M.d)
        d = dm if d is None else d + dm
    return Dual(v, d)


# ---------------------------------------------------------------- elementwise functions
def chain(a, value, slope) -> Dual:
    """The dual of ``f(a)`` from its value ``f(a.v)`` and slope ``f'(a.v)`` (chain rule)."""
    a = lift(a)
    value = np.asarray(value, dtype=np.float64)
    return Dual(value, None if a.d is None else a.d * slope)


def exp(a) -> Dual:
    a = lift(a)
    e = np.exp(a.v)
    return chain(a, e, e)


def log(a) -> Dual:
    """``ln a`` for ``a > 0``."""
    a = lift(a)
    return chain(a, np.log(a.v), 1.0 / a.v)


def arccos(a) -> Dual:
    """``acos a`` on [-1, 1] (clipped); the slope is taken as 0 at the ends."""
    a = lift(a)
    c = np.clip(a.v, -1.0, 1.0)
    s = np.sqrt(np.maximum(1.0 - c * c, 0.0))
    return chain(a, np.arccos(c), np.where(s > 0, -1.0 / np.where(s > 0, s, 1.0), 0.0))


def power(a, p: float) -> Dual:
    """``a**p`` for a constant exponent ``p`` and ``a ≥ 0`` (slope 0 where ``a = 0``)."""
    a = lift(a)
    v = np.power(a.v, p)
    return chain(a, v, np.where(a.v > 0, p * v / np.where(a.v > 0, a.v, 1.0), 0.0))


def maximum(a, b) -> Dual:
    """``max(a, b)``, the derivative of the larger (``a`` on ties)."""
    a, b = lift(a), lift(b)
    return where(a.v >= b.v, a, b)


def minimum(a, b) -> Dual:
    a, b = lift(a), lift(b)
    return where(a.v <= b.v, a, b)


def clip(a, lo, hi) -> Dual:
    """``a`` clamped to ``[lo, hi]`` (constants); zero slope where clamped."""
    return minimum(maximum(a, lo), hi)
