"""Mesh edges and their silhouettes as seen from a point or along a direction (DESIGN §5).

Each edge entry has its two incident faces ``f0, f1`` (``f1 = −1`` for a boundary edge of an
open mesh; a non-manifold edge is entered once per incident face, as a boundary) and the
vertex ``q`` of ``f0`` opposite the edge: projected, it lies on the occluder's side of the edge.

A silhouette from a viewpoint is a boundary edge, or an edge whose faces face the viewpoint
differently (one front-, one back-facing).  Both faces of such an edge project to the same side
of it, so ``q`` marks the occluder side whichever face it belongs to.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import vec
from .geometry import Geometry


@dataclass
class Edges:
    a: np.ndarray      # (E,) vertex indices of the edge's ends
    b: np.ndarray
    q: np.ndarray      # (E,) vertex of f0 opposite the edge (the occluder side)
    f0: np.ndarray     # (E,) incident faces; f1 = −1 for boundary edges
    f1: np.ndarray

    def __len__(self):
        return len(self.a)

    def take(self, i) -> "Edges":
        return Edges(self.a[i], self.b[i], self.q[i], self.f0[i], self.f1[i])


def mesh_edges(geom: Geometry) -> Edges:
    """Every edge of the scene's triangle soup with its incident faces (:func:`edge_table`)."""
    return edge_table(geom.triangles, len(geom.vertices))


def edge_table(triangles: np.ndarray, n_vertices: int) -> Edges:
    """Edges of triangles (T,3) over ``n_vertices`` vertices, grouped by an integer key.

    Half-edge ``h = k·T + f`` is edge ``k`` of face ``f``: ``(t[f,k], t[f,k+1])``, opposite
    corner ``t[f,k+2]``.  Its undirected key is ``min·V + max`` (int64); one sort of the keys
    groups the half-edges of each edge.  A group of two is one manifold entry whose ``f0`` (and
    ends, and ``q``) come from the lower half-edge index; every half-edge of a group of one
    (boundary) or of three and more (non-manifold) is an entry of its own with ``f1 = −1``.
    Entries are in key order (ties in half-edge order), so faces appended after the others add
    their edges after the others'.  Indices are int32 (Embree's own index type).
    """
    t = np.asarray(triangles)
    T = len(t)
    if T == 0:
        z = np.zeros(0, np.int32)
        return Edges(z, z, z, z, z)
    a = np.concatenate([t[:, 0], t[:, 1], t[:, 2]]).astype(np.int64, copy=False)
    b = np.concatenate([t[:, 1], t[:, 2], t[:, 0]]).astype(np.int64, copy=False)
    key = np.minimum(a, b)
    np.maximum(a, b, out=a)
    del b
    key *= n_vertices
    key += a
    del a
    order = np.argsort(key)                              # not stable: ties are ordered below
    key.sort()
    first = np.empty(len(key), bool)
    first[0] = True
    np.not_equal(key[1:], key[:-1], out=first[1:])
    del key
    starts = np.flatnonzero(first)
    counts = np.diff(np.append(starts, len(order)))
    many = counts > 2
    if many.any():                                       # non-manifold: half-edge order within
        cm = counts[many]
        gid = np.repeat(np.arange(len(cm)), cm)
        pos = np.arange(int(cm.sum())) + np.repeat(starts[many] - (np.cumsum(cm) - cm), cm)
        order[pos] = order[pos][np.lexsort((order[pos], gid))]
    keep = first                                         # one entry per pair, all others
    if many.any():
        keep[pos] = True
    pair_start = starts[counts == 2]
    del first, starts, counts
    P = np.flatnonzero(keep)
    del keep
    h = order[P]                                         # half-edge of each entry
    pair = np.searchsorted(P, pair_start)                # entries that are manifold pairs
    other = order[pair_start + 1]
    del P, order, pair_start
    f1 = np.full(len(h), -1, np.int32)
    f1[pair] = np.maximum(h[pair], other) % T
    h[pair] = np.minimum(h[pair], other)
    del other
    k, face = np.divmod(h, T)
    del h
    flat = t.ravel()
    corner = face * 3
    out = [flat[corner + k].astype(np.int32), flat[corner + (k + 1) % 3].astype(np.int32),
           flat[corner + (k + 2) % 3].astype(np.int32)]
    return Edges(*out, f0=face.astype(np.int32), f1=f1)


def silhouettes(geom: Geometry, edges: Edges, point=None, direction=None) -> Edges:
    """The edges that are silhouettes seen from ``point`` (or along the unit ``direction`` the
    light travels): boundary edges and front/back transitions."""
    if len(edges) == 0:
        return edges
    n = geom.face_normal
    if point is not None:
        facing = vec.dot(n, geom.vertices[geom.triangles[:, 0]]) < n @ np.asarray(point, np.float64)
    else:
        facing = n @ direction < 0
    boundary = edges.f1 < 0
    f1 = np.where(boundary, 0, edges.f1)
    sil = boundary | (facing[edges.f0] != facing[f1])
    return edges.take(np.flatnonzero(sil))
