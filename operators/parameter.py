"""The parameter ``p`` and the homotopy ``H``: Blender evaluated at ``p``, velocities ``∂H/∂p``.

DESIGN §2 (``p`` is a frame, sub-frames allowed, or a property), §5 (``fd`` needs the true ``H``
at ``p0 ± h``), §7 (velocities from float32 positions: step near the optimum, Richardson, error
estimate, discontinuity warning, topology change and NaN errors naming the culprit).

* :class:`Parameter` resolves the settings into something that can ``get()`` and ``set(p)``:
  ``FRAME`` → ``scene.frame_set(floor p, subframe=frac p)``; ``PROPERTY`` → writes
  ``owner.<data_path>[array_index]`` (owner = target object, or the scene) and updates the
  depsgraph so drivers follow.
* :func:`velocities` evaluates Blender at ``p0 ± h`` and ``p0 ± h/2`` and combines the central
  differences ``D(h)``, ``D(h/2)`` by Richardson, ``(4 D(h/2) − D(h)) / 3`` (error ``O(h⁴)``),
  with ``|D(h/2) − D(h)|`` as the error estimate.  ``h`` is a power of two (so ``p0 ± h`` are
  exact in float32 for frames) near ``ε^(1/5)`` frames (``ε^(1/5)·max(1, |p0|)`` for a property), the cancellation/truncation optimum
  of a Richardson-extrapolated central difference of float32 data (ε ≈ 6e-8).
"""
from __future__ import annotations

import math
import re

import numpy as np

from .export import ExportError, ExportLog, RawState, gather

EPS32 = float(np.finfo(np.float32).eps)
_IDENT = re.compile(r"[A-Za-z_]\w*$")


def _split_path(path: str):
    """``'a.b["k"]'`` → ``('a.b', None, 'k')``; ``'data.energy'`` → ``('data', 'energy', None)``.

    Returns ``(None, None, None)`` when the last segment is neither an identifier nor a quoted key.
    """
    if path.endswith('"]') or path.endswith("']"):
        q = path[-2]
        i = path.rfind("[" + q, 0, len(path) - 2)
        if i < 0:
            return None, None, None
        return path[:i].rstrip("."), None, path[i + 2:-2]
    prefix, _, attr = path.rpartition(".")
    if not _IDENT.match(attr):
        return None, None, None
    return prefix, attr, None


