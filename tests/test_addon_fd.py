"""``grad_fd`` of a moving object against Cycles' own finite difference (DESIGN §5: ``fd`` is
unbiased for everything up to O(h²) and 1/h noise, so both must agree on the same h).

A cube moves (linear keyframes) over a floor lit by a point light (moving silhouette and moving
shadow).  Cycles renders frames p0 ± h (h = 1 frame, integer frames, same seed, high spp); the
operator computes ``grad_fd`` with ``fd_step = h``.  Compared on 8×8-block sums: relative L2
error over the blocks, and the mean.
"""
import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="add-on tests need Blender's bpy module")
import blender_util as bu  # noqa: E402

L2_TOL = 0.05


def test_grad_fd_matches_cycles_finite_difference(tmp_path):
    sc = bu.reset_scene((64, 48))
    bu.add_plane("Floor", 8, bu.diffuse_material("floor"))
    ob = bu.add_cube("Mover", 1.0, bu.diffuse_material("red", (0.8, 0.2, 0.1)), (-1.0, 0, 0.5))
    ob.keyframe_insert("location", frame=1)
    ob.location.x = 1.5
    ob.keyframe_insert("location", frame=11)
    bu.set_interpolation(ob, "LINEAR")
    bu.add_camera()
    bu.add_point_light()
    p0, h = 6, 1.0
    res, err = bu.run_operator(parameter="FRAME", p0=float(p0), fd_step=h, spp=256, output_dir="")
    assert res == {"FINISHED"}, err
    from path_warp_gradient.blender import images
    ours = images.get_image("grad_fd").astype(np.float64)
    sc.frame_set(p0 + 1)
    plus = bu.render_cycles(str(tmp_path / "plus.exr"), spp=1024, seed=3)
    sc.frame_set(p0 - 1)
    minus = bu.render_cycles(str(tmp_path / "minus.exr"), spp=1024, seed=3)
    ref = (plus - minus) / (2 * h)
    bo = bu.block_sums(ours.mean(2, keepdims=True))
    br = bu.block_sums(ref.mean(2, keepdims=True))
    rel_l2 = float(np.linalg.norm(bo - br) / np.linalg.norm(br))
    worst = float(np.abs(bo - br).max() / np.abs(br).max())
    mean_diff = float(abs(ours.mean() - ref.mean()) / np.abs(ref).mean())
    print(f"\n[fd vs cycles] rel L2 of 8x8 blocks {rel_l2:.4f}, worst block / max block {worst:.4f}, "
          f"mean diff / mean |ref| {mean_diff:.4f}")
    bu.record("fd_vs_cycles", "moving_cube", {"rel_l2_blocks": rel_l2, "worst_block_over_max": worst,
                                              "mean_diff_over_mean_abs": mean_diff})
    assert np.linalg.norm(br) > 0
    assert rel_l2 < L2_TOL
    assert worst < 0.1
    assert mean_diff < 0.05
