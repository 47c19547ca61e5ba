"""What a job's report says about the scene and its images, and the one JSON encoder.

The report (``Result.report``, written as ``report.json`` and shown in Blender's panels) is plain
JSON: :func:`json_default` turns numpy values into Python ones and :func:`clean` turns NaN/Inf
into ``null`` (strict JSON).  Per-pass timings are structured (``report["seconds"]["passes"]``:
``{pass: {"seconds": s, "shared_with": [...]}}``), never inferred from free-text keys.
"""
from __future__ import annotations

import json
import math

import numpy as np

from .scene import Scene


def json_default(o):
    """``json.dumps`` fallback: numpy scalars and arrays as Python values, anything else as text."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def clean(o):
    """NaN/Inf → None, recursively (strict JSON)."""
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, dict):
        return {k: clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [clean(v) for v in o]
    if isinstance(o, np.ndarray):
        return clean(o.tolist())
    if isinstance(o, np.generic):
        return clean(o.item())
    return o


def dumps(o, **kw) -> str:
    """Strict JSON text of ``o`` (numpy values converted, NaN/Inf as null)."""
    return json.dumps(clean(o), default=json_default, allow_nan=False, **kw)


def scene_summary(scene: Scene) -> dict:
    cam = scene.camera
    return {
        "resolution": [int(cam.resolution_x), int(cam.resolution_y)],
        "meshes": len(scene.meshes),
        "triangles": int(sum(len(m.triangles) for m in scene.meshes)),
        "moving_meshes": [m.name for m in scene.meshes if m.moves],
        "camera_moves": cam.moves,
        "point_lights": len(scene.point_lights),
        "sun_lights": len(scene.sun_lights),
        "emissive_materials": [m.name for m in scene.materials if np.any(m.emission > 0)],
        "extent": scene.extent,
    }


def what_moves(scene: Scene) -> dict:
    """Which parts of the scene depend on ``p`` (DESIGN §8: plan the passes from this)."""
    cam = scene.camera
    return {
        "meshes": [m.name for m in scene.meshes if m.moves],
        "camera": cam.moves,
        "lights": [l.name for l in scene.point_lights
                   if np.any(l.d_position != 0) or l.d_power != 0 or np.any(l.d_color != 0)]
                  + [l.name for l in scene.sun_lights
                     if np.any(l.d_direction != 0) or l.d_strength != 0 or np.any(l.d_color != 0)],
        "materials": [m.name for m in scene.materials if m.moves],
    }


def pass_stats(img: np.ndarray) -> dict:
    return {"min": float(img.min()), "max": float(img.max()),
            "rms": float(np.sqrt(np.mean(np.square(img, dtype=np.float64))))}
