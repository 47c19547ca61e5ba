"""Packaging test: build the extension zip, validate it with Blender's validator, install it into an
isolated Blender user directory and check that it enables, that ``embreex`` comes from the bundled
wheel (not from the venv) and that ``bpy.ops.pathwarp.compute_gradient`` runs headless.

Everything Blender-side runs in a subprocess (``BLENDER_USER_RESOURCES`` must be set before bpy is
imported, and the venv's own embreex must be hidden), through the real ``bpy`` module.

Only the current platform and Python (linux-x64 / cp311 here) is built, to keep it quick.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
import textwrap
import tomllib
import zipfile

import pytest

bpy = pytest.importorskip("bpy", reason="needs the bpy module (Blender as a Python module, pip install bpy)")

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BUILD_TOOL = os.path.join(REPO, "tools", "build_extension.py")
MANIFEST_PATH = os.path.join(REPO, "blender_manifest.toml")
EXT_ID = "path_warp_gradient"


def _blender_cli():
    """Blender's own extension CLI (``blender_ext.py``) and its list of valid tags."""
    scripts = bpy.utils.system_resource("SCRIPTS")
    cli = os.path.join(scripts, "addons_core", "bl_pkg", "cli", "blender_ext.py")
    tags = os.path.join(scripts, "modules", "_bpy_internal", "extensions", "tags.py")
    if not os.path.exists(cli):
        pytest.fail("blender_ext.py not found under {}".format(scripts))
    return cli, tags


def _blender_platform():
    plat = sysconfig.get_platform()
    return {
        "linux-x86_64": "linux-x64",
        "win-amd64": "windows-x64",
        "macosx-x86_64": "macos-x64",
        "macosx-arm64": "macos-arm64",
    }.get(plat if not plat.startswith("macosx") else "macosx-" + plat.rsplit("-", 1)[-1])


def _validate(path):
    cli, tags = _blender_cli()
    proc = subprocess.run([sys.executable, cli, "validate", path, "--valid-tags", tags],
                          capture_output=True, text=True, timeout=120)
    return proc.returncode, (proc.stdout + proc.stderr).strip()


def _manifest():
    with open(MANIFEST_PATH, "rb") as fh:
        return tomllib.load(fh)


# -----------------------------------------------------------------------------
# Manifest (fast)

def test_manifest_validates_with_blender_validator():
    rc, out = _validate(REPO)
    assert rc == 0, out
    assert "Success" in out, out


def test_manifest_content():
    m = _manifest()
    assert m["schema_version"] == "1.0.0"
    assert m["id"] == EXT_ID
    assert m["type"] == "add-on"
    assert m["blender_version_min"] == "4.2.0"
    assert m["license"] == ["SPDX:GPL-3.0-or-later"]
    assert len(m["tagline"]) < 64 and not m["tagline"].endswith(".")
    # Only the file permission is used.
    assert set(m["permissions"]) == {"files"}
    # Only embreex is bundled: numpy and OpenImageIO ship with Blender.
    names = [os.path.basename(w) for w in m["wheels"]]
    assert names and all(n.startswith("embreex-") for n in names), names
    # One wheel per declared platform and Python version (cp311: Blender 4.2-5.0, cp313: 5.1+).
    sys.path.insert(0, os.path.dirname(BUILD_TOOL))
    try:
        import build_extension as be
    finally:
        sys.path.pop(0)
    have = {(be.wheel_platform_of(n), be.wheel_python_of(n)) for n in names}
    want = {(p, py) for p in m["platforms"] for py in ("3.11", "3.13")}
    assert have == want, sorted(want ^ have)
    excl = m["build"]["paths_exclude_pattern"]
    for pat in ("/tests/", "/tools/", "/bench/", "/.ci/", "/examples/", "/out/", "/dist/", "*.npz", "__pycache__/"):
        assert pat in excl, pat


# -----------------------------------------------------------------------------
# Build + install (slow-ish: a few seconds, plus the wheel download the first time)

