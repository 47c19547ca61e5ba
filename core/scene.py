"""The core scene model: plain numpy arrays, no Blender (DESIGN §2, §9).

A :class:`Scene` is the state of the scene at one parameter value ``p`` together with the
derivatives w.r.t. ``p`` of everything that can move: per-vertex velocities ``V = ∂H/∂p``
(world units per unit ``p``, linear inside each triangle), and the derivatives of the camera,
light and material quantities.  Everything is world space, float64.

Conventions (DESIGN §2):

* Meshes are triangle soups per object, exactly what Blender renders (evaluated, world space).
  Faces are flat: every geometric quantity uses the face's geometric normal, whose orientation is
  the counter-clockwise winding of ``triangles``.  ``corner_normals`` are for shading only, and
  ``d_corner_normals`` (optional) is their material derivative ``∂n/∂p`` (each corner rides with
  its vertex).  Render flags as in Cycles: ``visible_camera`` (camera rays see the mesh),
  ``visible_shadow`` (it casts shadows), ``terminator_offset`` (Cycles' per-object shadow
  terminator geometry offset, 0 = off).
* The camera sees depths ``clip_start ≤ z ≤ clip_end`` along its axis (Cycles' clipping planes).
* Lights in Cycles' units (measured against Cycles: tests/test_addon_lights.py):

  - point light of power ``P`` W and radius 0: radiant intensity ``P c/(4π)`` W/sr; with a radius
    ``r`` it is a sphere (``soft_falloff=False``) or, Cycles' default, a disk of radius ``r``
    facing the shading point, of radiance ``P c/(4π² r²)`` either way;
  - spot light: a point light whose emission is scaled by Cycles' cone falloff
    ``smoothstep((cos∠ − cos(size/2)) / ((1 − cos(size/2))·blend))``, the angle measured in the
    light's own (possibly non-uniformly scaled) frame ``matrix``;
  - area light (SQUARE, RECTANGLE, DISK, ELLIPSE) spanned by the world matrix's x and y columns
    times ``size`` (and ``size_y``), emitting along its −Z on one side only, radiance
    ``P c/(π A)``, scaled by Cycles' spread falloff when ``spread < π``;
  - sun: ``strength`` is irradiance in W/m² on a surface facing it; ``direction`` is the
    direction the light travels (Blender's sun local −Z); with an ``angle`` it is a disk of
    radiance ``E c/(π sin²(angle/2))`` of that angular diameter.

  ``normalize=False`` is Blender's *Normalize* off (the power is not divided by the light's area).
* Materials: emitted radiance ``emission`` (colour × strength) plus the BSDF of their flattened
  node tree, ``bsdfs`` (:class:`Bsdf`: Principled, Diffuse, Glossy or Metallic nodes, each with
  the product of the Mix Shader factors above it as ``weight``); without ``bsdfs`` a material is
  diffuse ``albedo/π`` (older scene files).  Image textures (:class:`Texture`) are read at the
  surface point's UV (``Mesh.uv``, per corner) through a :class:`TextureMap` on a BSDF input.
  The emission lights the scene from both sides (``emission_sampling`` says which sides
  next-event estimation samples, as Cycles' material setting; the image does not depend on it).
* ``background`` is the world's constant radiance (colour × strength): what rays that miss
  everything see, and a light; ``environment`` (optional) replaces it by an equirectangular
  image × strength.  ``background_camera=False`` is Cycles' world Ray Visibility > Camera off:
  camera rays that miss see black, while the world still lights the scene (bounces and
  next-event estimation see it).

:func:`Scene.validate` checks shapes, dtypes and finiteness and names the offending object.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np

from .errors import SceneError  # noqa: F401  (re-exported: the scene model's error)

SENSOR_FITS = ("AUTO", "HORIZONTAL", "VERTICAL")
#: Largest coordinate (world units, any axis) of a rendered vertex, the camera or a point light.
#: Embree intersects in float32, where a triangle's determinants grow as the cube of its
#: coordinates: beyond (float32 max)^(1/3) ≈ 7e12 they overflow and the triangle silently
#: vanishes (measured: a unit square scaled by 3e12 is hit, by 7e12 never).  Such input is
#: refused by name rather than rendered wrong.
MAX_COORDINATE = 1e12
# The least a render holds at once: the film's accumulator and the finished image, each (H, W, 3)
# float64 (every estimator needs at least this; passes and samples come on top).
IMAGE_COPIES = 2
BYTES_PER_PIXEL = 3 * 8


def physical_memory() -> Optional[int]:
    """Bytes of physical memory of this machine (``None`` when the OS does not say)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        return None


def image_memory(width: int, height: int) -> int:
    """Bytes the smallest render of a ``width`` × ``height`` image needs (see IMAGE_COPIES)."""
    return IMAGE_COPIES * BYTES_PER_PIXEL * int(width) * int(height)
EMISSION_SAMPLING = ("AUTO", "NONE", "FRONT", "BACK", "FRONT_BACK")




def _vec(x, n=3):
    return np.asarray(x, dtype=np.float64).reshape(n)


