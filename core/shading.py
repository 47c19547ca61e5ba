"""Materials at surface points: the closures of :mod:`core.bsdf` and the emitted radiance.

Material form (DESIGN §3): a surface point is a material point (triangle + barycentric labels),
so whatever the material holds at it — colours, and later textures read at the labels' UVs —
moves with the surface and needs no derivative of its own; only material parameters that
depend on ``p`` (``d_albedo``, ``d_emission``) carry tangents, along the parameter directions
``pk``.

Today a material is Lambertian ``albedo/π`` plus emitted radiance ``emission`` (DESIGN §2).
"""
from __future__ import annotations

import numpy as np

from .bsdf import Closures, Diffuse
from .dual import Dual, param
from .geometry import Geometry
from .scene import Scene


class Shading:
    """Per-material parameter tables of a scene, indexed by each triangle's material."""

    #: the closures depend on the outgoing direction (glossy lobes): the integrator builds ω_o
    uses_wo = False

    def __init__(self, scene: Scene, geom: Geometry):
        self.geom = geom
        self.albedo = np.array([m.albedo for m in scene.materials])
        self.emission = np.array([m.emission for m in scene.materials])
        self.d_albedo = np.array([m.d_albedo for m in scene.materials])
        self.d_emission = np.array([m.d_emission for m in scene.materials])

    def emitted(self, prim: np.ndarray, pk=None) -> Dual:
        """``L_e`` (M,3): the radiance the surface emits (towards every direction, both sides)."""
        m = self.geom.material[prim]
        return param(self.emission[m], self.d_emission[m], pk)

    def closures(self, prim: np.ndarray, ns: Dual, ng: Dual, wo=None, pk=None) -> Closures:
        """The BSDF at the points of triangles ``prim`` with oriented normals ``ns``, ``ng``."""
        m = self.geom.material[prim]
        return Closures(ns, ng, wo, [(Diffuse, param(self.albedo[m], self.d_albedo[m], pk))])

    def reflects(self, prim: np.ndarray) -> np.ndarray:
        """(M,) True where the material can scatter light (paths continue only there)."""
        return np.any(self.albedo[self.geom.material[prim]] > 0, axis=1)
