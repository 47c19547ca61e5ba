"""The parameter ``p`` and the homotopy ``H``: Blender evaluated at ``p``, velocities ``∂H/∂p``.

DESIGN §2 (``p`` is a frame, sub-frames allowed, or a property), §5 (``fd`` needs the true ``H``
at ``p0 ± h``), §7 (velocities from float32 positions: step near the optimum, Richardson, error
estimate, discontinuity warning, topology change and NaN errors naming the culprit).

* :class:`Parameter` resolves the settings into something that can ``get()`` and ``set(p)``:
  ``FRAME`` → ``scene.frame_set(floor p, subframe=frac p)``; ``PROPERTY`` → writes
  ``owner.<data_path>[array_index]`` (owner = target object, or the scene) and updates the
  depsgraph so drivers follow.  While :attr:`Parameter.evaluation` holds the render depsgraph
  (:mod:`.render_depsgraph`), both act on it instead of the viewport's: ``RenderEngine.frame_set``
  and ``Depsgraph.update``.
* :func:`velocities` evaluates Blender at ``p0 ± h`` and ``p0 ± h/2`` and combines the central
  differences ``D(h)``, ``D(h/2)`` by Richardson, ``(4 D(h/2) − D(h)) / 3`` (error ``O(h⁴)``),
  with ``|D(h/2) − D(h)|`` as the error estimate.  ``h`` is a power of two (so ``p0 ± h`` are
  exact in float32 for frames) near ``ε^(1/5)`` frames (``ε^(1/5)·max(1, |p0|)`` for a property), the cancellation/truncation optimum
  of a Richardson-extrapolated central difference of float32 data (ε ≈ 6e-8).  The same five
  evaluations give the one-sided derivatives; where left and right disagree (a kink) the
  exporter warns naming the f-curve and key, and ``velocity_side`` picks centred, left or right
  (issue 10 §4).
* What Blender can take (issue 10 §5, §9): :func:`check_steps` refuses ``p0 ± h`` outside the
  frame / property range (Blender would clamp silently) and steps Blender does not resolve at
  ``p0`` (it evaluates frames and stores properties as float32: :func:`blender_value`);
  :func:`check_velocity_resolved` / :func:`check_fd_resolved` refuse steps the scene's float32
  data do not resolve (nothing changes); a driven property, a string, an integer or a matrix as
  ``p`` is refused by :class:`Parameter`, a driven one with the driver's inputs as suggestions.
"""
from __future__ import annotations

import math
import re

import numpy as np

from ..blender.animation import animated_ids as _animated_ids, fcurves as _fcurves
from .export import ExportError, ExportLog, RawState, gather

EPS32 = float(np.finfo(np.float32).eps)
FLT_MAX = float(np.finfo(np.float32).max)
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


def _a(word: str) -> str:
    """``word`` after its indefinite article, for the messages ("an int", "a float")."""
    return f"{'an' if word[:1] in 'aeiou' else 'a'} {word}"


