"""One versioned ``.npz`` per scene (DESIGN §9): a scene can be rendered without Blender.

Layout: ``format`` (string), ``version`` (int), ``header`` (JSON: scalars, names, info) and one
array per field, keyed ``<prefix>mesh/<i>/<field>``, ``<prefix>material/<i>/<field>``, ...  The
``fd`` states, when present, are stored the same way under the prefixes ``fd_minus/`` and
``fd_plus/``.  Loading validates everything (:meth:`core.scene.Scene.validate`).

Version 2 adds ``Scene.fd_extra`` (more fd states at other steps, for the two-step fd reference
of the error report) under the prefixes ``fd_extra/<k>/minus/`` and ``fd_extra/<k>/plus/``.

Version 3 adds the render fields of issue 9: ``Camera.clip_start/clip_end``, ``Mesh.
d_corner_normals`` (an array like the others), ``Mesh.visible_camera/visible_shadow/
terminator_offset`` (header scalars); and the materials' node-tree BSDFs
(``material/<i>/bsdfs/<k>/…``, their texture maps ``…/maps/<j>/…``), the images
``texture/<i>/pixels`` and per-corner mesh UVs (``mesh/<i>/uv``).  A file is written with the
lowest version that holds what it uses (a scene without them stays version 1 or 2), so older
cores read what they can; files of every version load, missing fields taking their defaults (no
clipping, no normal derivatives, visible, no terminator offset, diffuse materials, no UVs).

Version 4 adds the lights of issue 9: ``spot/<i>/…`` and ``area/<i>/…`` lists, the new fields of
point and sun lights (radius, angle, flags: header scalars), ``Material.emission_sampling``,
``Scene.d_background`` and ``Scene.environment`` (``environment/image`` and a header entry);
written only when a scene uses them (:func:`file_version`), missing fields taking their defaults
(no radius, no angle, no environment).

Version 5 adds ``Scene.background_camera`` (a header scalar, written only when False: the world
hidden from camera rays), so an older core refuses such a file rather than show the world.

Version 6 adds ``Camera.d_shift_x/d_shift_y`` (header scalars, written only when non-zero: the
shift moving with ``p``).
"""
from __future__ import annotations

import json
import os
import zipfile
import zlib
from dataclasses import fields

import numpy as np

from .report import json_default
from .scene import (AreaLight, Bsdf, Camera, Environment, FDStates, Material, Mesh, PointLight, Scene, SceneError,
                    SpotLight, SunLight, Texture, TextureMap)

FORMAT = "path-warp-gradient scene"
VERSION = 6
READS = (1, 2, 3, 4, 5, 6)

_LISTS = (("mesh", "meshes", Mesh), ("material", "materials", Material),
          ("point", "point_lights", PointLight), ("sun", "sun_lights", SunLight),
          ("texture", "textures", Texture), ("spot", "spot_lights", SpotLight), ("area", "area_lights", AreaLight))
#: lists an older core does not know: left out of the header when empty
_NEW_LISTS = ("spot", "area")
#: dataclass fields holding lists of dataclasses, stored nested under ``<prefix><field>/<k>/``
_NESTED = {(Material, "bsdfs"): Bsdf, (Bsdf, "maps"): TextureMap}
#: the same by class *name*, for writing: a scene built by another import of this package (the
#: add-on's ``path_warp_gradient.core`` beside a checkout's ``core``) has equal but distinct classes
_NESTED_BY_NAME = {(owner.__name__, name) for owner, name in _NESTED}


def _split(obj):
    """Dataclass -> (JSON scalars, arrays)."""
    scal, arr = {}, {}
    for f in fields(obj):
        v = getattr(obj, f.name)
        if isinstance(v, np.ndarray):
            arr[f.name] = v
        elif v is not None and (type(obj).__name__, f.name) not in _NESTED_BY_NAME:
            scal[f.name] = v
    return scal, arr


def _dump(obj, prefix: str, out: dict) -> dict:
    """Arrays of ``obj`` into ``out`` under ``prefix``; returns its JSON header (nested lists
    of dataclasses recursively, under ``<prefix><field>/<k>/``)."""
    scal, arr = _split(obj)
    for k, v in arr.items():
        out[prefix + k] = v
    for (cls, name) in _NESTED:
        if type(obj).__name__ == cls.__name__:
            scal[name] = [_dump(x, f"{prefix}{name}/{k}/", out) for k, x in enumerate(getattr(obj, name))]
    return scal


