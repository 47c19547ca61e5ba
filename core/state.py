"""Everything built once per scene state, and the stage timer every pass reports into.

A :class:`SceneState` is the scene at one parameter value made ready to trace: the concatenated
triangles (:class:`core.geometry.Geometry`), the BVH (:class:`core.tracer.Tracer`), the camera
(:class:`core.camera.PinholeCamera`), the lights (:class:`core.lights.LightSet`) and the materials
(:class:`core.shading.Shading`); the mesh edges for the boundary term are built on first use only
(DESIGN §8).  The fd estimator builds one per state at ``p0 ± h``.
"""
from __future__ import annotations

import functools
import threading
import time
from collections import defaultdict

from .camera import PinholeCamera
from .geometry import Geometry
from .lights import LightSet
from .scene import Scene
from .shading import Shading
from .tracer import Tracer


class StageTimer:
    """Seconds per named stage, summed over threads (thread-safe)."""

    def __init__(self):
        self.seconds = defaultdict(float)
        self._lock = threading.Lock()

    def add(self, name: str, t0: float) -> float:
        """Add the seconds since ``t0`` to ``name``; returns now (the next stage's ``t0``)."""
        t1 = time.perf_counter()
        with self._lock:
            self.seconds[name] += t1 - t0
        return t1


class SceneState:
    """Geometry, BVH, camera, lights and materials of one scene state."""

    def __init__(self, scene: Scene, timer: StageTimer | None = None):
        scene.validate()
        self.timer = timer or StageTimer()
        t0 = time.perf_counter()
        self.scene = scene
        self.geom = Geometry(scene)
        self.tracer = Tracer(self.geom)
        self.camera = PinholeCamera(scene.camera)
        self.shading = Shading(scene, self.geom)
        self.lights = LightSet(scene, self.tracer, self.geom, self.shading)
        #: tables a term builds on first use and keeps for this state (the shadow-edge pilots,
        #: :func:`core.boundary._shadow_pilot`; the warp's candidates, :func:`core.warp.edges_of`):
        #: the sample-count pilot's renders and the run's share them
        self.tables = {}
        self.timer.add("build_bvh", t0)

    @functools.cached_property
    def edges(self):
        """Mesh edges with their faces (built on first use: only the boundary term needs them)."""
        from .edges import mesh_edges
        return mesh_edges(self.geom)

    @property
    def warnings(self):
        return self.geom.warnings + self.shading.warnings
