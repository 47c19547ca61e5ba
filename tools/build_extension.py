#!/usr/bin/env python3
"""Build the installable Blender extension zips of Path Warp Gradient.

Usage (from the repository root, with a Python >= 3.11 that has pip; the project venv works)::

    python tools/build_extension.py

This

1. downloads the embreex wheels listed in ``blender_manifest.toml`` into ``wheels/`` with
   ``pip download embreex==<ver> --no-deps --only-binary=:all: --platform <tag> --python-version <X.Y>``
   (skipped for wheels already present; ``wheels/`` is not committed),
2. stages a copy of the extension (only the requested platforms / Python versions and the
   wheels that really exist),
3. validates it with Blender's own extension validator (``blender_ext.py validate``, with
   Blender's list of valid tags),
4. builds one zip per platform with ``blender_ext.py build --split-platforms`` into ``dist/``
   (``dist/path_warp_gradient-<version>-<platform>.zip``), and validates every zip.

Blender's CLI is taken from the ``bpy`` module if it is importable (``pip install bpy``), or from
``--blender-ext PATH/TO/blender_ext.py``, or a Blender binary given with ``--blender PATH``
(then ``blender --command extension ...`` is used).

Options: ``--platform linux-x64 --python 3.11`` restricts the build (the package test uses this),
``--offline`` forbids downloading, ``--allow-missing`` builds even if some wheels cannot be had
(they are reported; the exit status is then still 0).  A platform for which no wheel at all is
available is dropped, never shipped without embreex.
"""

from __future__ import annotations

import argparse
import glob
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile

try:
    import tomllib
except ImportError:  # pragma: no cover
    sys.exit("build_extension.py needs Python >= 3.11 (tomllib)")

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MANIFEST = "blender_manifest.toml"

EMBREEX_DIST = "embreex"

# Blender platform -> (pip --platform tag, suffix that the wheel's platform tag must end with).
PLATFORMS = {
    "linux-x64": ("manylinux_2_28_x86_64", "linux_x86_64"),
    "windows-x64": ("win_amd64", "win_amd64"),
    "macos-x64": ("macosx_13_0_x86_64", "_x86_64"),
    "macos-arm64": ("macosx_13_0_arm64", "_arm64"),
}
# Python version -> Blender versions (for messages only).
PYTHONS = {
    "3.11": "Blender 4.2 - 5.0",
    "3.13": "Blender 5.1+",
}

# Never copied into the staging directory (the manifest's [build] excludes do the rest).
STAGE_IGNORE_TOP = {".git", "wheels", "dist", "out", ".pytest_cache", ".venv", "venv"}


def log(msg: str = "") -> None:
    print(msg, flush=True)


# -----------------------------------------------------------------------------
# Wheel naming

def wheel_platform_of(filename: str) -> str | None:
    """Blender platform of a wheel file name (None if unknown)."""
    tag = filename[:-4].split("-")[-1]
    for plat_tag in tag.split("."):
        if plat_tag.startswith("manylinux") and plat_tag.endswith("_x86_64"):
            return "linux-x64"
        if plat_tag == "win_amd64":
            return "windows-x64"
        if plat_tag.startswith("macosx_") and (plat_tag.endswith("_x86_64")):
            return "macos-x64"
        if plat_tag.startswith("macosx_") and (plat_tag.endswith("_arm64")):
            return "macos-arm64"
    return None


def wheel_python_of(filename: str) -> str | None:
    m = re.match(r"cp(\d)(\d+)$", filename[:-4].split("-")[-3])
    return "{}.{}".format(m.group(1), m.group(2)) if m else None


def embreex_version_from_manifest(wheels: list[str]) -> str:
    versions = {os.path.basename(w).split("-")[1] for w in wheels if os.path.basename(w).startswith(EMBREEX_DIST + "-")}
    if len(versions) != 1:
        sys.exit("manifest: expected exactly one embreex version in 'wheels', found {}".format(sorted(versions)))
    return versions.pop()


# -----------------------------------------------------------------------------
# Download

def find_wheel(wheels_dir: str, version: str, platform: str, python: str) -> str | None:
    for path in sorted(glob.glob(os.path.join(wheels_dir, "{}-{}-*.whl".format(EMBREEX_DIST, version)))):
        name = os.path.basename(path)
        if wheel_platform_of(name) == platform and wheel_python_of(name) == python:
            return path
    return None


