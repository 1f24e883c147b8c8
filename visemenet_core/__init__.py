"""VisemeNet core: pure Python + numpy at run time (never imports bpy).

Stages (README "Layout"): audio -> features -> engine (inference: the Engine interface and its
registry; engine: numpy, what Blender runs; torch_engine: optional) -> postprocess -> keys/
(dense curves -> keys) -> result (the Animation every mode returns) -> exporters. pipeline runs
them; procedural/ is the JALI animator (transcript mode, training targets); training/ is
training-only and never ships in the add-on.
"""
__version__ = "0.1.0"

# `from visemenet_core import animator` for the files not yet moved to the new path
# (tests/test_realspeech.py, bench/real_dev.py); new code imports visemenet_core.procedural.animator
_MOVED = {"animator": "visemenet_core.procedural.animator"}


def __getattr__(name):
    if name in _MOVED:
        import importlib
        return importlib.import_module(_MOVED[name])
    raise AttributeError(f"module 'visemenet_core' has no attribute {name!r}")
