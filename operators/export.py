"""Exporter: the Blender scene as it is *now* → plain numpy arrays → ``core.scene.Scene``.

DESIGN §2 (conventions), §8 (leave out what is not needed), §9 (data flows one way).

:func:`gather` reads one evaluation of the depsgraph into a :class:`RawState` (numpy only, no bpy
references kept), :func:`build_scene` turns a raw state (plus optional derivatives) into a core
:class:`Scene`.  What Blender has and the core does not model is *not* silently dropped: every
approximation adds a warning (once per material / light / object, see :class:`ExportLog`) and
every object left out is recorded with the reason, for the report.

* Geometry: what the *render* depsgraph evaluates (:mod:`.render_depsgraph`: render visibility,
  render subdivision levels, render-only modifiers; modifiers, shape keys, armatures, geometry
  nodes, instances), triangulated through ``loop_triangles``, world space, with corner normals
  and smooth flags for shading.  Every evaluated object is exported exactly once, by Cycles'
  rule: an object instance is geometry when its data is a ``Mesh`` (curve, text, surface and
  metaball objects are listed once as themselves, which is skipped, and once as the mesh
  instance of their evaluated geometry, which is exported); instances of other objects
  (collections, geometry nodes, particles) are exported each with its own key.  Objects the
  render does not see (``hide_render``, collections disabled or excluded) are listed as left
  out (§8); curves (hair), point clouds, volumes and grease pencil are left out with a warning.
* Corner normals follow the world matrix by its cofactor ``det(A) A⁻ᵀ``, so a mirrored
  (negative-scale) object's normals follow its mirrored winding, as the face normals do.
* Render flags: ``visible_camera`` and ``visible_shadow`` (an instance's ANDed with its
  parent's, as Cycles does; an indirect-only collection hides from the camera) and
  ``shadow_terminator_geometry_offset`` go to the core Mesh; holdout, shadow catcher,
  ``visible_diffuse`` off and a shading terminator offset are warned about by object name.
* Rigid objects (a plain mesh without modifiers, shape keys, deforming parent or animated mesh
  data) keep their object-space vertices; their per-vertex motion then comes from
  ``d(matrix_world)/dp`` alone (§8: no mesh evaluation per step).
* Materials: the node tree's BSDF nodes, image textures and emission (:mod:`.materials`);
  textured meshes also export their per-corner UVs; no material or an empty slot → Blender's
  default surface (a Principled BSDF at its defaults, as Cycles renders it).
* Lights and the world: every Blender light type, the world's Background colour × strength or
  an Environment Texture, in Cycles' units (:mod:`operators.lights`).
* Camera: the scene camera, perspective only (anything else is an :class:`ExportError`), with
  its ``clip_start``/``clip_end``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core import scene as cs
from . import constant_nodes, lights
from . import materials as mx

DEFAULT_MATERIAL = "PathWarp default grey"
DEFAULT_ALBEDO = (0.8, 0.8, 0.8)
MESHLIKE = {"MESH", "CURVE", "SURFACE", "FONT", "META"}


class ExportError(ValueError):
    """The scene cannot be exported; the message names the object or setting."""


class ExportLog:
    """Warnings (deduplicated, in order) and what was left out, for the report."""

    def __init__(self):
        self.warnings: list[str] = []
        self.left_out: list[dict] = []
        self._seen: set = set()

    def warn(self, msg: str, key=None):
        key = msg if key is None else key
        if key not in self._seen:
            self._seen.add(key)
            self.warnings.append(msg)

    def leave_out(self, name: str, kind: str, reason: str):
        item = {"name": name, "kind": kind, "reason": reason}
        if item not in self.left_out:
            self.left_out.append(item)


@dataclass
class RawMesh:
    key: str                 # stable identity across evaluations
    name: str
    matrix: np.ndarray       # (4,4) world matrix
    local: np.ndarray        # (V,3) object-space vertices (float64 of Blender's float32)
    triangles: np.ndarray    # (T,3) int32
    materials: list          # (T,) global material names, as list of str per slot
    slot_index: np.ndarray   # (T,) index into ``materials``
    corner_normals: np.ndarray  # (T,3,3) object space
    smooth: np.ndarray       # (T,) bool
    rigid: bool
    flags: dict = field(default_factory=dict)   # core Mesh render fields (visibility, terminator)
    uv: np.ndarray = None    # (T,3,2) render-active UV map per corner (textured meshes only)

    def world(self) -> np.ndarray:
        return self.local @ self.matrix[:3, :3].T + self.matrix[:3, 3]

    def world_normals(self) -> np.ndarray:
        """Unit world corner normals (T,3,3): ``cof(A) n`` normalised, ``cof(A) = det(A) A⁻ᵀ``
        (no inverse needed; a mirror flips them with the winding)."""
        return _unit_rows(self.corner_normals @ _cofactor(self.matrix[:3, :3]).T)

    def d_world_normals(self, dM: np.ndarray) -> np.ndarray:
        """``d/dp`` of :meth:`world_normals` when only the matrix moves (rigid: DESIGN §8)."""
        A, dA = self.matrix[:3, :3], dM[:3, :3]
        m = self.corner_normals @ _cofactor(A).T
        dm = self.corner_normals @ _d_cofactor(A, dA).T
        ln = np.linalg.norm(m, axis=-1, keepdims=True)
        n = m / np.where(ln > 0, ln, 1.0)
        return np.where(ln > 0, (dm - n * np.sum(n * dm, axis=-1, keepdims=True)) / np.where(ln > 0, ln, 1.0), 0.0)


@dataclass
class RawState:
    """One evaluation of the scene, plain numpy."""

    p: float
    camera: dict
    meshes: dict = field(default_factory=dict)       # key -> RawMesh
    materials: dict = field(default_factory=dict)    # name -> {"albedo", "emission", "bsdfs"} (.materials)
    images: dict = field(default_factory=dict)       # image name -> {"pixels", "srgb"} (.materials)
    points: dict = field(default_factory=dict)       # name -> {"position", "power", "color", "radius", …}
    suns: dict = field(default_factory=dict)         # name -> {"direction", "strength", "color", "angle", …}
    background: np.ndarray = field(default_factory=lambda: np.zeros(3))
    spots: dict = field(default_factory=dict)        # name -> point fields + "matrix", "spot_size", "spot_blend"
    areas: dict = field(default_factory=dict)        # name -> {"matrix", "shape", "size", "size_y", "spread", …}
    environment: dict = None                         # {"name", "image", "strength"} or None (.lights)
    film_exposure: float = 1.0                       # Cycles' Film > Exposure, in every emitter above
    background_camera: bool = True                   # the world's Ray Visibility > Camera (.lights)

    # -------- the quantities that may depend on p, flattened (for velocities / checks)
    def quantities(self, with_vertices=True) -> dict:
        """``{name: float64 array}`` of everything that can move with ``p``."""
        c = self.camera
        q = {"camera/matrix": c["matrix"], "camera/lens": np.array([c["lens"]])}
        if "sensor_width" in c:
            # the sensor the fit uses (the core's pixel size is sensor / (lens · viewfac), so its
            # rate enters as a rate of the lens), the shift and the pixel aspect (warned: held
            # constant)
            q["camera/sensor"] = np.array([_fit_sensor(c)])
            q["camera/fixed"] = np.array([c["shift_x"], c["shift_y"], c["pixel_aspect_x"],
                                          c["pixel_aspect_y"]])
        for k, m in self.meshes.items():
            q[f"mesh/{k}/matrix"] = m.matrix
            if with_vertices and not m.rigid:
                q[f"mesh/{k}/world"] = m.world()
                if m.smooth.any():     # ∂n/∂p of the shading normals (issue 9)
                    q[f"mesh/{k}/normals"] = m.world_normals()
        for n, d in self.materials.items():
            q.update(mx.material_quantities(n, d))
        q.update(lights.quantities(self))
        return q


# ---------------------------------------------------------------------------------- helpers
def _fit_sensor(c: dict) -> float:
    """The sensor size Blender's view plane uses (``core.camera``): the height for an explicit
    VERTICAL fit, else the width."""
    return float(c["sensor_height"] if c["sensor_fit"] == "VERTICAL" else c["sensor_width"])


#: the camera's shift (whose rate moves the principal point) and pixel aspect (which the core
#: holds constant), in ``camera/fixed`` order
CAMERA_FIXED = ("shift_x", "shift_y", "pixel_aspect_x", "pixel_aspect_y")


def _rgb(v) -> np.ndarray:
    return np.array(tuple(v)[:3], dtype=np.float64)


def _normalized_rotation(M: np.ndarray) -> np.ndarray:
    """World matrix without scale (columns of the 3x3 normalised): cameras and suns ignore it."""
    M = np.array(M, dtype=np.float64)
    n = np.linalg.norm(M[:3, :3], axis=0)
    if np.any(n < 1e-300):
        return M
    M[:3, :3] /= n
    return M


def _matrix(m) -> np.ndarray:
    return np.array(m, dtype=np.float64).reshape(4, 4)


def _cofactor(A: np.ndarray) -> np.ndarray:
    """``det(A) A⁻ᵀ`` as the columns ``(a2×a3, a3×a1, a1×a2)``: maps normals the way ``A`` maps
    oriented surfaces (defined for singular ``A`` too)."""
    a1, a2, a3 = A[:, 0], A[:, 1], A[:, 2]
    return np.column_stack([np.cross(a2, a3), np.cross(a3, a1), np.cross(a1, a2)])


def _d_cofactor(A: np.ndarray, dA: np.ndarray) -> np.ndarray:
    a1, a2, a3 = A[:, 0], A[:, 1], A[:, 2]
    d1, d2, d3 = dA[:, 0], dA[:, 1], dA[:, 2]
    return np.column_stack([np.cross(d2, a3) + np.cross(a2, d3), np.cross(d3, a1) + np.cross(a3, d1),
                            np.cross(d1, a2) + np.cross(a1, d2)])


def _unit_rows(v: np.ndarray) -> np.ndarray:
    ln = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(ln > 0, v / np.where(ln > 0, ln, 1.0), 0.0)


def is_rigid(obj) -> bool:
    """True when the object's evaluated mesh is its mesh data unchanged (only matrix_world moves).

    Conservative: any modifier, shape keys, a deforming parent (armature/lattice parenting),
    animated mesh data or a non-mesh type counts as deforming (DESIGN §8).
    """
    if obj.type != "MESH":
        return False
    if len(obj.modifiers) or obj.data is None:
        return False
    if obj.data.shape_keys is not None:
        return False
    if obj.parent is not None and obj.parent_type in {"ARMATURE", "LATTICE"}:
        return False
    if obj.data.animation_data is not None:
        return False
    return True


# ---------------------------------------------------------------------------------- materials
def _socket(node, *names):
    for n in names:
        s = node.inputs.get(n)
        if s is not None:
            return s
    return None


def _input_value(node, names, log: ExportLog, mat_name: str, what: str, default):
    s = _socket(node, *names) if isinstance(names, tuple) else _socket(node, names)
    if s is None:
        return default
    if s.is_linked:
        try:
            return constant_nodes.fold_input(s)  # a constant sub-tree, folded as Cycles does
        except constant_nodes.NotConstant as e:
            log.warn(f"material '{mat_name}': {what} of node '{node.name}' is linked to '{e.node.name}' "
                     f"({e.node.bl_idname}), which is not a constant; its unlinked value is used",
                     key=("linked", mat_name, what))
    v = s.default_value
    try:
        return np.array(tuple(v)[:3], dtype=np.float64)
    except TypeError:
        return float(v)


# ---------------------------------------------------------------------------------- meshes
def _mesh_arrays(me):
    """Vertices, loop triangles, corner normals and smooth flags via ``foreach_get`` (vectorised)."""
    nv = len(me.vertices)
    co = np.empty(nv * 3, dtype=np.float32)
    me.vertices.foreach_get("co", co)
    lt = me.loop_triangles
    nt = len(lt)
    tri = np.empty(nt * 3, dtype=np.int32)
    lt.foreach_get("vertices", tri)
    loops = np.empty(nt * 3, dtype=np.int32)
    lt.foreach_get("loops", loops)
    mat = np.empty(nt, dtype=np.int32)
    lt.foreach_get("material_index", mat)
    smooth = np.empty(nt, dtype=bool)
    lt.foreach_get("use_smooth", smooth)
    cn = np.empty(len(me.loops) * 3, dtype=np.float32)
    me.corner_normals.foreach_get("vector", cn)
    cn = cn.reshape(-1, 3)[loops].reshape(nt, 3, 3)
    tri = tri.reshape(nt, 3)
    if me.normals_domain == "FACE" and smooth.any():
        # Blender's corner normals of a face-domain mesh are its face normals, also on faces
        # marked smooth whose every edge is sharp; Cycles shades such faces by the vertex
        # normals (measured: a smooth cube with every edge sharp renders as the smooth cube)
        vn = np.empty(nv * 3, dtype=np.float32)
        me.vertex_normals.foreach_get("vector", vn)
        cn[smooth] = vn.reshape(nv, 3)[tri[smooth]]
    if me.has_custom_normals and not smooth.all():
        # Cycles shades a face marked flat by its corner normals too when custom split normals
        # give it some (Blender puts them on its corners): such a face is smooth for the core.
        # A flat face without custom normals keeps its face normal (Blender's corners equal it)
        v = co.reshape(nv, 3).astype(np.float64)[tri]
        fn = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
        fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
        off = np.abs(cn.astype(np.float64) - fn[:, None, :]).max(axis=(1, 2)) > 1e-5
        smooth |= off
    return (co.reshape(nv, 3).astype(np.float64), tri, mat, smooth,
            cn.astype(np.float64))


def _instance_key(inst) -> tuple[str, str]:
    """``(key, name)``: the key is stable across evaluations (persistent id); the name is what
    messages show — an object's own evaluated geometry (a curve's mesh) is named as the object."""
    obj = inst.object.original
    if not inst.is_instance:
        return obj.name, obj.name
    parent = inst.parent.original.name if inst.parent is not None else "?"
    pid = ",".join(str(i) for i in inst.persistent_id if i != 0x7FFFFFFF)
    if parent == obj.name:
        return f"{parent}/{pid}", obj.name
    return f"{parent}/{obj.name}/{pid}", f"{obj.name} (instance {pid} of {parent})"


#: object types Cycles renders that the core does not (no mesh instance is made of them)
UNSUPPORTED = {"CURVES": "hair curves", "POINTCLOUD": "point cloud", "VOLUME": "volume",
               "GREASEPENCIL": "grease pencil"}


def render_flags(obj, parent, view_layer, log: ExportLog, name: str) -> dict:
    """The core Mesh's render fields of one instance (Cycles: an instance's ray visibility is its
    own ANDed with its instancer's), warning by name about the flags the core ignores."""
    who = [o for o in (obj, parent) if o is not None]
    flag = {k: all(bool(getattr(o, k, True)) for o in who)
            for k in ("visible_camera", "visible_shadow", "visible_diffuse", "is_holdout", "is_shadow_catcher")}
    base = (parent if parent is not None else obj).original
    try:
        indirect = base.indirect_only_get(view_layer=view_layer)
        holdout = base.holdout_get(view_layer=view_layer)
    except (RuntimeError, TypeError):
        indirect = holdout = False
    flag["is_holdout"] = any(bool(getattr(o, "is_holdout", False)) for o in who) or holdout
    flag["is_shadow_catcher"] = any(bool(getattr(o, "is_shadow_catcher", False)) for o in who)
    if flag["is_holdout"]:
        log.warn(f"object '{name}': holdout is not modelled; it is rendered as an ordinary object",
                 key=("holdout", name))
    if flag["is_shadow_catcher"]:
        log.warn(f"object '{name}': shadow catcher is not modelled; it is rendered as an ordinary "
                 f"object", key=("catcher", name))
    if not flag["visible_diffuse"]:
        log.warn(f"object '{name}': Ray Visibility > Diffuse is off in Cycles, but diffuse bounce "
                 f"rays see it here", key=("visdiff", name))
    if float(getattr(obj, "shadow_terminator_shading_offset", 0.0)) > 0:
        log.warn(f"object '{name}': Shadow Terminator > Shading Offset "
                 f"{obj.shadow_terminator_shading_offset:g} is not modelled (0 is used)",
                 key=("termshade", name))
    return {"visible_camera": flag["visible_camera"] and not indirect,
            "visible_shadow": flag["visible_shadow"],
            "terminator_offset": float(getattr(obj, "shadow_terminator_geometry_offset", 0.1))}


