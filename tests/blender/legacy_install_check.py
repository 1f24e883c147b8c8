"""Run inside a Blender binary (blender -b --factory-startup --python this -- ZIP AUDIO OUT.json):
the route an animator clicks on Blender 3.4-4.1: Preferences > Add-ons > Install (addon_install),
the add-on's checkbox (addon_enable), Add Demo Face, Generate. Writes what it saw to OUT.json."""
import json
import sys

import bpy

ZIP, AUDIO, OUT = sys.argv[sys.argv.index("--") + 1:][:3]
log = {"version": list(bpy.app.version)}
log["install"] = sorted(bpy.ops.preferences.addon_install(filepath=ZIP, overwrite=True))
log["enable"] = sorted(bpy.ops.preferences.addon_enable(module="visemenet_lipsync"))
log["enabled"] = "visemenet_lipsync" in bpy.context.preferences.addons
mod = sys.modules.get("visemenet_lipsync")
log["module_file"] = getattr(mod, "__file__", None)
log["core_module"] = sys.modules[mod.rigs.__name__].rigmap.__name__ if mod else None
bpy.ops.lipsync.demo_face()
s = bpy.context.scene.lipsync
s.source, s.filepath, s.file_frame = "FILE", AUDIO, 1
log["generate"] = sorted(bpy.ops.lipsync.generate())
st = bpy.context.window_manager.lipsync_state
log["keys"], log["curves"], log["template"] = st.last_keys, st.last_curves, st.last_template
with open(OUT, "w") as f:
    json.dump(log, f)
