"""Finding (unclear message): geometry-nodes instances whose count depends on the frame (Mesh
Line count = Scene Time frame, Instance on Points), p0 = 6: refused with "object 'Cube' appears
at p = 6 but not at p = 5.96875" — the object 'Cube' exists at both; it is its 6th GN instance
that appears.  Also, the original message always says "appears at a.p but not at b.p" even when
the item exists only at b (operators/parameter.py _same_topology)."""
import sys, os; sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import *
base_scene(); cube = bpy.data.objects["Cube"]; cube.location.z = 1.0
ng = bpy.data.node_groups.new("GN", "GeometryNodeTree")
ng.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
ng.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
gi = ng.nodes.new("NodeGroupInput"); go = ng.nodes.new("NodeGroupOutput")
t = ng.nodes.new("GeometryNodeInputSceneTime"); line = ng.nodes.new("GeometryNodeMeshLine"); iop = ng.nodes.new("GeometryNodeInstanceOnPoints")
box = ng.nodes.new("GeometryNodeMeshCube"); box.inputs["Size"].default_value = (0.2, 0.2, 0.2)
ng.links.new(t.outputs["Frame"], line.inputs["Count"]); ng.links.new(line.outputs[0], iop.inputs["Points"]); ng.links.new(box.outputs[0], iop.inputs["Instance"])
j = ng.nodes.new("GeometryNodeJoinGeometry"); ng.links.new(iop.outputs[0], j.inputs[0]); ng.links.new(gi.outputs[0], j.inputs[0]); ng.links.new(j.outputs[0], go.inputs[0])
cube.modifiers.new("GN", "NODES").node_group = ng
r = run(spp=8, parameter="FRAME", p0=6.0, fd_step=0.25)
print(r["res"], repr(r["err"].strip()))