@dataclass
class Camera:
    """A Blender perspective camera (``bpy.types.Camera`` + render settings).

    ``matrix_world`` is the camera object's world matrix (its scale is ignored, as in Cycles);
    the camera looks along its local −Z with +Y up.  ``resolution_x/y`` are the rendered pixel
    counts (resolution percentage already applied).  ``d_matrix_world``, ``d_lens`` and
    ``d_shift_x/y`` are derivatives w.r.t. ``p``.
    """

    lens: float = 50.0
    sensor_width: float = 36.0
    sensor_height: float = 24.0
    sensor_fit: str = "AUTO"
    shift_x: float = 0.0
    shift_y: float = 0.0
    resolution_x: int = 64
    resolution_y: int = 64
    pixel_aspect_x: float = 1.0
    pixel_aspect_y: float = 1.0
    matrix_world: np.ndarray = field(default_factory=lambda: np.eye(4))
    d_matrix_world: np.ndarray = field(default_factory=lambda: np.zeros((4, 4)))
    d_lens: float = 0.0
    d_shift_x: float = 0.0
    d_shift_y: float = 0.0
    name: str = "Camera"
    clip_start: float = 0.0       # depth (along the view axis) of the near clipping plane
    clip_end: float = np.inf      # depth of the far clipping plane

    def __post_init__(self):
        self.matrix_world = np.asarray(self.matrix_world, dtype=np.float64)
        self.d_matrix_world = np.asarray(self.d_matrix_world, dtype=np.float64)
        self.clip_start, self.clip_end = float(self.clip_start), float(self.clip_end)

    @property
    def clips(self) -> bool:
        return self.clip_start > 0 or np.isfinite(self.clip_end)

    @property
    def moves(self) -> bool:
        return bool(np.any(self.d_matrix_world != 0) or self.d_lens != 0 or self.d_shift_x != 0
                    or self.d_shift_y != 0)


@dataclass
class Mesh:
    """One evaluated mesh object in world space.

    ``vertices`` (V,3) float64, ``triangles`` (T,3) int, ``material`` (T,) index into
    ``Scene.materials``, ``velocity`` (V,3) = ∂H/∂p per vertex.  ``corner_normals`` (T,3,3) and
    ``smooth`` (T,) are optional shading normals: a smooth triangle interpolates its corner
    normals barycentrically, a flat one uses its face normal.  ``d_corner_normals`` (T,3,3),
    optional, is ``∂n/∂p`` of the corner normals following the material (without it, a smooth
    triangle's normals turn with its face: :func:`core.surface.surface_vertex`).
    ``visible_camera``, ``visible_shadow`` and ``terminator_offset`` are Cycles' render flags
    (module docstring).  ``uv`` (T,3,2): the UV of each corner (textured meshes; interpolated
    with the barycentric labels like the normals).
    """

    name: str
    vertices: np.ndarray
    triangles: np.ndarray
    material: Optional[np.ndarray] = None
    velocity: Optional[np.ndarray] = None
    corner_normals: Optional[np.ndarray] = None
    smooth: Optional[np.ndarray] = None
    d_corner_normals: Optional[np.ndarray] = None
    visible_camera: bool = True
    visible_shadow: bool = True
    terminator_offset: float = 0.0
    uv: Optional[np.ndarray] = None           # (T,3,2) per-corner UVs (render-active UV map)

    def __post_init__(self):
        self.vertices = np.asarray(self.vertices, dtype=np.float64)
        if self.uv is not None:
            self.uv = np.asarray(self.uv, dtype=np.float64)
        self.triangles = np.asarray(self.triangles)
        if self.material is None:
            self.material = np.zeros(len(self.triangles), dtype=np.int32)
        self.material = np.asarray(self.material)
        if self.velocity is None:
            self.velocity = np.zeros_like(self.vertices)
        self.velocity = np.asarray(self.velocity, dtype=np.float64)
        if self.corner_normals is not None:
            self.corner_normals = np.asarray(self.corner_normals, dtype=np.float64)
        if self.smooth is not None:
            self.smooth = np.asarray(self.smooth, dtype=bool)
        if self.d_corner_normals is not None:
            self.d_corner_normals = np.asarray(self.d_corner_normals, dtype=np.float64)
        self.visible_camera, self.visible_shadow = bool(self.visible_camera), bool(self.visible_shadow)
        self.terminator_offset = float(self.terminator_offset)

    @property
    def moves(self) -> bool:
        return bool(np.any(self.velocity != 0))


INTERPOLATIONS = ("Closest", "Linear", "Cubic")
EXTENSIONS = ("REPEAT", "EXTEND", "CLIP", "MIRROR")
TEXTURE_INPUTS = ("color", "roughness", "metallic")
BSDF_KINDS = ("principled", "diffuse", "glossy", "metallic")
DISTRIBUTIONS = ("GGX", "MULTI_GGX", "BECKMANN", "ASHIKHMIN_SHIRLEY")


