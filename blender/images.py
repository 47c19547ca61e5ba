"""Result passes as float image datablocks ``PathWarp <pass>`` (issue 3 §5, DESIGN §1).

Core images are (H, W, 3) top row first; Blender pixels are RGBA bottom row first.  Radiance is
scene linear (``Linear Rec.709``); every other pass is data (``Non-Color``).  Non-finite values
never go in silently: they are set to 0 and reported.

Surviving save and reopen (issue 10 §11): a data image has no users, so Blender would not save
it, and a generated image comes back blank.  With an output folder, :func:`show_file` makes
``PathWarp <pass>`` an image of source FILE whose file is the run's ``<pass>.exr`` (float32,
read back bit for bit); without one, :func:`pack` packs the pixels into the .blend as float
EXR.  Both get a fake user so the file keeps them.  The ``(view)`` images are rebuilt from the
data images after a file is opened or an undo step is loaded (:func:`.display.restore`).

Only operators (a run's publish step) and the deferred display timer call the functions that
create or remove datablocks — never an RNA update callback (:mod:`.display`).
"""
import bpy
import numpy as np

from .report import IMAGE_PREFIX as PREFIX


def image_name(pass_name: str) -> str:
    return PREFIX + pass_name


def set_image(pass_name: str, data: np.ndarray) -> tuple:
    """Create or update ``PathWarp <pass_name>``; returns ``(image, n_nonfinite)``."""
    data = np.asarray(data, dtype=np.float32)
    if data.ndim == 2:
        data = data[:, :, None]
    H, W, C = data.shape
    bad = ~np.isfinite(data)
    n_bad = int(bad.any(axis=2).sum())
    if n_bad:
        data = np.where(bad, 0.0, data).astype(np.float32)
    rgba = np.ones((H, W, 4), dtype=np.float32)
    rgba[:, :, :min(C, 3)] = data[:, :, :3]
    if C == 1:
        rgba[:, :, 1] = rgba[:, :, 2] = data[:, :, 0]
    name = image_name(pass_name)
    img = bpy.data.images.get(name)
    if img is not None and (tuple(img.size) != (W, H) or not img.is_float):
        bpy.data.images.remove(img)
        img = None
    if img is None:
        img = bpy.data.images.new(name, W, H, alpha=True, float_buffer=True)
    _colorspace(img, pass_name)
    img.pixels.foreach_set(np.ascontiguousarray(rgba[::-1]).ravel())
    img.update()
    return img, n_bad


def _colorspace(img, pass_name):
    img.colorspace_settings.name = "Linear Rec.709" if pass_name == "radiance" else "Non-Color"


def show_file(pass_name: str, path: str):
    """``PathWarp <pass_name>`` backed by the EXR at ``path`` (source FILE, reloaded now; the
    same datablock when it exists, so editors showing it keep it)."""
    name = image_name(pass_name)
    img = bpy.data.images.get(name)
    if img is None:
        img = bpy.data.images.load(path, check_existing=False)
        img.name = name
    else:
        if img.packed_file is not None:
            img.unpack(method="REMOVE")
        img.source = "FILE"
        img.filepath_raw = path
        img.reload()
    _colorspace(img, pass_name)
    img.use_fake_user = True
    return img


def pack(pass_name: str):
    """Pack ``PathWarp <pass_name>``'s pixels into the .blend (float EXR, exact)."""
    img = bpy.data.images[image_name(pass_name)]
    img.file_format = "OPEN_EXR"
    img.pack()
    img.use_fake_user = True
    return img


def has_pixels(pass_name: str) -> bool:
    """The data image exists and holds pixels (a FILE image whose file is gone has none)."""
    img = bpy.data.images.get(image_name(pass_name))
    return img is not None and tuple(img.size) != (0, 0)


def _read_rgb(name: str) -> np.ndarray:
    """(H, W, 3) float32, top row first, of the image datablock ``name``."""
    img = bpy.data.images[name]
    W, H = img.size
    a = np.empty(W * H * 4, dtype=np.float32)
    img.pixels.foreach_get(a)
    return a.reshape(H, W, 4)[::-1, :, :3].copy()


def get_image(pass_name: str) -> np.ndarray:
    """(H, W, 3) float32, top row first, of ``PathWarp <pass_name>`` (for tests and scripts)."""
    return _read_rgb(image_name(pass_name))


VIEW_SUFFIX = " (view)"


def view_image_name(pass_name: str) -> str:
    return PREFIX + pass_name + VIEW_SUFFIX


def set_view_image(pass_name: str, rgb: np.ndarray):
    """Create or update ``PathWarp <pass_name> (view)`` from colour-mapped *display* values
    (H, W, 3) in [0, 1], top row first (:mod:`.colormaps`).

    A byte image tagged ``sRGB``: the Image Editor shows it as the colours of the map (no view
    transform, ``use_view_as_render`` off), whatever the scene's view transform is.  The numbers
    stay in the data image ``PathWarp <pass_name>``."""
    rgb = np.asarray(rgb, dtype=np.float32)
    if not np.all(np.isfinite(rgb)):
        raise ValueError(f"view image of {pass_name}: colour map produced non-finite values")
    H, W = rgb.shape[:2]
    rgba = np.ones((H, W, 4), dtype=np.float32)
    rgba[:, :, :3] = np.clip(rgb[:, :, :3], 0.0, 1.0)
    name = view_image_name(pass_name)
    img = bpy.data.images.get(name)
    if img is not None and (tuple(img.size) != (W, H) or img.is_float):
        bpy.data.images.remove(img)
        img = None
    if img is None:
        img = bpy.data.images.new(name, W, H, alpha=True, float_buffer=False)
    img.colorspace_settings.name = "sRGB"
    img.use_view_as_render = False
    img.pixels.foreach_set(np.ascontiguousarray(rgba[::-1]).ravel())
    img.update()
    return img


def get_view_image(pass_name: str) -> np.ndarray:
    """(H, W, 3) display values, top row first, of ``PathWarp <pass_name> (view)``."""
    return _read_rgb(view_image_name(pass_name))