def pip_download(wheels_dir: str, version: str, platform: str, python: str) -> tuple[str | None, str]:
    pip_tag = PLATFORMS[platform][0]
    cmd = [
        sys.executable, "-m", "pip", "download",
        "{}=={}".format(EMBREEX_DIST, version),
        "--no-deps", "--only-binary=:all:",
        "--platform", pip_tag,
        "--python-version", python,
        "--implementation", "cp",
        "-d", wheels_dir,
        "--disable-pip-version-check", "--no-input", "-q",
    ]
    log("  $ " + " ".join(cmd[2:]))
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["pip failed"])[-1]
        return None, last
    path = find_wheel(wheels_dir, version, platform, python)
    if path is None:
        return None, "pip succeeded but no matching wheel appeared in {}".format(wheels_dir)
    return path, ""


# -----------------------------------------------------------------------------
# Blender CLI

def find_blender_cli(args) -> tuple[list[str], str]:
    """Return (command prefix, tags file or "")."""
    if args.blender:
        return [args.blender, "--background", "--factory-startup", "--command", "extension"], ""
    cli = args.blender_ext or os.environ.get("BLENDER_EXT_CLI", "")
    if not cli:
        spec = importlib.util.find_spec("bpy")
        if spec is None or not spec.origin:
            sys.exit(
                "Cannot find Blender's extension CLI: install the 'bpy' module (pip install bpy), "
                "or pass --blender-ext PATH/TO/blender_ext.py or --blender PATH/TO/blender"
            )
        hits = sorted(glob.glob(os.path.join(
            os.path.dirname(spec.origin), "*", "scripts", "addons_core", "bl_pkg", "cli", "blender_ext.py")))
        if not hits:
            sys.exit("bpy found at {} but blender_ext.py is not inside it".format(spec.origin))
        cli = hits[-1]
    scripts = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(cli))))
    tags = os.path.join(scripts, "modules", "_bpy_internal", "extensions", "tags.py")
    return [sys.executable, cli], tags if os.path.exists(tags) else ""


def run_cli(prefix: list[str], tags: str, *args: str) -> tuple[int, str]:
    cmd = list(prefix) + list(args)
    if tags:
        cmd += ["--valid-tags", tags]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    return proc.returncode, (proc.stdout + proc.stderr).strip()


# -----------------------------------------------------------------------------
# Staging

def toml_list(name: str, items: list[str]) -> str:
    if not items:
        return "{} = []".format(name)
    return "{} = [\n{}\n]".format(name, "\n".join('  "{}",'.format(i) for i in items))


def rewrite_manifest(text: str, platforms: list[str], wheels: list[str]) -> str:
    for key, items in (("platforms", platforms), ("wheels", wheels)):
        pat = re.compile(r"^{}\s*=\s*\[[^\]]*\]".format(key), re.M)
        if not pat.search(text):
            sys.exit("manifest: no top-level '{} = [...]' to rewrite".format(key))
        text = pat.sub(lambda _m: toml_list(key, items), text, count=1)
    return text


def stage(dst: str, platforms: list[str], wheels: list[str]) -> None:
    def ignore(src, names):
        out = {n for n in names if n == "__pycache__" or n.endswith(".pyc")}
        if os.path.abspath(src) == REPO:
            out |= {n for n in names if n in STAGE_IGNORE_TOP}
        return out

    shutil.copytree(REPO, dst, ignore=ignore, symlinks=False)
    os.makedirs(os.path.join(dst, "wheels"), exist_ok=True)
    rel = []
    for w in wheels:
        shutil.copy2(w, os.path.join(dst, "wheels", os.path.basename(w)))
        rel.append("./wheels/" + os.path.basename(w))
    with open(os.path.join(REPO, MANIFEST), encoding="utf-8") as fh:
        text = fh.read()
    with open(os.path.join(dst, MANIFEST), "w", encoding="utf-8") as fh:
        fh.write(rewrite_manifest(text, platforms, rel))


# -----------------------------------------------------------------------------

