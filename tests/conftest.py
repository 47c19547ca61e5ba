"""Shared fixtures.  Core tests need numpy + embreex only; add-on tests import bpy and skip
(with the reason) where it is absent."""
import numpy as np
import pytest


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