class Parameter:
    """``p`` as a frame or as one float property (see module docstring)."""

    def __init__(self, context, settings):
        self.context = context
        self.scene = context.scene
        self.evaluation = None      # a render_depsgraph.Evaluation while the export runs
        self.kind = settings.parameter
        self.index = int(settings.array_index)
        if self.kind == "FRAME":
            self.owner, self.data_path = self.scene, "frame"
            fr = self.scene.bl_rna.properties["frame_current"]     # MINAFRAME, MAXFRAME
            self.hard_range = (float(fr.hard_min), float(fr.hard_max))
            self.who = "the frame"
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
            if isinstance(v, (str, bytes)):
                raise ExportError(f"{self.who} is a string custom property ({str(v)[:40]!r}); p must "
                                  f"be a float custom property (e.g. set it to 0.0)")
            if self.is_array:
                try:
                    n = len(v)
                    ok = n > 0 and all(isinstance(x, float) for x in v)
                except TypeError:
                    ok = False
                if not ok:
                    raise ExportError(f"{self.who} is {_a(type(v).__name__)} custom property, not a "
                                      f"float or an array of floats; p must be a float")
                self._check_index(n)
        else:
            prop = self.parent.bl_rna.properties.get(self.attr)
            if prop is None:
                raise ExportError(f"Data Path '{self.data_path}': {who} has no property '{self.attr}'")
            if prop.type != "FLOAT":
                raise ExportError(f"{self.who} is {_a(prop.type.lower())} property; p must be a float "
                                  f"property")
            if prop.is_readonly:
                raise ExportError(f"{self.who} is read-only")
            self.is_array = prop.is_array
            dims = [d for d in tuple(getattr(prop, "array_dimensions", ())) if d]
            if len(dims) > 1:
                raise ExportError(
                    f"{self.who} is a {' x '.join(map(str, dims))} matrix; p must be one float: use "
                    f"the property it is made from (e.g. location, rotation_euler or scale, with Array "
                    f"Index for the component)")
            if self.is_array:
                self._check_index(prop.array_length)
            self.hard_range = (float(prop.hard_min), float(prop.hard_max))
        self._check_not_driven()
        v = self.get()
        if not math.isfinite(v):
            raise ExportError(f"{self.who} is not finite ({v})")

    hard_range = (-FLT_MAX, FLT_MAX)     # what the property accepts (custom: float32 via drivers)

    def id_path(self):
        """``(ID, data path from it)`` of the property, as drivers and f-curves name it."""
        idd = getattr(self.parent, "id_data", None) or self.owner
        if self.parent == idd:
            base = ""
        else:
            try:
                base = self.parent.path_from_id()
            except (ValueError, TypeError):
                return idd, None
        leaf = f'["{self.key}"]' if self.key is not None else (("." if base else "") + self.attr)
        return idd, base + leaf

    def driver(self):
        """The driver f-curve that computes this property, or ``None``."""
        idd, path = self.id_path()
        ad = getattr(idd, "animation_data", None)
        if path is None or ad is None:
            return None
        fc = ad.drivers.find(path, index=self.index if self.is_array else 0)
        return fc if fc is not None and not fc.mute else None

    def _check_not_driven(self):
        """Blender recomputes a driven property from its driver on every update, so writing p
        there changes nothing ('moves nothing'): name the driver and suggest its inputs."""
        fc = self.driver()
        if fc is None:
            return
        drv = fc.driver
        what = f"'{drv.expression}'" if drv.type == "SCRIPTED" else drv.type.lower()
        inputs = driver_inputs(drv)
        hint = ("; use one of its inputs as p instead: " + "; ".join(inputs)) if inputs else \
               "; it has no variables to use as p instead"
        raise ExportError(f"{self.who} is driven (driver {what}): Blender recomputes it from the "
                          f"driver's inputs, so setting p there would move nothing{hint}")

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
            if self.evaluation is not None:
                self.evaluation.frame_set(int(f), float(p - f))
            else:
                self.scene.frame_set(int(f), subframe=float(p - f))
            return
        self._write(p)

    def depsgraph(self):
        """The depsgraph evaluations are read from (the render one while exporting)."""
        if self.evaluation is not None:
            return self.evaluation.depsgraph
        return self.context.evaluated_depsgraph_get()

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
        if self.evaluation is not None:
            self.evaluation.update()
        else:
            self.context.view_layer.update()

    def restore(self, raw):
        if self.kind == "FRAME":
            self.scene.frame_set(int(raw[0]), subframe=float(raw[1]))
        else:
            self._write(raw)


_TRANSFORM = {"LOC": "location", "ROT": "rotation_euler", "SCALE": "scale"}