@pytest.fixture(scope="module")
def built_zip(tmp_path_factory):
    plat = _blender_platform()
    if plat is None:
        pytest.skip("no Blender platform for {}".format(sysconfig.get_platform()))
    py = "{}.{}".format(*sys.version_info[:2])
    out_dir = tmp_path_factory.mktemp("dist")
    # The wheels are cached in <repo>/wheels (git-ignored), downloaded with pip the first time.
    proc = subprocess.run(
        [sys.executable, BUILD_TOOL, "--platform", plat, "--python", py, "--output-dir", str(out_dir)],
        capture_output=True, text=True, timeout=600,
    )
    log = proc.stdout + proc.stderr
    if proc.returncode == 2 and "MISSING" in log:
        pytest.skip("embreex wheel for {} / Python {} not available (offline?):\n{}".format(plat, py, log))
    assert proc.returncode == 0, log
    zpath = out_dir / "{}-{}-{}.zip".format(EXT_ID, _manifest()["version"], plat.replace("-", "_"))
    assert zpath.exists(), log
    return str(zpath), plat, py


def test_zip_validates_and_contents(built_zip):
    zpath, plat, py = built_zip
    rc, out = _validate(zpath)
    assert rc == 0, out
    with zipfile.ZipFile(zpath) as zf:
        names = zf.namelist()
        manifest = tomllib.loads(zf.read("blender_manifest.toml").decode("utf-8"))
    assert "__init__.py" in names and "blender_manifest.toml" in names
    assert manifest["platforms"] == [plat]
    wheels = [n for n in names if n.endswith(".whl")]
    assert len(wheels) == 1 and "-cp{}-".format(py.replace(".", "")) in wheels[0], wheels
    assert ["./" + w for w in wheels] == manifest["wheels"]
    for n in names:
        top = n.split("/", 1)[0]
        assert top not in {"tests", "tools", "bench", ".ci", "examples", "out", "dist", ".git",
                           "pytest.ini", "conftest.py", "requirements.txt"}, n
        assert "__pycache__" not in n and not n.endswith((".pyc", ".npz")), n
        assert "numpy" not in n.lower() and "openimageio" not in n.lower(), n


def test_build_reports_missing_wheels(tmp_path):
    """A wheel that cannot be had is reported (and its platform dropped), never faked."""
    empty = tmp_path / "no_wheels"
    empty.mkdir()
    proc = subprocess.run(
        [sys.executable, BUILD_TOOL, "--offline", "--platform", "windows-x64", "--python", "3.13",
         "--wheels-dir", str(empty), "--output-dir", str(tmp_path / "dist")],
        capture_output=True, text=True, timeout=300,
    )
    log = proc.stdout + proc.stderr
    assert proc.returncode != 0, log
    assert "MISSING" in log and "windows-x64" in log and "DROPPED platform windows-x64" in log, log
    assert not list((tmp_path / "dist").glob("*.zip")), log


