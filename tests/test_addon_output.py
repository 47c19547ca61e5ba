"""The output folder is checked before the work (issue 10 §7), through the real operators: a
folder that cannot take a run cancels with an error naming the setting and the reason before
anything is exported (no frame is evaluated) and before any image in ``bpy.data`` is replaced;
``//out`` on a never-saved .blend is refused with what to do, and works once the file is saved."""
import os

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="add-on tests need Blender's bpy module")
import blender_util as bu  # noqa: E402
from test_addon_state import build, state_of  # noqa: E402

SETTINGS = dict(parameter="FRAME", p0=10.0, fd_step=1.0, spp=2, seed=1, estimators={"FD", "INTERIOR"})


def images_now():
    from path_warp_gradient.blender import images
    return {im.name: images._read_rgb(im.name).tobytes() for im in bpy.data.images
            if im.name.startswith(images.PREFIX) and tuple(im.size) != (0, 0)}


class FrameCounter:
    """Counts Blender evaluations at other frames (every export changes the frame)."""

    def __init__(self):
        self.n = 0

    def __call__(self, *args):
        self.n += 1

    def __enter__(self):
        bpy.app.handlers.frame_change_post.append(self)
        return self

    def __exit__(self, *exc):
        bpy.app.handlers.frame_change_post.remove(self)


def bad_folder(kind, tmp_path, read_only_dir):
    if kind == "under_a_file":
        (tmp_path / "a_file").write_text("x")
        return tmp_path / "a_file" / "out", "which is a file"
    if kind == "read_only":
        d = tmp_path / "ro"
        d.mkdir()
        read_only_dir(d)
        return d, "is not writable"
    if kind == "users_files":
        d = tmp_path / "mine"
        d.mkdir()
        (d / "notes.txt").write_text("the user's")
        return d, "not Path Warp outputs (notes.txt)"
    raise ValueError(kind)


@pytest.mark.parametrize("operator", ["compute_gradient", "error_report"])
@pytest.mark.parametrize("kind", ["under_a_file", "read_only", "users_files"])
def test_an_unusable_folder_cancels_before_any_work(tmp_path, read_only_dir, kind, operator):
    sc, ob = build()
    res, err = bu.run_operator(output_dir="", **SETTINGS)          # results of an earlier run
    assert res == {"FINISHED"}, err
    before_images, before_state = images_now(), state_of(sc, ob)
    report_before = sc.path_warp.report_json
    assert "PathWarp grad_fd" in before_images
    ob.location.z = 2.0                                             # a new run would differ
    before_state = state_of(sc, ob)
    folder, reason = bad_folder(kind, tmp_path, read_only_dir)
    sc.path_warp.output_dir = str(folder)
    with FrameCounter() as frames, pytest.raises(RuntimeError) as e:
        getattr(bpy.ops.pathwarp, operator)()
    msg = str(e.value)
    assert "Output Directory (scene.path_warp.output_dir)" in msg and reason in msg, msg
    assert "Traceback" not in msg
    assert frames.n == 0                                            # nothing was exported
    assert images_now() == before_images                            # no image replaced
    assert sc.path_warp.report_json == report_before
    assert state_of(sc, ob) == before_state


def test_relative_folder_on_an_unsaved_file_is_refused_then_works_once_saved(tmp_path, monkeypatch):
    sc, ob = build()
    monkeypatch.chdir(tmp_path)                                     # where '//out' would have gone
    assert bpy.data.filepath == ""
    with FrameCounter() as frames:
        res, err = bu.run_operator(output_dir="//out", **SETTINGS)
    assert res == {"CANCELLED"}
    assert "'//out' is relative to the .blend file" in err and "never been saved" in err
    assert "save the .blend first, or give an absolute folder" in err
    assert frames.n == 0 and os.listdir(tmp_path) == []
    blend = tmp_path / "saved" / "scene.blend"
    blend.parent.mkdir()
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    res, err = bu.run_operator(output_dir="//out", **SETTINGS)
    assert res == {"FINISHED"}, err
    assert {"grad_fd.exr", "grad_fd.png", "report.json"} <= set(os.listdir(blend.parent / "out"))
    from path_warp_gradient.core import imageio
    from path_warp_gradient.blender import images
    np.testing.assert_array_equal(imageio.read_exr(blend.parent / "out" / "grad_fd.exr"),
                                  images.get_image("grad_fd"))