def driver_inputs(drv) -> list:
    """What a driver reads, each said as a setting of p (``Target`` / ``Data Path`` / ``Array
    Index``), for the 'driven' error."""
    out = []
    for var in drv.variables:
        n = {"SINGLE_PROP": 1, "TRANSFORMS": 1, "CONTEXT_PROP": 1}.get(var.type, 2)
        for t in list(var.targets)[:n]:
            idb = t.id
            if var.type == "SINGLE_PROP":
                if idb is None or not t.data_path:
                    continue
                kind = type(idb).__name__
                owner = "Target empty (the scene)" if kind == "Scene" else \
                    (f"Target '{idb.name}'" if kind == "Object" else f"the {kind.lower()} '{idb.name}'")
                out.append(f"{owner}, Data Path '{t.data_path}' (variable {var.name})")
            elif var.type == "TRANSFORMS" and idb is not None:
                kind, _, axis = t.transform_type.partition("_")
                path = _TRANSFORM.get(kind)
                if path and axis in "XYZ" and len(axis) == 1:
                    out.append(f"Target '{idb.name}', Data Path '{path}', Array Index "
                               f"{'XYZ'.index(axis)} (variable {var.name})")
            elif idb is not None:
                out.append(f"the transform of '{idb.name}' (variable {var.name})")
    if drv.type == "SCRIPTED" and re.search(r"\bframe\b", drv.expression or ""):
        out.append("Parameter 'Frame' (the expression reads the frame)")
    return list(dict.fromkeys(out))


# ---------------------------------------------------------------------------------- steps
# Blender keeps the frame as frame_current (int) + frame_subframe, but frame_set() adds the two
# and evaluates the animation at that sum rounded to float32 (measured: the smallest resolved
# sub-frame is the float32 spacing of the frame number: 1.2e-7 at frame 1, 1.5e-5 at frame 250,
# 0.0625 at frame 1e6; below it p0 ± h is p0 itself).  Float properties are float32 too, and
# custom (double) properties reach the scene through drivers, which read float32.
STEP_TOLERANCE = 0.01      # a step is resolved when p0 ± h land within 1 % of h of where asked


def blender_value(p: float, kind: str = "FRAME") -> float:
    """Where Blender puts ``p``: a frame as :meth:`Parameter.set` hands it over, ``frame_set(f,
    subframe=p − f)`` with ``f = ⌊p⌋``, which Blender sums in float32 after rounding the sub-frame
    to float32 (so ``−1e-9`` becomes frame 0); a property value: the nearest float32."""
    with np.errstate(over="ignore"):            # beyond float32: inf, refused by check_steps
        if kind != "FRAME" or not math.isfinite(p):
            return float(np.float32(p))
        f = math.floor(p)
        return float(np.float32(f + float(np.float32(p - f))))


def step_error(p0: float, h: float, kind: str = "FRAME") -> float:
    """Largest relative error of the one-sided steps Blender really takes at ``p0 ± h``."""
    b0 = blender_value(p0, kind)
    return max(abs((blender_value(p0 + h, kind) - b0) - h), abs((b0 - blender_value(p0 - h, kind)) - h)) / h


def smallest_step(p0: float, h: float, kind: str = "FRAME") -> float:
    """The smallest power of two ≥ ``h`` that Blender resolves at ``p0`` (see :func:`step_error`)."""
    h = 2.0 ** math.ceil(math.log2(max(h, 1e-300)))
    while step_error(p0, h, kind) > STEP_TOLERANCE and h < FLT_MAX / 4:
        h *= 2.0
    return h


def check_steps(param: "Parameter", p0: float, steps) -> None:
    """``steps``: ``(setting, h, smallest offset used)`` — e.g. ``("Velocity Step", h, h/2)``.
    Refuse, naming the setting and the reason, ``p0`` or ``p0 ± h`` outside what Blender accepts
    (it would clamp them silently) and offsets that Blender does not resolve at ``p0`` (silent
    zeros)."""
    lo, hi = param.hard_range
    kind = param.kind
    unit = "frame" if kind == "FRAME" else "value"
    what = ("the frame (Blender evaluates frame + sub-frame as one 32-bit float)" if kind == "FRAME"
            else f"{param.who} (a 32-bit float as Blender stores and drivers read it)")
    if not (lo <= p0 <= hi):
        raise ExportError(f"p0 = {p0:.10g} is outside the {unit} range Blender accepts [{lo:.10g}, "
                          f"{hi:.10g}] (it would clamp it silently)")
    for setting, h, d in steps:
        for q, tag in ((p0 - h, "p0 - h"), (p0 + h, "p0 + h")):
            if not (lo <= q <= hi):
                raise ExportError(f"{setting} {h:g} at p0 = {p0:.10g}: {tag} = {q:.10g} is outside the "
                                  f"{unit} range Blender accepts [{lo:.10g}, {hi:.10g}] (it would clamp "
                                  f"it silently); keep p0 ± {setting} inside it")
        if step_error(p0, d, kind) > STEP_TOLERANCE:
            ulp = float(np.spacing(np.float32(abs(p0) + d)))
            at = blender_value(p0 + d, kind)
            need = smallest_step(p0, d, kind) * (h / d)
            raise ExportError(
                f"{setting} {h:g} is below what Blender resolves at p0 = {p0:g}: {what} has a "
                f"spacing of {ulp:.3g} there, so p0 + {d:g} becomes {at:.10g} (a step of "
                f"{at - blender_value(p0, kind):.3g}, not {d:g}) and the result would be silently "
                f"wrong or zero; use at least {need:g} (a power of two: exact there) or any step of "
                f"at least {100 * ulp * (h / d):.3g}")


