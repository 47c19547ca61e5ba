"""The table of ``dI/dp`` estimators (DESIGN §5): one row per estimator, read by the pipeline
(what to plan and run), the error report (what to measure), the CLI and Blender's UI (names,
labels, descriptions).

An estimator either is a pass of the image driver (:mod:`core.passes`: its terms are made from
the same image samples as the radiance) or has a ``run(job)`` that makes its image from the
scene state and the passes made before it (``uses`` names the estimators it combines).  Adding
an estimator is one module with its maths and one row here.

==========  ===============  ==================================================================
name        pass             unbiased for
==========  ===============  ==================================================================
FD          grad_fd          everything, up to O(h²) and 1/h noise
PATHWARP    grad_pathwarp    interior only (the seed's estimator; biased at moving boundaries)
INTERIOR    grad_interior    interior only
BOUNDARY    grad_boundary    primary silhouettes, shadow edges and penumbrae of every light with
                             or without a size (not the world) on camera-seen receivers, and the
                             visibility of the first bounce (the world's shadows with it)
TOTAL       grad_total       interior + whatever BOUNDARY covers
WARP        grad_warp        interior + primary silhouettes + hard shadow edges, as an area integral
                             with a constructed warp (no edge sampling)
==========  ===============  ==================================================================
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from .scene import Scene
from .settings import Settings
from .state import SceneState


@dataclass
class Job:
    """What an estimator's ``run`` sees: the scene and its state at ``p0``, the settings, the
    passes made so far (float64), what depends on ``p``, and the report's lists to add to."""

    scene: Scene
    state: SceneState
    settings: Settings
    moves: dict
    passes: dict = field(default_factory=dict)
    left_out: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    sections: dict = field(default_factory=dict)     # report sections by name (e.g. "boundary")


@dataclass(frozen=True)
class Estimator:
    name: str
    pass_name: str
    label: str
    description: str
    unbiased_for: str
    image_passes: tuple = ()            # passes of the image driver it is made of
    extra_passes: tuple = ()            # more outputs of those passes (e.g. the seed's ∇·(g v))
    motion: bool = False                # comes with the velocity / flow / divergence passes
    uses: tuple = ()                    # estimators whose passes it combines
    run: Optional[Callable[[Job], np.ndarray]] = None
    needs: Optional[Callable[[Scene], Optional[str]]] = None   # → why it cannot run, or None
    cost: float = 1.0                   # relative seconds per spp (error-report progress)
    shown: int = 0                      # which pass Blender shows after a run: the highest asked


def _run_fd(job: Job) -> np.ndarray:
    from .fd import fd_gradient
    return fd_gradient(job.scene.fd_states, job.settings, job.state.timer)


def _needs_fd(scene: Scene):
    if scene.fd_states is None:
        return ("estimator FD needs the scene states at p0 ± h (Scene.fd_states);"
                " export them with the fd step set")
    return None


def _run_boundary(job: Job) -> np.ndarray:
    from .boundary import boundary_term
    return boundary_term(job)


def _run_total(job: Job) -> np.ndarray:
    return job.passes["grad_interior"] + job.passes["grad_boundary"]


TABLE = (
    Estimator("FD", "grad_fd", "FD",
              "Central difference of two full renders at p0 ± fd_step (common random numbers)",
              "everything, up to O(h²) and 1/h noise", run=_run_fd, needs=_needs_fd, cost=2.0, shown=1),
    Estimator("PATHWARP", "grad_pathwarp", "Path Warp",
              "The seed paper's estimator: ∂g/∂p + ∇·(g v) (interior only)",
              "interior only (biased at moving silhouettes and shadow edges)",
              image_passes=("grad_pathwarp", "divergence_gv"), extra_passes=("divergence_gv",),
              motion=True, cost=3.0, shown=3),
    Estimator("INTERIOR", "grad_interior", "Interior", "Interior term of the material-form derivative",
              "interior only", image_passes=("grad_interior",), motion=True, cost=1.5, shown=4),
    Estimator("BOUNDARY", "grad_boundary", "Boundary", "Moving visibility boundaries by edge sampling",
              "primary silhouettes, shadow edges and penumbrae of every light but the world on camera-seen"
              " receivers, the visibility of the first bounce (and the world's shadows)",
              image_passes=("grad_boundary_bounce",), run=_run_boundary, cost=1.5, shown=2),
    Estimator("TOTAL", "grad_total", "Total", "Interior + boundary",
              "interior + whatever BOUNDARY covers", uses=("INTERIOR", "BOUNDARY"), run=_run_total,
              cost=3.0, shown=5),
    Estimator("WARP", "grad_warp", "Warp",
              "Interior + the boundary term as an area integral ∫∇·(g V) of a constructed warp V "
              "(continuous, the boundary's relative velocity on every silhouette and hard shadow edge; "
              "no edge sampling)",
              "interior + primary silhouettes + hard shadow edges of point, spot and sun lights",
              image_passes=("grad_warp", "warp_field"), extra_passes=("warp_field",), motion=True,
              cost=2.0, shown=0),
)
BY_NAME = {e.name: e for e in TABLE}
NAMES = tuple(e.name for e in TABLE)
PASS_OF = {e.name: e.pass_name for e in TABLE}


def get(name: str) -> Estimator:
    return BY_NAME[name]


def closure(names) -> list:
    """The estimators ``names`` need, dependencies first, in table order within each level."""
    out = []

    def add(n):
        e = BY_NAME[n]
        for u in e.uses:
            add(u)
        if e not in out:
            out.append(e)
    for n in [e.name for e in TABLE if e.name in set(names)]:
        add(n)
    return out
