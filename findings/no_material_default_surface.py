"""Finding: an object with no material (or an empty slot) is rendered as diffuse grey 0.8, but
Cycles renders Blender's default surface = a default Principled BSDF (roughness 0.5, specular).
Symptom: radiance off Cycles with no warning; Cycles' no-material render == default Principled."""
import sys, os; sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import *
base_scene(); ob = bpy.data.objects["Cube"]; ob.data.materials.clear()
r = run(spp=64); ours = r["imgs"]["radiance"]
cyc_nomat = cycles(512)
ob.data.materials.append(principled("P8", (0.8, 0.8, 0.8))); cyc_pr = cycles(512)
ob.data.materials.clear(); ob.data.materials.append(bu.diffuse_material("D8", (0.8, 0.8, 0.8))); cyc_diff = cycles(512)
print("Cycles no-material vs default Principled (mean, worst block):", bu.compare(cyc_nomat, cyc_pr))
print("Cycles no-material vs diffuse 0.8:", bu.compare(cyc_nomat, cyc_diff))
m, w = bu.compare(ours, cyc_nomat)
print(f"ours vs Cycles (no material): mean {m*100:.2f} %, worst block {w*100:.1f} %; warnings: {r['warnings']}")
print("BUG" if w > 0.01 else "ok")
