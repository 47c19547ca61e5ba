"""One versioned ``.npz`` per scene (DESIGN §9): a scene can be rendered without Blender.

Layout: ``format`` (string), ``version`` (int), ``header`` (JSON: scalars, names, info) and one
array per field, keyed ``<prefix>mesh/<i>/<field>``, ``<prefix>material/<i>/<field>``, ...  The
``fd`` states, when present, are stored the same way under the prefixes ``fd_minus/`` and
``fd_plus/``.  Loading validates everything (:meth:`core.scene.Scene.validate`).

Version 2 adds ``Scene.fd_extra`` (more fd states at other steps, for the two-step fd reference
of the error report) under the prefixes ``fd_extra/<k>/minus/`` and ``fd_extra/<k>/plus/``.  A
scene without them is still written as version 1, so older cores read it; this core reads both.
"""
from __future__ import annotations

import json
from dataclasses import fields

import numpy as np

from .report import json_default
from .scene import (Camera, FDStates, Material, Mesh, PointLight, Scene, SceneError, SunLight)

FORMAT = "path-warp-gradient scene"
VERSION = 2
READS = (1, 2)

_LISTS = (("mesh", "meshes", Mesh), ("material", "materials", Material),
          ("point", "point_lights", PointLight), ("sun", "sun_lights", SunLight))


def _split(obj):
    """Dataclass -> (JSON scalars, arrays)."""
    scal, arr = {}, {}
    for f in fields(obj):
        v = getattr(obj, f.name)
        if isinstance(v, np.ndarray):
            arr[f.name] = v
        elif v is not None:
            scal[f.name] = v
    return scal, arr


def _pack(scene: Scene, prefix: str, out: dict) -> dict:
    header = {"p0": float(scene.p0), "info": scene.info}
    out[prefix + "background"] = scene.background
    if scene.camera is not None:
        s, a = _split(scene.camera)
        header["camera"] = s
        for k, v in a.items():
            out[f"{prefix}camera/{k}"] = v
    for tag, attr, _ in _LISTS:
        items = []
        for i, obj in enumerate(getattr(scene, attr)):
            s, a = _split(obj)
            items.append(s)
            for k, v in a.items():
                out[f"{prefix}{tag}/{i}/{k}"] = v
        header[attr] = items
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
    out["version"] = np.array(VERSION if scene.fd_extra else 1)
    out["header"] = np.array(json.dumps(header, default=json_default))
    np.savez_compressed(path, **out)


def _unpack(header: dict, data, prefix: str) -> Scene:
    def arrays(key):
        pre = f"{prefix}{key}/"
        return {k[len(pre):]: data[k] for k in data.files if k.startswith(pre) and "/" not in k[len(pre):]}

    cam = None
    if "camera" in header:
        cam = Camera(**header["camera"], **arrays("camera"))
    lists = {}
    for tag, attr, cls in _LISTS:
        lists[attr] = [cls(**s, **arrays(f"{tag}/{i}")) for i, s in enumerate(header.get(attr, []))]
    return Scene(camera=cam, background=data[prefix + "background"], p0=header["p0"],
                 info=header.get("info", {}), **lists)


def load_scene(path) -> Scene:
    """Read and validate a scene written by :func:`save_scene`."""
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise SceneError(f"{path}: not a readable .npz file ({e})") from None
    with data:
        if "format" not in data.files or str(data["format"]) != FORMAT:
            raise SceneError(f"{path}: not a Path Warp Gradient scene file")
        version = int(data["version"])
        if version not in READS:
            raise SceneError(f"{path}: scene file version {version}, this core reads {list(READS)}")
        header = json.loads(str(data["header"]))
        try:
            scene = _unpack(header, data, "")
            if "fd" in header:
                fd = header["fd"]
                scene.fd_states = FDStates(fd["h"], _unpack(fd["minus"], data, "fd_minus/"),
                                           _unpack(fd["plus"], data, "fd_plus/"))
            for k, fd in enumerate(header.get("fd_extra", [])):
                scene.fd_extra.append(FDStates(fd["h"], _unpack(fd["minus"], data, f"fd_extra/{k}/minus/"),
                                               _unpack(fd["plus"], data, f"fd_extra/{k}/plus/")))
        except (KeyError, TypeError) as e:
            raise SceneError(f"{path}: malformed scene file ({e})") from None
    return scene.validate()