def auto_step(p0: float, kind: str = "PROPERTY") -> float:
    """Power of two nearest ``ε^(1/5)·scale`` (see module docstring): ``scale`` is one frame for
    ``FRAME`` (animation varies on the scale of frames whatever the frame number) and
    ``max(1, |p0|)`` for a property; doubled until Blender resolves ``p0 ± h/2`` (far frames)."""
    scale = 1.0 if kind == "FRAME" else max(1.0, abs(p0))
    h = 2.0 ** round(math.log2(EPS32 ** 0.2 * scale))
    return 2.0 * smallest_step(p0, h / 2.0, kind)


# ---------------------------------------------------------------------------------- checks
def check_finite(context, raw: RawState, param: Parameter):
    """NaN/Inf anywhere → :class:`ExportError` naming the driver (if one is the cause) or the quantity."""
    bad = [k for k, v in raw.quantities().items() if not np.all(np.isfinite(v))]
    if raw.background is not None and not np.all(np.isfinite(raw.background)):
        bad.append("world/background")
    if not bad:
        return
    culprit = _bad_driver(context, param.depsgraph())
    at = f"at p = {raw.p:g}"
    if culprit:
        raise ExportError(f"driver on {culprit} evaluates to a non-finite value {at} "
                          f"(affects {bad[0]})")
    raise ExportError(f"{bad[0]} is not finite (NaN or Inf) {at}")


_MATH = {k: getattr(math, k) for k in dir(math) if not k.startswith("_")}
_MATH.update(min=min, max=max, abs=abs, round=round, int=int, float=float, bool=bool, pow=pow)


def _driver_value(drv, depsgraph=None):
    """Re-evaluate a driver whose variables are plain properties (SINGLE_PROP, read from
    ``depsgraph``'s evaluated copies when given); ``None`` when that is not possible.  Only
    simple expressions (Blender's own safe subset) are evaluated, without builtins.  A math
    error counts as NaN (Blender replaces such results by 0 silently)."""
    vals = {}
    for var in drv.variables:
        if var.type != "SINGLE_PROP" or var.targets[0].id is None:
            return None
        try:
            tid = var.targets[0].id
            if depsgraph is not None and hasattr(tid, "evaluated_get"):
                tid = tid.evaluated_get(depsgraph)
            v = tid.path_resolve(var.targets[0].data_path)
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


def check_drivers(context, p: float, depsgraph=None):
    """Blender replaces a driver's NaN/Inf by 0 (printing an error only): find such drivers and
    raise :class:`ExportError` naming the driven property (DESIGN §7)."""
    for idb in _animated_ids(context):
        for fc in idb.animation_data.drivers:
            if fc.mute or not len(fc.driver.variables):
                continue
            v = _driver_value(fc.driver, depsgraph)
            if v is not None and not math.isfinite(v):
                raise ExportError(f"driver on {type(idb).__name__} '{idb.name}' {fc.data_path}"
                                  f"[{fc.array_index}] ('{fc.driver.expression}') evaluates to a "
                                  f"non-finite value ({v}) at p = {p:g}")


def _bad_driver(context, depsgraph=None):
    depsgraph = depsgraph if depsgraph is not None else context.evaluated_depsgraph_get()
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
    """The scene at ``p``; ``raw.p`` is where Blender really is (the frame or the stored value,
    see :func:`blender_value`), so differences divide by the step Blender took."""
    param.set(p)
    raw = gather(context, log, p, rigid_cache, param.depsgraph())
    raw.p = param.get()
    check_finite(context, raw, param)
    check_drivers(context, p, param.depsgraph())
    return raw


