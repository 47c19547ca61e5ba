"""Finding: a mesh object in Edit Mode when the operator runs is silently left out (its evaluated
data is an edit-mesh wrapper whose vertices read as empty; export.py skips empty meshes), so
the radiance lacks it and a gradient w.r.t. it is 0 — no warning.  Cycles renders it (with the
unsaved edit-mode changes)."""
import sys, os; sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import *
import bmesh
base_scene(); ob = bpy.data.objects["Cube"]
bpy.context.view_layer.objects.active = ob; ob.select_set(True)
bpy.ops.object.mode_set(mode="EDIT")
bm = bmesh.from_edit_mesh(ob.data)
for v in bm.verts:
    if v.co.z > 0: v.co.z += 0.4           # an unsaved edit: the cube made taller
bmesh.update_edit_mesh(ob.data)
r = run(spp=32, estimators=("INTERIOR",), parameter="PROPERTY", target=ob, data_path="location", array_index=0, p0=0.0, fd_step=0.05)
ref = cycles(512)                          # Cycles, still in edit mode
print("mode after run:", ob.mode, "| exported meshes:", r["report"]["scene"]["meshes"], "triangles:", r["report"]["scene"]["triangles"])
m, w = bu.compare(r["imgs"]["radiance"], ref)
print(f"radiance vs Cycles: mean {m*100:.2f} %, worst block {w*100:.1f} %; |grad_interior| max {np.abs(r['imgs']['grad_interior']).max():.3g}")
print("warnings:", r["warnings"])
print("BUG" if m > 0.01 else "ok")