# The probe runs in a fresh interpreter: python -I (no PYTHONPATH, no user site, no cwd on sys.path),
# BLENDER_USER_RESOURCES=<tmp> (isolated user dir, set before bpy is imported), and a meta-path
# finder that makes the venv's own embreex unimportable, so the only embreex that can load is the
# one Blender extracted from the bundled wheel.
PROBE = textwrap.dedent(r'''
    import importlib.machinery, importlib.util, json, os, sys, traceback

    zip_path, ext_id, has_compute, out_dir = sys.argv[1], sys.argv[2], sys.argv[3] == "1", sys.argv[4]
    res = {}

    venv = importlib.util.find_spec("embreex")
    hidden = set()
    if venv is not None:
        hidden.add(os.path.realpath(os.path.dirname(os.path.dirname(venv.origin))))
    res["hidden_dirs"] = sorted(hidden)

    class HideVenvEmbreex:
        def find_spec(self, name, path=None, target=None):
            if name != "embreex":
                return None
            search = [p for p in sys.path if os.path.realpath(p or ".") not in hidden]
            spec = importlib.machinery.PathFinder.find_spec(name, search)
            if spec is None:
                raise ModuleNotFoundError("No module named 'embreex' (venv copy hidden)", name=name)
            return spec

    sys.meta_path.insert(0, HideVenvEmbreex())
    try:
        import embreex
        res["embreex_before_install"] = embreex.__file__
        del sys.modules["embreex"]
    except ImportError:
        res["embreex_before_install"] = None

    import bpy
    import addon_utils
    res["user_resources"] = bpy.utils.resource_path("USER")
    res["site_packages"] = os.path.join(
        bpy.utils.user_resource("EXTENSIONS"), ".local", "lib",
        "python{}.{}".format(*sys.version_info[:2]), "site-packages")

    try:
        r = bpy.ops.extensions.package_install_files(
            filepath=zip_path, repo="user_default", enable_on_install=True)
        res["install"] = sorted(r)
    except Exception:
        res["install"] = ["EXCEPTION", traceback.format_exc()]

    mod = "bl_ext.user_default." + ext_id
    res["module"] = mod
    res["enabled"] = mod in bpy.context.preferences.addons
    res["imported"] = mod in sys.modules
    res["module_file"] = getattr(sys.modules.get(mod), "__file__", None)
    res["addon_state"] = list(addon_utils.check(mod))

    try:
        import embreex
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh
        import numpy as np
        scene = rtcore_scene.EmbreeScene()
        tri = np.array([[[-1, -1, 0], [1, -1, 0], [0, 1, 0]]], dtype=np.float32)
        TriangleMesh(scene, tri)
        org = np.array([[0, 0, -1], [5, 5, -1]], dtype=np.float32)
        d = np.array([[0, 0, 1], [0, 0, 1]], dtype=np.float32)
        res["embreex_file"] = embreex.__file__
        res["embreex_hits"] = [int(x) for x in scene.run(org, d)]
        libs = [p for p in open("/proc/self/maps").read().split() if "libembree" in p] \
            if os.path.exists("/proc/self/maps") else []
        res["libembree"] = sorted(set(libs))
        wheel_meta = os.path.join(os.path.dirname(os.path.dirname(embreex.__file__)),
                                  "embreex-4.4.0.post1.dist-info", "WHEEL")
        res["wheel_tags"] = [l.split(":", 1)[1].strip() for l in open(wheel_meta) if l.startswith("Tag:")]
    except Exception:
        res["embreex_error"] = traceback.format_exc()

    # --- the operator, headless, on a tiny scene -------------------------------------------
    ops = bpy.ops.pathwarp if hasattr(bpy.ops, "pathwarp") else None
    res["operator_registered"] = bool(ops) and "compute_gradient" in dir(ops)
    if has_compute and res["operator_registered"]:
        try:
            scene = bpy.context.scene            # factory startup: Cube, Camera, point Light
            scene.render.resolution_x = 16
            scene.render.resolution_y = 12
            scene.render.resolution_percentage = 100
            cube = bpy.data.objects["Cube"]
            s = scene.path_warp
            s.parameter = "PROPERTY"                 # p = Cube.location.x
            s.target = cube
            s.data_path = "location"
            s.array_index = 0
            s.p0 = cube.location[0]
            s.fd_step = 0.05
            s.spp = 1
            s.max_bounces = 0
            s.seed = 1
            s.estimators = {"FD"}
            s.output_dir = out_dir
            loc_before = tuple(cube.location)
            r = bpy.ops.pathwarp.compute_gradient()
            res["operator_result"] = sorted(r)
            res["outputs"] = sorted(os.listdir(out_dir))
            res["scene_restored"] = tuple(cube.location) == loc_before
            import numpy as np
            imgs = {}
            for img in bpy.data.images:
                if img.name.startswith("PathWarp"):
                    px = np.empty(len(img.pixels), dtype=np.float32)
                    img.pixels.foreach_get(px)
                    imgs[img.name] = {"size": list(img.size), "finite": bool(np.isfinite(px).all()),
                                      "max_abs_rgb": float(np.abs(px.reshape(-1, 4)[:, :3]).max())}
            res["images"] = imgs
            # worker processes under the installed extension's package name (bl_ext.<repo>.<id>.core):
            # enough work items for a worker, until it is ready and takes some
            scene.render.resolution_x, scene.render.resolution_y = 128, 96
            s.spp = 12
            res["workers"] = []
            for _ in range(10):
                bpy.ops.pathwarp.compute_gradient()
                st = json.loads(s.report_json)["settings"]
                res["workers"].append([st["workers"], st["work_items_here"], st["work_items_workers"]])
                if st["work_items_workers"] > 0:
                    break
        except Exception:
            res["operator_error"] = traceback.format_exc()

    print("PWG_PROBE_RESULT=" + json.dumps(res), flush=True)
''')


