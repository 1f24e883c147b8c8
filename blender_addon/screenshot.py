"""Screenshots of the add-on in a real Blender UI (docs/blender_panel.png, docs/blender_graph.png).

Two steps (Debian's blender 3.4 under Xvfb works; any Blender >= 3.4 does):
  blender -b --factory-startup --python blender_addon/screenshot.py -- --prepare /tmp/shot.blend \\
      --audio speech.wav [--animation anim.json]
  xvfb-run -a -s "-screen 0 1500x950x24" blender /tmp/shot.blend -p 0 0 1500 950 \\
      --python blender_addon/screenshot.py -- --out docs
(Opening a file skips the splash screen.) For the picture only, the other 3D View sidebar panels
are unregistered, because Blender 3.4 cannot select a sidebar tab from Python.
--rig vroid prepares a VRoid-named face (the demo face's mouth shapes renamed Fcl_MTH_*) with the
mapping table open; its shot (--rig vroid again) is docs/blender_mapping.png, the panel only.
--rig odd: a face whose names no template knows (the table open with its default rows, one
mapped), shot to blender_mapping.png as well (the tests draw it in a real UI).
"""
import argparse
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
import bpy  # noqa: E402

import blender_addon  # noqa: E402

SHOWN = {'["Ah"]', '["U"]', '["MBP"]', '["lips_FFF"]', '["JA"]'}



# the ARKit demo face's mouth shapes as a VRoid face names them (the rest are removed)
VROID = {"jawOpen": "Fcl_MTH_A", "mouthStretchLeft": "Fcl_MTH_I", "mouthPucker": "Fcl_MTH_U",
         "mouthLowerDownLeft": "Fcl_MTH_E", "mouthFunnel": "Fcl_MTH_O", "mouthClose": "Fcl_MTH_Close",
         "mouthSmileLeft": "Fcl_MTH_Joy", "eyeBlinkLeft": "Fcl_EYE_Close"}


# ... and as names no template knows
ODD = {"jawOpen": "Jaw_Drop", "mouthClose": "Lips_Seal", "mouthPucker": "Ooh",
       "mouthStretchLeft": "Ee_Spread", "eyeBlinkLeft": "Blink"}


def renamed_face(sc, names):
    from blender_addon import demo_face
    ob = demo_face.build(sc, naming="arkit52", name="Face")
    kb = ob.data.shape_keys.key_blocks
    for k in list(kb)[1:]:
        if k.name in names:
            k.name = names[k.name]
        else:
            ob.shape_key_remove(k)
    return ob


def prepare(path, audio, animation, rig="jali"):
    from blender_addon import compat, demo_face, drivers, sound
    sc = bpy.context.scene
    for o in list(bpy.data.objects):
        bpy.data.objects.remove(o)
    sc.render.fps = 24
    ob = demo_face.build(sc) if rig == "jali" else renamed_face(sc, VROID if rig == "vroid" else ODD)
    if rig == "odd":                             # nothing matches: map one row, no keys yet
        s = sc.lipsync
        s.target = ob
        ob.lipsync_mapping.rows[0].shape_key = "Jaw_Drop"
        s.source, s.filepath = "FILE", os.path.abspath(audio)
        bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(path))
        return
    s = sc.lipsync
    s.target, s.source, s.filepath, s.file_frame = ob, "FILE", os.path.abspath(audio), 1
    s.animation_path = os.path.abspath(animation) if animation else ""
    bpy.ops.lipsync.generate()
    last_strip = bpy.context.window_manager.lipsync_state.last_strip
    s.source, s.strip_name = "STRIP", last_strip
    strip = sound.find_strip(sc, last_strip)
    sc.frame_start, sc.frame_end = 1, int(strip.frame_final_end)
    sc.frame_set(40)
    if rig != "jali":
        s.show_mapping = True
        ob.lipsync_mapping.index = 1
        bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(path))
        return
    ctrl = drivers.controller_of(ob)
    for fc in compat.action_fcurves(ctrl.animation_data.action, ctrl):
        fc.hide = fc.data_path not in SHOWN          # a readable handful of curves
        fc.select = fc.data_path == '["MBP"]'
        for k in fc.keyframe_points:
            k.select_control_point = k.select_left_handle = k.select_right_handle = False
    bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(path))


def shoot(out, rig="jali"):
    for cls in list(bpy.types.Panel.__subclasses__()):
        if getattr(cls, "bl_space_type", "") == 'VIEW_3D' and getattr(cls, "bl_region_type", "") == 'UI' \
                and getattr(cls, "bl_category", "") != "Lip Sync":
            try:
                bpy.utils.unregister_class(cls)
            except RuntimeError:
                pass
    ctrl = bpy.data.objects.get("Face_LipSync")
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
            # no active object: the sidebar then has no Item tab (C-defined, it cannot be
            # unregistered) and shows Lip Sync
            bpy.context.view_layer.objects.active = None
            bpy.ops.view3d.view_axis(type='FRONT')
        sp.region_3d.view_location = (0.0, 0.0, -0.05)
        sp.region_3d.view_distance = 0.9

    def step2():
        w = win()
        with bpy.context.temp_override(window=w):
            bpy.ops.screen.screenshot(filepath=os.path.join(
                out, "blender_panel.png" if rig == "jali" else "blender_mapping.png"))
        if rig != "jali":
            done()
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
    ap.add_argument("--rig", choices=("jali", "vroid", "odd"), default="jali")
    a = ap.parse_args(argv)
    if not hasattr(bpy.types.Scene, "lipsync"):
        blender_addon.register()
    if a.prepare:
        prepare(a.prepare, a.audio, a.animation, a.rig)
    else:
        shoot(a.out, a.rig)


main()