@dataclass
class Texture:
    """An image, as Cycles samples it: ``pixels`` (H,W,C) float32 with row 0 at ``v = 0`` (the
    order of Blender's ``Image.pixels``), C = 3 or 4.  ``srgb``: a byte image in the sRGB colour
    space, whose values are decoded to linear *after* interpolation (Cycles' byte textures);
    otherwise the values are used as stored (float images are scene-linear, Non-Color data raw)."""

    name: str = "Image"
    pixels: np.ndarray = field(default_factory=lambda: np.ones((1, 1, 3), np.float32))
    srgb: bool = False

    def __post_init__(self):
        self.pixels = np.asarray(self.pixels, dtype=np.float32)
        if self.pixels.ndim == 2:
            self.pixels = self.pixels[..., None]
        self.srgb = bool(self.srgb)


@dataclass
class TextureMap:
    """An Image Texture node on a BSDF input (``input`` one of :data:`TEXTURE_INPUTS`):
    ``texture`` indexes ``Scene.textures``; the UV of the surface point goes through the affine
    ``uv_matrix`` (2,3) (a Mapping node: ``uv' = A [u, v]ᵀ + b``, ``[A | b]``; identity without
    one) and is read with ``interpolation`` and ``extension``.  A colour input takes the RGB, a
    float input the luminance (Cycles' colour → float conversion).  ``d_uv_matrix``: its
    derivative w.r.t. ``p`` (a Mapping node's location / rotation / scale as ``p``)."""

    texture: int = 0
    input: str = "color"
    interpolation: str = "Linear"
    extension: str = "REPEAT"
    uv_matrix: np.ndarray = field(default_factory=lambda: np.array([[1.0, 0, 0], [0, 1.0, 0]]))
    d_uv_matrix: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))

    def __post_init__(self):
        self.uv_matrix = np.asarray(self.uv_matrix, dtype=np.float64).reshape(2, 3)
        self.d_uv_matrix = np.asarray(self.d_uv_matrix, dtype=np.float64).reshape(2, 3)
        self.texture = int(self.texture)


@dataclass
class Bsdf:
    """One BSDF node of a material's flattened node tree, with the product of the Mix Shader
    factors on its way to the output (``weight``).  ``kind``:

    * ``principled`` — Principled BSDF v2: ``color`` = Base Color, ``metallic``, ``roughness``,
      ``ior``, ``specular_ior_level``, ``specular_tint``, ``diffuse_roughness``,
      ``distribution`` GGX / MULTI_GGX;
    * ``diffuse`` — Diffuse BSDF: ``color``, ``roughness`` (Oren–Nayar σ);
    * ``glossy`` — Glossy BSDF: ``color``, ``roughness``, ``distribution`` (any of
      :data:`DISTRIBUTIONS`);
    * ``metallic`` — Metallic BSDF (F82 tint): ``color`` = Base Color, ``specular_tint`` = Edge
      Tint, ``roughness``, ``distribution`` GGX / MULTI_GGX / BECKMANN.

    ``d_<field>``: derivatives w.r.t. ``p``; ``maps``: image textures on its inputs."""

    kind: str = "diffuse"
    weight: float = 1.0
    color: np.ndarray = field(default_factory=lambda: np.full(3, 0.8))
    roughness: float = 0.5
    metallic: float = 0.0
    ior: float = 1.5
    specular_ior_level: float = 0.5
    specular_tint: np.ndarray = field(default_factory=lambda: np.ones(3))
    diffuse_roughness: float = 0.0
    distribution: str = "MULTI_GGX"
    d_weight: float = 0.0
    d_color: np.ndarray = field(default_factory=lambda: np.zeros(3))
    d_roughness: float = 0.0
    d_metallic: float = 0.0
    d_ior: float = 0.0
    d_specular_ior_level: float = 0.0
    d_specular_tint: np.ndarray = field(default_factory=lambda: np.zeros(3))
    d_diffuse_roughness: float = 0.0
    maps: list = field(default_factory=list)

    VECTORS = ("color", "specular_tint", "d_color", "d_specular_tint")
    SCALARS = ("weight", "roughness", "metallic", "ior", "specular_ior_level", "diffuse_roughness")

    def __post_init__(self):
        for k in self.VECTORS:
            setattr(self, k, _vec(getattr(self, k)))
        for k in self.SCALARS:
            setattr(self, k, float(getattr(self, k)))
            setattr(self, "d_" + k, float(getattr(self, "d_" + k)))
        self.maps = [m if isinstance(m, TextureMap) else TextureMap(**m) for m in self.maps]

    @property
    def moves(self) -> bool:
        return any(getattr(self, "d_" + k) != 0 for k in self.SCALARS) or \
            bool(np.any(self.d_color != 0) or np.any(self.d_specular_tint != 0)) or \
            any(np.any(m.d_uv_matrix != 0) for m in self.maps)