def _some_names(keys) -> str:
    """The first five of ``keys``, sorted and quoted, and how many more: an error message names
    what changed without listing a thousand particles."""
    ks = sorted(map(str, keys))
    return ", ".join(f"'{k}'" for k in ks[:5]) + (f" and {len(ks) - 5} more" if len(ks) > 5 else "")


def _same_topology(a: RawState, b: RawState):
    """Refuse two evaluations whose objects, instances, materials or lights differ (velocities
    are differences of the same items), naming what appears or vanishes and the remedy."""
    for k in a.meshes.keys() | b.meshes.keys():
        if k not in a.meshes or k not in b.meshes:
            who = (a.meshes.get(k) or b.meshes.get(k)).name
            what = f"object '{who}'" if k == who else f"'{who}' (instance {k})"
            where, gone = (a.p, b.p) if k in a.meshes else (b.p, a.p)
            raise ExportError(f"{what} appears at p = {where:g} but not at p = {gone:g}: the set of "
                              f"objects and instances (e.g. a keyed Disable in Renders, or geometry-nodes "
                              f"or particle instances whose count depends on p) changes with p; choose a p0 "
                              f"where it stays the same within the steps")
        ma, mb = a.meshes[k], b.meshes[k]
        if ma.local.shape != mb.local.shape or not np.array_equal(ma.triangles, mb.triangles):
            raise ExportError(f"object '{ma.name}': topology changes with p (vertices {len(ma.local)} "
                              f"→ {len(mb.local)}, triangles {len(ma.triangles)} → {len(mb.triangles)} "
                              f"between p = {a.p:g} and p = {b.p:g}); velocities are undefined")
    labels = {"materials": "materials", "points": "point lights", "suns": "sun lights",
              "spots": "spot lights", "areas": "area lights"}
    for attr in ("materials", "points", "suns", "spots", "areas"):
        ka, kb = getattr(a, attr).keys(), getattr(b, attr).keys()
        if ka != kb:
            parts = []
            if kb - ka:
                parts.append(f"{_some_names(kb - ka)} appear at p = {b.p:g}")
            if ka - kb:
                parts.append(f"{_some_names(ka - kb)} vanish at p = {b.p:g}")
            raise ExportError(f"the set of {labels[attr]} changes between p = {a.p:g} and p = {b.p:g} "
                              f"({'; '.join(parts)}): velocities are undefined there (e.g. particles "
                              f"being emitted); choose a p0 where the set stays the same within the steps")


SIDES = ("CENTRED", "LEFT", "RIGHT")