def _load(cls, header: dict, data, prefix: str):
    arrays = {k[len(prefix):]: data[k] for k in data.files if k.startswith(prefix) and "/" not in k[len(prefix):]}
    kw = dict(header)
    for (owner, name), item in _NESTED.items():
        if owner is cls and name in kw:
            kw[name] = [_load(item, h, data, f"{prefix}{name}/{k}/") for k, h in enumerate(kw[name])]
    return cls(**kw, **arrays)


def _needs_v3(scene: Scene) -> bool:
    return bool(scene.textures) or any(m.bsdfs for m in scene.materials) or \
        any(m.uv is not None for m in scene.meshes)


def _pack(scene: Scene, prefix: str, out: dict) -> dict:
    header = {"p0": float(scene.p0), "info": scene.info}
    if not scene.background_camera:
        header["background_camera"] = False
    out[prefix + "background"] = scene.background
    if np.any(scene.d_background != 0):
        out[prefix + "d_background"] = scene.d_background
    if scene.environment is not None:
        header["environment"] = _dump(scene.environment, f"{prefix}environment/", out)
    if scene.camera is not None:
        s, a = _split(scene.camera)
        for k in _CAMERA_V6:
            if s.get(k) == 0:
                del s[k]                  # (an older core reads the file)
        header["camera"] = s
        for k, v in a.items():
            out[f"{prefix}camera/{k}"] = v
    for tag, attr, _ in _LISTS:
        if tag in _NEW_LISTS and not getattr(scene, attr):
            continue
        header[attr] = [_dump(obj, f"{prefix}{tag}/{i}/", out) for i, obj in enumerate(getattr(scene, attr))]
    return header


def save_scene(path, scene: Scene) -> None:
    """Write ``scene`` (and its ``fd_states``) to ``path`` as a compressed ``.npz``."""
    out = {}
    header = _pack(scene, "", out)
    if scene.fd_states is not None:
        header["fd"] = {"h": float(scene.fd_states.h),
                        "minus": _pack(scene.fd_states.minus, "fd_minus/", out),
                        "plus": _pack(scene.fd_states.plus, "fd_plus/", out)}
    if scene.fd_extra:
        header["fd_extra"] = [{"h": float(fd.h),
                               "minus": _pack(fd.minus, f"fd_extra/{k}/minus/", out),
                               "plus": _pack(fd.plus, f"fd_extra/{k}/plus/", out)}
                              for k, fd in enumerate(scene.fd_extra)]
    out["format"] = np.array(FORMAT)
    out["version"] = np.array(file_version(scene))
    out["header"] = np.array(json.dumps(header, default=json_default))
    np.savez_compressed(path, **out)


def _uses_v3(scene: Scene) -> bool:
    cam = scene.camera
    if cam is not None and cam.clips:
        return True
    return _needs_v3(scene) or any(m.d_corner_normals is not None or not m.visible_camera
                                   or not m.visible_shadow or m.terminator_offset != 0 for m in scene.meshes)


_LIGHT_DEFAULTS = {"radius": 0.0, "d_radius": 0.0, "soft_falloff": True, "angle": 0.0, "d_angle": 0.0,
                   "normalize": True, "mis": True, "shadow": True}


def _uses_v4(scene: Scene) -> bool:
    """Whether ``scene`` uses anything version 4 added (the lights of issue 9, the world light)."""
    if scene.spot_lights or scene.area_lights or scene.environment is not None or np.any(scene.d_background != 0):
        return True
    if any(m.emission_sampling != "AUTO" for m in scene.materials):
        return True
    return any(getattr(l, k, v) != v for l in scene.point_lights + scene.sun_lights for k, v in _LIGHT_DEFAULTS.items())


#: the camera's fields version 6 added
_CAMERA_V6 = ("d_shift_x", "d_shift_y")


def file_version(scene: Scene) -> int:
    """The lowest version that holds everything ``scene`` (with its fd states) uses."""
    states = [scene] + ([scene.fd_states.minus, scene.fd_states.plus] if scene.fd_states else [])
    states += [s for fd in scene.fd_extra for s in (fd.minus, fd.plus)]
    if any(s.camera is not None and any(getattr(s.camera, k) != 0 for k in _CAMERA_V6) for s in states):
        return 6
    if any(not s.background_camera for s in states):
        return 5
    if any(_uses_v4(s) for s in states):
        return 4
    if any(_uses_v3(s) for s in states):
        return 3
    return 2 if scene.fd_extra else 1


