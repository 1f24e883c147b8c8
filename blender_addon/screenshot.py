"""Screenshots of the add-on in a real Blender UI (docs/blender_panel.png, docs/blender_graph.png).

Two steps (Debian's blender 3.4 under Xvfb works; any Blender >= 3.4 does):
  blender -b --factory-startup --python blender_addon/screenshot.py -- --prepare /tmp/shot.blend \\
      --audio speech.wav [--animation anim.json]
  xvfb-run -a -s "-screen 0 1500x950x24" blender /tmp/shot.blend -p 0 0 1500 950 \\
      --python blender_addon/screenshot.py -- --out docs
(Opening a file skips the splash screen.) For the picture only, the other 3D View sidebar panels
are unregistered, because Blender 3.4 cannot select a sidebar tab from Python.
"""
import argparse
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
import bpy  # noqa: E402

import blender_addon  # noqa: E402

SHOWN = {'["Ah"]', '["U"]', '["MBP"]', '["lips_FFF"]', '["JA"]'}



def prepare(path, audio, animation):
    from blender_addon import compat, demo_face, drivers, sound
    sc = bpy.context.scene
    for o in list(bpy.data.objects):
        bpy.data.objects.remove(o)
    sc.render.fps = 24
    ob = demo_face.build(sc)
    s = sc.lipsync
    s.target, s.source, s.filepath, s.file_frame = ob, "FILE", os.path.abspath(audio), 1
    s.animation_path = os.path.abspath(animation) if animation else ""
    bpy.ops.lipsync.generate()
    last_strip = bpy.context.window_manager.lipsync_state.last_strip
    s.source, s.strip_name = "STRIP", last_strip
    strip = sound.find_strip(sc, last_strip)
    sc.frame_start, sc.frame_end = 1, int(strip.frame_final_end)
    sc.frame_set(40)
    ctrl = drivers.controller_of(ob)
    for fc in compat.action_fcurves(ctrl.animation_data.action, ctrl):
        fc.hide = fc.data_path not in SHOWN          # a readable handful of curves
        fc.select = fc.data_path == '["MBP"]'
        for k in fc.keyframe_points:
            k.select_control_point = k.select_left_handle = k.select_right_handle = False
    bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(path))


def shoot(out):
    for cls in list(bpy.types.Panel.__subclasses__()):
        if getattr(cls, "bl_space_type", "") == 'VIEW_3D' and getattr(cls, "bl_region_type", "") == 'UI' \
                and getattr(cls, "bl_category", "") != "Lip Sync":
            try:
                bpy.utils.unregister_class(cls)
            except RuntimeError:
                pass
    ctrl = bpy.data.objects["Face_LipSync"]
    win = lambda: bpy.context.window_manager.windows[0]   # noqa: E731

    def step1():
        w = win()
        v3d = next(a for a in w.screen.areas if a.type == 'VIEW_3D')
        sp = v3d.spaces.active
        sp.show_region_ui = True
        sp.shading.color_type = 'MATERIAL'
        reg = [r for r in v3d.regions if r.type == 'WINDOW'][0]
        with bpy.context.temp_override(window=w, area=v3d, region=reg):
            for o in bpy.context.view_layer.objects:
                o.select_set(False)
            bpy.ops.view3d.view_axis(type='FRONT')
        sp.region_3d.view_location = (0.0, 0.0, -0.05)
        sp.region_3d.view_distance = 0.9

    def step2():
        w = win()
        with bpy.context.temp_override(window=w):
            bpy.ops.screen.screenshot(filepath=os.path.join(out, "blender_panel.png"))
        v3d = next(a for a in w.screen.areas if a.type == 'VIEW_3D')
        v3d.type = 'GRAPH_EDITOR'
        for o in bpy.context.view_layer.objects:
            o.select_set(o == ctrl)
        bpy.context.view_layer.objects.active = ctrl

    def step3():
        w = win()
        ge = next(a for a in w.screen.areas if a.type == 'GRAPH_EDITOR')
        ge.spaces.active.show_region_ui = False
        reg = [r for r in ge.regions if r.type == 'WINDOW'][0]
        with bpy.context.temp_override(window=w, area=ge, region=reg):
            bpy.ops.anim.channels_expand(all=True)
            bpy.ops.graph.view_all()

    def step4():
        with bpy.context.temp_override(window=win()):
            bpy.ops.screen.screenshot(filepath=os.path.join(out, "blender_graph.png"))

    def done():
        print("screenshots written to", out)
        sys.stdout.flush()
        os._exit(0)

    # each step needs the UI drawn after the previous one
    for i, f in enumerate((step1, step2, step3, step4, done)):
        bpy.app.timers.register(lambda f=f: f() and None, first_interval=2.0 + 1.5 * i)


def main():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    ap = argparse.ArgumentParser()
    ap.add_argument("--prepare", metavar="BLEND")
    ap.add_argument("--audio")
    ap.add_argument("--animation")
    ap.add_argument("--out", default=os.path.join(ROOT, "docs"))
    a = ap.parse_args(argv)
    if not hasattr(bpy.types.Scene, "lipsync"):
        blender_addon.register()
    if a.prepare:
        prepare(a.prepare, a.audio, a.animation)
    else:
        shoot(a.out)


main()
