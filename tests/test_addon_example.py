"""``examples/default_scene.py`` runs headless through the bpy module and writes its outputs."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("bpy", reason="the example needs Blender's bpy module")

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_default_scene_example_writes_outputs(tmp_path):
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, os.path.join(REPO, "examples", "default_scene.py"),
                        "--out", str(out), "--spp", "4"], cwd=tmp_path, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    for f in ("radiance.exr", "grad_fd.exr", "grad_warp.exr", "warp_field.exr", "radiance.png", "grad_fd.png", "report.json"):
        assert (out / f).exists(), f
    rep = json.loads((out / "report.json").read_text())
    assert rep["settings"]["estimators"] == ["FD", "PATHWARP", "INTERIOR", "BOUNDARY", "TOTAL", "WARP"]
    assert rep["scene"]["moving_meshes"] == ["Cube"]
    assert rep["blender"]["seconds"]["export"] > 0
    from core import imageio
    g = imageio.read_exr(out / "grad_fd.exr")
    assert g.shape == (120, 160, 3) and np.all(np.isfinite(g))
    assert np.abs(g).max() > 0.01          # the moving cube changes the image
