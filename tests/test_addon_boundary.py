"""Shadow edges and silhouettes against Cycles' own finite differences (issue 5 proof).

A cube moves over a floor under a point light (p = its location x): its silhouette and its
shadow move.  ``grad_total`` (interior + boundary, 256 spp) against Cycles' central difference at
x ± 0.025 (a third of a pixel's motion; 2048 spp, same seed), compared on 8×8-block sums;
``grad_interior`` alone is far off there.
"""
import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="add-on tests need Blender's bpy module")
import blender_util as bu  # noqa: E402


def _blocks(img):
    return bu.block_sums(np.asarray(img, float).mean(2, keepdims=True))


def test_total_matches_cycles_finite_difference_on_a_moving_occluder(tmp_path):
    sc = bu.reset_scene((64, 48))
    bu.add_plane("Floor", 8, bu.diffuse_material("floor"))
    x0, h = 0.25, 0.025
    ob = bu.add_cube("Mover", 0.8, bu.diffuse_material("red", (0.8, 0.2, 0.1)), (x0, 0.3, 0.9))
    bu.add_camera()
    bu.add_point_light(location=(0.5, -0.5, 3.5))
    res, err = bu.run_operator(parameter="PROPERTY", target=ob, data_path="location", array_index=0,
                               p0=x0, spp=256, max_bounces=0,
                               estimators={"TOTAL", "BOUNDARY", "INTERIOR"}, output_dir="")
    assert res == {"FINISHED"}, err
    from path_warp_gradient.blender import images
    total, interior = images.get_image("grad_total"), images.get_image("grad_interior")
    boundary = images.get_image("grad_boundary")
    assert ob.location.x == pytest.approx(x0)
    ob.location.x = x0 + h
    plus = bu.render_cycles(str(tmp_path / "plus.exr"), spp=2048, seed=3)
    ob.location.x = x0 - h
    minus = bu.render_cycles(str(tmp_path / "minus.exr"), spp=2048, seed=3)
    ref = (plus - minus) / (2 * h)
    br = _blocks(ref)
    rel = {k: float(np.linalg.norm(_blocks(v) - br) / np.linalg.norm(br))
           for k, v in (("total", total), ("interior", interior), ("boundary", boundary))}
    print(f"\n[total vs cycles fd] rel L2 of 8x8 blocks: total {rel['total']:.4f}, "
          f"interior alone {rel['interior']:.4f}, boundary alone {rel['boundary']:.4f}")
    bu.record("total_vs_cycles", "moving_cube_shadow", rel)
    assert rel["total"] < 0.08
    assert rel["interior"] > 3 * rel["total"]          # the boundary term is what was missing
