"""The ``fd`` estimator (DESIGN §5): central difference of two full renders.

    dI/dp ≈ (I(p0 + h) − I(p0 − h)) / 2h

with the scene states at ``p0 ± h`` exported by Blender (the true ``H``, not linearised) and
*common random numbers*: both renders use the same image samples and light samples (same seed),
so their difference is made of the samples whose path changed, not of independent noise.
Unbiased for everything up to ``O(h²)``; its noise grows like ``1/h``.
"""
from __future__ import annotations

import numpy as np

from .render import SceneState, StageTimer
from .scene import FDStates


def fd_gradient(fd: FDStates, spp: int, seed: int = 0, threads=None, timer: StageTimer | None = None,
                cancel=None, max_bounces: int = 0) -> np.ndarray:
    """``(I₊ − I₋)/2h`` (H, W, 3) from the two states of ``fd`` with common random numbers."""
    timer = timer or StageTimer()
    plus = SceneState(fd.plus, timer).render(spp, seed, threads, cancel, max_bounces)
    minus = SceneState(fd.minus, timer).render(spp, seed, threads, cancel, max_bounces)
    return (plus - minus) / (2.0 * fd.h)