class Parameter:
    """``p`` as a frame or as one float property (see module docstring)."""

    def __init__(self, context, settings):
        self.context = context
        self.scene = context.scene
        self.kind = settings.parameter
        self.index = int(settings.array_index)
        if self.kind == "FRAME":
            self.owner, self.data_path = self.scene, "frame"
            return
        self.owner = settings.target if settings.target is not None else self.scene
        self.data_path = settings.data_path.strip()
        who = f"{'object' if settings.target is not None else 'scene'} '{self.owner.name}'"
        if not self.data_path:
            raise ExportError(f"Data Path is empty: give the property of {who} that is p "
                              f"(e.g. '[\"p\"]' or 'location')")
        prefix, self.attr, self.key = _split_path(self.data_path)
        if prefix is None:
            raise ExportError(f"Data Path '{self.data_path}' is not a valid data path (e.g. "
                              f"'[\"p\"]', 'location', 'data.energy'; the index goes in Array Index)")
        try:
            self.parent = self.owner.path_resolve(prefix) if prefix else self.owner
        except (ValueError, AttributeError):
            raise ExportError(f"Data Path '{self.data_path}': '{prefix}' does not resolve on {who}") from None
        self.who = f"{who} {self.data_path}"
        if self.key is not None:
            if self.key not in self.parent.keys():
                raise ExportError(f"Data Path '{self.data_path}': {who} has no custom property "
                                  f"'{self.key}'")
            v = self.parent[self.key]
            self.is_array = not isinstance(v, (int, float))
            if isinstance(v, bool) or (isinstance(v, int)):
                raise ExportError(f"{self.who} is an integer/boolean custom property; p must be a "
                                  f"float (e.g. set it to {float(v)!r})")
            if self.is_array:
                try:
                    n = len(v)
                    float(v[0])
                except TypeError:
                    raise ExportError(f"{self.who} is not a number") from None
                self._check_index(n)
        else:
            prop = self.parent.bl_rna.properties.get(self.attr)
            if prop is None:
                raise ExportError(f"Data Path '{self.data_path}': {who} has no property '{self.attr}'")
            if prop.type != "FLOAT":
                raise ExportError(f"{self.who} is a {prop.type.lower()} property; p must be a float property")
            if prop.is_readonly:
                raise ExportError(f"{self.who} is read-only")
            self.is_array = prop.is_array
            if self.is_array:
                self._check_index(prop.array_length)
        v = self.get()
        if not math.isfinite(v):
            raise ExportError(f"{self.who} is not finite ({v})")

    def _check_index(self, n):
        if not 0 <= self.index < n:
            raise ExportError(f"Array Index {self.index} is out of range for {self.who} "
                              f"(length {n})")

    # ------------------------------------------------------------------
    def describe(self) -> dict:
        if self.kind == "FRAME":
            return {"kind": "FRAME", "unit": "frame"}
        return {"kind": "PROPERTY", "owner": self.owner.name, "owner_type": type(self.owner).__name__,
                "data_path": self.data_path, "array_index": self.index if self.is_array else None}

    def get(self) -> float:
        if self.kind == "FRAME":
            return self.scene.frame_current + self.scene.frame_subframe
        v = self.parent[self.key] if self.key is not None else getattr(self.parent, self.attr)
        return float(v[self.index] if self.is_array else v)

    def raw_value(self):
        """The exact current value (type preserved) for restoring."""
        if self.kind == "FRAME":
            return (self.scene.frame_current, self.scene.frame_subframe)
        v = self.parent[self.key] if self.key is not None else getattr(self.parent, self.attr)
        return v[self.index] if self.is_array else v

    def set(self, p: float):
        """Put Blender at ``p`` and update the depsgraph (drivers follow)."""
        if self.kind == "FRAME":
            f = math.floor(p)
            self.scene.frame_set(int(f), subframe=float(p - f))
            return
        self._write(p)

    def _write(self, v):
        if self.key is not None:
            if self.is_array:
                arr = self.parent[self.key]
                arr[self.index] = v
            else:
                self.parent[self.key] = v
        else:
            if self.is_array:
                getattr(self.parent, self.attr)[self.index] = v
            else:
                setattr(self.parent, self.attr, v)
        idd = getattr(self.parent, "id_data", None) or self.owner
        idd.update_tag()
        if idd != self.owner:
            self.owner.update_tag()
        self.context.view_layer.update()

    def restore(self, raw):
        if self.kind == "FRAME":
            self.scene.frame_set(int(raw[0]), subframe=float(raw[1]))
        else:
            self._write(raw)


def auto_step(p0: float, kind: str = "PROPERTY") -> float:
    """Power of two nearest ``ε^(1/5)·scale`` (see module docstring): ``scale`` is one frame for
    ``FRAME`` (animation varies on the scale of frames whatever the frame number) and
    ``max(1, |p0|)`` for a property."""
    scale = 1.0 if kind == "FRAME" else max(1.0, abs(p0))
    return 2.0 ** round(math.log2(EPS32 ** 0.2 * scale))


# ---------------------------------------------------------------------------------- checks
def check_finite(context, raw: RawState, param: Parameter):
    """NaN/Inf anywhere → :class:`ExportError` naming the driver (if one is the cause) or the quantity."""
    bad = [k for k, v in raw.quantities().items() if not np.all(np.isfinite(v))]
    if raw.background is not None and not np.all(np.isfinite(raw.background)):
        bad.append("world/background")
    if not bad:
        return
    culprit = _bad_driver(context)
    at = f"at p = {raw.p:g}"
    if culprit:
        raise ExportError(f"driver on {culprit} evaluates to a non-finite value {at} "
                          f"(affects {bad[0]})")
    raise ExportError(f"{bad[0]} is not finite (NaN or Inf) {at}")


