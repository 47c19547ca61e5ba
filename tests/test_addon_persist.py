"""Results survive save and reopen (issue 10 §11), through real bpy: ``save_as_mainfile`` then
``open_mainfile`` in a temp dir.  With an output folder the ``PathWarp <pass>`` images come back
bit for bit from the run's EXRs (source FILE); without one they come back packed in the .blend;
the view images and the overlay are rebuilt by the ``load_post`` handler; when the output
folder is gone the results are marked stale (the panel says so) instead of showing blanks."""
import json
import os
import shutil

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="add-on tests need Blender's bpy module")
import blender_util as bu  # noqa: E402
from test_addon_state import build  # noqa: E402

SETTINGS = dict(parameter="FRAME", p0=10.0, fd_step=1.0, spp=2, seed=3, estimators={"FD", "INTERIOR"})


def compute_save_reopen(tmp_path, output_dir, before_reopen=None):
    build()
    from path_warp_gradient.blender import images
    res, err = bu.run_operator(output_dir=output_dir, **SETTINGS)
    assert res == {"FINISHED"}, err
    s = bpy.context.scene.path_warp
    names = list(json.loads(s.report_json)["passes"])
    assert {"radiance", "grad_fd", "grad_interior"} <= set(names)
    data = {n: images.get_image(n).copy() for n in names}
    shown = s.display_pass
    blend = tmp_path / "saved.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    if before_reopen:
        before_reopen()
    bpy.ops.wm.read_factory_settings(use_empty=True)           # really forget everything
    assert "PathWarp radiance" not in bpy.data.images
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    return names, data, shown


def check_restored(names, data, shown):
    from path_warp_gradient.blender import colormaps, display, images, report as results
    sc = bpy.context.scene
    s = sc.path_warp
    assert list(json.loads(s.report_json)["passes"]) == names
    assert results.stale(s) == []
    for n in names:
        np.testing.assert_array_equal(images.get_image(n), data[n], err_msg=n)
        v = images.get_view_image(n)                            # rebuilt by load_post
        ref = colormaps.colorize(n, data[n], "AUTO").rgb if n != shown else display.shown(sc).rgb
        np.testing.assert_allclose(v, ref, atol=1 / 255 + 1e-6, err_msg=n)
    m = display.shown(sc)
    assert m is not None and m.pass_name == shown                # the overlay has its data


def test_results_backed_by_the_exrs_survive_save_and_reopen(tmp_path):
    out = tmp_path / "out"
    names, data, shown = compute_save_reopen(tmp_path, str(out))
    for n in names:
        img = bpy.data.images[f"PathWarp {n}"]
        assert img.source == "FILE" and img.packed_file is None
        assert os.path.samefile(bpy.path.abspath(img.filepath), out / f"{n}.exr")
        assert img.colorspace_settings.name == ("Linear Rec.709" if n == "radiance" else "Non-Color")
    check_restored(names, data, shown)


def test_results_without_an_output_folder_are_packed_and_survive(tmp_path):
    names, data, shown = compute_save_reopen(tmp_path, "")
    for n in names:
        assert bpy.data.images[f"PathWarp {n}"].packed_file is not None
    check_restored(names, data, shown)
    # a later run into the same datablocks (packed → file-backed) still shows the new numbers
    out = tmp_path / "out"
    bpy.data.objects["Point"].data.energy *= 2          # not animated: a different result
    res, err = bu.run_operator(output_dir=str(out))
    assert res == {"FINISHED"}, err
    from path_warp_gradient.core import imageio
    from path_warp_gradient.blender import images
    img = bpy.data.images["PathWarp grad_fd"]
    assert img.packed_file is None and img.source == "FILE"
    np.testing.assert_array_equal(images.get_image("grad_fd"), imageio.read_exr(out / "grad_fd.exr"))
    np.testing.assert_allclose(images.get_image("grad_fd"), 2 * data["grad_fd"], rtol=1e-5, atol=1e-6)


def test_results_whose_folder_is_gone_are_marked_stale(tmp_path):
    out = tmp_path / "out"
    names, _, _ = compute_save_reopen(tmp_path, str(out), before_reopen=lambda: shutil.rmtree(out))
    from path_warp_gradient.blender import display, report as results
    s = bpy.context.scene.path_warp
    assert results.stale(s) == names                             # every pass: the panel says so
    assert display.shown(bpy.context.scene) is None              # no blank overlay
    res, err = bu.run_operator(output_dir=str(out))              # computing again clears it
    assert res == {"FINISHED"}, err
    assert results.stale(s) == []