def _unpack(header: dict, data, prefix: str) -> Scene:
    def arrays(key):
        pre = f"{prefix}{key}/"
        return {k[len(pre):]: data[k] for k in data.files if k.startswith(pre) and "/" not in k[len(pre):]}

    cam = None
    if "camera" in header:
        cam = Camera(**header["camera"], **arrays("camera"))
    lists = {}
    for tag, attr, cls in _LISTS:
        lists[attr] = [_load(cls, s, data, f"{prefix}{tag}/{i}/") for i, s in enumerate(header.get(attr, []))]
    env = _load(Environment, header["environment"], data, f"{prefix}environment/") if "environment" in header else None
    d_bg = data[prefix + "d_background"] if prefix + "d_background" in data.files else np.zeros(3)
    return Scene(camera=cam, background=data[prefix + "background"], p0=header["p0"],
                 info=header.get("info", {}), d_background=d_bg, environment=env,
                 background_camera=bool(header.get("background_camera", True)), **lists)


# What a damaged file raises somewhere inside numpy / zipfile / zlib / json: a truncated archive
# (BadZipFile, EOFError), a flipped byte (zlib.error, BadZipFile on the CRC), a missing member
# (KeyError), a broken header (JSONDecodeError is a ValueError), a member whose header claims
# a huge array (MemoryError).
_DAMAGE = (OSError, ValueError, EOFError, KeyError, TypeError, IndexError, AttributeError,
           zipfile.BadZipFile, zlib.error, MemoryError)


def load_scene(path) -> Scene:
    """Read and validate a scene written by :func:`save_scene`.

    Every way a file can be unreadable (missing, empty, truncated, corrupt, not a scene, a
    malformed header) is a :class:`SceneError` naming the file and what is wrong with it."""
    if not os.path.isfile(path):
        what = "a folder" if os.path.isdir(path) else "no such file"
        raise SceneError(f"{path}: not a readable .npz file ({what})")
    if os.path.getsize(path) == 0:
        raise SceneError(f"{path}: not a readable .npz file (the file is empty, 0 bytes)")
    try:
        data = np.load(path, allow_pickle=False)
    except _DAMAGE as e:
        raise SceneError(f"{path}: not a readable .npz file (truncated or corrupt: "
                         f"{type(e).__name__}: {e})") from None
    if not hasattr(data, "files"):                      # np.load gives an array for a .npy
        raise SceneError(f"{path}: not a Path Warp Gradient scene file (a single .npy array, not an .npz)")
    with data:
        try:
            scene = _read(path, data)
        except SceneError:
            raise
        except json.JSONDecodeError as e:
            raise SceneError(f"{path}: malformed scene file (its header is not valid JSON: {e})") from None
        except _DAMAGE as e:
            raise SceneError(f"{path}: corrupt or malformed scene file ({type(e).__name__}: {e})") from None
    try:
        return scene.validate()
    except SceneError as e:
        raise SceneError(f"{path}: {e}") from None


def _read(path, data) -> Scene:
    if "format" not in data.files or str(data["format"]) != FORMAT:
        raise SceneError(f"{path}: not a Path Warp Gradient scene file")
    for k in ("version", "header"):
        if k not in data.files:
            raise SceneError(f"{path}: malformed scene file (no '{k}' entry)")
    version = int(data["version"])
    if version not in READS:
        raise SceneError(f"{path}: scene file version {version}, this core reads {list(READS)}")
    header = json.loads(str(data["header"]))
    if not isinstance(header, dict):
        raise SceneError(f"{path}: malformed scene file (its header is not a JSON object)")
    scene = _unpack(header, data, "")
    if "fd" in header:
        fd = header["fd"]
        scene.fd_states = FDStates(fd["h"], _unpack(fd["minus"], data, "fd_minus/"),
                                   _unpack(fd["plus"], data, "fd_plus/"))
    for k, fd in enumerate(header.get("fd_extra", [])):
        scene.fd_extra.append(FDStates(fd["h"], _unpack(fd["minus"], data, f"fd_extra/{k}/minus/"),
                                       _unpack(fd["plus"], data, f"fd_extra/{k}/plus/")))
    return scene
