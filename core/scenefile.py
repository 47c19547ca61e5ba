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
"""
from __future__ import annotations

import json
import os
import zipfile
import zlib
from dataclasses import fields

import numpy as np

from .report import json_default
from .scene import (Bsdf, Camera, FDStates, Material, Mesh, PointLight, Scene, SceneError, SunLight,
                    Texture, TextureMap)

FORMAT = "path-warp-gradient scene"
VERSION = 3
READS = (1, 2, 3)

_LISTS = (("mesh", "meshes", Mesh), ("material", "materials", Material),
          ("point", "point_lights", PointLight), ("sun", "sun_lights", SunLight),
          ("texture", "textures", Texture))
#: dataclass fields holding lists of dataclasses, stored nested under ``<prefix><field>/<k>/``
_NESTED = {(Material, "bsdfs"): Bsdf, (Bsdf, "maps"): TextureMap}


def _split(obj):
    """Dataclass -> (JSON scalars, arrays)."""
    scal, arr = {}, {}
    for f in fields(obj):
        v = getattr(obj, f.name)
        if isinstance(v, np.ndarray):
            arr[f.name] = v
        elif v is not None and (type(obj), f.name) not in _NESTED:
            scal[f.name] = v
    return scal, arr


def _dump(obj, prefix: str, out: dict) -> dict:
    """Arrays of ``obj`` into ``out`` under ``prefix``; returns its JSON header (nested lists
    of dataclasses recursively, under ``<prefix><field>/<k>/``)."""
    scal, arr = _split(obj)
    for k, v in arr.items():
        out[prefix + k] = v
    for (cls, name) in _NESTED:
        if isinstance(obj, cls):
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
    out[prefix + "background"] = scene.background
    if scene.camera is not None:
        s, a = _split(scene.camera)
        header["camera"] = s
        for k, v in a.items():
            out[f"{prefix}camera/{k}"] = v
    for tag, attr, _ in _LISTS:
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


def file_version(scene: Scene) -> int:
    """The lowest version that holds everything ``scene`` (with its fd states) uses."""
    states = [scene] + ([scene.fd_states.minus, scene.fd_states.plus] if scene.fd_states else [])
    states += [s for fd in scene.fd_extra for s in (fd.minus, fd.plus)]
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
    return Scene(camera=cam, background=data[prefix + "background"], p0=header["p0"],
                 info=header.get("info", {}), **lists)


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