@dataclass
class Material:
    """Emitted radiance ``emission`` plus the BSDF ``bsdfs`` (:class:`Bsdf`); without ``bsdfs``
    the BSDF is diffuse ``albedo/π``.  ``albedo`` is also the diffuse colour reported for a
    material whatever its BSDF."""

    name: str = "Material"
    albedo: np.ndarray = field(default_factory=lambda: np.full(3, 0.8))
    emission: np.ndarray = field(default_factory=lambda: np.zeros(3))
    d_albedo: np.ndarray = field(default_factory=lambda: np.zeros(3))
    d_emission: np.ndarray = field(default_factory=lambda: np.zeros(3))
    bsdfs: list = field(default_factory=list)
    emission_sampling: str = "AUTO"   # Cycles' Emission Sampling: which sides NEE samples

    def __post_init__(self):
        for k in ("albedo", "emission", "d_albedo", "d_emission"):
            setattr(self, k, _vec(getattr(self, k)))
        self.bsdfs = [b if isinstance(b, Bsdf) else Bsdf(**b) for b in self.bsdfs]

    @property
    def moves(self) -> bool:
        return bool(np.any(self.d_albedo != 0) or np.any(self.d_emission != 0)) or \
            any(b.moves for b in self.bsdfs)


LIGHT_FLAGS = ("normalize", "mis", "shadow")


@dataclass
class PointLight:
    """Point light: radiant intensity ``power·color/(4π)`` W/sr at ``radius`` 0; a sphere or a
    disk facing the shading point (``soft_falloff``, Cycles' default) of radiance
    ``power·color/(4π² r²)`` otherwise.  ``mis``: bounces may hit it (multiple importance
    sampling); ``shadow``: it casts shadows."""

    name: str = "Light"
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    power: float = 1000.0
    color: np.ndarray = field(default_factory=lambda: np.ones(3))
    d_position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    d_power: float = 0.0
    d_color: np.ndarray = field(default_factory=lambda: np.zeros(3))
    radius: float = 0.0
    d_radius: float = 0.0
    soft_falloff: bool = True
    normalize: bool = True
    mis: bool = True
    shadow: bool = True

    def __post_init__(self):
        for k in ("position", "color", "d_position", "d_color"):
            setattr(self, k, _vec(getattr(self, k)))
        for k in ("power", "d_power", "radius", "d_radius"):
            setattr(self, k, float(getattr(self, k)))
        for k in ("soft_falloff",) + LIGHT_FLAGS:
            setattr(self, k, bool(getattr(self, k)))

    @property
    def delta(self) -> bool:
        """A point (no size): its shadows have hard edges, no bounce can hit it."""
        return self.radius == 0.0


@dataclass
class SpotLight(PointLight):
    """A point light (radius, soft falloff as :class:`PointLight`) restricted to a cone:
    emission × ``smoothstep((cos∠ − cos(spot_size/2)) / ((1 − cos(spot_size/2))·spot_blend))``
    with ``∠`` the angle between the light's local −Z and the direction to the shading point
    measured in the light's frame ``matrix`` (the object's world 3×3: rotation × scale, so a
    non-uniform scale makes an elliptic cone, as in Cycles); a hard edge at ``spot_blend`` 0."""

    name: str = "Spot"
    matrix: np.ndarray = field(default_factory=lambda: np.eye(3))
    d_matrix: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    spot_size: float = np.pi / 4
    spot_blend: float = 0.15
    d_spot_size: float = 0.0
    d_spot_blend: float = 0.0

    def __post_init__(self):
        super().__post_init__()
        self.matrix = np.asarray(self.matrix, dtype=np.float64).reshape(3, 3)
        self.d_matrix = np.asarray(self.d_matrix, dtype=np.float64).reshape(3, 3)
        for k in ("spot_size", "spot_blend", "d_spot_size", "d_spot_blend"):
            setattr(self, k, float(getattr(self, k)))


AREA_SHAPES = ("SQUARE", "RECTANGLE", "DISK", "ELLIPSE")


@dataclass
class AreaLight:
    """Blender's area light: the parallelogram ``c + a·e_u + b·e_v`` (``|a|, |b| ≤ ½``, or the
    inscribed ellipse for DISK and ELLIPSE) with ``e_u = col0·size``, ``e_v = col1·size_y``
    (``size`` for SQUARE and DISK) of ``matrix_world``, emitting on its −Z side only: radiance
    ``power·color/(π A)`` with ``A = |e_u||e_v|`` (× π/4 for the ellipses), times Cycles' spread
    falloff ``max(0, (tan(spread/2) − tan θ) / (tan(spread/2) − spread/2))`` when spread < π."""

    name: str = "Area"
    matrix_world: np.ndarray = field(default_factory=lambda: np.eye(4))
    d_matrix_world: np.ndarray = field(default_factory=lambda: np.zeros((4, 4)))
    shape: str = "SQUARE"
    size: float = 1.0
    size_y: float = 1.0
    d_size: float = 0.0
    d_size_y: float = 0.0
    power: float = 100.0
    d_power: float = 0.0
    color: np.ndarray = field(default_factory=lambda: np.ones(3))
    d_color: np.ndarray = field(default_factory=lambda: np.zeros(3))
    spread: float = np.pi
    d_spread: float = 0.0
    normalize: bool = True
    mis: bool = True
    shadow: bool = True

    def __post_init__(self):
        self.matrix_world = np.asarray(self.matrix_world, dtype=np.float64).reshape(4, 4)
        self.d_matrix_world = np.asarray(self.d_matrix_world, dtype=np.float64).reshape(4, 4)
        for k in ("color", "d_color"):
            setattr(self, k, _vec(getattr(self, k)))
        for k in ("size", "size_y", "d_size", "d_size_y", "power", "d_power", "spread", "d_spread"):
            setattr(self, k, float(getattr(self, k)))
        if np.pi < self.spread <= np.pi * (1 + 1e-6):
            self.spread = np.pi          # π in float32 (Blender's maximum) is a hair above π
        for k in LIGHT_FLAGS:
            setattr(self, k, bool(getattr(self, k)))
        self.shape = str(self.shape)

    @property
    def ellipse(self) -> bool:
        return self.shape in ("DISK", "ELLIPSE")

    @property
    def position(self) -> np.ndarray:
        return self.matrix_world[:3, 3]

    def extents(self, M=None):
        """``(e_u, e_v)`` of the light at world matrix ``M`` (default: its own)."""
        M = self.matrix_world if M is None else M
        sy = self.size if self.shape in ("SQUARE", "DISK") else self.size_y
        return M[:3, 0] * self.size, M[:3, 1] * sy


