"""Run inside a Blender UI (xvfb-run blender FILE --python this -- OUT.json [esc]): clicks Generate
the way the button does ('INVOKE_DEFAULT': worker thread + modal timer), records the progress
while it runs and what was written at the end. With "esc", presses Escape (a real X key press via
xdotool) 1.5 s after the click."""
import json
import os
import sys
import time

import bpy

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, ROOT)
import blender_addon  # noqa: E402

ARGS = sys.argv[sys.argv.index("--") + 1:]
OUT = ARGS[0]
ESC = "esc" in ARGS[1:]
if not hasattr(bpy.types.Scene, "lipsync"):
    blender_addon.register()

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
    if ESC:
        bpy.app.timers.register(press_esc, first_interval=1.5)
    return None


def press_esc():
    import subprocess
    subprocess.Popen(["xdotool", "mousemove", "600", "400", "key", "Escape"])
    log["esc_at"] = round(time.time() - log["t0"], 2)
    return None


def watch():
    st = bpy.context.window_manager.lipsync_state
    if st.running:
        log["seen_running"] = True
        log["progress"].append(round(st.progress, 3))
        return 0.02
    ctrl = bpy.data.objects.get("Face_LipSync")
    act = ctrl.animation_data.action if ctrl and ctrl.animation_data else None
    log["action"] = act.name if act else None
    log["keys"] = st.last_keys if st.last_template else None     # None: no write recorded
    log["seconds"] = round(time.time() - log["t0"], 2)
    if "esc_at" in log:                 # Esc to the modal's end (the key press itself included)
        log["cancel_latency"] = round(log["seconds"] - log["esc_at"], 3)
    log["report"] = st.last_report
    log["actions"] = [a.name for a in bpy.data.actions]
    log["running"] = st.running
    json.dump(log, open(OUT, "w"))
    print("UI CHECK DONE", log)
    sys.stdout.flush()
    os._exit(0)


bpy.app.timers.register(start, first_interval=2.0)
