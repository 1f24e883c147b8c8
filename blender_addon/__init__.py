"""VisemeNet lip-sync for Blender: speech audio -> sparse, editable keys on JALI viseme shape keys
(or ARKit / Oculus / 2D mouth-chart rigs through rig templates)."""
bl_info = {
    "name": "VisemeNet Lip Sync",
    "author": "VisemeNet for Blender",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),                 # legacy add-on on 3.4-4.1; 4.2+ reads blender_manifest.toml
    "location": "3D View > Sidebar > Lip Sync; Sequencer > Sidebar > Lip Sync",
    "description": "Generate lip-sync keyframes on viseme shape keys from a dialogue recording",
    "category": "Animation",
}

if "bpy" in locals():                     # F8 / reload: re-import the submodules
    import importlib
    for _m in ("compat", "settings", "sound", "rigs", "drivers", "edits", "job", "writing", "props", "ops", "ui"):
        if _m in locals():
            importlib.reload(locals()[_m])

import bpy  # noqa: E402

from . import compat, drivers, edits, job, ops, props, rigs, settings, sound, ui, writing  # noqa: E402,F401

_modules = (props, ops, ui)


def register():
    for m in _modules:
        m.register()


def unregister():
    for m in reversed(_modules):
        m.unregister()
