"""Row-vector helpers for (…, 3) arrays.  ``np.einsum`` reduces the short last axis several
times faster than ``np.sum(a * b, axis=-1)``, which matters on every hot path here."""
import numpy as np


def dot(a, b):
    """``⟨a, b⟩`` over the last axis (broadcasting)."""
    return np.einsum("...i,...i->...", a, b)


def norm(a):
    return np.sqrt(dot(a, a))
