"""Image textures read at surface points, on dual numbers (DESIGN §3), as Cycles samples them.

A textured BSDF input is ``T(M(uv(b)))``: the barycentric labels ``b`` of the surface point,
the UV map interpolated at them (``uv = Σ_v b_v uv_v``, per-corner UVs), an affine Mapping node
``M`` and the image lookup ``T`` (Closest / Linear / Cubic, extension REPEAT / EXTEND / CLIP /
MIRROR, Cycles' conventions: texel ``k`` covers ``[k, k+1)/W``; Linear and Cubic interpolate
between texel centres, Cubic with uniform B-spline weights; CLIP reads texels outside the image
as zero, so Linear and Cubic fade out beyond the border; byte images in sRGB are decoded to
linear after interpolation).

Material form (DESIGN §3): a path vertex is a material point — a triangle and its labels — and
a texture painted on the surface moves with it, so the texture needs **no gradient of its own**
for the interior term: along the ``"material"`` tangent the labels are constant and so is
``T``.  Two things do carry derivatives through here:

* the seed's route (:mod:`core.pathwarp`): its Eulerian ``∂/∂p`` and the directional
  derivatives ``t1``, ``t2`` slide the labels over the surface (:class:`core.surface.
  SurfaceVertex` ``labels``), so the lookup is differentiable in the labels — the chain
  labels → UV → texel interpolation — and the texture's spatial derivative enters both the
  Eulerian term and ``∇·(g v)``, where it cancels (Reynolds): ``grad_pathwarp`` equals
  ``grad_interior`` with textures too.  Closest interpolation is piecewise constant (slope 0
  a.e.); its texel edges are fixed to the material, so they need no boundary term either;
* a Mapping node whose location / rotation / scale depends on ``p`` moves the texture *over*
  the surface: ``d_uv_matrix`` enters as a parameter tangent.  With Linear or Cubic
  interpolation that is an ordinary interior derivative; with Closest the texel edges slide
  over the material, a discontinuity no estimator but ``fd`` sees (the exporter warns).
"""
from __future__ import annotations

import numpy as np

from .dual import Dual, chain, lift, param

#: luminance of linear Rec.709 / sRGB primaries (Cycles' colour → float conversion, rgb_to_y):
#: the coefficients Cycles 5.0 uses with Blender's OCIO config, measured (an Emission Strength
#: fed by pure red, green, blue: 0.21263912, 0.71516913, 0.07219276; the textbook 0.2126729,
#: 0.7151522, 0.0721750 are 1.6e-4 off on red), normalised so that grey stays grey
RGB_TO_Y = np.array([0.21263912, 0.71516913, 0.07219276]) / 1.00000101


def srgb_to_linear(c) -> Dual:
    """Cycles' ``color_srgb_to_linear`` elementwise (negative values → 0), on duals."""
    c = lift(c)
    v = c.v
    lo = v < 0.04045
    base = np.maximum((v + 0.055) / 1.055, 0.0)
    value = np.where(lo, np.where(v < 0, 0.0, v / 12.92), base ** 2.4)
    slope = np.where(lo, np.where(v < 0, 0.0, 1.0 / 12.92), 2.4 / 1.055 * base ** 1.4)
    return chain(c, value, slope)


def _wrap(i: np.ndarray, n: int, extension: str):
    """Texel indices ``i`` → valid indices and a mask (False: reads zero, CLIP outside)."""
    if extension == "REPEAT":
        return np.mod(i, n), None
    if extension == "EXTEND":
        return np.clip(i, 0, n - 1), None
    if extension == "CLIP":
        return np.clip(i, 0, n - 1), (i >= 0) & (i < n)
    if extension == "MIRROR":
        m = np.mod(i, 2 * n)
        return np.where(m >= n, 2 * n - 1 - m, m), None
    raise ValueError(f"unknown texture extension {extension!r}")