@dataclass
class Environment:
    """An equirectangular world image (Cycles' Environment Texture, default mapping, linear
    interpolation): radiance ``strength · image(u, v)`` towards the direction
    ``(sin θ cos φ, sin θ sin φ, cos θ)``, ``φ = π − 2πu``, ``θ = π(1 − v)``; ``image`` (H, W, 3)
    is linear RGB with row 0 at ``v`` = 0 (the bottom, as Blender stores pixels)."""

    name: str = "Environment"
    image: np.ndarray = field(default_factory=lambda: np.ones((1, 1, 3)))
    strength: float = 1.0
    d_strength: float = 0.0

    def __post_init__(self):
        # a float32 image (Blender's float pixels, the exporter's) stays float32: a lookup widens
        # what it reads, exactly, and a 4K world is 100 MB, not 200, in every process
        self.image = np.asarray(self.image)
        if self.image.dtype != np.float32:
            self.image = self.image.astype(np.float64)
        if self.image.ndim == 2:
            self.image = np.repeat(self.image[..., None], 3, axis=2)
        self.strength, self.d_strength = float(self.strength), float(self.d_strength)


@dataclass
class SunLight:
    """Distant light travelling along unit ``direction``; irradiance ``strength·color`` W/m²
    (from a disk of angular diameter ``angle``, or a single direction at ``angle`` 0)."""

    name: str = "Sun"
    direction: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -1.0]))
    strength: float = 1.0
    color: np.ndarray = field(default_factory=lambda: np.ones(3))
    d_direction: np.ndarray = field(default_factory=lambda: np.zeros(3))
    d_strength: float = 0.0
    d_color: np.ndarray = field(default_factory=lambda: np.zeros(3))
    angle: float = 0.0           # angular diameter of the sun's disk (radians)
    d_angle: float = 0.0
    normalize: bool = True
    mis: bool = True
    shadow: bool = True

    def __post_init__(self):
        for k in ("direction", "color", "d_direction", "d_color"):
            setattr(self, k, _vec(getattr(self, k)))
        for k in ("strength", "d_strength", "angle", "d_angle"):
            setattr(self, k, float(getattr(self, k)))
        for k in LIGHT_FLAGS:
            setattr(self, k, bool(getattr(self, k)))

    @property
    def delta(self) -> bool:
        return self.angle == 0.0


@dataclass
class FDStates:
    """Full scene states at ``p0 − h`` and ``p0 + h`` for the ``fd`` estimator (DESIGN §5)."""

    h: float
    minus: "Scene"
    plus: "Scene"


