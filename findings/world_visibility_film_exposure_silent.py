"""Finding (silent drop): the world's Ray Visibility (world.cycles_visibility.camera / .diffuse
off) and Cycles' Film > Exposure (scene.cycles.film_exposure) change Cycles' image but are
ignored without a warning (operators/lights.py gather_world)."""
import sys, os; sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import *
for mode in ("world camera visibility off", "world diffuse visibility off", "film exposure 2"):
    base_scene()
    bpy.context.scene.world.node_tree.nodes["Background"].inputs[0].default_value = (0.3, 0.4, 0.6, 1)
    w = bpy.context.scene.world
    if "camera" in mode: w.cycles_visibility.camera = False
    elif "diffuse" in mode: w.cycles_visibility.diffuse = False
    else: bpy.context.scene.cycles.film_exposure = 2.0
    r = run(spp=32); ref = cycles(512); m, wst = bu.compare(r["imgs"]["radiance"], ref)
    print(f"{mode}: ours vs Cycles mean {m*100:.1f} %, worst block {wst*100:.0f} %; warnings: {[x for x in r['warnings'] if 'interior term' not in x]}")
