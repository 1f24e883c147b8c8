"""Run inside a Blender UI (xvfb-run blender FILE --python this -- OUT.json [esc]): clicks Generate
the way the button does ('INVOKE_DEFAULT': worker thread + modal timer), records the progress
while it runs and what was written at the end. With "esc", presses Escape 1.5 s after the click: a
real X key event through the XTEST extension (libXtst via ctypes, what xdotool uses), sent from
this process so the press time is known to the millisecond (spawning xdotool under load took
0.3-0.5 s, which the earlier measure counted as cancel latency). loop_stall: the longest gap
between two of watch()'s 20 ms timer calls before the press: Blender's own event loop on this
machine now, while the worker runs."""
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

log = {"seen_running": False, "progress": [], "loop_stall": 0.0}
_last_watch = []        # the previous watch() call's time: the gaps are the event loop's stalls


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
    import ctypes
    x11 = ctypes.cdll.LoadLibrary("libX11.so.6")
    xtst = ctypes.cdll.LoadLibrary("libXtst.so.6")
    x11.XOpenDisplay.restype = ctypes.c_void_p
    x11.XOpenDisplay.argtypes = [ctypes.c_char_p]
    x11.XKeysymToKeycode.argtypes = [ctypes.c_void_p, ctypes.c_ulong]
    x11.XFlush.argtypes = [ctypes.c_void_p]
    xtst.XTestFakeMotionEvent.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_ulong]
    xtst.XTestFakeKeyEvent.argtypes = [ctypes.c_void_p, ctypes.c_uint, ctypes.c_int, ctypes.c_ulong]
    d = x11.XOpenDisplay(None)
    esc = x11.XKeysymToKeycode(d, 0xFF1B)                  # XK_Escape
    xtst.XTestFakeMotionEvent(d, -1, 600, 400, 0)           # over the 3D View
    x11.XFlush(d)
    xtst.XTestFakeKeyEvent(d, esc, 1, 0)
    xtst.XTestFakeKeyEvent(d, esc, 0, 0)
    x11.XFlush(d)
    log["esc_at"] = round(time.time() - log["t0"], 3)
    return None


def watch():
    now = time.time()
    if _last_watch and "esc_at" not in log:     # before the press only: a modal that blocked
        # the main thread after it would otherwise widen its own allowance
        log["loop_stall"] = round(max(log["loop_stall"], now - _last_watch[-1]), 3)
    _last_watch[:] = [now]
    st = bpy.context.window_manager.lipsync_state
    if st.running:
        log["seen_running"] = True
        log["progress"].append(round(st.progress, 3))
        return 0.02
    ctrl = bpy.data.objects.get("Face_LipSync")
    act = ctrl.animation_data.action if ctrl and ctrl.animation_data else None
    log["action"] = act.name if act else None
    log["keys"] = st.last_keys if st.last_template else None     # None: no write recorded
    log["seconds"] = round(time.time() - log["t0"], 3)
    if "esc_at" in log:                 # the key press to the modal's end (watch polls every 20 ms,
                                        # late by up to one loop_stall on a busy machine)
        log["cancel_latency"] = round(log["seconds"] - log["esc_at"], 3)
    log["report"] = st.last_report
    log["actions"] = [a.name for a in bpy.data.actions]
    log["running"] = st.running
    json.dump(log, open(OUT, "w"))
    print("UI CHECK DONE", log)
    sys.stdout.flush()
    os._exit(0)


bpy.app.timers.register(start, first_interval=2.0)