def velocities(context, param: Parameter, raw0: RawState, h: float, log: ExportLog,
               side: str = "CENTRED", out: dict | None = None):
    """``(deriv, error)``: Richardson derivatives of every quantity and their error estimates.

    From the evaluations at ``p0``, ``p0 ± h/2``, ``p0 ± h`` (steps as Blender took them):

    * centred: ``D(h)``, ``D(h/2)`` central differences, ``(4 D(h/2) − D(h)) / 3`` (``O(h⁴)``),
      error ``|D(h/2) − D(h)|``;
    * one-sided: ``R(h) = (x(p0+h) − x(p0)) / h`` and ``R(h/2)``, ``2 R(h/2) − R(h)`` (``O(h²)``),
      error ``|R(h/2) − R(h)|``; ``L`` the same to the left.

    A **kink** (the derivative does not exist: a key of a linear f-curve, the first or last key
    with constant extrapolation, ``abs`` in a driver) is where the left and right derivatives
    disagree beyond their own errors and the float32 noise: ``|R − L| > 4 (e_R + e_L) +
    16 τ/h``, ``τ = 64 ε₃₂ (1 + |x₀|)``; for smooth data ``R − L = O(h³)`` while ``e_R + e_L ≈
    |x''| h / 2``.  There the centred value is the mean of the two sides and its own error
    estimate is 0, so the error is set to ``|R − L| / 2`` and a warning names the object, the
    f-curve and the key's frame; ``side`` (``CENTRED``, ``LEFT``, ``RIGHT``) chooses which
    derivative every velocity is.  ``out`` (a dict) receives ``kinks`` (one dict per kinked
    quantity) and ``unchanged`` (nothing at all differs between the five evaluations).

    Rigid meshes are evaluated through their matrix only (``raw0`` is the cache).
    """
    if side not in SIDES:
        raise ExportError(f"Velocity Side must be one of {SIDES}, got {side!r}")
    p0 = raw0.p
    cache = {k: m for k, m in raw0.meshes.items() if m.rigid}
    st = {}
    for s in (-1.0, -0.5, 0.5, 1.0):
        st[s] = evaluate(context, param, p0 + s * h, log, cache)
        _same_topology(raw0, st[s])
    pr = {s: r.p for s, r in st.items()}
    q = {s: r.quantities() for s, r in st.items()}
    q0 = raw0.quantities()
    deriv, err = {}, {}
    found = []
    for k, x0 in q0.items():
        xm1, xm, xp, xp1 = q[-1.0][k], q[-0.5][k], q[0.5][k], q[1.0][k]
        D1 = (xp1 - xm1) / (pr[1.0] - pr[-1.0])
        D2 = (xp - xm) / (pr[0.5] - pr[-0.5])
        R1, R2 = (xp1 - x0) / (pr[1.0] - p0), (xp - x0) / (pr[0.5] - p0)
        L1, L2 = (x0 - xm1) / (p0 - pr[-1.0]), (x0 - xm) / (p0 - pr[-0.5])
        right, e_right = 2 * R2 - R1, np.abs(R2 - R1)
        left, e_left = 2 * L2 - L1, np.abs(L2 - L1)
        centred, e_centred = (4 * D2 - D1) / 3, np.abs(D2 - D1)
        tol = 64 * EPS32 * (1.0 + np.abs(x0))
        # discontinuity: smooth → |second diff at h/2| ≈ |at h| / 4; a kink gives 1/2, a jump 1
        s1 = np.abs(xp1 - 2 * x0 + xm1)
        s2 = np.abs(xp - 2 * x0 + xm)
        jump = (s2 > 0.75 * s1) & (s2 > tol)
        kink = ~jump & (np.abs(right - left) > 4 * (e_right + e_left) + 16 * tol / h)
        if side == "CENTRED":
            deriv[k], e = centred, np.where(kink, np.abs(right - left) / 2, e_centred)
        elif side == "LEFT":
            deriv[k], e = left, e_left
        else:
            deriv[k], e = right, e_right
        err[k] = e
        if jump.any():
            log.warn(f"{k} jumps near p0 = {p0:g} (a discontinuity within ±{h / 2:g}: constant "
                     f"keyframes, a switch or a driver step?): its velocity is meaningless there"
                     f"{_simulation_hint(context, raw0, k, p0)}", key=("jump", k))
        elif kink.any():
            i = int(np.argmax(np.where(kink, np.abs(right - left), -1.0)))
            found.append({"quantity": k, "object": _quantity_label(raw0, k), "elements": int(kink.sum()),
                          "left": float(left.flat[i]), "right": float(right.flat[i]),
                          "simulated": _simulation_hint(context, raw0, k, p0)})
        big = e_centred > np.maximum(0.1 * np.abs(centred), tol / h)
        if big.any() and not jump.any() and not kink.any():
            log.warn(f"{k}: velocity error estimate {float(e_centred.max()):.3g} is large (a kink or "
                     f"discontinuity within ±{h:g} of p0?)", key=("verr", k))
    if found:
        _warn_kinks(context, param, p0, h, side, found, log)
    if out is not None:
        out["kinks"] = found
        out["unchanged"] = all(_first_change(q0, q[s]) is None for s in q)
    return deriv, err


#: modifiers whose result Blender simulates frame by frame (and caches)
_SIMULATIONS = {"CLOTH": "Cloth", "SOFT_BODY": "Soft Body", "FLUID": "Fluid", "DYNAMIC_PAINT": "Dynamic Paint"}


