#!/usr/bin/env python3
"""Build the installable Blender zip (dist/visemenet_lipsync-<version>.zip): one file that installs
as an extension on Blender 4.2+ (Get Extensions > Install from Disk) and as a legacy add-on on
3.4 - 4.1 (Preferences > Add-ons > Install).

    python build_addon.py [--output-dir dist] [--with-soundfile]

Layout of the extension (module visemenet_lipsync), by inclusion (what users run, nothing else):
  ADDON_MODULES of blender_addon/, blender_manifest.toml (from blender_addon/'s template),
  visemenet_core/  the core's CORE_PACKAGES minus TORCH_ONLY, vendored as a subpackage, with the
                   model weights in visemenet_core/models/ (training/ and the doc tools
                   blender_addon/preview.py, screenshot.py never ship),
  rig_templates/*.json.
The add-on imports the core as `visemenet_core` (the repo's, during development); the staged copies
of its modules import the vendored one instead (`from visemenet_core` -> `from .visemenet_core`),
so the extension never picks up another installed visemenet_core.
--with-soundfile bundles soundfile (+cffi, pycparser) and soxr (the core's resampler) wheels for a
Blender without the aud module
(e.g. the bpy 4.2 wheel); every full Blender build has aud, so the default zip has no wheels.
The staged folder is checked and zipped with Blender's own extension tool (blender_ext.py, which
ships inside the bpy wheel and runs with plain Python). That tool puts the files at the zip's top
level, which a legacy install (3.x-4.1) spills loose into scripts/addons/; so the zip is then
repacked with everything under one folder, visemenet_lipsync/ (the legacy add-on layout, and a
layout the extension installer accepts too: one folder holding blender_manifest.toml), and
validated again as it ships.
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

ROOT = os.path.dirname(os.path.abspath(__file__))
PKG_ID = "visemenet_lipsync"
# the add-on's user-facing modules (blender_addon/ also holds doc tools that stay behind)
ADDON_MODULES = ("__init__.py", "cli.py", "compat.py", "demo_face.py", "drivers.py", "edits.py", "job.py",
                 "ops.py", "props.py", "rigs.py", "settings.py", "sound.py", "ui.py", "writing.py")
CORE_PACKAGES = ("", "keys", "procedural", "models")     # folders of visemenet_core/ that ship
TORCH_ONLY = ("nets.py", "torch_engine.py")              # the core's torch code (pipelines only)
MODEL_FILES = (".json", ".npz")
_CORE_IMPORT = re.compile(r"^(\s*)from visemenet_core([. ])", re.M)


def version() -> str:
    with open(os.path.join(ROOT, "pyproject.toml"), encoding="utf-8") as f:
        m = re.search(r'^version\s*=\s*"([^"]+)"', f.read(), re.M)
    return m.group(1) if m else "0.1.0"


def find_blender_ext() -> str:
    spec = importlib.util.find_spec("bpy")
    roots = [os.path.dirname(spec.origin)] if spec and spec.origin else []
    for r in roots:
        hits = sorted(glob.glob(os.path.join(r, "*", "scripts", "addons_core", "bl_pkg", "cli", "blender_ext.py")))
        if hits:
            return hits[-1]
    raise SystemExit("build_addon: blender_ext.py not found: install the bpy wheel (pip install bpy==5.0.1)")


def stage(dest: str, wheels=()) -> str:
    pkg = os.path.join(dest, PKG_ID)
    shutil.rmtree(pkg, ignore_errors=True)
    os.makedirs(pkg)
    for fn in ADDON_MODULES:
        with open(os.path.join(ROOT, "blender_addon", fn), encoding="utf-8") as f:
            text = f.read()
        if re.search(r"^\s*import visemenet_core", text, re.M):
            raise SystemExit(f"build_addon: blender_addon/{fn}: write `from visemenet_core... import`, "
                             f"which the build points at the vendored copy")
        with open(os.path.join(pkg, fn), "w", encoding="utf-8") as f:
            f.write(_CORE_IMPORT.sub(r"\1from .visemenet_core\2", text))
    for sub in CORE_PACKAGES:
        src = os.path.join(ROOT, "visemenet_core", sub)
        dst = os.path.join(pkg, "visemenet_core", sub)
        os.makedirs(dst, exist_ok=True)
        for fn in sorted(os.listdir(src)):
            ship = fn.endswith(".py") and fn not in TORCH_ONLY or sub == "models" and fn.endswith(MODEL_FILES)
            if ship and os.path.isfile(os.path.join(src, fn)):
                shutil.copy2(os.path.join(src, fn), dst)
    shutil.copytree(os.path.join(ROOT, "rig_templates"), os.path.join(pkg, "rig_templates"),
                    ignore=lambda d, names: [n for n in names if not (n.endswith(".json") or n.endswith(".md"))])
    wl = []
    if wheels:
        os.makedirs(os.path.join(pkg, "wheels"))
        for w in wheels:
            shutil.copy2(w, os.path.join(pkg, "wheels"))
            wl.append(f'"./wheels/{os.path.basename(w)}"')
    with open(os.path.join(ROOT, "blender_addon", "blender_manifest.toml"), encoding="utf-8") as f:
        tmpl = f.read()
    text = (tmpl.replace("{version}", version())
            .replace("{wheels}", f"wheels = [{', '.join(wl)}]" if wl else "")
            .replace("{platforms}", 'platforms = ["linux-x64"]' if wl else ""))
    with open(os.path.join(pkg, "blender_manifest.toml"), "w", encoding="utf-8") as f:
        f.write(text)
    return pkg


def fetch_soundfile_wheels(dest: str):
    os.makedirs(dest, exist_ok=True)
    # --no-deps: soundfile would pull numpy 2, which must never shadow Blender's own numpy
    subprocess.run([sys.executable, "-m", "pip", "download", "-q", "--only-binary=:all:", "--no-deps",
                    "--python-version", "3.11", "--platform", "manylinux_2_28_x86_64",
                    "--platform", "manylinux2014_x86_64", "-d", dest,
                    "soundfile", "cffi", "pycparser", "soxr"], check=True)
    return sorted(glob.glob(os.path.join(dest, "*.whl")))


def repack_in_folder(flat_zip: str, out: str) -> None:
    """Rewrite the extension tool's flat zip as `out` with every member under PKG_ID/ (temp file in
    the same folder + os.replace: a failed build never leaves a half-written zip)."""
    fd, tmp = tempfile.mkstemp(prefix=".build_", suffix=".zip", dir=os.path.dirname(out) or ".")
    os.close(fd)
    try:
        with zipfile.ZipFile(flat_zip) as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
            for info in src.infolist():
                if info.is_dir():
                    continue
                info2 = zipfile.ZipInfo(f"{PKG_ID}/{info.filename}", info.date_time)
                info2.external_attr = info.external_attr
                info2.compress_type = zipfile.ZIP_DEFLATED
                dst.writestr(info2, src.read(info))
        os.replace(tmp, out)
    except BaseException:
        os.remove(tmp)
        raise


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--output-dir", default=os.path.join(ROOT, "dist"))
    ap.add_argument("--build-dir", default=os.path.join(ROOT, "build", "addon"))
    ap.add_argument("--with-soundfile", action="store_true")
    a = ap.parse_args(argv)
    wheels = fetch_soundfile_wheels(os.path.join(a.build_dir, "wheels")) if a.with_soundfile else ()
    pkg = stage(a.build_dir, wheels)
    if not glob.glob(os.path.join(pkg, "visemenet_core", "models", "*.npz")):
        print("build_addon: warning: no model weights in visemenet_core/models/: the add-on will "
              "report 'model missing' until one is added (animation files still work)", file=sys.stderr)
    tool = find_blender_ext()
    os.makedirs(a.output_dir, exist_ok=True)          # blender_ext needs an existing folder
    r = subprocess.run([sys.executable, tool, "validate", pkg], capture_output=True, text=True)
    if r.returncode != 0:
        print(f"build_addon: the extension does not validate:\n{r.stdout}{r.stderr}", file=sys.stderr)
        return 1
    out = os.path.join(a.output_dir, f"{PKG_ID}-{version()}.zip")
    flat = os.path.join(a.build_dir, f"{PKG_ID}-flat.zip")
    if os.path.exists(flat):
        os.remove(flat)
    cmd = [sys.executable, tool, "build", "--source-dir", pkg, "--output-filepath", flat]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0 or not os.path.exists(flat):
        print(f"build_addon: build failed:\n{r.stdout}{r.stderr}", file=sys.stderr)
        return 1
    repack_in_folder(flat, out)
    r = subprocess.run([sys.executable, tool, "validate", out], capture_output=True, text=True)
    if r.returncode != 0:
        print(f"build_addon: the repacked zip does not validate:\n{r.stdout}{r.stderr}", file=sys.stderr)
        return 1
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