def _left_out_by_render(bscene, depsgraph, log: ExportLog):
    """Scene objects the render depsgraph does not hold, with the reason (DESIGN §8)."""
    present = {o.original.name for o in depsgraph.objects}
    for ob in bscene.objects:
        if ob.type not in MESHLIKE and ob.type != "LIGHT" or ob.name in present:
            continue
        if ob.hide_render:
            reason = "disabled in renders (hide_render)"
        else:
            cols = ", ".join(f"'{c.name}'" for c in ob.users_collection)
            reason = (f"not in the render: its collection ({cols}) is disabled in renders or "
                      f"excluded from the view layer")
        log.leave_out(ob.name, ob.type.lower(), reason)


# ---------------------------------------------------------------------------------- gather
def camera_values(bscene, log: ExportLog, depsgraph=None) -> dict:
    """The scene camera's settings, evaluated in ``depsgraph`` when given (animated lens,
    matrix)."""
    cam_obj = bscene.camera
    if cam_obj is None:
        raise ExportError("the scene has no camera: set Scene > Camera")
    if cam_obj.type != "CAMERA":
        raise ExportError(f"scene camera '{cam_obj.name}' is not a camera object")
    if depsgraph is not None:
        cam_obj = cam_obj.evaluated_get(depsgraph)
    cam = cam_obj.data
    if cam.type != "PERSP":
        raise ExportError(f"camera '{cam_obj.name}' is of type {cam.type}; only perspective "
                          f"cameras are supported (set Camera > Type to Perspective)")
    if cam.dof.use_dof:
        log.warn(f"camera '{cam_obj.name}': depth of field ignored (pinhole)", key=("dof",))
    r = bscene.render
    if r.use_motion_blur:
        log.warn("motion blur ignored: the images are of the instant p0 (Cycles would blur over the "
                 "shutter)", key=("motion_blur",))
    if r.use_border:
        log.warn("render region (border) ignored: the whole frame is rendered", key=("border",))
    return {"name": cam_obj.name, "lens": float(cam.lens), "sensor_width": float(cam.sensor_width),
            "sensor_height": float(cam.sensor_height), "sensor_fit": cam.sensor_fit,
            "shift_x": float(cam.shift_x), "shift_y": float(cam.shift_y),
            # Blender's integer rule (BKE_render_resolution): 100 px at 29 % is 29 px, where
            # the float product 100 * 0.29 = 28.999… truncated to 28
            "resolution_x": max(1, r.resolution_x * r.resolution_percentage // 100),
            "resolution_y": max(1, r.resolution_y * r.resolution_percentage // 100),
            "pixel_aspect_x": float(r.pixel_aspect_x), "pixel_aspect_y": float(r.pixel_aspect_y),
            "clip_start": float(cam.clip_start), "clip_end": float(cam.clip_end),
            "matrix": _normalized_rotation(_matrix(cam_obj.matrix_world))}


def gather(context, log: ExportLog, p: float, rigid_cache: dict | None = None,
           depsgraph=None) -> RawState:
    """Read the evaluated scene now, from ``depsgraph`` (the render depsgraph of
    :mod:`.render_depsgraph`; the viewport's when ``None``).  ``rigid_cache`` (key → RawMesh
    from ``p0``) skips the mesh evaluation of rigid objects: only their matrix is read (§8)."""
    import bpy
    if depsgraph is None:
        depsgraph = context.evaluated_depsgraph_get()
    bscene = depsgraph.scene
    view_layer = depsgraph.view_layer
    state = RawState(p=p, camera=camera_values(bscene, log, depsgraph))
    lights.gather_world(state, bscene, depsgraph, log, _input_value)

    def material_name(m):
        if m is None:
            if DEFAULT_MATERIAL not in state.materials:
                state.materials[DEFAULT_MATERIAL] = mx.default_material()
            return DEFAULT_MATERIAL
        n = m.original.name
        if n not in state.materials:
            me = m.evaluated_get(depsgraph) if not m.is_evaluated else m
            state.materials[n] = mx.material_values(me, log, state.images)
            state.materials[n]["emission_sampling"] = lights.emission_sampling(m)
        return n

    override = getattr(view_layer, "material_override", None)
    _left_out_by_render(bscene, depsgraph, log)
    for inst in depsgraph.object_instances:
        obj = inst.object
        orig = obj.original
        if obj.type == "LIGHT":
            key, name = _instance_key(inst)
            lights.gather_light(state, obj, orig, name, _matrix(inst.matrix_world), log)
            continue
        if not isinstance(obj.data, bpy.types.Mesh):
            # curve, text, surface, metaball: their geometry comes again as a mesh instance
            if obj.type in UNSUPPORTED:
                log.warn(f"object '{orig.name}': {UNSUPPORTED[obj.type]} is rendered by Cycles but "
                         f"not by the core; left out", key=("unsupported_type", orig.name))
                log.leave_out(orig.name, obj.type.lower(), f"{UNSUPPORTED[obj.type]} not supported by the core")
            continue
        if inst.show_particles and any(ps.settings.type == "HAIR" and ps.settings.render_type == "PATH"
                                       for ps in getattr(obj, "particle_systems", ())):
            log.warn(f"object '{orig.name}': particle hair is rendered by Cycles but not by the core; "
                     f"left out", key=("hair", orig.name))
        if not inst.show_self:
            continue
        key, name = _instance_key(inst)
        M = _matrix(inst.matrix_world)
        flags = render_flags(obj, inst.parent if inst.is_instance else None, view_layer, log, name)
        rigid = is_rigid(orig)
        cached = rigid_cache.get(key) if rigid_cache is not None else None
        if override is not None:
            names = [material_name(override)]
        else:
            names = [material_name(s.material) for s in obj.material_slots] or [material_name(None)]
        if cached is not None:
            state.meshes[key] = RawMesh(key, name, M, cached.local, cached.triangles, names,
                                        cached.slot_index, cached.corner_normals, cached.smooth, True,
                                        flags, cached.uv)
            continue
        me = obj.data
        converted = False
        if len(me.vertices) == 0 and orig.mode == "EDIT":
            # an object in edit mode evaluates to an edit-mesh wrapper whose arrays read as
            # empty: convert it (what Cycles renders: the edit mesh, flushed)
            me, converted = obj.to_mesh(), True
        try:
            if len(me.vertices) == 0 or len(me.polygons) == 0:
                continue
            co, tri, slot, smooth, cn = _mesh_arrays(me)
            uv = mx.corner_uvs(me) if any(mx.textured(state.materials[n]) for n in names) else None
        finally:
            if converted:
                obj.to_mesh_clear()
        slot = np.clip(slot, 0, len(names) - 1)
        state.meshes[key] = RawMesh(key, name, M, co, tri, names, slot, cn, smooth, rigid, flags, uv)
    if not state.materials:
        material_name(None)
    lights.apply_film_exposure(state, bscene)
    return state


# ---------------------------------------------------------------------------------- build
def build_scene(raw: RawState, deriv: dict | None = None, info: dict | None = None,
                log: ExportLog | None = None) -> cs.Scene:
    """Core :class:`Scene` of a raw state; ``deriv`` maps quantity names (see
    :meth:`RawState.quantities`) to their derivatives w.r.t. ``p`` (missing → 0).  With ``log``,
    warns where a clipping plane cuts a mesh while something moves (that moving cut is a
    visibility boundary no estimator but fd covers)."""
    deriv = deriv or {}

    def d(name, like):
        v = deriv.get(name)
        return np.zeros_like(np.asarray(like, dtype=np.float64)) if v is None else v

    c = raw.camera
    # pixsize = sensor / (lens · viewfac): a sensor's rate is the lens rate −lens·sensor'/sensor
    d_lens = float(d("camera/lens", [0.0])[0]) - \
        c["lens"] * float(d("camera/sensor", [0.0])[0]) / _fit_sensor(c)
    rates = np.asarray(d("camera/fixed", np.zeros(len(CAMERA_FIXED))), dtype=np.float64)
    d_shift = rates[:2]                   # the principal point's rate (core.camera)
    if log is not None and np.any(rates[2:] != 0):
        which = ", ".join(f"{n} ({v:.3g} per unit p)" for n, v in zip(CAMERA_FIXED[2:], rates[2:]) if v != 0)
        log.warn(f"camera '{c['name']}': {which} changes with p, and every estimator but fd holds it "
                 f"constant: their gradients leave out its part (fd has it)", key=("camfixed",))
    cam = cs.Camera(lens=c["lens"], sensor_width=c["sensor_width"], sensor_height=c["sensor_height"],
                    sensor_fit=c["sensor_fit"], shift_x=c["shift_x"], shift_y=c["shift_y"],
                    resolution_x=c["resolution_x"], resolution_y=c["resolution_y"],
                    pixel_aspect_x=c["pixel_aspect_x"], pixel_aspect_y=c["pixel_aspect_y"],
                    clip_start=c.get("clip_start", 0.0), clip_end=c.get("clip_end", np.inf),
                    matrix_world=c["matrix"], d_matrix_world=d("camera/matrix", c["matrix"]),
                    d_lens=d_lens, d_shift_x=float(d_shift[0]), d_shift_y=float(d_shift[1]), name=c["name"])
    mat_names = list(raw.materials)
    mat_index = {n: i for i, n in enumerate(mat_names)}
    textures, texture_index = mx.core_textures(raw.images)
    materials = [mx.core_material(n, v, d, texture_index) for n, v in raw.materials.items()]
    for m, v in zip(materials, raw.materials.values()):
        m.emission_sampling = v.get("emission_sampling", "AUTO")
    meshes = []
    for k, m in raw.meshes.items():
        world = m.world()
        dM = deriv.get(f"mesh/{k}/matrix")
        if m.rigid:
            vel = (np.zeros_like(world) if dM is None else m.local @ dM[:3, :3].T + dM[:3, 3])
        else:
            vel = d(f"mesh/{k}/world", world)
        cn = m.world_normals()
        # ∂n/∂p of the shading normals: rigid from d(matrix_world)/dp, otherwise the Richardson
        # derivative of the evaluated normals; none for flat meshes or without derivatives (FD states)
        dcn = None
        if deriv and m.smooth.any():
            if m.rigid:
                dcn = np.zeros_like(cn) if dM is None else m.d_world_normals(dM)
            else:
                dcn = d(f"mesh/{k}/normals", cn)
        lut = np.array([mat_index[n] for n in m.materials], dtype=np.int32)
        meshes.append(cs.Mesh(name=m.name, vertices=world, triangles=m.triangles,
                              material=lut[m.slot_index], velocity=vel, corner_normals=cn,
                              smooth=m.smooth, d_corner_normals=dcn, uv=m.uv, **m.flags))
    if log is not None:
        _clip_warnings(cam, meshes, log)
    return cs.Scene(camera=cam, meshes=meshes, materials=materials, textures=textures, p0=raw.p,
                    info=dict(info or {}), **lights.build(raw, deriv))


def _clip_warnings(cam: cs.Camera, meshes, log: ExportLog):
    if not cam.clips:
        return
    R = _normalized_rotation(cam.matrix_world)
    fwd, C = -R[:3, 2], R[:3, 3]
    for m in meshes:
        if not m.visible_camera or not len(m.vertices) or not (m.moves or cam.moves):
            continue
        z = (m.vertices - C) @ fwd
        for plane, at in (("clip_start", cam.clip_start), ("clip_end", cam.clip_end)):
            if z.min() < at < z.max():
                log.warn(f"camera '{cam.name}': {plane} {at:g} cuts mesh '{m.name}'; where a clipping "
                         f"plane cuts a moving surface, the moving cut is a visibility boundary that no "
                         f"estimator but fd covers", key=("clip", plane, m.name))
