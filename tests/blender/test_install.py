"""The one zip from build_addon.py installs the way animators install it: as an extension on
Blender 4.2+ (the bpy module, conftest's `addon` fixture: extensions.package_install_files) and as a
legacy add-on on 3.4-4.1 (Debian's Blender 3.4 binary: Preferences > Add-ons > Install, enable,
Generate)."""
import json
import os
import shutil
import subprocess
import zipfile

import pytest

bpy = pytest.importorskip("bpy")

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BLENDER = shutil.which("blender")


def test_zip_is_one_folder_for_both_installers(built_zip, addon):
    names = zipfile.ZipFile(built_zip).namelist()
    assert {n.split("/")[0] for n in names} == {"visemenet_lipsync"}
    assert "visemenet_lipsync/__init__.py" in names and "visemenet_lipsync/blender_manifest.toml" in names
    # the extension route (4.2+) took it: enabled from the user's extension folder
    assert addon.name in bpy.context.preferences.addons
    assert addon.pkg.__file__.startswith(os.environ["BLENDER_USER_RESOURCES"])


@pytest.mark.skipif(BLENDER is None, reason="no `blender` binary on PATH (Debian: apt-get install blender)")
def test_legacy_install_enable_generate_in_blender_binary(built_zip, tmp_path):
    """Debian's `blender -b` (3.4): install the zip as a legacy add-on into a fresh user folder,
    enable it, add the demo face and generate from a sound file with the bundled engine."""
    out = tmp_path / "legacy.json"
    env = dict(os.environ, BLENDER_USER_SCRIPTS=str(tmp_path / "user_scripts"))
    env.pop("BLENDER_USER_RESOURCES", None)
    env.pop("PYTHONPATH", None)                     # only the installed copy may be imported
    r = subprocess.run([BLENDER, "-b", "--factory-startup", "--python-exit-code", "1", "--python",
                        os.path.join(ROOT, "tests", "blender", "legacy_install_check.py"), "--",
                        built_zip, os.path.join(ROOT, "examples", "hello.wav"), str(out)],
                       capture_output=True, text=True, timeout=300, env=env, cwd=str(tmp_path))
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    log = json.loads(out.read_text())
    assert log["install"] == ["FINISHED"] and log["enable"] == ["FINISHED"] and log["enabled"]
    installed = tmp_path / "user_scripts" / "addons" / "visemenet_lipsync"
    assert log["module_file"] == str(installed / "__init__.py")
    assert log["core_module"] == "visemenet_lipsync.visemenet_core.rigmap"      # the vendored core
    # nothing spilled loose next to the package
    assert sorted(os.listdir(tmp_path / "user_scripts" / "addons")) == ["visemenet_lipsync"]
    assert log["generate"] == ["FINISHED"] and log["template"] == "jali"
    assert log["curves"] == 31 and log["keys"] > 31