def _bspline(t: Dual):
    """Uniform cubic B-spline weights of the four texels around ``t`` ∈ [0, 1) (Cycles' Cubic)."""
    t2 = t * t
    t3 = t2 * t
    return [((1.0 / 6.0) - 0.5 * t + 0.5 * t2 - (1.0 / 6.0) * t3),
            ((2.0 / 3.0) - t2 + 0.5 * t3),
            ((1.0 / 6.0) + 0.5 * t + 0.5 * t2 - 0.5 * t3),
            (1.0 / 6.0) * t3]


def sample(texture, u: Dual, v: Dual, interpolation: str = "Linear", extension: str = "REPEAT") -> Dual:
    """RGB (n,3) of ``texture`` (:class:`core.scene.Texture`) at texture coordinates ``(u, v)``
    (duals (n,)), linear colour (sRGB byte images decoded after interpolation)."""
    # the texels a lookup reads, gathered from the stored float32 image and widened (exactly):
    # a whole 4K image in float64 would be 400 MB made again at every call
    px = texture.pixels
    H, W = px.shape[:2]
    grey = px.shape[2] < 3
    u, v = lift(u), lift(v)

    def texel(ix, iy):
        x, okx = _wrap(ix, W, extension)
        y, oky = _wrap(iy, H, extension)
        t = px[y, x, :1] if grey else px[y, x, :3]
        t = np.repeat(t, 3, axis=1).astype(np.float64) if grey else t.astype(np.float64)
        ok = okx if oky is None else oky if okx is None else okx & oky
        return t if ok is None else t * ok[:, None]

    if interpolation == "Closest":
        out = Dual(texel(np.floor(u.v * W).astype(np.int64), np.floor(v.v * H).astype(np.int64)))
    else:
        x, y = u * W - 0.5, v * H - 0.5
        ix, iy = np.floor(x.v).astype(np.int64), np.floor(y.v).astype(np.int64)
        tx, ty = (x - ix).col(), (y - iy).col()
        if interpolation == "Linear":
            out = (1.0 - ty) * ((1.0 - tx) * texel(ix, iy) + tx * texel(ix + 1, iy)) + \
                ty * ((1.0 - tx) * texel(ix, iy + 1) + tx * texel(ix + 1, iy + 1))
        elif interpolation == "Cubic":
            wu, wv = _bspline(tx), _bspline(ty)
            out = None
            for a in range(4):
                row = None
                for b in range(4):
                    term = wu[b] * texel(ix + b - 1, iy + a - 1)
                    row = term if row is None else row + term
                term = wv[a] * row
                out = term if out is None else out + term
        else:
            raise ValueError(f"unknown texture interpolation {interpolation!r}")
    return srgb_to_linear(out) if texture.srgb else out


def surface_uv(corner_uv: np.ndarray, labels: Dual):
    """``(u, v)`` duals (n,) at barycentric labels ``labels`` (n,3) of triangles with corner
    UVs ``corner_uv`` (n,3,2)."""
    uv = lift(labels)[:, 0:1] * corner_uv[:, 0] + lift(labels)[:, 1:2] * corner_uv[:, 1] + \
        lift(labels)[:, 2:3] * corner_uv[:, 2]
    return uv[:, 0], uv[:, 1]


def mapped(tmap, u: Dual, v: Dual, pk=None):
    """The Mapping node of a :class:`core.scene.TextureMap`: ``[u', v'] = A [u, v] + b``, with
    ``A | b`` depending on ``p`` along the parameter tangents ``pk``."""
    A = param(tmap.uv_matrix, tmap.d_uv_matrix, pk)
    return (A[0, 0] * u + A[0, 1] * v + A[0, 2], A[1, 0] * u + A[1, 1] * v + A[1, 2])


def read(textures, tmap, corner_uv: np.ndarray, labels: Dual, pk=None) -> Dual:
    """The value of texture map ``tmap`` at the surface points: RGB (n,3) for a colour input,
    the luminance (n,) for a float input (roughness, metallic)."""
    u, v = mapped(tmap, *surface_uv(corner_uv, labels), pk)
    rgb = sample(textures[tmap.texture], u, v, tmap.interpolation, tmap.extension)
    if tmap.input == "color":
        return rgb
    return (rgb * RGB_TO_Y).sum(axis=-1)
