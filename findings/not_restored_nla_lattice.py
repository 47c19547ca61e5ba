"""Finding: a hand edit (not keyed) of a property animated through an NLA strip (no active
action), or of a keyed Lattice point, is overwritten by the run: Snapshot only records the
active action's f-curves (blender/animation.py fcurves) of the ANIMATED_COLLECTIONS datablocks
(no lattices, metaballs, particles, textures, ...).  README: "the user's scene restored exactly"."""
import sys, os; sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import *
bad = 0
base_scene(); ob = bpy.data.objects["Cube"]
ob.keyframe_insert("location", frame=1); ob.location.x = 1.5; ob.keyframe_insert("location", frame=11)
ad = ob.animation_data; act = ad.action
ad.nla_tracks.new().strips.new("push", 1, act); ad.action = None      # "Push Down" to the NLA
bpy.context.scene.frame_set(3); ob.location.x = -0.7                  # hand edit
r = run(spp=8, parameter="FRAME", p0=5.0)
print(f"NLA: Cube location.x after run {ob.location.x:.4f} (user had -0.7000)"); bad += abs(ob.location.x + 0.7) > 1e-6

base_scene(); ob = bpy.data.objects["Cube"]
lat = bpy.data.lattices.new("Lat"); lo = bpy.data.objects.new("Lat", lat); bpy.context.scene.collection.objects.link(lo)
lo.location = (0, 0, 0.5); lo.scale = (1.2, 1.2, 1.2); ob.modifiers.new("L", "LATTICE").object = lo
pt = lat.points[-1]; pt.keyframe_insert("co_deform", frame=1); pt.co_deform.z += 0.6; pt.keyframe_insert("co_deform", frame=11)
bpy.context.scene.frame_set(3); pt.co_deform.z = 2.0                   # hand edit
r = run(spp=8, parameter="FRAME", p0=5.0)
z = lat.points[-1].co_deform.z
print(f"Lattice: point co_deform.z after run {z:.4f} (user had 2.0000)"); bad += abs(z - 2.0) > 1e-6
print("BUG" if bad else "ok")
