"""Shared fixtures.  Core tests need numpy + embreex only; add-on tests import bpy and skip
(with the reason) where it is absent."""
import os
import subprocess

import numpy as np
import pytest


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


@pytest.fixture
def read_only_dir():
    """Make a folder really unwritable: mode 0555, and as root (which ignores modes) the
    immutable flag.  Skips when neither works here."""
    done = []

    def make(path):
        os.chmod(path, 0o555)
        done.append(("chmod", path))
        if _writable(path) and hasattr(os, "geteuid") and os.geteuid() == 0:
            r = subprocess.run(["chattr", "+i", str(path)], capture_output=True)
            if r.returncode == 0:
                done.append(("chattr", path))
        if _writable(path):
            pytest.skip("cannot make a folder read-only here (root without chattr)")
    yield make
    for kind, path in reversed(done):
        if kind == "chattr":
            subprocess.run(["chattr", "-i", str(path)], capture_output=True)
        else:
            os.chmod(path, 0o755)


def _writable(path):
    try:
        p = os.path.join(path, ".probe")
        open(p, "w").close()
        os.remove(p)
        return True
    except OSError:
        return False