@pytest.fixture(scope="module")
def installed(built_zip, tmp_path_factory):
    zpath, _plat, _py = built_zip
    root = tmp_path_factory.mktemp("blender_user")
    probe = root / "probe.py"
    probe.write_text(PROBE)
    user = root / "user_resources"
    user.mkdir()
    out_dir = root / "out"
    out_dir.mkdir()
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "BLENDER_"))}
    env.update(BLENDER_USER_RESOURCES=str(user), PYTHONNOUSERSITE="1")
    has_compute = os.path.exists(os.path.join(REPO, "operators", "compute.py"))
    proc = subprocess.run(
        [sys.executable, "-I", str(probe), zpath, EXT_ID, "1" if has_compute else "0", str(out_dir)],
        capture_output=True, text=True, timeout=900, env=env, cwd=str(root),
    )
    log = proc.stdout + proc.stderr
    lines = [line for line in proc.stdout.splitlines() if line.startswith("PWG_PROBE_RESULT=")]
    assert proc.returncode == 0 and lines, "probe failed (rc={}):\n{}".format(proc.returncode, log)
    res = json.loads(lines[-1].split("=", 1)[1])
    res["log"] = "\n".join(line for line in log.splitlines() if not line.startswith("PWG_PROBE_RESULT="))
    res["user_dir"] = str(user)
    res["has_compute"] = has_compute
    return res


def test_install_enables_extension(installed):
    r = installed
    assert r["user_resources"].startswith(r["user_dir"]), r
    assert r["install"] == ["FINISHED"], "\n".join(r["install"][1:]) + "\n" + r["log"]
    assert r["enabled"] and r["imported"], r["log"]
    assert r["module_file"].startswith(os.path.join(r["user_dir"], "extensions", "user_default", EXT_ID)), r
    assert r["addon_state"] == [True, True], r


def test_embreex_comes_from_bundled_wheel(installed):
    r = installed
    # The venv's embreex was really hidden (otherwise the check below would prove nothing).
    assert r["embreex_before_install"] is None, r
    assert r["enabled"], "extension did not enable (Blender then removes its wheels):\n" + r["log"]
    assert "embreex_error" not in r, r["embreex_error"] + "\n" + r["log"]
    site = r["site_packages"]
    assert site.startswith(r["user_dir"]), r
    assert r["embreex_file"] == os.path.join(site, "embreex", "__init__.py"), r
    assert r["wheel_tags"] and all(t.startswith("cp{}{}-".format(*sys.version_info[:2])) for t in r["wheel_tags"]), r
    if sys.platform.startswith("linux"):
        # bpy itself links its own libembree4 (Cycles); embreex must load the wheel's copy.
        assert any(p.startswith(os.path.join(site, "embreex.libs")) for p in r["libembree"]), r["libembree"]
    # The bundled Embree works: one ray hits the triangle (primitive 0), one misses (-1).
    assert r["embreex_hits"] == [0, -1], r


def test_operator_runs_headless(installed):
    r = installed
    if not r["has_compute"]:
        pytest.skip("operators/compute.py does not exist yet: bpy.ops.pathwarp.compute_gradient not testable")
    assert r["enabled"], "extension did not enable:\n" + r["log"]
    assert r["operator_registered"], "bpy.ops.pathwarp.compute_gradient not registered:\n" + r["log"]
    assert "operator_error" not in r, r["operator_error"] + "\n" + r["log"]
    assert r["operator_result"] == ["FINISHED"], r["log"]
    assert r["scene_restored"], "the operator left Cube.location changed"
    assert "report.json" in r["outputs"], r["outputs"]
    assert any(n.endswith(".exr") for n in r["outputs"]), r["outputs"]
    fd = [v for k, v in r["images"].items() if "grad_fd" in k]
    assert fd, "no 'PathWarp grad_fd' image: {}".format(sorted(r["images"]))
    assert fd[0]["size"] == [16, 12] and fd[0]["finite"], fd
    # Moving the cube sideways changes the image: the FD gradient is not identically zero.
    assert fd[0]["max_abs_rgb"] > 0, fd


def test_worker_processes_run_under_the_installed_extension(installed):
    """On two cores the installed extension's compute hands work items to a worker process,
    which loaded the core under the extension's package name (``bl_ext.user_default.<id>.core``)
    from the extension's folder, without the extension's ``__init__`` (else it would end before
    it is ready and the report would say why)."""
    r = installed
    if not r["has_compute"]:
        pytest.skip("operators/compute.py does not exist yet")
    assert "operator_error" not in r, r["operator_error"] + "\n" + r["log"]
    if (os.cpu_count() or 1) < 2:
        pytest.skip("one core: no worker process")
    runs = r["workers"]
    assert runs and runs[-1][0] == "processes", (runs, r["log"])
    assert runs[-1][2] > 0, (runs, r["log"])