@dataclass
class Scene:
    """The scene at ``p0`` with its derivatives; optionally the ``fd`` states around it.

    ``info`` is free-form JSON-able metadata from the exporter (parameter description, velocity
    error estimate, warnings); the core does not interpret it.  ``fd_extra`` holds more
    :class:`FDStates` at other steps (e.g. ``h/2``) for the two-step ``fd`` reference of the error
    report (:mod:`core.errorreport`); the estimators use ``fd_states`` only.
    """

    camera: Optional[Camera]
    meshes: list = field(default_factory=list)
    materials: list = field(default_factory=lambda: [Material()])
    point_lights: list = field(default_factory=list)
    sun_lights: list = field(default_factory=list)
    textures: list = field(default_factory=list)     # Texture, indexed by TextureMap.texture
    background: np.ndarray = field(default_factory=lambda: np.zeros(3))
    p0: float = 0.0
    info: dict = field(default_factory=dict)
    fd_states: Optional[FDStates] = None
    fd_extra: list = field(default_factory=list)    # more FDStates at other steps (fd reference)
    spot_lights: list = field(default_factory=list)
    area_lights: list = field(default_factory=list)
    d_background: np.ndarray = field(default_factory=lambda: np.zeros(3))
    environment: Optional[Environment] = None
    background_camera: bool = True      # camera rays that miss see the world (Ray Visibility > Camera)

    def __post_init__(self):
        self.background = _vec(self.background)
        self.d_background = _vec(self.d_background)

    @property
    def lights(self) -> list:
        """Every light object (point, spot, area, sun), for iteration and reports."""
        return list(self.point_lights) + list(self.spot_lights) + list(self.area_lights) + list(self.sun_lights)

    # ------------------------------------------------------------------ validation
    def validate(self) -> "Scene":
        """Check shapes, dtypes, ranges and finiteness; raise :class:`SceneError` naming what."""
        cam = self.camera
        if cam is None:
            raise SceneError("the scene has no camera")
        if not isinstance(cam, Camera):
            raise SceneError(f"camera must be a Camera, got {type(cam).__name__}")
        if cam.sensor_fit not in SENSOR_FITS:
            raise SceneError(f"camera '{cam.name}': sensor_fit {cam.sensor_fit!r} is not one of {SENSOR_FITS}")
        for k in ("lens", "sensor_width", "sensor_height", "pixel_aspect_x", "pixel_aspect_y"):
            v = getattr(cam, k)
            if not (np.isfinite(v) and v > 0):
                raise SceneError(f"camera '{cam.name}': {k} must be a positive finite number, got {v}")
        for k in ("shift_x", "shift_y", "d_lens", "d_shift_x", "d_shift_y"):
            if not np.isfinite(getattr(cam, k)):
                raise SceneError(f"camera '{cam.name}': {k} is not finite")
        for k in ("resolution_x", "resolution_y"):
            v = getattr(cam, k)
            if int(v) != v or v < 1:
                raise SceneError(f"camera '{cam.name}': {k} must be a positive integer, got {v}")
        need, have = image_memory(cam.resolution_x, cam.resolution_y), physical_memory()
        if have is not None and need > have:
            raise SceneError(f"camera '{cam.name}': resolution {int(cam.resolution_x)} x "
                             f"{int(cam.resolution_y)} needs at least {need / 1e9:.3g} GB for its "
                             f"images ({IMAGE_COPIES} float64 RGB copies), more than this machine's "
                             f"{have / 1e9:.3g} GB of memory: lower the resolution (or the resolution %)")
        for k in ("matrix_world", "d_matrix_world"):
            m = getattr(cam, k)
            if m.shape != (4, 4):
                raise SceneError(f"camera '{cam.name}': {k} must be 4x4, got shape {m.shape}")
            if not np.all(np.isfinite(m)):
                raise SceneError(f"camera '{cam.name}': {k} is not finite (NaN or Inf)")
        if not (cam.clip_start >= 0 and np.isfinite(cam.clip_start) and cam.clip_end > cam.clip_start):
            raise SceneError(f"camera '{cam.name}': clipping needs 0 <= clip_start < clip_end, got "
                             f"{cam.clip_start} and {cam.clip_end}")
        if abs(np.linalg.det(cam.matrix_world[:3, :3])) < 1e-300:
            raise SceneError(f"camera '{cam.name}': matrix_world is singular")
        _check_range(f"camera '{cam.name}'", "location", cam.matrix_world[:3, 3])
        if not self.materials:
            raise SceneError("the scene has no materials (at least one is needed)")
        for m in self.materials:
            for k in ("albedo", "emission", "d_albedo", "d_emission"):
                if not np.all(np.isfinite(getattr(m, k))):
                    raise SceneError(f"material '{m.name}': {k} is not finite")
            for b in m.bsdfs:
                _validate_bsdf(m.name, b, len(self.textures))
        for t in self.textures:
            if t.pixels.ndim != 3 or t.pixels.shape[2] not in (1, 3, 4) or t.pixels.shape[0] < 1 or t.pixels.shape[1] < 1:
                raise SceneError(f"image '{t.name}': pixels must have shape (H, W, 1|3|4), got {t.pixels.shape}")
            if not np.all(np.isfinite(t.pixels)):
                raise SceneError(f"image '{t.name}': pixels are not finite (NaN or Inf)")
        for i, mesh in enumerate(self.meshes):
            _validate_mesh(mesh, len(self.materials))
        for m in self.materials:
            if m.emission_sampling not in EMISSION_SAMPLING:
                raise SceneError(f"material '{m.name}': emission_sampling {m.emission_sampling!r} is not one"
                                 f" of {EMISSION_SAMPLING}")
        _validate_lights(self)
        for k in ("background", "d_background"):
            if not np.all(np.isfinite(getattr(self, k))):
                raise SceneError(f"{k} is not finite")
        env = self.environment
        if env is not None:
            if not isinstance(env, Environment):
                raise SceneError(f"environment must be an Environment, got {type(env).__name__}")
            if env.image.ndim != 3 or env.image.shape[2] != 3 or min(env.image.shape[:2]) < 1:
                raise SceneError(f"environment '{env.name}': image must have shape (H, W, 3), got {env.image.shape}")
            if not (np.all(np.isfinite(env.image)) and np.isfinite(env.strength) and np.isfinite(env.d_strength)):
                raise SceneError(f"environment '{env.name}': image or strength is not finite")
            if np.any(env.image < 0):
                raise SceneError(f"environment '{env.name}': image has negative radiance")
        if not np.isfinite(self.p0):
            raise SceneError("p0 is not finite")
        if self.fd_states is not None:
            h = self.fd_states.h
            if not (np.isfinite(h) and h > 0):
                raise SceneError(f"fd step h must be positive and finite, got {h}")
            for tag, s in (("p0-h", self.fd_states.minus), ("p0+h", self.fd_states.plus)):
                try:
                    s.validate()
                except SceneError as e:
                    raise SceneError(f"fd state at {tag}: {e}") from None
        for k, fd in enumerate(self.fd_extra):
            if not isinstance(fd, FDStates):
                raise SceneError(f"fd_extra[{k}] must be FDStates, got {type(fd).__name__}")
            if not (np.isfinite(fd.h) and fd.h > 0):
                raise SceneError(f"fd_extra[{k}]: step h must be positive and finite, got {fd.h}")
            for tag, s in (("p0-h", fd.minus), ("p0+h", fd.plus)):
                try:
                    s.validate()
                except SceneError as e:
                    raise SceneError(f"fd_extra[{k}] (h = {fd.h}) state at {tag}: {e}") from None
        return self

    # ------------------------------------------------------------------ helpers
    @property
    def extent(self) -> float:
        """Diagonal of the bounding box of geometry, lights and camera: the scene's length scale."""
        pts = [self.camera.matrix_world[:3, 3][None]] if self.camera is not None else []
        pts += [m.vertices for m in self.meshes if len(m.vertices)]
        pts += [l.position[None] for l in self.point_lights + self.spot_lights + self.area_lights]
        if not pts:
            return 1.0
        p = np.concatenate(pts)
        d = float(np.linalg.norm(p.max(0) - p.min(0)))
        return d if d > 0 else 1.0

    def mesh(self, name: str) -> Mesh:
        for m in self.meshes:
            if m.name == name:
                return m
        raise KeyError(name)

    def copy(self, **changes) -> "Scene":
        return replace(self, **changes)


