"""What the panels draw from: the last report, parsed once (issue 6 §3-4).

The report lives in ``scene.path_warp.report_json`` (saved with the file); parsing it on every
redraw would be wasteful, so :func:`report` caches the parsed dict by the string itself.  No bpy
here: the functions take the settings object (anything with ``report_json``) or a dict.
"""
from __future__ import annotations

import json
import math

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
    return list(report(settings).get("passes", {}))


def pass_seconds(rep: dict, name: str):
    """``(seconds, shared)`` of a pass from the core's structured timings
    (``report["seconds"]["passes"][name]``: the wall seconds of the steps that made it, and the
    passes made in the same steps), or ``(None, False)`` when the report has none."""
    entry = (rep.get("seconds", {}) or {}).get("passes", {}).get(name)
    if not isinstance(entry, dict):
        return None, False
    sec = entry.get("seconds")
    if isinstance(sec, bool) or not isinstance(sec, (int, float)):
        return None, False
    return float(sec), bool(entry.get("shared_with"))


def stats_rows(settings) -> list:
    """One dict per pass: name, min, max, rms, seconds, shared (the Image Editor panel's table)."""
    rep = report(settings)
    rows = []
    for name, st in rep.get("passes", {}).items():
        sec, shared = pass_seconds(rep, name)
        rows.append({"name": name, "min": st.get("min"), "max": st.get("max"), "rms": st.get("rms"),
                     "seconds": sec, "shared": shared})
    return rows


def warnings(settings) -> list:
    rep = report(settings)
    return list(rep.get("warnings", []))


def left_out(settings) -> list:
    """The core's ``left_out`` strings and the exporter's ``{name, kind, reason}`` entries, as text."""
    rep = report(settings)
    out = [str(x) for x in rep.get("left_out", [])]
    for x in rep.get("exporter", {}).get("left_out", []) or []:
        if isinstance(x, dict):
            out.append(f"{x.get('kind', '')} {x.get('name', '')}: {x.get('reason', '')}".strip())
        else:
            out.append(str(x))
    return out


def timings(settings) -> list:
    """``(label, seconds)``: Blender-side steps (export, restore, images) and core stages."""
    rep = report(settings)
    out = [(f"blender {k}", float(v)) for k, v in rep.get("blender", {}).get("seconds", {}).items()]
    out += [(k, float(v)) for k, v in rep.get("seconds", {}).get("wall", {}).items()]
    return out


def error_table(settings):
    """``(columns, rows)`` of ``report["error_report"]`` (a list of dicts, or ``{"rows": [...]}``),
    ``None`` when absent.  Columns: the keys of the rows in first-seen order."""
    er = report(settings).get("error_report")
    if not er:
        return None
    rows = er.get("rows", []) if isinstance(er, dict) else er
    rows = [r for r in rows if isinstance(r, dict)]
    if not rows:
        return None
    cols = []
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    return cols, rows


def fmt(x) -> str:
    """Compact number for a panel cell."""
    if x is None:
        return "—"
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return str(x)
    if not math.isfinite(x):
        return str(x)
    return f"{x:.4g}"
