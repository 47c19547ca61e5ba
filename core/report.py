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
        "spot_lights": len(scene.spot_lights),
        "area_lights": len(scene.area_lights),
        "sun_lights": len(scene.sun_lights),
        "emissive_materials": [m.name for m in scene.materials if np.any(m.emission > 0)],
        "world": ("environment image" if scene.environment is not None else
                  "constant" if np.any(scene.background != 0) else "black"),
        "extent": scene.extent,
    }


def light_moves(light) -> bool:
    """Some quantity of ``light`` depends on ``p`` (any of its ``d_*`` fields is non-zero)."""
    return any(np.any(np.asarray(v) != 0) for k, v in vars(light).items() if k.startswith("d_"))


def what_moves(scene: Scene) -> dict:
    """Which parts of the scene depend on ``p`` (DESIGN §8: plan the passes from this)."""
    cam = scene.camera
    world = bool(np.any(scene.d_background != 0)) or (scene.environment is not None
                                                       and scene.environment.d_strength != 0)
    return {
        "meshes": [m.name for m in scene.meshes if m.moves],
        "camera": cam.moves,
        "lights": [l.name for l in scene.lights if light_moves(l)] + (["World"] if world else []),
        "materials": [m.name for m in scene.materials if m.moves],
    }


def pass_stats(img: np.ndarray) -> dict:
    return {"min": float(img.min()), "max": float(img.max()),
            "rms": float(np.sqrt(np.mean(np.square(img, dtype=np.float64))))}


def boundary_coverage(state, settings) -> dict:
    """What ``grad_boundary`` holds for this scene and settings, what it leaves out, and its
    approximations (issue 12; the report's ``boundary.coverage``)."""
    lights = state.lights
    covered = ["primary silhouettes (camera vertex)"]
    out, approx = [], []
    named = [f.names[k] for f in lights.families if f is not lights.world for k in range(len(f)) if f.shadow[k]]
    if named:
        covered.append("shadow edges and penumbrae on camera-seen receivers of " + ", ".join(named))
    if settings.max_bounces > 0:
        covered.append("the visibility of the first bounce at camera hits")
    if len(lights.world):
        covered.append("the world light's shadows on camera-seen receivers (with the first bounce's visibility)")
    if settings.max_bounces > 0 and named:
        covered.append("shadow edges and penumbrae on the first bounce vertex (seen through one bounce)")
    if settings.max_bounces > 1:
        out.append("the visibility of bounces after the first, and shadows on later bounce vertices")
    no_shadow = [f.names[k] for f in lights.families if f is not lights.world for k in range(len(f)) if not f.shadow[k]]
    if no_shadow:
        out.append(f"lights that cast no shadow ({', '.join(no_shadow)}): nothing to cover")
    out += ["the moving curve where a clipping plane cuts a moving surface",
            "the cone edge of a spot light of blend 0", "the shadow-edge shift of the terminator offset"]
    sph = [f for f in lights.families if f.kind == "sphere"]
    if sph and np.any(sph[0].soft):
        approx.append("the penumbra of a soft-falloff point or spot light is cast from the disk facing the edge"
                      " point rather than each receiver point: exact as radius/distance → 0 (measured 3 % of"
                      " the gradient at radius/distance 0.15)")
    if settings.max_bounces > 0 and named:
        approx.append("a shadow edge on a bounce vertex is connected to one camera-seen point per sample"
                      " (uniform over the image): unbiased, noisier than a shadow seen directly")
    if settings.max_bounces > 0 or len(lights.world):
        approx.append("the first bounce's visibility is sampled by one edge point per camera hit with a"
                      " length-based edge choice: unbiased, but noisy where many edges are silhouettes")
    return {"covered": covered, "not_covered": out, "approximations": approx}