def _animated_ids(context):
    import bpy
    seen = set()
    for coll in (bpy.data.objects, bpy.data.meshes, bpy.data.lights, bpy.data.cameras,
                 bpy.data.materials, bpy.data.worlds, bpy.data.scenes, bpy.data.shape_keys,
                 bpy.data.armatures, bpy.data.node_groups, bpy.data.curves):
        for idb in coll:
            for i in (idb, getattr(idb, "node_tree", None)):
                if i is not None and i.animation_data is not None and id(i) not in seen:
                    seen.add(id(i))
                    yield i


_MATH = {k: getattr(math, k) for k in dir(math) if not k.startswith("_")}
_MATH.update(min=min, max=max, abs=abs, round=round, int=int, float=float, bool=bool, pow=pow)


def _driver_value(drv):
    """Re-evaluate a driver whose variables are plain properties (SINGLE_PROP); ``None`` when that
    is not possible.  Only simple expressions (Blender's own safe subset) are evaluated, without
    builtins.  A math error counts as NaN (Blender replaces such results by 0 silently)."""
    vals = {}
    for var in drv.variables:
        if var.type != "SINGLE_PROP" or var.targets[0].id is None:
            return None
        try:
            v = var.targets[0].id.path_resolve(var.targets[0].data_path)
            vals[var.name] = float(v)
        except (ValueError, TypeError, AttributeError):
            return None
    x = list(vals.values())
    try:
        if drv.type == "SCRIPTED":
            if not drv.is_simple_expression:
                return None
            return float(eval(drv.expression, {"__builtins__": {}, **_MATH}, vals))  # noqa: S307
        if drv.type == "AVERAGE":
            return sum(x) / len(x) if x else None
        if drv.type == "SUM":
            return sum(x)
        if drv.type == "MIN":
            return min(x) if x else None
        if drv.type == "MAX":
            return max(x) if x else None
    except (ZeroDivisionError, ValueError, OverflowError):
        return float("nan")
    except Exception:
        return None
    return None


def check_drivers(context, p: float):
    """Blender replaces a driver's NaN/Inf by 0 (printing an error only): find such drivers and
    raise :class:`ExportError` naming the driven property (DESIGN §7)."""
    for idb in _animated_ids(context):
        for fc in idb.animation_data.drivers:
            if fc.mute or not len(fc.driver.variables):
                continue
            v = _driver_value(fc.driver)
            if v is not None and not math.isfinite(v):
                raise ExportError(f"driver on {type(idb).__name__} '{idb.name}' {fc.data_path}"
                                  f"[{fc.array_index}] ('{fc.driver.expression}') evaluates to a "
                                  f"non-finite value ({v}) at p = {p:g}")


def _bad_driver(context):
    depsgraph = context.evaluated_depsgraph_get()
    for idb in _animated_ids(context):
        for fc in idb.animation_data.drivers:
            try:
                ev = idb.evaluated_get(depsgraph) if hasattr(idb, "evaluated_get") else idb
                v = ev.path_resolve(fc.data_path)
                try:
                    v = v[fc.array_index]
                except TypeError:
                    pass
                v = float(v)
            except Exception:
                continue
            if not math.isfinite(v):
                return f"{type(idb).__name__} '{idb.name}' {fc.data_path}[{fc.array_index}]"
    return None


def _fcurves(idb):
    ad = idb.animation_data
    act = ad.action if ad is not None else None
    if act is None:
        return []
    if hasattr(act, "fcurves"):  # legacy API (< 5.0)
        return list(act.fcurves)
    out = []
    slot = getattr(ad, "action_slot", None)
    for layer in act.layers:
        for strip in layer.strips:
            cb = strip.channelbag(slot) if slot is not None else None
            if cb is not None:
                out.extend(cb.fcurves)
    return out


def constant_interpolation_warnings(context, p0: float, log: ExportLog):
    """FRAME only: p0 inside a constant-interpolation segment whose value jumps at its end(s)."""
    for idb in _animated_ids(context):
        for fc in _fcurves(idb):
            kps = fc.keyframe_points
            n = len(kps)
            if n < 2:
                continue
            co = np.empty(2 * n, dtype=np.float64)
            kps.foreach_get("co", co)
            t, v = co[0::2], co[1::2]
            i = int(np.searchsorted(t, p0, side="right")) - 1
            if not 0 <= i < n - 1:
                continue
            if kps[i].interpolation == "CONSTANT" and v[i + 1] != v[i]:
                log.warn(f"{type(idb).__name__} '{idb.name}' {fc.data_path}[{fc.array_index}] has "
                         f"constant interpolation at p0 = {p0:g}: its velocity there is 0, but the value "
                         f"jumps from {v[i]:g} to {v[i + 1]:g} at frame {t[i + 1]:g}",
                         key=("const", idb.name, fc.data_path, fc.array_index))


