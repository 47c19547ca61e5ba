"""Finding: an area light with Cycles' Portal option on (light.cycles.is_portal) is exported as an
ordinary emitting area light; in Cycles a portal emits nothing (it only guides world sampling).
Symptom: radiance far too bright, no warning."""
import sys, os; sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import *
base_scene(light=False)
bu.add_sun((0.5, 0.3, 0.0), 3.0)
li = bpy.data.lights.new("Portal", "AREA"); li.energy = 600; li.size = 1.0; li.cycles.is_portal = True
ob = bpy.data.objects.new("Portal", li); bpy.context.scene.collection.objects.link(ob); ob.location = (1.5, -1.5, 3.0); ob.rotation_euler = (0.4, 0.3, 0.2)
r = run(spp=32); ref = cycles(512)
m, w = bu.compare(r["imgs"]["radiance"], ref)
print(f"ours vs Cycles: mean {m*100:.2f} %, worst block {w*100:.1f} %; area lights exported: {r['report']['scene']['area_lights']}; left_out: {r['report'].get('left_out')}")
print("BUG" if m > 0.01 else "ok")
