"""The extension zip carries only what users run: the add-on's modules and the core's numpy
engine, model and templates; no training, corpus, TTS, torch or doc-tool code."""
import importlib.util
import os
import sys
import zipfile

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)


@pytest.mark.skipif(importlib.util.find_spec("bpy") is None,
                    reason="the bpy module (it carries Blender's extension tool) is not installed")
def test_zip_members(tmp_path):
    import build_addon
    assert build_addon.main(["--output-dir", str(tmp_path / "dist"), "--build-dir", str(tmp_path / "stage")]) == 0
    (z,) = (tmp_path / "dist").glob("*.zip")
    every = zipfile.ZipFile(z).namelist()
    # one folder (the legacy add-on layout, which the extension installer accepts too)
    assert {n.split("/")[0] for n in every} == {build_addon.PKG_ID}
    names = [n.split("/", 1)[1] for n in every]
    top = {n for n in names if "/" not in n}
    assert top == set(build_addon.ADDON_MODULES) | {"blender_manifest.toml"}
    for banned in ("training/", "corpus/", "tts/", "nets.py", "torch_engine.py", "preview.py",
                   "screenshot.py", "voicewarp", "train"):
        assert not [n for n in names if banned in n], banned
    core = {n for n in names if n.startswith("visemenet_core/")}
    assert {"visemenet_core/keys/reduce.py", "visemenet_core/procedural/animator.py",
            "visemenet_core/engine.py", "visemenet_core/pipeline.py"} <= core
    src_models = sorted(f for f in os.listdir(os.path.join(ROOT, "visemenet_core", "models"))
                        if f.endswith((".json", ".npz")))
    assert sorted(os.path.basename(n) for n in core if "/models/" in n and not n.endswith(".py")) == src_models
    assert any(n.startswith("rig_templates/") and n.endswith(".json") for n in names)
    # the add-on's modules import the vendored core, never a visemenet_core found on sys.path
    with zipfile.ZipFile(z) as zf:
        for fn in build_addon.ADDON_MODULES:
            text = zf.read(f"{build_addon.PKG_ID}/{fn}").decode()
            assert "from visemenet_core" not in text, fn
