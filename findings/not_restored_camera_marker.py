"""Finding (minor): with camera markers (timeline marker bound to a camera), a run's frame
changes switch scene.camera; Snapshot restores the frame but not scene.camera, so a user who
had picked another camera by hand gets the marker's camera back."""
import sys, os; sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import *
sc = base_scene(); cam2 = bu.add_camera((3, -5, 3), (0, 0, 0.3)); cam2.name = "Cam2"
sc.timeline_markers.new("M", frame=5).camera = cam2
sc.camera = bpy.data.objects["Camera"]          # the user's choice at frame 1
r = run(spp=8, parameter="FRAME", p0=6.0, fd_step=0.5)
print("scene.camera after run:", sc.camera.name, "(user had 'Camera')", r["res"])
print("BUG" if sc.camera.name != "Camera" else "ok")
