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

from . import crossings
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


def intersecting_meshes(state, limit: int = 5) -> list:
    """Pairs of mesh names ``(a, b)`` whose surfaces pass through each other while they move
    relative to each other: crossing at ``p0`` (:func:`core.crossings.segments_of`), or touching
    at ``p0`` and pushed into each other.  The curve where they cross
    bounds what the camera and the lights see of both, it moves with ``p``, and no mesh edge
    lies on it (:mod:`core.crossings`).  :func:`crossing_and_pushed` tells the two apart."""
    crossing, pushed = crossing_and_pushed(state)
    return sorted(crossing | pushed)[:limit]


def grazing_crossings(state) -> set:
    """Mesh-name pairs crossing at ``p0`` at a grazing angle while they move relative to each
    other (:data:`core.crossings.GRAZING_SLANT`): a curve too close to parallel planes to be
    placed, which no term samples."""
    pc = crossings.piercings_of(state)
    if pc is None or pc.grazing is None or not len(pc.grazing):
        return set()
    g = state.geom
    return {tuple(sorted((g.names[i], g.names[j]))) for i, j in g.owner[pc.grazing]}


def crossing_and_pushed(state) -> tuple:
    """``(crossing, pushed)``: sets of mesh-name pairs whose surfaces cross at ``p0`` while they
    move relative to each other, and of those that only touch at ``p0`` and are pushed into each
    other (the crossing starts at ``p0``: its derivative there is one-sided).

    It runs in every boundary run's coverage, so only meshes whose bounding boxes overlap a
    moving mesh's box are looked at, and of those only the triangles inside a partner's box:
    surfaces that cross or touch lie in each other's boxes (800 k triangles, one moving mesh
    clear of the rest: 1.3 s → 0.06 s)."""
    near = crossings.near_moving_of(state)
    if near is None:
        return set(), set()
    eps, _, meshes = near
    g, seg = state.geom, crossings.segments_of(state, camera_only=False)
    crossing = {tuple(sorted((g.names[i], g.names[j]))) for i, j in zip(g.owner[seg.fa], g.owner[seg.fb])}
    return crossing, _touching_and_pushing(state, meshes, eps) - crossing


def sliding_contacts(state, limit: int = 5) -> list:
    """Pairs of mesh names ``(a, b)`` with faces lying on each other (coplanar, facing each
    other, their boxes in the plane overlapping) while one slides along the other: a box resting
    on a floor and moved along it.

    With a bounce traced, the interior term follows each path vertex with its own material, and
    between a vertex on the floor and one on the box the geometry factor's derivative grows as
    ``1/r`` towards the contact line (``r`` their distance): not square-integrable there, so the
    noise of ``grad_interior`` (and ``grad_total``, ``grad_pathwarp``) does not fall as 1/√N
    (measured: a room with a box sliding on its floor, one bounce, ``grad_total`` 146 % off a
    finite difference at 256 spp; 3.9 % with the box 5 cm above the floor)."""
    g = state.geom
    near = crossings.near_moving_of(state)
    if near is None:
        return []
    eps, tris, _ = near
    n = g.face_normal[tris]
    # one orientation per plane (the first non-zero component positive), its offset in eps units
    flip = np.where(n[np.arange(len(n)), np.argmax(np.abs(n) > 1e-9, axis=1)] < 0, -1.0, 1.0)
    m = n * flip[:, None]
    a = g.vertices[g.triangles[tris, 0]]
    key = np.column_stack([np.round(m * 1e4), np.round(np.einsum("ij,ij->i", m, a) / eps)]).astype(np.int64)
    _, plane = np.unique(key, axis=0, return_inverse=True)
    plane = plane.ravel()
    corners = g.vertices[g.triangles[tris]]
    lo, hi = corners.min(axis=1) - eps, corners.max(axis=1) + eps
    vel = g.velocity[g.triangles[tris]].mean(axis=1)
    owner = g.owner[tris]
    out = set()
    order = np.lexsort((owner, plane))
    starts = np.flatnonzero(np.r_[True, (plane[order][1:] != plane[order][:-1]) | (owner[order][1:] != owner[order][:-1])])
    groups = [order[s:e] for s, e in zip(starts, np.r_[starts[1:], len(order)])]
    by_plane = {}
    for gi in groups:
        by_plane.setdefault(int(plane[gi[0]]), []).append(gi)
    for members in by_plane.values():
        if len(members) < 2:
            continue
        for i, A in enumerate(members):
            for B in members[i + 1:]:
                # facing each other (a floor's top under a box's bottom), boxes overlapping
                if np.dot(n[A[0]], n[B[0]]) > 0:
                    continue
                if not np.all((lo[A].min(0) <= hi[B].max(0)) & (lo[B].min(0) <= hi[A].max(0))):
                    continue
                rel = vel[A].mean(0) - vel[B].mean(0)
                nn = m[A[0]]
                if np.linalg.norm(rel) > 0 and abs(float(rel @ nn)) <= 1e-6 * np.linalg.norm(rel):
                    out.add(tuple(sorted((g.names[owner[A[0]]], g.names[owner[B[0]]]))))
    return sorted(out)[:limit]


