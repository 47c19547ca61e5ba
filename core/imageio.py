"""Results to disk: EXR (RGB float32, top row first) through OpenImageIO, PNG previews, report.

OpenImageIO is imported only when a file is written (DESIGN §8).  Previews are for eyes, not for
numbers: ``radiance`` is shown with the sRGB transfer curve, signed passes with a diverging map
around zero at the 99th percentile of ``|value|``.
"""
from __future__ import annotations

import json

import numpy as np

from .report import json_default

SIGNED_PREFIXES = ("grad_", "divergence", "velocity", "flow")


def write_exr(path, img: np.ndarray) -> None:
    import OpenImageIO as oiio
    img = np.ascontiguousarray(img, dtype=np.float32)
    h, w, c = img.shape
    spec = oiio.ImageSpec(w, h, c, "float")
    spec.channelnames = ("R", "G", "B", "A")[:c] if c in (3, 4) else tuple(f"C{i}" for i in range(c))
    out = oiio.ImageOutput.create(str(path))
    if out is None:
        raise OSError(f"cannot write {path}: {oiio.geterror()}")
    try:
        if not out.open(str(path), spec):
            raise OSError(f"cannot write {path}: {out.geterror()}")
        out.write_image(img)
    finally:
        out.close()


def read_exr(path) -> np.ndarray:
    import OpenImageIO as oiio
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise OSError(f"cannot read {path}: {oiio.geterror()}")
    try:
        return np.asarray(inp.read_image("float"))
    finally:
        inp.close()


def srgb(x):
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def diverging(v, vmax=None):
    """Blue (negative) – white (0) – red (positive) on the luminance of ``v``, range ±vmax."""
    y = v.mean(axis=2) if v.ndim == 3 else v
    if vmax is None:
        vmax = float(np.percentile(np.abs(y), 99)) if y.size else 0.0
    t = np.clip(y / vmax, -1, 1) if vmax > 0 else np.zeros_like(y)
    pos, neg = np.clip(t, 0, 1), np.clip(-t, 0, 1)
    rgb = np.stack([1 - neg, 1 - pos - neg, 1 - pos], axis=-1)
    return rgb


def preview(name: str, img: np.ndarray) -> np.ndarray:
    """8-bit preview (H, W, 3) of a pass."""
    rgb = diverging(img) if name.startswith(SIGNED_PREFIXES) else srgb(img)
    return (np.clip(rgb, 0, 1) * 255 + 0.5).astype(np.uint8)


def write_png(path, rgb8: np.ndarray) -> None:
    import OpenImageIO as oiio
    h, w, c = rgb8.shape
    out = oiio.ImageOutput.create(str(path))
    if out is None or not out.open(str(path), oiio.ImageSpec(w, h, c, "uint8")):
        raise OSError(f"cannot write {path}: {oiio.geterror()}")
    try:
        out.write_image(np.ascontiguousarray(rgb8))
    finally:
        out.close()


def finite(img: np.ndarray) -> tuple:
    """``(image with every non-finite value set to 0, number of pixels that had one)``."""
    img = np.asarray(img)
    bad = ~np.isfinite(img)
    if not bad.any():
        return img, 0
    return np.where(bad, 0, img).astype(img.dtype), int(bad.reshape(*img.shape[:2], -1).any(axis=2).sum())


def write_outputs(out_dir, result, extra_report=None, run_info=None) -> list:
    """``<pass>.exr``, ``<pass>.png`` and ``report.json`` into ``out_dir`` as one whole run
    (:class:`core.outdir.Run`: written beside it, then swapped in; a failure changes nothing);
    ``report.json["run"]`` says which run (and ``run_info``, a dict, receives the same).
    Non-finite pixels are written as 0 and counted in ``run["nonfinite_pixels"]``.  Returns the
    final paths."""
    from .outdir import Run
    report = dict(result.report)
    if extra_report:
        report.update(extra_report)
    bad = {}
    with Run(out_dir, "passes") as run:
        for name, img in result.passes.items():
            img, n = finite(img)
            if n:
                bad[name] = n
            write_exr(run.path(f"{name}.exr"), img)
            write_png(run.path(f"{name}.png"), preview(name, img))
        report["run"] = dict(run.info(), folder=run.target, nonfinite_pixels=bad)
        with open(run.path("report.json"), "w") as f:
            json.dump(report, f, indent=2, default=json_default)
    if run_info is not None:
        run_info.update(report["run"])
    return [run.final_path(n) for n in run.files]

