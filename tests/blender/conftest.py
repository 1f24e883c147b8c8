"""bpy-module tests: one pytest process (scripts/test.sh runs `pytest tests/blender` on its own).

The add-on is tested as users get it: build_addon.py builds the extension zip, Blender installs
and enables it into a temporary user folder (BLENDER_USER_RESOURCES, set before bpy loads).
The process ends with os._exit: the bpy wheels crash or hang at interpreter exit otherwise.
"""
import os
import sys
import tempfile

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
_USER = tempfile.mkdtemp(prefix="vn_blender_user_")
os.environ["BLENDER_USER_RESOURCES"] = _USER
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

try:
    import bpy  # noqa: F401
    HAVE_BPY = True
except ImportError:
    HAVE_BPY = False

PKG = "bl_ext.user_default.visemenet_lipsync"
# one utterance: the flite wrapper drops phones after a sentence break (reported)
TEXT = "I turn a voice recording into lip sync, so watch my mouth move"


def pytest_collection_modifyitems(config, items):
    if not HAVE_BPY:
        skip = pytest.mark.skip(reason="the bpy module is not installed (pip install bpy==5.0.1)")
        for it in items:
            it.add_marker(skip)


def pytest_sessionfinish(session, exitstatus):
    session.config._vn_exit = int(exitstatus)


def pytest_unconfigure(config):
    sys.stdout.flush()
    sys.stderr.flush()
    # no session-finish hook ran (pytest stopped before or during the session): never exit 0
    os._exit(getattr(config, "_vn_exit", 3))


@pytest.fixture(scope="session")
def built_zip(tmp_path_factory):
    import build_addon
    out = tmp_path_factory.mktemp("dist")
    assert build_addon.main(["--output-dir", str(out), "--build-dir", str(tmp_path_factory.mktemp("stage"))]) == 0
    zips = list(out.glob("*.zip"))
    assert len(zips) == 1
    return str(zips[0])


@pytest.fixture(scope="session")
def addon(built_zip):
    """The installed, enabled extension's modules: ns.job, ns.rigs, ns.drivers, ns.compat, ..."""
    import importlib
    import types
    r = bpy.ops.extensions.package_install_files(filepath=built_zip, repo="user_default",
                                                 enable_on_install=True)
    assert r == {'FINISHED'}
    mod = importlib.import_module(PKG)
    ns = types.SimpleNamespace(pkg=mod, name=PKG)
    for m in ("job", "rigs", "drivers", "sound", "writing", "compat", "demo_face", "cli", "edits"):
        setattr(ns, m, importlib.import_module(f"{PKG}.{m}"))
    return ns


@pytest.fixture(scope="session")
def speech(tmp_path_factory):
    """A flite speech clip and the procedural animation of its exact phone timings (an Animation
    JSON, as `visemenet align` writes): the key and curve checks then do not depend on the
    trained model; the tests of the network path run on the wav itself."""
    from visemenet_core.procedural import animator
    from visemenet_core.training.tts import flite
    import wave
    import numpy as np
    d = tmp_path_factory.mktemp("speech")
    x, sr, phones = flite.synthesize(TEXT)
    wav = str(d / "ada.wav")
    with wave.open(wav, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(sr)
        w.writeframes((np.clip(x, -1, 1) * 32767).astype("<i2").tobytes())
    anim = animator.animate(phones, x, sr, source="ada.wav")
    path = str(d / "ada_anim.json")
    anim.to_json(path)
    return {"wav": wav, "anim_path": path, "anim": anim, "seconds": len(x) / sr}


@pytest.fixture
def scene(addon):
    """An empty scene of its own, active in the window (so bpy.ops see it)."""
    bpy.ops.wm.read_homefile(use_empty=True)
    assert hasattr(bpy.types.Scene, "lipsync"), "reading the home file must keep the add-on enabled"
    return bpy.context.scene


def have_model():
    from visemenet_core import model_io
    return model_io.available()
