"""The stored report as the panels read it (issue 6 §3-4, issue 11 §5).

A run's report lives in ``scene.path_warp.report_json`` (saved with the file); :func:`report`
parses it once per distinct string.  The report is data from disk or from an older version, so
every reader here takes whatever shape it finds: a field of the wrong type (a string where
seconds should be, a list where a table should be) reads as absent — a panel shows "—", it never
raises in ``draw()``.  No bpy here: the functions take the settings object (anything with
``report_json``).
"""
from __future__ import annotations

import json
import math

#: the result datablocks' names start with this (``PathWarp <pass>``, :mod:`.images`)
IMAGE_PREFIX = "PathWarp "

_cache = {"text": None, "report": {}}
_stale = {}        # owner (scene) name -> passes listed in the report whose images are missing


def report(settings) -> dict:
    """The parsed report of ``settings.report_json`` ({} when there is none or it is broken)."""
    text = getattr(settings, "report_json", "") or ""
    if text != _cache["text"]:
        try:
            rep = json.loads(text) if text else {}
        except ValueError:
            rep = {"warnings": ["the stored report is not valid JSON"]}
        _cache["text"], _cache["report"] = text, rep if isinstance(rep, dict) else {}
    return _cache["report"]


def clear():
    _cache["text"], _cache["report"] = None, {}
    _stale.clear()


def _dict(x) -> dict:
    return x if isinstance(x, dict) else {}


def _list(x) -> list:
    return x if isinstance(x, list) else []


def number(x):
    """``x`` as a float when it is a real number (not a bool), else ``None``."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return None
    return float(x)


def _owner(settings):
    return getattr(getattr(settings, "id_data", None), "name", None)


def set_stale(settings, missing):
    """Record which passes of the stored report have no image (after a file was opened)."""
    if missing:
        _stale[_owner(settings)] = list(missing)
    else:
        _stale.pop(_owner(settings), None)


def stale(settings) -> list:
    """Passes listed in the stored report whose images did not come back ([] = results intact)."""
    return list(_stale.get(_owner(settings), []))


def pass_names(settings) -> list:
    return [str(n) for n in _dict(report(settings).get("passes"))]


def has_passes(settings) -> bool:
    """The stored report holds a compute's passes (an error report alone has none)."""
    return bool(pass_names(settings))


def pass_seconds(rep: dict, name: str):
    """``(seconds, shared)`` of a pass from the core's structured timings
    (``report["seconds"]["passes"][name]``: the wall seconds of the steps that made it, and the
    passes made in the same steps), or ``(None, False)`` when the report has none."""
    entry = _dict(_dict(_dict(rep.get("seconds")).get("passes")).get(name))
    sec = number(entry.get("seconds"))
    if sec is None:
        return None, False
    return sec, bool(entry.get("shared_with"))


def stats_rows(settings) -> list:
    """One dict per pass: name, min, max, rms, seconds, shared (the Image Editor panel's table)."""
    rep = report(settings)
    rows = []
    for name, st in _dict(rep.get("passes")).items():
        st = _dict(st)
        sec, shared = pass_seconds(rep, name)
        rows.append({"name": str(name), "min": st.get("min"), "max": st.get("max"), "rms": st.get("rms"),
                     "seconds": sec, "shared": shared})
    return rows


def warnings(settings) -> list:
    return [str(w) for w in _list(report(settings).get("warnings"))]


def left_out(settings) -> list:
    """The core's ``left_out`` strings and the exporter's ``{name, kind, reason}`` entries, as text."""
    rep = report(settings)
    out = [str(x) for x in _list(rep.get("left_out"))]
    for x in _list(_dict(rep.get("exporter")).get("left_out")):
        if isinstance(x, dict):
            out.append(f"{x.get('kind', '')} {x.get('name', '')}: {x.get('reason', '')}".strip())
        else:
            out.append(str(x))
    return out


def timings(settings) -> list:
    """``(label, seconds)``: Blender-side steps (export, restore, images) and core stages; an
    entry whose seconds are not a number is ``(label, None)``."""
    rep = report(settings)
    out = [(f"blender {k}", number(v))
           for k, v in _dict(_dict(rep.get("blender")).get("seconds")).items()]
    out += [(str(k), number(v)) for k, v in _dict(_dict(rep.get("seconds")).get("wall")).items()]
    return out


def _error_report(settings) -> dict:
    er = report(settings).get("error_report")
    return {"rows": er} if isinstance(er, list) else _dict(er)


def error_table(settings):
    """``(columns, rows)`` of ``report["error_report"]`` (a list of dicts, or ``{"rows": [...]}``),
    ``None`` when absent.  Columns: the keys of the rows in first-seen order."""
    rows = [r for r in _list(_error_report(settings).get("rows")) if isinstance(r, dict)]
    if not rows:
        return None
    cols = []
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    return cols, rows


def error_notes(settings) -> list:
    """The error report's quality notes (reference noise, few samples …): its warnings."""
    return [str(n) for n in _list(_error_report(settings).get("notes"))]


def summary(settings) -> str:
    """The short text of the stored compute (``scene.path_warp.last_report``): its passes, how many
    warnings, where it was written; '' without one.  Derived from the report, so it is never out
    of step with it and nothing but the report is saved."""
    names = pass_names(settings)
    if not names:
        return ""
    rep = report(settings)
    out = _dict(_dict(_dict(rep.get("blender")).get("settings"))).get("output_dir_used")
    n = len(warnings(settings))
    text = f"{len(names)} passes: {', '.join(IMAGE_PREFIX + x for x in names)}\n{n} warnings"
    return text + (f"\nwritten to {out}" if out else "")


def samples_line(rep: dict) -> str:
    """Which sample count each part of the run used (the report's ``samples`` section,
    :mod:`..core.samples`): '' when the report has none."""
    s = _dict(rep.get("samples"))
    passes = _dict(s.get("passes"))
    n = {k: number(s.get(k)) for k in ("image_spp", "primary_spp", "shadow_spp", "fd_spp")}
    if n["image_spp"] is None:
        return ""
    parts = [f"image {n['image_spp']:.0f}"]
    if ("grad_boundary" in passes or "grad_total" in passes) and None not in (n["primary_spp"], n["shadow_spp"]):
        parts += [f"silhouettes {n['primary_spp']:.0f}", f"shadow edges {n['shadow_spp']:.0f}"]
    if "grad_fd" in passes and n["fd_spp"] is not None:
        parts.append(f"fd {n['fd_spp']:.0f}")
    how = "auto pilot" if isinstance(s.get("pilot"), dict) else str(s.get("split", "")).lower()
    return f"samples: {', '.join(parts)}" + (f" ({how})" if how else "")


def fmt(x) -> str:
    """Compact number for a panel cell."""
    if x is None:
        return "—"
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return str(x)
    if not math.isfinite(x):
        return str(x)
    return f"{x:.4g}"