def _simulation_hint(context, raw0: RawState, k: str, p0: float) -> str:
    """The cause and remedy when quantity ``k`` is a mesh Blender simulates (cloth, soft body,
    fluid, dynamic paint, rigid body): a simulation is stepped on whole frames and read in
    between from its cache, so its motion is kinked or jumps at every frame ('' otherwise)."""
    kind, _, rest = k.partition("/")
    if kind != "mesh" or context is None:
        return ""
    m = raw0.meshes.get(rest.rpartition("/")[0] or rest)
    obj = context.scene.objects.get(m.name) if m is not None else None
    if obj is None:
        return ""
    sims = [_SIMULATIONS[md.type] for md in obj.modifiers if md.type in _SIMULATIONS]
    if getattr(obj, "rigid_body", None) is not None:
        sims.append("Rigid Body")
    if not sims:
        return ""
    mid = math.floor(p0) + 0.5
    return (f" — object '{obj.name}' is simulated ({', '.join(sims)}): Blender steps a simulation on "
            f"whole frames and reads it in between from its cache, so it has a kink or a jump at every "
            f"frame; choose a p0 between two simulated frames (e.g. {mid:g}) with steps that stay "
            f"within that frame")


def _quantity_label(raw0: RawState, k: str) -> str:
    kind, _, rest = k.partition("/")
    name = rest.rpartition("/")[0] or rest
    if kind == "mesh":
        m = raw0.meshes.get(name)
        return f"object '{m.name if m is not None else name}'"
    if kind == "camera":
        return f"camera '{raw0.camera.get('name', 'Camera')}'"
    return {"point": "point light", "sun": "sun", "material": "material"}.get(kind, kind) + f" '{name}'"


def keys_near(context, p0: float, h: float) -> list:
    """F-curves with a key within ``±h`` of frame ``p0`` whose one-sided slopes differ there
    (evaluated on the f-curve itself: the scene is not touched)."""
    out = []
    for idb in _animated_ids(context):
        for fc in _fcurves(idb):
            kps = fc.keyframe_points
            if not len(kps):
                continue
            co = np.empty(2 * len(kps), dtype=np.float64)
            kps.foreach_get("co", co)
            near = [float(t) for t in co[0::2] if abs(t - p0) <= h]
            if not near:
                continue
            t = min(near, key=lambda t: abs(t - p0))
            v = {d: fc.evaluate(t + d * h) for d in (-1.0, -0.5, 0.0, 0.5, 1.0)}
            r1, r2 = (v[1.0] - v[0.0]) / h, 2 * (v[0.5] - v[0.0]) / h
            l1, l2 = (v[0.0] - v[-1.0]) / h, 2 * (v[0.0] - v[-0.5]) / h
            sr, sl = 2 * r2 - r1, 2 * l2 - l1           # the same one-sided Richardson as velocities
            tol = 64 * EPS32 * (1.0 + abs(v[0.0]))
            if abs(sr - sl) > 4 * (abs(r2 - r1) + abs(l2 - l1)) + 16 * tol / h:
                out.append({"id": f"{type(idb).__name__} '{idb.name}'", "data_path": fc.data_path,
                            "index": fc.array_index, "frame": t, "slope_left": sl, "slope_right": sr})
    return out


def _warn_kinks(context, param, p0, h, side, found, log):
    use = {"CENTRED": "the centred value (the mean of both sides; set Velocity Side to Left or "
                      "Right for a one-sided derivative)",
           "LEFT": "the left derivative (Velocity Side)", "RIGHT": "the right derivative (Velocity Side)"}[side]
    objects = ", ".join(dict.fromkeys(f["object"] for f in found))
    keys = keys_near(context, p0, h) if param.kind == "FRAME" else []
    for f in found:
        f["keys"] = keys
    if keys:
        for kk in keys:
            log.warn(f"velocity kink at p0 = {p0:g}: {kk['id']} {kk['data_path']}[{kk['index']}] has a "
                     f"key at frame {kk['frame']:g} where its slope changes from {kk['slope_left']:.4g} "
                     f"to {kk['slope_right']:.4g} per frame, so the derivative does not exist there "
                     f"(kinked: {objects}); using {use}", key=("kink", kk["id"], kk["data_path"], kk["index"]))
        return
    for f in found:
        log.warn(f"velocity kink at p0 = {p0:g}: {f['object']} ({f['quantity']}) has left derivative "
                 f"{f['left']:.4g} and right derivative {f['right']:.4g} per unit p, so the derivative "
                 f"does not exist there; using {use}{f.get('simulated', '')}", key=("kink", f["quantity"]))