def _touching_and_pushing(state, meshes: np.ndarray, eps: float) -> set:
    """Pairs where a moving vertex of one of ``meshes`` (bool (M,)) lies within ``eps`` of
    another mesh's surface and moves through it (an object resting on a floor and pushed into
    it: the crossing starts at ``p0``)."""
    g = state.geom
    speed = np.linalg.norm(g.velocity, axis=1)
    idx = np.flatnonzero(speed > 0)
    if not len(idx):
        return set()
    vowner = np.full(len(g.vertices), -1, np.int64)
    vowner[g.triangles.ravel()] = np.repeat(g.owner, 3)
    idx = idx[vowner[idx] >= 0]
    idx = idx[meshes[vowner[idx]]]
    if not len(idx):
        return set()
    x, v = g.vertices[idx], g.velocity[idx] / speed[idx, None]
    hits = state.tracer.intersect(x - eps * v, v, tnear=np.zeros(len(x)), tfar=np.full(len(x), 2 * eps),
                                  which="all")
    h = np.flatnonzero(hits.hit)
    if not len(h):
        return set()
    other = g.owner[hits.prim[h]]
    n = g.face_normal[hits.prim[h]]
    vt = g.velocity[g.triangles[hits.prim[h]]].mean(axis=1)
    rel_n = np.abs(np.einsum("ij,ij->i", g.velocity[idx[h]] - vt, n))
    slant = np.abs(np.einsum("ij,ij->i", v[h], n))
    ok = (other != vowner[idx[h]]) & (slant > 1e-3) & (rel_n > 1e-9)
    return {tuple(sorted((g.names[i], g.names[j]))) for i, j in zip(vowner[idx[h]][ok], other[ok])}


def _pairs(pairs: set, limit: int = 5) -> str:
    return ", ".join(f"'{a}' and '{b}'" for a, b in sorted(pairs)[:limit])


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
    crossing, pushed = crossing_and_pushed(state)
    if crossing:
        pairs = _pairs(crossing)
        # the camera's term has only the pairs it sees both of (a mesh hidden from the camera: none)
        g, seen = state.geom, crossings.segments_of(state, camera_only=True)
        seen = {tuple(sorted((g.names[i], g.names[j]))) for i, j in zip(g.owner[seen.fa], g.owner[seen.fb])}
        if seen:
            covered.append(f"the moving curve where two surfaces pass through each other, as the camera sees it"
                           f" ({_pairs(seen)})")
        out.append(f"the shadow cast by the curve where two surfaces pass through each other, where it is a"
                   f" light's silhouette ({pairs})")
        seg, emits = crossings.segments_of(state, camera_only=False), lights.emits
        if emits is not None and (np.any(emits[seg.fa]) or np.any(emits[seg.fb])):
            covered.append(f"the direct light of an emitting surface across the curve where it passes through"
                           f" another surface ({pairs})")
        if settings.max_bounces > 0:
            covered.append(f"the curve where two surfaces pass through each other seen from the first bounce ({pairs})")
    if pushed:
        out.append(f"surfaces touching at p0 and pushed into each other, the curve where they pass through each"
                   f" other starting at p0 ({_pairs(pushed)}): one-sided there")
    grazing = grazing_crossings(state) - crossing
    if grazing:
        out.append(f"the curve where two surfaces pass through each other at a grazing angle (under 0.06°:"
                   f" {_pairs(grazing)}): not sampled")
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

