"""The main job: plan the passes a request needs from the estimator table, run them, report
(DESIGN §1, §8).

``compute`` is what the Blender operator, the CLI and the error report call.  It renders only
what was asked and what the scene needs, and the report says what was left out and why.  The
plan comes from :data:`core.estimators.TABLE`: the image passes of every asked estimator (and of
the estimators it uses) are made in one run of the tile driver (:mod:`core.passes`), together
with the radiance; then every estimator with a ``run`` makes its image in dependency order.
Only the asked estimators' passes are returned (plus radiance and the motion passes).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from . import estimators as est
from . import crossings, heap, samples, secondary, workers
from .errors import SceneError
from .passes import MOTION_PASSES, bounce_passes, render_passes
from .report import crossing_and_pushed, pass_stats, scene_summary, sliding_contacts, what_moves
from .scene import Scene
from .parallel import worker_processes
from .settings import Settings, settings_of
from .state import SceneState, StageTimer

#: nominal thread-seconds per image sample (radiance, direct light; this machine class), used
#: only for the cost estimate a run announces before it starts
SECONDS_PER_SAMPLE = 1.0e-6
#: nominal bytes in flight per image sample of a work item (bench/bench_passes.py: 0.4 KB the
#: radiance pass, 0.75 KB interior, 1.3 KB the seed's route)
BYTES_PER_SAMPLE = 1200


@dataclass
class Result:
    passes: dict = field(default_factory=dict)     # name -> (H, W, 3) float32, top row first
    report: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)


def light_warnings(scene: Scene, names) -> list:
    """What the gradients leave out about the scene's lights (the radiance has them all)."""
    out = []
    gradient = {"PATHWARP", "INTERIOR", "TOTAL", "BOUNDARY", "WARP"} & set(names)
    if not gradient:
        return out
    hard = [l.name for l in scene.spot_lights if l.spot_blend == 0 and (l.d_spot_size != 0 or np.any(l.d_matrix != 0))]
    if hard:
        out.append(f"spot light(s) {', '.join(hard)}: blend 0 gives the cone a hard edge; its motion with p is a"
                   " boundary term in no estimator but fd")
    return out


def samples_of_passes(passes, settings: Settings) -> dict:
    """Which sample count made each pass: image samples per pixel, edge samples per pixel of edge
    length (``grad_boundary``: ``{"primary", "shadow"}``), or both for ``grad_total``."""
    edges = {"primary": settings.primary, "shadow": settings.shadow}
    out = {}
    for p in passes:
        if p == "grad_fd":
            out[p] = int(settings.spp)
        elif p == "grad_boundary":
            out[p] = dict(edges)
        elif p == "grad_total":
            out[p] = dict(image=settings.image, **edges)
        else:
            out[p] = int(settings.image)
    return out


def check_estimators(names) -> tuple:
    """The asked estimator names in table order; :class:`SceneError` for unknown ones."""
    names = [str(n).strip().upper() for n in names]
    unknown = [n for n in names if n not in est.BY_NAME]
    if unknown:
        raise SceneError(f"unknown estimator(s) {unknown}; choose from {list(est.NAMES)}")
    return tuple(n for n in est.NAMES if n in names)


