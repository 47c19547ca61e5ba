"""The output folder, checked before the work and written as one whole run (issue 10 §7-8, §11).

:func:`folder` is what both operators call first, before anything is exported or any image in
``bpy.data`` is replaced: it resolves the setting (``scene.path_warp.output_dir``, else the
add-on preference *Default Output Folder*) and refuses, with the setting and the reason,

* ``//…`` (relative to the .blend) while the .blend has never been saved: Blender would resolve
  it against the process's working directory, somewhere the user did not choose.  The choice
  here is to refuse, not to fall back to Blender's temp folder (results there vanish unseen);
  the message says to save the file or give an absolute folder;
* whatever :func:`core.outdir.check` refuses: a path under a file, a file in its place, a folder
  (or its parent) that cannot be written, a mount point, a folder holding the user's own files.

:func:`write_passes` writes the compute's files through :func:`core.imageio.write_outputs`
(written beside the folder and swapped in: a failure changes nothing).
"""
from __future__ import annotations

import bpy

from ..blender import preferences
from ..core import outdir
from .export import ExportError

SETTING = "Output Directory (scene.path_warp.output_dir)"
PREFERENCE = "the add-on preference Default Output Folder"


class OutputFolderError(ExportError):
    """The output folder cannot take a run; names the setting and the reason."""


def raw_setting(context, s) -> tuple:
    """``(text as typed, which setting it came from)``; ``('', None)`` when both are empty."""
    if s.output_dir:
        return s.output_dir, SETTING
    p = preferences.get(context)
    if p is not None and p.output_dir:
        return p.output_dir, PREFERENCE
    return "", None


def folder(context, s) -> str:
    """The absolute output folder ('' = none set), checked; raises :class:`OutputFolderError`."""
    raw, where = raw_setting(context, s)
    if not raw:
        return ""
    if raw.startswith("//") and not bpy.data.filepath:
        raise OutputFolderError(
            f"{where} '{raw}' is relative to the .blend file ('//'), but this file has never been "
            f"saved, so there is no folder to be relative to: save the .blend first, or give an "
            f"absolute folder")
    path = bpy.path.abspath(raw)
    try:
        return outdir.check(path)
    except outdir.OutputFolderError as e:
        raise OutputFolderError(f"{where}: {e}") from None


def write_passes(out: str, result, extra: dict, run_info: dict | None = None) -> list:
    """The compute's ``<pass>.exr``, ``<pass>.png`` and ``report.json`` as one whole run; returns
    the final paths, ``run_info`` receives the run's id, folder and files.  Raises ``OSError``
    (nothing in the folder changed)."""
    from ..core import imageio
    return imageio.write_outputs(out, result, extra_report=extra, run_info=run_info)