# ---------------------------------------------------------------------------------- velocities
def evaluate(context, param: Parameter, p: float, log: ExportLog, rigid_cache=None) -> RawState:
    param.set(p)
    raw = gather(context, log, p, rigid_cache)
    check_finite(context, raw, param)
    check_drivers(context, p)
    return raw


def _same_topology(a: RawState, b: RawState):
    for k in a.meshes.keys() | b.meshes.keys():
        if k not in a.meshes or k not in b.meshes:
            who = (a.meshes.get(k) or b.meshes.get(k)).name
            raise ExportError(f"object '{who}' appears at p = {a.p:g} but not at p = {b.p:g}: the "
                              f"scene's topology changes with p")
        ma, mb = a.meshes[k], b.meshes[k]
        if ma.local.shape != mb.local.shape or not np.array_equal(ma.triangles, mb.triangles):
            raise ExportError(f"object '{ma.name}': topology changes with p (vertices {len(ma.local)} "
                              f"→ {len(mb.local)}, triangles {len(ma.triangles)} → {len(mb.triangles)} "
                              f"between p = {a.p:g} and p = {b.p:g}); velocities are undefined")
    for attr in ("materials", "points", "suns"):
        if getattr(a, attr).keys() != getattr(b, attr).keys():
            raise ExportError(f"the set of {attr} changes between p = {a.p:g} and p = {b.p:g}")


def velocities(context, param: Parameter, raw0: RawState, h: float, log: ExportLog):
    """``(deriv, error)``: Richardson derivatives of every quantity and their error estimates.

    Rigid meshes are evaluated through their matrix only (``raw0`` is the cache).
    """
    p0 = raw0.p
    cache = {k: m for k, m in raw0.meshes.items() if m.rigid}
    st = {}
    for s in (-1.0, -0.5, 0.5, 1.0):
        st[s] = evaluate(context, param, p0 + s * h, log, cache)
        _same_topology(raw0, st[s])
    q = {s: r.quantities() for s, r in st.items()}
    q0 = raw0.quantities()
    deriv, err = {}, {}
    for k, x0 in q0.items():
        D1 = (q[1.0][k] - q[-1.0][k]) / (2 * h)
        D2 = (q[0.5][k] - q[-0.5][k]) / h
        deriv[k] = (4 * D2 - D1) / 3
        e = np.abs(D2 - D1)
        err[k] = e
        # discontinuity check: smooth → |second diff at h/2| ≈ |second diff at h| / 4
        s1 = np.abs(q[1.0][k] - 2 * x0 + q[-1.0][k])
        s2 = np.abs(q[0.5][k] - 2 * x0 + q[-0.5][k])
        tol = 64 * EPS32 * (1.0 + np.abs(x0))
        jump = (s2 > 0.5 * s1) & (s2 > tol)
        if jump.any():
            log.warn(f"{k} jumps near p0 = {p0:g} (a discontinuity within ±{h / 2:g}: constant "
                     f"keyframes, a switch or a driver step?): its velocity is meaningless there",
                     key=("jump", k))
        big = e > np.maximum(0.1 * np.abs(deriv[k]), tol / h)
        if big.any() and not jump.any():
            log.warn(f"{k}: velocity error estimate {float(e.max()):.3g} is large (a kink or "
                     f"discontinuity within ±{h:g} of p0?)", key=("verr", k))
    return deriv, err


def summarize_error(deriv: dict, err: dict) -> dict:
    """Per-quantity max error estimate and max |derivative| (JSON-able, for the report)."""
    out = {}
    for k, e in err.items():
        out[k] = {"max_error": float(np.max(e)) if e.size else 0.0,
                  "max_abs_velocity": float(np.max(np.abs(deriv[k]))) if e.size else 0.0}
    return out
