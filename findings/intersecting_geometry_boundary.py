"""Finding: a mesh that passes through another surface (a cube sunk into the floor) and moves:
grad_total misses the boundary along the intersection curve (the cube's surface slides under the
floor there), and report.json's boundary.coverage does not list it as not covered.
Compare: the same motion with the cube lifted clear of the floor."""
import sys, os; sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import *
for label, z, path, idx in (("clear of floor, move z", 1.0, "location", 2),
                            ("sunk 0.2 into floor, move z", 0.3, "location", 2),
                            ("clear of floor, scale z", 1.0, "scale", 2),
                            ("sunk 0.2, scale z", 0.3, "scale", 2),
                            ("resting on floor, scale z (pushed in)", 0.5, "scale", 2),
                            ("resting on floor (coplanar), move x", 0.5, "location", 0)):
    base_scene((48, 36)); cube = bpy.data.objects["Cube"]; cube.location.z = z
    p0 = getattr(cube, path)[idx]
    r = run(spp=64, estimators=("FD", "TOTAL", "INTERIOR", "BOUNDARY"), parameter="PROPERTY", target=cube,
            data_path=path, array_index=idx, p0=p0, fd_step=0.05)
    fd, gt = r["imgs"]["grad_fd"], r["imgs"]["grad_total"]
    cov = r["report"]["boundary"]["coverage"]["not_covered"]
    print(f"{label:36s}: blockrel(grad_total, grad_fd) = {bu.block_rel(gt, fd):.3f}   sum fd {fd.sum():+.3f} total {gt.sum():+.3f}"
          f"  | not_covered mentions crossing: {any('pass through' in c for c in cov)}")
    if label.startswith("resting on floor, scale"):     # independent reference: Cycles' own central difference
        h = 0.05
        cube.scale[2] = p0 + h; A = bu.render_cycles_tent(TMP + "/a.exr", spp=1024, seed=3)
        cube.scale[2] = p0 - h; B = bu.render_cycles_tent(TMP + "/b.exr", spp=1024, seed=3)
        cube.scale[2] = p0; cd = (A - B) / (2 * h)
        print(f"   vs Cycles CD: grad_total {bu.block_rel(gt, cd):.3f}, grad_fd {bu.block_rel(fd, cd):.3f}; sum Cycles {cd.sum():+.3f}")
        print("   warnings:", [w for w in r["warnings"] if "pass through" in w])