def _first_change(a: dict, b: dict):
    """The first quantity that differs between two ``quantities()`` dicts (``None``: identical)."""
    for k, x in a.items():
        if k in b and not np.array_equal(x, b[k]):
            return k
    return None


def check_velocity_resolved(context, param, raw0: RawState, unchanged: bool, h: float, auto: float,
                            log: ExportLog):
    """A Velocity Step the scene's float32 data do not resolve makes every velocity exactly 0
    ('moves nothing'): when nothing at all changes within ±h of a user step, look at ±(automatic
    step) and refuse if something does change there."""
    if h == auto or not unchanged:
        return
    q0 = raw0.quantities()
    cache = {k: m for k, m in raw0.meshes.items() if m.rigid}
    for sgn in (1.0, -1.0):
        k = _first_change(q0, evaluate(context, param, raw0.p + sgn * auto, log, cache).quantities())
        if k is not None:
            raise ExportError(
                f"Velocity Step {h:g}: nothing in the scene changes between p0 - h and p0 + h, but "
                f"{_quantity_label(raw0, k)} ({k}) does within ±{auto:g}: the step is below what the "
                f"scene's 32-bit data resolve, so every velocity would be a silent 0; use a larger "
                f"Velocity Step (or 0 = automatic, {auto:g})")


def check_fd_resolved(raw0: RawState, deriv: dict, minus: RawState, plus: RawState, fd: float):
    """The states at ``p0 − h``, ``p0`` and ``p0 + h`` all identical while something moves:
    grad_fd would be ≡ 0 (a symmetric motion, ``abs(p)`` at 0, differs at ``p0`` and passes)."""
    qm = minus.quantities()
    if _first_change(qm, plus.quantities()) is not None or \
            _first_change(raw0.quantities(), qm) is not None:
        return
    moving = [k for k, v in deriv.items() if np.any(v != 0)]
    if moving:
        raise ExportError(
            f"FD Step {fd:g}: the scene at p0 - h, p0 and p0 + h is exactly the same (its 32-bit data "
            f"do not resolve so small a step), so grad_fd would be a silent 0 although "
            f"{_quantity_label(raw0, moving[0])} moves; use a larger FD Step")


def fd_zero_warning(result, fd_step: float):
    """``grad_fd`` exactly 0 everywhere although something moves with ``p``: with common random
    numbers no sample changed between ``p0 ± h`` (edges moved far less than a pixel), a silent
    zero the user must hear about — or nothing is lit at all (a black image), which it says
    instead.  Returns the warning or ``None``."""
    g = result.passes.get("grad_fd")
    moves = result.report.get("depends_on_p", {})
    what = [f"mesh '{m}'" for m in moves.get("meshes", [])] + (["the camera"] if moves.get("camera") else []) \
        + [f"light '{n}'" for n in moves.get("lights", [])] + [f"material '{n}'" for n in moves.get("materials", [])]
    if g is None or np.any(g != 0) or not what:
        return None
    rad = result.passes.get("radiance")
    if rad is not None and not np.any(rad != 0):
        return ("the image is black (no light reaches the camera: no light, or none with power, and a "
                "black world), so every gradient is 0; add a light or a world colour")
    return (f"grad_fd is exactly 0 everywhere although {', '.join(what[:3])} moves with p: over p0 ± "
            f"{fd_step:g} no sample saw a change (edges move far less than a pixel); use a larger FD Step")


def summarize_error(deriv: dict, err: dict) -> dict:
    """Per-quantity max error estimate and max |derivative| (JSON-able, for the report)."""
    out = {}
    for k, e in err.items():
        out[k] = {"max_error": float(np.max(e)) if e.size else 0.0,
                  "max_abs_velocity": float(np.max(np.abs(deriv[k]))) if e.size else 0.0}
    return out