def _check_range(who: str, what: str, x) -> None:
    x = np.asarray(x, np.float64)
    if np.abs(x).max() > MAX_COORDINATE:
        raise SceneError(f"{who}: {what} ({', '.join(f'{c:.3g}' for c in x)}) is beyond ±{MAX_COORDINATE:.0e} on"
                         " an axis, where the float32 ray tracer (Embree) cannot intersect; move it closer")


def _validate_bsdf(name: str, b: Bsdf, n_textures: int) -> None:
    who = f"material '{name}': {b.kind} BSDF"
    if b.kind not in BSDF_KINDS:
        raise SceneError(f"material '{name}': BSDF kind {b.kind!r} is not one of {BSDF_KINDS}")
    if b.distribution not in DISTRIBUTIONS:
        raise SceneError(f"{who}: distribution {b.distribution!r} is not one of {DISTRIBUTIONS}")
    for k in b.VECTORS + b.SCALARS + tuple("d_" + k for k in b.SCALARS):
        if not np.all(np.isfinite(getattr(b, k))):
            raise SceneError(f"{who}: {k} is not finite")
    for m in b.maps:
        if not 0 <= m.texture < n_textures:
            raise SceneError(f"{who}: texture index {m.texture} out of range [0, {n_textures})")
        if m.input not in TEXTURE_INPUTS:
            raise SceneError(f"{who}: texture input {m.input!r} is not one of {TEXTURE_INPUTS}")
        if m.interpolation not in INTERPOLATIONS:
            raise SceneError(f"{who}: interpolation {m.interpolation!r} is not one of {INTERPOLATIONS}")
        if m.extension not in EXTENSIONS:
            raise SceneError(f"{who}: extension {m.extension!r} is not one of {EXTENSIONS}")
        if not (np.all(np.isfinite(m.uv_matrix)) and np.all(np.isfinite(m.d_uv_matrix))):
            raise SceneError(f"{who}: texture mapping is not finite")


