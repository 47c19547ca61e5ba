"""The core runs without Blender: importing it never pulls in bpy (DESIGN §9)."""
import subprocess
import sys


def test_core_never_imports_bpy():
    code = ("import sys, core.pipeline, core.passes, core.state, core.estimators, core.fd, core.analytic, core.scenefile, core.imageio;"
            "print('bpy' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "False"

