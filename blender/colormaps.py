"""Colour maps for the passes: pure numpy, no bpy (issue 6 §2-3), so they are testable anywhere.

Every function returns *display* values in [0, 1] (what the screen shows, sRGB-encoded), never
scene-linear values: the viewport overlay draws them with the plain ``IMAGE`` shader and the
Image Editor gets them as an ``sRGB`` byte image, so neither applies a view transform on top.

Maps (piecewise linear between anchors, so values at the anchors are exact):

* ``DIVERGING`` — signed scalars (gradients, divergences): ColorBrewer RdBu, blue < 0 < red,
  white-ish at 0, symmetric range ``±vmax``; ``vmax`` is the 99th percentile of ``|value|``
  unless given (one hot pixel must not wash out the rest).
* ``SEQUENTIAL`` — magnitudes (velocity magnitude, radiance luminance): viridis, ``[0, vmax]``.
* ``FLOW`` — image-space flow: HSV colour wheel, hue = direction on screen, saturation =
  ``|flow| / vmax``, value 1 (white = no motion).
* ``IMAGE`` — radiance as a picture: the sRGB transfer curve of the clipped linear RGB.

Non-finite inputs never go through silently: they are drawn in :data:`BAD_COLOR` and counted.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MODES = ("DIVERGING", "SEQUENTIAL", "FLOW", "IMAGE")
LUMA = np.array([0.2126, 0.7152, 0.0722])        # Rec.709 luminance of scene-linear RGB
BAD_COLOR = np.array([1.0, 0.0, 1.0])            # magenta: non-finite input


def _hex(*codes):
    return np.array([[int(c[i:i + 2], 16) / 255.0 for i in (0, 2, 4)] for c in codes])


# RdBu (ColorBrewer), at t = -1, -0.5, 0, 0.5, 1
DIVERGING_ANCHORS = _hex("2166ac", "92c5de", "f7f7f7", "f4a582", "b2182b")
DIVERGING_T = np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
# viridis (matplotlib), at t = 0, 0.25, 0.5, 0.75, 1
SEQUENTIAL_ANCHORS = _hex("440154", "3b528b", "21918c", "5ec962", "fde725")
SEQUENTIAL_T = np.array([0.0, 0.25, 0.5, 0.75, 1.0])


@dataclass
class Mapped:
    """A colour-mapped pass: ``rgb`` (H, W, 3) float32 display values, the range shown, the mode,
    and how many pixels were non-finite."""
    rgb: np.ndarray
    vmin: float
    vmax: float
    mode: str
    n_bad: int = 0
    label: str = ""


def _lut(t, ts, anchors):
    t = np.asarray(t, dtype=np.float64)
    return np.stack([np.interp(t, ts, anchors[:, c]) for c in range(3)], axis=-1)


def luminance(rgb):
    """Rec.709 luminance of (..., 3) scene-linear RGB (a signed linear combination for
    gradients, so ``d luminance / dp`` is the luminance of ``dI/dp``)."""
    rgb = np.asarray(rgb, dtype=np.float64)
    if rgb.ndim == 2:
        return rgb
    return rgb[..., :3] @ LUMA if rgb.shape[-1] >= 3 else rgb[..., 0]


def magnitude(v):
    """Euclidean norm over the last axis (velocities, flow)."""
    v = np.asarray(v, dtype=np.float64)
    return np.sqrt(np.sum(v * v, axis=-1)) if v.ndim == 3 else np.abs(v)


def robust_max(a, percentile=99.0):
    """The ``percentile``-th percentile of ``|a|`` over finite values (0 when there are none)."""
    a = np.abs(np.asarray(a, dtype=np.float64))
    a = a[np.isfinite(a)]
    if a.size == 0:
        return 0.0
    return float(np.percentile(a, float(percentile)))


def diverging(x, vmax):
    """Signed scalar → RdBu, ``-vmax`` blue, 0 near white, ``+vmax`` red (clipped beyond).
    ``vmax <= 0`` maps everything to the zero colour (an exactly zero gradient is white)."""
    x = np.asarray(x, dtype=np.float64)
    t = np.clip(x / vmax, -1.0, 1.0) if vmax > 0 else np.zeros_like(x)
    return _lut(np.nan_to_num(t), DIVERGING_T, DIVERGING_ANCHORS)


def sequential(x, vmax, vmin=0.0):
    """Scalar → viridis over ``[vmin, vmax]`` (clipped)."""
    x = np.asarray(x, dtype=np.float64)
    span = vmax - vmin
    t = np.clip((x - vmin) / span, 0.0, 1.0) if span > 0 else np.zeros_like(x)
    return _lut(np.nan_to_num(t), SEQUENTIAL_T, SEQUENTIAL_ANCHORS)


def hsv_to_rgb(h, s, v):
    """Vectorised HSV → RGB, ``h`` in turns [0, 1)."""
    h = np.mod(h, 1.0) * 6.0
    i = np.floor(h).astype(int) % 6
    f = h - np.floor(h)
    p, q, t = v * (1 - s), v * (1 - s * f), v * (1 - s * (1 - f))
    r = np.choose(i, [v, q, p, p, t, v])
    g = np.choose(i, [t, v, v, q, p, p])
    b = np.choose(i, [p, p, t, v, v, q])
    return np.stack([r, g, b], axis=-1)


def flow_wheel(flow, vmax):
    """Image flow (..., ≥2): channel 0 along columns (right), channel 1 along rows (*down*, as
    the core stores images top row first).  Hue is the direction *on screen* measured
    counter-clockwise from +x (right = red, up = 1/4 turn = chartreuse, left = cyan, down =
    violet); saturation ``|flow| / vmax`` (clipped); zero motion is white."""
    flow = np.asarray(flow, dtype=np.float64)
    fx, fy_down = flow[..., 0], flow[..., 1]
    ang = np.arctan2(-fy_down, fx)                      # screen y points up
    mag = np.hypot(fx, fy_down)
    s = np.clip(mag / vmax, 0.0, 1.0) if vmax > 0 else np.zeros_like(mag)
    return hsv_to_rgb(np.nan_to_num(ang) / (2 * np.pi), np.nan_to_num(s), np.ones_like(mag))


def srgb_encode(x):
    """Scene-linear [0, 1] → sRGB display value (IEC 61966-2-1)."""
    x = np.clip(np.nan_to_num(np.asarray(x, dtype=np.float64)), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


#: passes that are image velocities (px per unit p; R along columns, G along rows downward)
FLOWS = ("flow", "warp_field")


def auto_mode(pass_name: str, data=None) -> str:
    """The map a pass is shown with by default: ``flow`` and ``warp_field`` (both image velocities,
    px per unit p) → FLOW, velocities and radiance →
    SEQUENTIAL (magnitude, luminance), gradients and divergences → DIVERGING; an unknown pass
    is DIVERGING if it has negative values, else SEQUENTIAL."""
    if pass_name in FLOWS:
        return "FLOW"
    if pass_name.startswith("velocity") or pass_name == "radiance":
        return "SEQUENTIAL"
    if pass_name.startswith(("grad_", "divergence")):
        return "DIVERGING"
    if data is not None and np.any(np.asarray(data) < 0):
        return "DIVERGING"
    return "SEQUENTIAL"


def scalar_of(pass_name: str, data, mode: str):
    """The scalar a pass is mapped through: magnitude for velocities and flow, luminance for
    everything else (radiance, gradients; a grey divergence pass (d, d, d) gives d)."""
    if mode == "SEQUENTIAL" and (pass_name.startswith("velocity") or pass_name in FLOWS):
        return magnitude(data), "|v|" if pass_name.startswith("velocity") else f"|{pass_name}|"
    if mode == "DIVERGING" and pass_name in FLOWS:
        return np.asarray(data, dtype=np.float64)[..., 0], f"{pass_name} x"
    return luminance(data), "luminance"


def colorize(pass_name: str, data, mode: str = "AUTO", vmax=None, percentile: float = 99.0) -> Mapped:
    """Colour-map one pass ((H, W) or (H, W, C), top row first) → :class:`Mapped`.

    ``vmax`` None/≤0 = automatic: ``percentile`` of ``|scalar|`` (FLOW: of ``|flow|``; IMAGE:
    unused, radiance is shown as is).  The range is symmetric for DIVERGING."""
    data = np.asarray(data, dtype=np.float64)
    if data.ndim == 2:
        data = data[:, :, None]
    if mode == "AUTO":
        mode = auto_mode(pass_name, data)
    if mode not in MODES:
        raise ValueError(f"unknown colour map {mode!r}; choose from AUTO, {', '.join(MODES)}")
    bad = ~np.all(np.isfinite(data), axis=-1)
    manual = vmax is not None and np.isfinite(vmax) and vmax > 0
    if mode == "FLOW":
        f = data[..., :2] if data.shape[-1] >= 2 else np.concatenate([data, 0 * data], -1)
        vm = float(vmax) if manual else robust_max(magnitude(f)[~bad], percentile)
        rgb, lo, label = flow_wheel(f, vm), 0.0, "|flow|"
    elif mode == "IMAGE":
        c = data[..., :3] if data.shape[-1] >= 3 else np.repeat(data[..., :1], 3, -1)
        vm = float(vmax) if manual else 1.0
        rgb, lo, label = srgb_encode(c / vm), 0.0, "linear RGB"
    else:
        x, label = scalar_of(pass_name, data, mode)
        vm = float(vmax) if manual else robust_max(x[~bad], percentile)
        if mode == "DIVERGING":
            rgb, lo = diverging(x, vm), -vm
        else:
            rgb, lo = sequential(x, vm), 0.0
    rgb = np.where(bad[..., None], BAD_COLOR, rgb)
    return Mapped(rgb.astype(np.float32), float(lo), float(vm), mode, int(bad.sum()), label)


def colorbar(mode: str, n: int = 256, vmax: float = 1.0) -> np.ndarray:
    """(n, 3) display colours of the bar from the low end to the high end of the range
    (FLOW: full-saturation hues around the wheel, 0 → 1 turn)."""
    t = np.linspace(0.0, 1.0, n)
    if mode == "DIVERGING":
        return diverging(2 * t - 1, 1.0).astype(np.float32)
    if mode == "SEQUENTIAL":
        return sequential(t, 1.0).astype(np.float32)
    if mode == "FLOW":
        return hsv_to_rgb(t, np.ones(n), np.ones(n)).astype(np.float32)
    if mode == "IMAGE":
        return np.repeat(srgb_encode(t)[:, None], 3, 1).astype(np.float32)
    raise ValueError(f"unknown colour map {mode!r}")


def rgba(rgb, alpha: float = 1.0) -> np.ndarray:
    """(H, W, 3) → (H, W, 4) float32 with constant alpha (the overlay's opacity)."""
    rgb = np.asarray(rgb, dtype=np.float32)
    out = np.empty(rgb.shape[:-1] + (4,), dtype=np.float32)
    out[..., :3] = rgb
    out[..., 3] = float(np.clip(alpha, 0.0, 1.0))
    return out


def format_range(m: Mapped) -> tuple:
    """Short labels for the two ends of the colour bar."""
    def f(x):
        return f"{x:.3g}"
    if m.mode == "FLOW":
        return ("direction", f"|flow| {f(m.vmax)} px/p")
    return (f(m.vmin), f(m.vmax))