def cost_estimate(scene: Scene, names, settings: Settings) -> dict:
    """What a run will cost before it starts: image samples, work items, memory (the work items in
    flight and the images) and a rough estimate of seconds (nominal rates; the report gives the
    measured ones)."""
    cam = scene.camera
    samples = (int(cam.resolution_x) + 2) * (int(cam.resolution_y) + 2) * int(settings.image)
    plan = est.closure(names)
    weight = 1.0 + sum(e.cost for e in plan if e.image_passes) + sum(e.cost for e in plan if e.run)
    threads = settings.threads or 1
    in_flight = min(samples, settings.tile_samples) * min(threads, 64)
    # what grows with the image, three channels a pass (the film holds only a few rows of its
    # accumulators, core.passes.accumulate): the float32 results, and float64 images of the
    # passes an estimator's run reads or makes (compute converts the others once they are made)
    image = {"radiance"} | {p for e in plan for p in e.image_passes}
    image |= set(MOTION_PASSES) if any(e.motion for e in plan) else set()
    wide = _read_by_runs(plan) | {e.pass_name for e in plan if e.run}
    W, H = int(cam.resolution_x), int(cam.resolution_y)
    image_bytes = W * H * 3 * (4 * len(image | wide) + 8 * len(wide))
    return {"image_samples": samples, "work_items": -(-samples // settings.tile_samples),
            "tile_samples": int(settings.tile_samples),
            "peak_bytes_estimate": int(in_flight * BYTES_PER_SAMPLE + image_bytes),
            "estimated_seconds": samples * SECONDS_PER_SAMPLE * weight * (1 + settings.max_bounces) / threads}


def _read_by_runs(plan) -> set:
    """The passes the ``run`` of an estimator of ``plan`` reads: its own image passes and the
    passes of the estimators it combines."""
    return ({p for e in plan if e.run for p in e.image_passes}
            | {est.get(u).pass_name for e in plan if e.run for u in e.uses})


def _to_float32(passes: dict, names, keep, results: dict) -> None:
    """Move ``names`` out of ``passes`` (float64, or float32 as rendered), into ``results`` as
    float32 where ``keep`` has them, one at a time: each float64 image is dropped once
    converted, so the float64 and float32 images of every pass are never all held at once (at
    1920×1080 the numpy peak of ``INTERIOR`` + ``TOTAL`` went 608 → 285–299 MiB, with the
    passes no run reads rendered as float32 and the boundary terms summed in one image,
    :func:`core.boundary.boundary_term`)."""
    for k in names:
        img = passes.pop(k)
        if k in keep:
            results[k] = img.astype(np.float32, copy=False)


def compute(scene: Scene, settings: Settings | None = None, *, estimators=("FD",), **fields) -> Result:
    """Render ``radiance`` and the requested gradient estimators of ``scene``.

    ``settings`` (or its fields as keywords: ``spp``, ``seed``, ``max_bounces``, ``threads``,
    ``image_spp``, ``primary_spp``, ``shadow_spp``, ``sample_split``, ``progress``, ``cancel`` …).
    The sample counts left unset are resolved first (:func:`core.samples.resolve`: ``spp``, or a
    pilot's choice under ``sample_split="AUTO"``); the report's ``samples`` section says which
    count each pass used.  ``progress(fraction, message)`` is called between stages and
    work items; ``cancel()`` returning True stops the job with :class:`core.errors.Cancelled`.
    """
    settings = settings_of(settings, **fields)
    names = check_estimators(estimators)
    scene.validate()
    plan = est.closure(names)
    for e in plan:
        why = e.needs(scene) if e.needs else None
        if why:
            raise SceneError(why)
    # the workers start and build the scene's state while this process builds its own (after
    # the checks: a refused run sends nothing)
    preloaded = workers.preload(scene, worker_processes(settings.threads, settings.parallel))
    items_before = workers.items_so_far()
    progress = settings.progress
    timer = StageTimer()
    warnings = list(scene.info.get("warnings", []))
    left_out = []
    if settings.max_bounces > 0 and {"PATHWARP", "INTERIOR", "TOTAL", "WARP"} & set(names):
        warnings.append("with max_bounces > 0, visibility changes between bounces are in grad_boundary for the first"
                        " bounce only (its visibility and the shadows on its vertex)"
                        + ("; the visibility of later bounces and the shadows on their vertices are in no estimator"
                           " but fd" if settings.max_bounces > 1 else ""))
    warnings += light_warnings(scene, names)
    if "FD" not in names:
        left_out.append("fd renders: FD not asked")

    moves = what_moves(scene)
    moves_anything = any(bool(v) for v in moves.values())
    image = [p for e in plan for p in e.image_passes]
    if "grad_boundary_bounce" in image and not secondary.needed_for(scene, settings):
        # no bounce and no world: the bounce boundary has nothing to do (DESIGN §8)
        image = [p for p in image if p != "grad_boundary_bounce"]
    if any(e.motion for e in plan):
        image += list(MOTION_PASSES) + list(bounce_passes(settings.max_bounces))
    if not any(e.motion for e in plan):
        left_out.append("velocity, flow and divergence passes: no PATHWARP, INTERIOR or TOTAL asked")
    weights = {"image": 1.0 + sum(e.cost for e in plan if e.image_passes)}
    weights.update({e.name: e.cost for e in plan if e.run})
    total_w = sum(weights.values())
    done = [0.0]

    def stage(name, message):
        base = done[0]
        w = weights[name] / total_w
        progress(base, message)
        done[0] += w
        return lambda k, n: progress(base + w * k / n, f"{message}: {k}/{n}")

    wall = {}
    t0 = time.perf_counter()
    step = "radiance" if not image else "image passes"
    state = SceneState(scene, timer)
    workers.adopt(state, preloaded)
    warnings += state.warnings
    if settings.sample_split == "AUTO":
        progress(0.0, "sample counts")
    t_p = time.perf_counter()
    settings, counts = samples.resolve(state, settings, names, image, moves)
    if "pilot" in counts:
        wall["pilot"] = time.perf_counter() - t_p
    cost = cost_estimate(scene, names, settings)
    on_tile = stage("image", f"{', '.join(['radiance'] + sorted(set(image)))} "
                             f"({cost['image_samples']:,} samples, about {cost['estimated_seconds']:.3g} s)")
    image_settings = settings.with_(spp=settings.image)
    keep = ["radiance"] + [p for p in image if p in MOTION_PASSES or p.startswith("velocity_path_b")]
    for e in plan:
        if e.name in names:
            keep += [e.pass_name, *e.extra_passes]
    keep = list(dict.fromkeys(keep))
    # the passes an estimator's run reads stay float64 until the end; the other results are
    # rendered as float32 (or converted before the boundary and fd terms run)
    read = _read_by_runs(plan)
    narrow = [p for p in keep if p not in read]
    if image and not moves_anything:
        left_out.append("dual (derivative) work: the parameter moves nothing, every gradient is exactly 0")
        H, W = state.camera.height, state.camera.width
        images = render_passes(state, image_settings, ("radiance",), on_tile, narrow=narrow)
        images.update({k: np.zeros((H, W, 3)) for k in image})
    else:
        if image and not moves["meshes"] and not moves["camera"]:
            left_out.append("geometric terms: no mesh and no camera moves, so ṡ, J̇ and d log|dπ/dA|"
                            " are exactly 0 and the gradient is the shading term alone")
        images = render_passes(state, image_settings, image, on_tile, narrow=narrow)
    wall[step] = time.perf_counter() - t0 - wall.get("pilot", 0.0)
    made_by = {p: [step] for p in images}

    job = est.Job(scene, state, settings, moves, images, left_out, warnings)
    del images                      # the job's passes hold them: each is dropped once converted
    results = {}
    _to_float32(job.passes, [k for k in job.passes if k not in read], keep, results)
    for e in plan:
        if e.run is None:
            continue
        on_tile = stage(e.name, e.pass_name)
        t0 = time.perf_counter()
        job.passes[e.pass_name] = e.run(job)
        wall[e.pass_name] = time.perf_counter() - t0
        made_by[e.pass_name] = sorted({s for u in e.uses for s in made_by[est.get(u).pass_name]}) + [e.pass_name]
    progress(1.0, "done")
    if {"PATHWARP", "INTERIOR"} & set(names):
        warnings.append("grad_pathwarp and grad_interior hold the interior term only: moving silhouettes"
                        " and shadow edges (the boundary term, the seed's missing velocity) are not in them")
    if settings.max_bounces > 0 and moves["meshes"] and {"PATHWARP", "INTERIOR", "TOTAL", "WARP"} & set(names):
        sliding = sliding_contacts(state)
        if sliding:
            warnings.append("with a bounce traced, the interior term is heavy-tailed near the contact of "
                            + ", ".join(f"'{a}' and '{b}'" for a, b in sliding)
                            + " (faces lying on each other, one sliding along the other): its noise there does"
                            " not fall as 1/√N; fd, or a small gap between the surfaces, avoids it")
        crossing = sorted(crossing_and_pushed(state)[0])
        if crossing:
            warnings.append("with a bounce traced, the interior term is heavy-tailed near the curve where "
                            + ", ".join(f"'{a}' and '{b}'" for a, b in crossing[:5])
                            + " pass through each other (a bounce between the two moving surfaces near it): its"
                            " noise there does not fall as 1/√N; fd, or surfaces that do not cross, avoid it")
    if "WARP" in names and moves["meshes"]:
        seg = crossings.segments_of(state)
        if seg is not None and len(seg):
            g = state.geom
            pairs = sorted({tuple(sorted((g.names[a], g.names[b]))) for a, b in zip(g.owner[seg.fa], g.owner[seg.fb])})
            warnings.append("the curve where " + ", ".join(f"'{a}' and '{b}'" for a, b in pairs[:5])
                            + " pass through each other moves: it is in grad_boundary (and grad_total), not in"
                            " grad_warp, whose area form covers mesh edges only (fd shows the gap)")
    if "WARP" in names and state.lights.sized_lights():
        warnings.append(f"lights with a size ({', '.join(state.lights.sized_lights())}): their penumbrae are not in"
                        " grad_warp (its area form covers primary silhouettes and the hard shadows of point, spot"
                        " and sun lights); within its band of a silhouette they bias it (fd shows the gap)")

    _to_float32(job.passes, list(job.passes), keep, results)
    res = Result()
    res.passes = {k: results[k] for k in keep}
    by_step = {}
    for p, steps in made_by.items():
        for s in steps:
            by_step.setdefault(s, []).append(p)
    seconds_of = {p: {"seconds": float(sum(wall[s] for s in made_by[p])), "steps": made_by[p],
                      "shared_with": sorted({q for s in made_by[p] for q in by_step[s] if q != p and q in res.passes})}
                  for p in res.passes}
    res.warnings = warnings
    res.report = {
        "settings": {"estimators": list(names), "spp": int(settings.spp), "seed": int(settings.seed),
                     "max_bounces": int(settings.max_bounces), "threads": settings.threads,
                     **workers.usage(settings.parallel, items_before),
                     "image_spp": settings.image, "primary_spp": settings.primary, "shadow_spp": settings.shadow,
                     "sample_split": settings.sample_split,
                     "tile_samples": int(settings.tile_samples),
                     "fd_step": None if scene.fd_states is None else scene.fd_states.h},
        "p0": scene.p0,
        "scene": scene_summary(scene),
        "depends_on_p": moves,
        "cost": cost,
        "seconds": {"wall": wall, "passes": seconds_of, "stages_thread_sum": dict(timer.seconds)},
        "passes": {k: pass_stats(v) for k, v in res.passes.items()},
        "warnings": warnings,
        "left_out": left_out,
        "lights": state.lights.summary(),
        "samples": dict(counts, passes=samples_of_passes(res.passes, settings)),
        **job.sections,
        "exporter": scene.info,
    }
    heap.release()                  # the memory kept for the work items goes back to the system
    return res
