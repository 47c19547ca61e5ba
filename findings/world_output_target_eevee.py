"""Finding: a world with two World Output nodes — the active one targeted at EEVEE (grey
background), another targeted at Cycles (black) — is exported from the EEVEE output
(operators/lights.py gather_world takes the active output whatever its target).  The material
case below is a control (it was right before the fix too: Blender keeps one active output per
target)."""
import sys, os; sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import *
bad = 0
base_scene()
wn = bpy.context.scene.world.node_tree; o1 = [n for n in wn.nodes if n.type == "OUTPUT_WORLD"][0]
bg2 = wn.nodes.new("ShaderNodeBackground"); bg2.inputs[0].default_value = (0.5, 0.5, 0.5, 1)
o2 = wn.nodes.new("ShaderNodeOutputWorld"); wn.links.new(bg2.outputs[0], o2.inputs[0])
o2.target = "EEVEE"; o1.target = "CYCLES"; o2.is_active_output = True
r = run(spp=32); ref = cycles(512); m, w = bu.compare(r["imgs"]["radiance"], ref)
print(f"world: ours vs Cycles mean {m*100:.2f} %, worst block {w*100:.1f} %; warnings {r['warnings'][:-1]}"); bad += m > 0.01

base_scene(); cube = bpy.data.objects["Cube"]
mat = bpy.data.materials.new("M"); nt = mat.node_tree
for n in list(nt.nodes): nt.nodes.remove(n)
ev = nt.nodes.new("ShaderNodeOutputMaterial"); ev.target = "EEVEE"            # first in the list
cy = nt.nodes.new("ShaderNodeOutputMaterial"); cy.target = "CYCLES"
red = nt.nodes.new("ShaderNodeBsdfDiffuse"); red.inputs[0].default_value = (0.9, 0.05, 0.05, 1)
blue = nt.nodes.new("ShaderNodeBsdfDiffuse"); blue.inputs[0].default_value = (0.05, 0.05, 0.9, 1)
nt.links.new(blue.outputs[0], ev.inputs[0]); nt.links.new(red.outputs[0], cy.inputs[0])
ev.is_active_output = True
cube.data.materials.clear(); cube.data.materials.append(mat)
r = run(spp=32); ref = cycles(512); m, w = bu.compare(r["imgs"]["radiance"], ref)
print(f"material: ours vs Cycles mean {m*100:.2f} %, worst block {w*100:.1f} %"); bad += w > 0.05
print("BUG" if bad else "ok")
