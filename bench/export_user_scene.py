"""Write ``bench/scenes/user_scene.npz``: the add-on suite's user scene, exported by the add-on.

    python bench/export_user_scene.py          (needs bpy: the project's .venv)

The scene of ``tests/test_addon_user_scene.py``: a textured Principled floor, a rough metal ball
on a Subdivision Surface moving along x, a mirrored cube, objects hidden in the viewport and
from the render, a collection instance, an emissive panel, a rectangular area light, a point
light with a radius and a coloured world — what a user's scene holds, not what the speed work
was tuned on.  Exported at frame 10 with the frame as the parameter, through the operator's own
code path (``tests/blender_util.export``); ``bench/bench_passes.py --scene`` times the passes
on it without Blender.
"""
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "tests"))

import blender_util as bu  # noqa: E402
import test_addon_user_scene as user  # noqa: E402

OUT = os.path.join(HERE, "scenes", "user_scene.npz")


def main():
    user.user_scene()
    scene, log = bu.export(parameter="FRAME", p0=10.0, fd_step=0.5, spp=16, max_bounces=1,
                           estimators={"FD", "INTERIOR", "PATHWARP", "TOTAL"})
    bu.load_addon()
    from path_warp_gradient.core.scenefile import save_scene
    os.makedirs(os.path.dirname(OUT), exist_ok=True)
    save_scene(OUT, scene)
    print(f"{OUT}: {len(scene.meshes)} meshes, warnings {log.warnings}")


if __name__ == "__main__":
    main()
