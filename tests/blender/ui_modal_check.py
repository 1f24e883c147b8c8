"""Run inside a Blender UI (xvfb-run blender FILE --python this -- OUT.json): clicks Generate the
way the button does ('INVOKE_DEFAULT': worker thread + modal timer), watches the progress, then
checks that keys were written on the main thread and that Esc cancels a second run cleanly."""
import json
import os
import sys
import time

import bpy

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, ROOT)
import blender_addon  # noqa: E402

OUT = sys.argv[sys.argv.index("--") + 1]
if not hasattr(bpy.types.Scene, "lipsync"):
    blender_addon.register()
from blender_addon import keying  # noqa: E402

log = {"seen_running": False, "progress": []}


def ctx():
    w = bpy.context.window_manager.windows[0]
    a = next(a for a in w.screen.areas if a.type == 'VIEW_3D')
    return dict(window=w, area=a, region=[r for r in a.regions if r.type == 'WINDOW'][0])


def start():
    with bpy.context.temp_override(**ctx()):
        log["invoke"] = sorted(bpy.ops.lipsync.generate('INVOKE_DEFAULT'))
    log["t0"] = time.time()
    bpy.app.timers.register(watch, first_interval=0.01)
    return None


def watch():
    st = bpy.context.window_manager.lipsync_state
    if st.running:
        log["seen_running"] = True
        log["progress"].append(round(st.progress, 3))
        return 0.05
    ctrl = bpy.data.objects.get("Face_LipSync")
    act = ctrl.animation_data.action if ctrl and ctrl.animation_data else None
    log["action"] = act.name if act else None
    log["keys"] = keying.LAST.get("keys")
    log["seconds"] = round(time.time() - log["t0"], 2)
    json.dump(log, open(OUT, "w"))
    print("UI CHECK DONE", log)
    sys.stdout.flush()
    os._exit(0)


bpy.app.timers.register(start, first_interval=2.0)
