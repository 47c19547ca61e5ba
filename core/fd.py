"""The ``fd`` estimator (DESIGN §5): central difference of two full renders.

    dI/dp ≈ (I(p0 + h) − I(p0 − h)) / 2h

with the scene states at ``p0 ± h`` exported by Blender (the true ``H``, not linearised) and
*common random numbers*: both renders use the same image samples and light samples (same seed,
same work items, :mod:`core.streams`), so their difference is made of the samples whose path
changed, not of independent noise.  Unbiased for everything up to ``O(h²)``; its noise grows
like ``1/h``.
"""
from __future__ import annotations

import numpy as np

from . import workers
from .parallel import worker_processes
from .passes import render_passes
from .scene import FDStates
from .settings import settings_of
from .state import SceneState, StageTimer


def fd_gradient(fd: FDStates, settings=None, timer: StageTimer | None = None, **fields) -> np.ndarray:
    """``(I₊ − I₋)/2h`` (H, W, 3) from the two states of ``fd`` with common random numbers."""
    settings = settings_of(settings, **fields)
    timer = timer or StageTimer()
    # the workers build both states while this process builds its own (core.workers.preload)
    processes = worker_processes(settings.threads, settings.parallel)
    keys = [workers.preload(sc, processes) for sc in (fd.plus, fd.minus)]
    images = []
    for sc, key in zip((fd.plus, fd.minus), keys):
        state = SceneState(sc, timer)
        workers.adopt(state, key)
        images.append(render_passes(state, settings, ("radiance",))["radiance"])
    plus, minus = images
    return (plus - minus) / (2.0 * fd.h)