def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--platform", nargs="+", choices=sorted(PLATFORMS), default=None,
                    help="Blender platforms to build (default: the manifest's 'platforms')")
    ap.add_argument("--python", nargs="+", choices=sorted(PYTHONS), default=None,
                    help="Python versions to bundle wheels for (default: all in the manifest)")
    ap.add_argument("--output-dir", default=os.path.join(REPO, "dist"))
    ap.add_argument("--wheels-dir", default=os.path.join(REPO, "wheels"))
    ap.add_argument("--offline", action="store_true", help="never run pip download")
    ap.add_argument("--allow-missing", action="store_true",
                    help="exit 0 even if some requested wheels are unavailable (they are still reported)")
    ap.add_argument("--blender-ext", default="", help="path to Blender's cli/blender_ext.py")
    ap.add_argument("--blender", default="", help="path to a Blender binary (uses 'blender --command extension')")
    ap.add_argument("--keep-stage", action="store_true", help="keep (and print) the staging directory")
    args = ap.parse_args(argv)

    with open(os.path.join(REPO, MANIFEST), "rb") as fh:
        manifest = tomllib.load(fh)
    m_platforms = list(manifest.get("platforms", []))
    m_wheels = list(manifest.get("wheels", []))
    version = embreex_version_from_manifest(m_wheels)
    m_pythons = sorted({p for p in (wheel_python_of(os.path.basename(w)) for w in m_wheels) if p})

    platforms = args.platform or m_platforms
    pythons = args.python or m_pythons
    for p in platforms:
        if p not in m_platforms:
            sys.exit("platform {} is not in the manifest's platforms {}".format(p, m_platforms))

    prefix, tags = find_blender_cli(args)
    log("Blender extension CLI: " + " ".join(prefix) + (" (tags: {})".format(tags) if tags else ""))

    # 1. wheels
    os.makedirs(args.wheels_dir, exist_ok=True)
    log("\n== embreex {} wheels ({}) ==".format(version, args.wheels_dir))
    found: dict[tuple[str, str], str] = {}
    missing: list[tuple[str, str, str]] = []
    for plat in platforms:
        for py in pythons:
            path = find_wheel(args.wheels_dir, version, plat, py)
            why = "not in {} (--offline)".format(args.wheels_dir)
            if path is None and not args.offline:
                path, why = pip_download(args.wheels_dir, version, plat, py)
            if path is None:
                missing.append((plat, py, why))
                log("  MISSING  {:12s} cp{}  ({}): {}".format(plat, py.replace(".", ""), PYTHONS[py], why))
                continue
            found[(plat, py)] = path
            name = os.path.basename(path)
            note = "" if ("./wheels/" + name) in m_wheels else "   (WARNING: not the name listed in the manifest)"
            log("  ok       {:12s} cp{}  {}{}".format(plat, py.replace(".", ""), name, note))

    build_platforms = [p for p in platforms if any((p, py) in found for py in pythons)]
    dropped = [p for p in platforms if p not in build_platforms]
    for p in dropped:
        log("  DROPPED platform {}: no embreex wheel for any requested Python".format(p))
    if not build_platforms:
        log("\nERROR: no wheels at all, nothing to build")
        return 1
    wheels = [found[(p, py)] for p in build_platforms for py in pythons if (p, py) in found]

    # 2.-4. stage, validate, build
    os.makedirs(args.output_dir, exist_ok=True)
    stage_root = tempfile.mkdtemp(prefix="pwg_stage_")
    stage_dir = os.path.join(stage_root, manifest["id"])
    ok = True
    try:
        stage(stage_dir, build_platforms, wheels)

        log("\n== validate (source) ==")
        rc, out = run_cli(prefix, tags, "validate", stage_dir)
        log(out)
        if rc != 0:
            log("ERROR: validation failed (exit {})".format(rc))
            return 1

        log("\n== build ==")
        rc, out = run_cli(prefix, tags, "build", "--source-dir", stage_dir,
                          "--output-dir", os.path.abspath(args.output_dir), "--split-platforms")
        log(out)
        if rc != 0:
            log("ERROR: build failed (exit {})".format(rc))
            return 1

        log("\n== result ==")
        for plat in build_platforms:
            zname = "{}-{}-{}.zip".format(manifest["id"], manifest["version"], plat.replace("-", "_"))
            zpath = os.path.join(os.path.abspath(args.output_dir), zname)
            if not os.path.exists(zpath):
                log("  ERROR: expected {} was not produced".format(zpath))
                ok = False
                continue
            rc, out = run_cli(prefix, tags, "validate", zpath)
            with zipfile.ZipFile(zpath) as zf:
                names = zf.namelist()
            zwheels = sorted(os.path.basename(n) for n in names if n.endswith(".whl"))
            log("  {}  {:.1f} MB  {} files  validate: {}".format(
                zpath, os.path.getsize(zpath) / 1e6, len(names), "OK" if rc == 0 else "FAILED"))
            if rc != 0:
                log("    " + out.replace("\n", "\n    "))
                ok = False
            for w in zwheels:
                log("    bundles {}".format(w))
            pys = {wheel_python_of(w) for w in zwheels}
            for py in pythons:
                if py not in pys:
                    log("    WARNING: no cp{} wheel -> this zip will NOT work on {}".format(
                        py.replace(".", ""), PYTHONS[py]))
    finally:
        if args.keep_stage:
            log("staging dir kept: " + stage_dir)
        else:
            shutil.rmtree(stage_root, ignore_errors=True)

    if missing:
        log("\nMISSING WHEELS (not on PyPI / not downloadable):")
        for plat, py, why in missing:
            log("  {} Python {} ({}): {}".format(plat, py, PYTHONS[py], why))
        if not args.allow_missing:
            return 2
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
