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
    """Every edge of the triangle soup with its incident faces (vectorised)."""
    t = geom.triangles
    T = len(t)
    if T == 0:
        z = np.zeros(0, np.int64)
        return Edges(z, z, z, z, z)
    ends = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    opp = np.concatenate([t[:, 2], t[:, 0], t[:, 1]])
    face = np.tile(np.arange(T), 3)
    key = np.sort(ends, axis=1)
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    order = np.argsort(inv, kind="stable")
    start = np.cumsum(counts) - counts
    manifold = counts == 2
    i0 = order[start[manifold]]
    i1 = order[start[manifold] + 1]
    # boundary and non-manifold edges: one entry per incident face
    lone = np.flatnonzero(~manifold[inv])
    return Edges(a=np.concatenate([ends[i0, 0], ends[lone, 0]]),
                 b=np.concatenate([ends[i0, 1], ends[lone, 1]]),
                 q=np.concatenate([opp[i0], opp[lone]]),
                 f0=np.concatenate([face[i0], face[lone]]),
                 f1=np.concatenate([face[i1], np.full(len(lone), -1)]))


def silhouettes(geom: Geometry, edges: Edges, point=None, direction=None) -> Edges:
    """The edges that are silhouettes seen from ``point`` (or along the unit ``direction`` the
    light travels): boundary edges and front/back transitions."""
    if len(edges) == 0:
        return edges
    n = geom.face_normal
    if point is not None:
        x0 = geom.vertices[geom.triangles[:, 0]]
        facing = np.sum(n * (x0 - point), axis=1) < 0
    else:
        facing = n @ direction < 0
    boundary = edges.f1 < 0
    f1 = np.where(boundary, 0, edges.f1)
    sil = boundary | (facing[edges.f0] != facing[f1])
    return edges.take(np.flatnonzero(sil))
