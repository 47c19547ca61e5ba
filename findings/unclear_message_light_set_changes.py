"""Finding (unclear message): lights instanced by a particle system whose particles are born at
frame 1, p0 = 1: the run is refused with "the set of points changes between p = 1 and
p = 0.96875" — 'points' is the internal name of the point-light table; neither the lights nor
the cause nor a remedy is named."""
import sys, os; sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import *
base_scene()
src = bpy.data.collections.new("LS"); bpy.context.scene.collection.children.link(src)
li = bpy.data.lights.new("PL", "POINT"); li.energy = 50; lo = bpy.data.objects.new("PL", li); src.objects.link(lo)
bpy.context.view_layer.layer_collection.children["LS"].exclude = True
em = bu.add_plane("Emitter", 2.0, None, (0, 0, 2.0)); ps = em.modifiers.new("P", "PARTICLE_SYSTEM").particle_system
ps.settings.count = 5; ps.settings.frame_start = ps.settings.frame_end = 1; ps.settings.render_type = "OBJECT"
ps.settings.instance_object = lo; ps.settings.physics_type = "NO"; em.show_instancer_for_render = False
for p0 in (1.0, 5.0):
    r = run(spp=8, parameter="FRAME", p0=p0, fd_step=0.5)
    print(f"p0 = {p0}: {r['res']} {r['err'].strip()!r}")
