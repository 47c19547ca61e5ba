"""The main job: plan the passes a request needs, run them, and report (DESIGN §1, §8).

``compute`` is what the Blender operator and the core CLI call.  It renders only what was asked
and what the scene needs, and the report says what was left out and why.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .boundary import primary_boundary, shadow_boundary
from .fd import fd_gradient
from .passes import MOTION_PASSES, bounce_passes, render_passes
from .render import SceneState, StageTimer
from .scene import Scene, SceneError

ESTIMATORS = ("FD", "PATHWARP", "INTERIOR", "BOUNDARY", "TOTAL")
IMPLEMENTED = ("FD", "PATHWARP", "INTERIOR", "BOUNDARY", "TOTAL")
PASS_OF = {"FD": "grad_fd", "PATHWARP": "grad_pathwarp", "INTERIOR": "grad_interior",
           "BOUNDARY": "grad_boundary", "TOTAL": "grad_total"}


@dataclass
class Result:
    passes: dict = field(default_factory=dict)     # name -> (H, W, 3) float32, top row first
    report: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)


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
        "materials": [m.name for m in scene.materials if np.any(m.d_albedo != 0) or np.any(m.d_emission != 0)],
    }


def compute(scene: Scene, *, estimators=("FD",), spp: int = 16, seed: int = 0, max_bounces: int = 0,
            threads=None, progress=None, cancel=None) -> Result:
    """Render ``radiance`` and the requested gradient estimators of ``scene``.

    ``progress(fraction, message)`` is called between stages; ``cancel()`` returning True stops
    the job with :class:`core.render.Cancelled`.
    """
    if int(spp) != spp or spp < 1:
        raise SceneError(f"spp must be a positive integer, got {spp}")
    if int(max_bounces) != max_bounces or max_bounces < 0:
        raise SceneError(f"max_bounces must be a non-negative integer, got {max_bounces}")
    unknown = [e for e in estimators if e not in ESTIMATORS]
    if unknown:
        raise SceneError(f"unknown estimator(s) {unknown}; choose from {list(ESTIMATORS)}")
    progress = progress or (lambda f, m: None)
    scene.validate()
    timer = StageTimer()
    res = Result()
    left_out = []
    warnings = list(scene.info.get("warnings", []))

    if max_bounces > 0 and {"PATHWARP", "INTERIOR"} & set(estimators):
        warnings.append("with max_bounces > 0, visibility changes between bounces are in no estimator but fd")
    if any(np.any(m.emission > 0) for m in scene.materials):
        warnings.append("emissive meshes are seen directly but do not light other surfaces yet")
    if np.any(scene.background > 0):
        warnings.append("the background is seen by camera rays but does not light surfaces")
    for e in estimators:
        if e not in IMPLEMENTED:
            left_out.append(f"estimator {e} ({PASS_OF[e]}): not implemented yet")
    if "FD" not in estimators:
        left_out.append("fd renders: FD not asked")

    moves = what_moves(scene)
    moves_anything = any(bool(v) for v in moves.values())
    wanted = set()
    if "INTERIOR" in estimators or "TOTAL" in estimators:
        wanted.add("grad_interior")
    if "PATHWARP" in estimators:
        wanted |= {"grad_pathwarp", "divergence_gv"}
    if wanted:
        wanted |= set(MOTION_PASSES) | set(bounce_passes(max_bounces))
    else:
        left_out.append("velocity, flow and divergence passes: no PATHWARP or INTERIOR asked")

    wall = {}
    t0 = time.perf_counter()
    progress(0.0, "radiance" + (" and " + ", ".join(sorted(wanted)) if wanted else ""))
    state = SceneState(scene, timer)
    warnings += state.warnings
    if wanted and not moves_anything:
        left_out.append("dual (derivative) work: the parameter moves nothing, every gradient is exactly 0")
        H, W = state.camera.height, state.camera.width
        images = {"radiance": state.render(spp, seed, threads, cancel, max_bounces)}
        images.update({k: np.zeros((H, W, 3)) for k in wanted})
    elif wanted:
        if not moves["meshes"] and not moves["camera"]:
            left_out.append("geometric terms: no mesh and no camera moves, so ṡ, J̇ and d log|dπ/dA|"
                            " are exactly 0 and the gradient is the shading term alone")
        images = render_passes(state, spp, seed, wanted, threads, cancel, max_bounces)
    else:
        images = {"radiance": state.render(spp, seed, threads, cancel, max_bounces)}
    for k, v in images.items():
        res.passes[k] = v.astype(np.float32)
    wall["radiance" if not wanted else "passes (radiance, interior, path warp, motion)"] = time.perf_counter() - t0

    if {"BOUNDARY", "TOTAL"} & set(estimators):
        progress(0.4, "boundary")
        t0 = time.perf_counter()
        res.passes["grad_boundary"] = boundary_term(state, scene, spp, seed, max_bounces, moves, left_out,
                                                    warnings, res.report).astype(np.float32)
        wall["grad_boundary"] = time.perf_counter() - t0
        if "TOTAL" in estimators:
            res.passes["grad_total"] = res.passes["grad_interior"] + res.passes["grad_boundary"]
            if "INTERIOR" not in estimators:
                del res.passes["grad_interior"]
        if "BOUNDARY" not in estimators:
            del res.passes["grad_boundary"]

    if "FD" in estimators:
        if scene.fd_states is None:
            raise SceneError("estimator FD needs the scene states at p0 ± h (Scene.fd_states);"
                             " export them with the fd step set")
        progress(0.5, "grad_fd")
        t0 = time.perf_counter()
        res.passes["grad_fd"] = fd_gradient(scene.fd_states, spp, seed, threads, timer, cancel, max_bounces).astype(np.float32)
        wall["grad_fd"] = time.perf_counter() - t0
    progress(1.0, "done")
    if {"PATHWARP", "INTERIOR"} & set(estimators):
        warnings.append("grad_pathwarp and grad_interior hold the interior term only: moving silhouettes"
                        " and shadow edges (the boundary term, the seed's missing velocity) are not in them")
    boundary_stats = res.report.pop("boundary", None)

    res.warnings = warnings
    res.report = {
        "settings": {"estimators": list(estimators), "spp": int(spp), "seed": int(seed),
                     "max_bounces": int(max_bounces), "threads": threads,
                     "fd_step": None if scene.fd_states is None else scene.fd_states.h},
        "p0": scene.p0,
        "scene": scene_summary(scene),
        "depends_on_p": moves,
        "seconds": {"wall": wall, "stages_thread_sum": dict(timer.seconds)},
        "passes": {k: pass_stats(v) for k, v in res.passes.items()},
        "warnings": warnings,
        "left_out": left_out,
        "boundary": boundary_stats,
        "exporter": scene.info,
    }
    return res


def boundary_term(state, scene, spp, seed, max_bounces, moves, left_out, warnings, report) -> np.ndarray:
    """``grad_boundary``: primary silhouettes + shadow edges, each only when something can move
    relative to something (DESIGN §8); says what it does not cover."""
    H, W = state.camera.height, state.camera.width
    img = np.zeros((H, W, 3))
    stats = {}
    geometry_moves = bool(moves["meshes"]) or moves["camera"]
    if geometry_moves:
        img += primary_boundary(state, spp, seed, max_bounces, stats)
    else:
        left_out.append("primary silhouettes: no mesh and no camera moves")
    lights_move = any(np.any(l.d_position != 0) for l in scene.point_lights) or \
        any(np.any(l.d_direction != 0) for l in scene.sun_lights)
    if not (scene.point_lights or scene.sun_lights):
        left_out.append("shadow edges: no point or sun light casts shadows")
    elif not (moves["meshes"] or lights_move):
        left_out.append("shadow edges: no mesh and no light moves")
    else:
        img += shadow_boundary(state, spp, seed, stats)
    if max_bounces > 0:
        warnings.append("grad_boundary covers primary silhouettes and shadow edges seen directly;"
                        " visibility changes between bounces (max_bounces > 0) are not in it (fd shows the gap)")
    if scene.info.get("area_lights"):
        warnings.append(f"lights with a size ({', '.join(scene.info['area_lights'])}) are rendered as points:"
                        " their penumbrae are not in grad_boundary")
    report["boundary"] = stats
    return img


def pass_stats(img: np.ndarray) -> dict:
    return {"min": float(img.min()), "max": float(img.max()),
            "rms": float(np.sqrt(np.mean(np.square(img, dtype=np.float64))))}
