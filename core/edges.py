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

#: pack ``(key, half-edge)`` into one int64 for a plain sort when it needs fewer bits than this
PACK_BITS = 63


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
    corner ``t[f,k+2]``.  Its undirected key is ``min·V + max``; one sort of the half-edges by
    ``(key, h)`` (of ``key·3T + h`` packed in an int64 when it fits, else a stable argsort)
    groups the half-edges of each edge in half-edge order.  A group of two is one manifold entry
    whose ends, ``q`` and ``f0`` come from its lower half-edge; every half-edge of a group of one
    (boundary) or of three and more (non-manifold) is an entry of its own with ``f1 = −1``.
    Entries are in key order, so faces appended after the others (another mesh) add their edges
    after the others'.  Indices are int32 (Embree's own index type).
    """
    t = np.asarray(triangles)
    T = len(t)
    if T == 0:
        z = np.zeros(0, np.int32)
        return Edges(z, z, z, z, z)
    n = 3 * T
    t32 = t.astype(np.int32, copy=False)
    a = np.concatenate([t32[:, 0], t32[:, 1], t32[:, 2]])          # half-edge h -> its ends, q
    b = np.concatenate([t32[:, 1], t32[:, 2], t32[:, 0]])
    key = np.minimum(a, b).astype(np.int64)
    key *= n_vertices
    key += np.maximum(a, b)
    if np.log2(max(n_vertices, 2)) * 2 + np.log2(n) < PACK_BITS:
        key *= n
        key += np.arange(n)
        key.sort()
        half = key % n
        key //= n
    else:
        half = np.argsort(key, kind="stable")
        key = key[half]
    # group structure over sorted positions: a group starts where the key changes
    first = np.ones(n + 2, bool)
    np.not_equal(key[1:], key[:-1], out=first[1:n])
    del key
    pair = first[:n] & ~first[1:n + 1] & first[2:n + 2]
    second = np.zeros(n, bool)
    second[1:] = pair[:-1]
    P = np.flatnonzero(~second)                 # pairs once (their lower half-edge), all others
    del first, second
    h = half[P]
    is_pair = pair[P]
    f1 = np.full(len(P), -1, np.int32)
    f1[is_pair] = half[P[is_pair] + 1] % T
    del half, pair, P
    q = np.concatenate([t32[:, 2], t32[:, 0], t32[:, 1]])
    return Edges(a=a[h], b=b[h], q=q[h], f0=(h % T).astype(np.int32), f1=f1)


def silhouettes(geom: Geometry, edges: Edges, point=None, direction=None) -> Edges:
    """The edges that are silhouettes seen from ``point`` (or along the unit ``direction`` the
    light travels): boundary edges and front/back transitions."""
    if len(edges) == 0:
        return edges
    n = geom.face_normal
    if point is not None:
        facing = vec.dot(n, geom.vertices[geom.triangles[:, 0]]) < vec.dot(n, np.asarray(point, np.float64))
    else:
        facing = vec.dot(n, np.asarray(direction, np.float64)) < 0
    boundary = edges.f1 < 0
    f1 = np.where(boundary, 0, edges.f1)
    sil = boundary | (facing[edges.f0] != facing[f1])
    return edges.take(np.flatnonzero(sil))
