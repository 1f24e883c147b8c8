"""The numpy engine: the vendored copy inside the extension (blender_addon/visemenet_core), or the
source tree's visemenet_core during development and with the bpy module."""
import importlib

try:
    from . import visemenet_core as pkg          # vendored by build_addon.py
except ImportError:
    import visemenet_core as pkg

keyreduce = importlib.import_module(pkg.__name__ + ".keys.reduce")
key_frames = importlib.import_module(pkg.__name__ + ".keys.frames")
rigmap = importlib.import_module(pkg.__name__ + ".rigmap")
schema = importlib.import_module(pkg.__name__ + ".schema")
animation = importlib.import_module(pkg.__name__ + ".result")


def module(name):
    """A core module loaded on demand (pipeline, audio, model_io: the engine may be absent)."""
    return importlib.import_module(pkg.__name__ + "." + name)