def _validate_mesh(mesh: Mesh, n_materials: int) -> None:
    who = f"mesh '{mesh.name}'"
    v, t = mesh.vertices, mesh.triangles
    if v.ndim != 2 or v.shape[1] != 3:
        raise SceneError(f"{who}: vertices must have shape (V, 3), got {v.shape}")
    if t.ndim != 2 or t.shape[1] != 3:
        raise SceneError(f"{who}: triangles must have shape (T, 3), got {t.shape}")
    if not np.issubdtype(t.dtype, np.integer):
        raise SceneError(f"{who}: triangles must be integers, got {t.dtype}")
    bad = ~np.all(np.isfinite(v), axis=1)
    if bad.any():
        raise SceneError(f"{who}: vertex {int(np.flatnonzero(bad)[0])} is not finite (NaN or Inf)"
                         f" ({int(bad.sum())} such vertices)")
    if t.size and (t.min() < 0 or t.max() >= len(v)):
        raise SceneError(f"{who}: triangle indices out of range [0, {len(v)})")
    far = np.abs(v).max(axis=1, initial=0.0) > MAX_COORDINATE
    if far.any():
        used = np.zeros(len(v), bool)
        used[t.ravel()] = True
        far &= used                                  # loose vertices are not rendered
        if far.any():
            i = int(np.flatnonzero(far)[0])
            _check_range(f"{who}: vertex {i} ({int(far.sum())} such vertices)", "position", v[i])
    if mesh.material.shape != (len(t),):
        raise SceneError(f"{who}: material must have shape ({len(t)},), got {mesh.material.shape}")
    if len(t) and (mesh.material.min() < 0 or mesh.material.max() >= n_materials):
        raise SceneError(f"{who}: material index out of range [0, {n_materials})")
    if mesh.velocity.shape != v.shape:
        raise SceneError(f"{who}: velocity must have shape {v.shape}, got {mesh.velocity.shape}")
    bad = ~np.all(np.isfinite(mesh.velocity), axis=1)
    if bad.any():
        raise SceneError(f"{who}: velocity of vertex {int(np.flatnonzero(bad)[0])} is not finite")
    if mesh.corner_normals is not None:
        if mesh.corner_normals.shape != (len(t), 3, 3):
            raise SceneError(f"{who}: corner_normals must have shape ({len(t)}, 3, 3),"
                             f" got {mesh.corner_normals.shape}")
        if not np.all(np.isfinite(mesh.corner_normals)):
            raise SceneError(f"{who}: corner_normals are not finite")
    if mesh.smooth is not None and mesh.smooth.shape != (len(t),):
        raise SceneError(f"{who}: smooth must have shape ({len(t)},), got {mesh.smooth.shape}")
    if mesh.d_corner_normals is not None:
        if mesh.corner_normals is None:
            raise SceneError(f"{who}: d_corner_normals needs corner_normals")
        if mesh.d_corner_normals.shape != (len(t), 3, 3):
            raise SceneError(f"{who}: d_corner_normals must have shape ({len(t)}, 3, 3),"
                             f" got {mesh.d_corner_normals.shape}")
        if not np.all(np.isfinite(mesh.d_corner_normals)):
            raise SceneError(f"{who}: d_corner_normals are not finite")
    if not (np.isfinite(mesh.terminator_offset) and 0 <= mesh.terminator_offset <= 1):
        raise SceneError(f"{who}: terminator_offset must be in [0, 1], got {mesh.terminator_offset}")
    if mesh.uv is not None:
        if mesh.uv.shape != (len(t), 3, 2):
            raise SceneError(f"{who}: uv must have shape ({len(t)}, 3, 2), got {mesh.uv.shape}")
        if not np.all(np.isfinite(mesh.uv)):
            raise SceneError(f"{who}: uv is not finite")


def _finite(who: str, obj, names) -> None:
    for k in names:
        if not np.all(np.isfinite(getattr(obj, k))):
            raise SceneError(f"{who}: {k} is not finite (NaN or Inf)")


def _validate_lights(scene: Scene) -> None:
    """Light parameters: finite, in Blender's ranges, named in the error."""
    for l in scene.point_lights + scene.spot_lights:
        who = f"{'spot' if isinstance(l, SpotLight) else 'point'} light '{l.name}'"
        _finite(who, l, ("position", "color", "d_position", "d_color", "power", "d_power", "radius", "d_radius"))
        _check_range(who, "position", l.position)
        if l.radius < 0:
            raise SceneError(f"{who}: radius must be >= 0, got {l.radius}")
        if isinstance(l, SpotLight):
            _finite(who, l, ("matrix", "d_matrix", "spot_size", "spot_blend", "d_spot_size", "d_spot_blend"))
            if not 0 < l.spot_size <= np.pi:
                raise SceneError(f"{who}: spot_size must be in (0, π], got {l.spot_size}")
            if not 0 <= l.spot_blend <= 1:
                raise SceneError(f"{who}: spot_blend must be in [0, 1], got {l.spot_blend}")
            if abs(np.linalg.det(l.matrix)) < 1e-300:
                raise SceneError(f"{who}: matrix is singular (a zero scale)")
    for l in scene.area_lights:
        who = f"area light '{l.name}'"
        _finite(who, l, ("matrix_world", "d_matrix_world", "size", "size_y", "d_size", "d_size_y", "power",
                         "d_power", "color", "d_color", "spread", "d_spread"))
        if l.shape not in AREA_SHAPES:
            raise SceneError(f"{who}: shape {l.shape!r} is not one of {AREA_SHAPES}")
        _check_range(who, "position", l.position)
        eu, ev = l.extents()
        if not (np.linalg.norm(eu) > 0 and np.linalg.norm(ev) > 0):
            raise SceneError(f"{who}: zero size (size, size_y or the object's scale is 0)")
        if np.linalg.norm(np.cross(eu, ev)) < 1e-9 * np.linalg.norm(eu) * np.linalg.norm(ev):
            raise SceneError(f"{who}: its x and y axes are parallel (a degenerate object matrix)")
        if not 0 < l.spread <= np.pi * (1 + 1e-6):
            raise SceneError(f"{who}: spread must be in (0, π], got {l.spread}")
    for l in scene.sun_lights:
        who = f"sun light '{l.name}'"
        _finite(who, l, ("direction", "color", "d_direction", "d_color", "strength", "d_strength", "angle", "d_angle"))
        if abs(np.linalg.norm(l.direction) - 1.0) > 1e-6:
            raise SceneError(f"{who}: direction must be a unit vector")
        if not 0 <= l.angle < np.pi:
            raise SceneError(f"{who}: angle must be in [0, π), got {l.angle}")
