"""Headless previews (Workbench) of the demo face, written as PNG contact sheets:

    python -m blender_addon.preview --out docs [--audio examples/hello.wav] [--animation ANIM.json]

  rig_visemes.png     every JALI viseme and co-articulation shape key of the demo face, labelled
  rig_templates.png   the ARKit- and Oculus-named demo meshes: their mouth shapes, labelled
  blender_lipsync_strip.png  frames of a generated lip-sync on the demo face (the add-on's own
                      operator; the neural engine, or --animation for a precomputed one)
"""
import argparse
import math
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TILE = (220, 180)


def _setup_render(scene):
    import bpy
    scene.render.engine = 'BLENDER_WORKBENCH'
    scene.render.resolution_x, scene.render.resolution_y = TILE
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    sh = scene.display.shading
    sh.light = 'STUDIO'
    sh.color_type = 'MATERIAL'
    sh.show_specular_highlight = False
    if scene.world is None:
        scene.world = bpy.data.worlds.new("World")
    scene.world.color = (0.06, 0.07, 0.09)
    cam = bpy.data.objects.new("PreviewCam", bpy.data.cameras.new("PreviewCam"))
    scene.collection.objects.link(cam)
    cam.data.type = 'ORTHO'
    cam.data.ortho_scale = 0.62
    cam.location = (0.0, -1.5, -0.06)
    cam.rotation_euler = (math.pi / 2, 0, 0)
    scene.camera = cam
    return cam


def _label(scene, text, z=-0.30):
    import bpy
    cu = bpy.data.curves.new("Label", 'FONT')
    cu.body = text
    cu.align_x = 'CENTER'
    cu.size = 0.05
    ob = bpy.data.objects.new("Label", cu)
    ob.location = (0.0, -0.35, z)
    ob.rotation_euler = (math.pi / 2, 0, 0)
    mat = bpy.data.materials.get("LabelMat") or bpy.data.materials.new("LabelMat")
    mat.diffuse_color = (1, 1, 1, 1)
    cu.materials.append(mat)
    scene.collection.objects.link(ob)
    return ob


def _render(scene, path):
    import bpy
    scene.render.filepath = path
    bpy.ops.render.render(write_still=True)
    img = bpy.data.images.load(path, check_existing=False)
    px = np.array(img.pixels[:], np.float32).reshape(img.size[1], img.size[0], 4)
    bpy.data.images.remove(img)
    return px


def _sheet(tiles, cols, path):
    import bpy
    h, w = tiles[0].shape[:2]
    rows = int(math.ceil(len(tiles) / cols))
    out = np.zeros((rows * h, cols * w, 4), np.float32)
    out[..., 3] = 1
    for i, t in enumerate(tiles):
        r, c = divmod(i, cols)
        out[(rows - 1 - r) * h:(rows - r) * h, c * w:(c + 1) * w] = t   # image rows start at the bottom
    img = bpy.data.images.new("sheet", cols * w, rows * h, alpha=True)
    img.pixels.foreach_set(out.ravel())
    img.filepath_raw = path
    img.file_format = 'PNG'
    img.save()
    bpy.data.images.remove(img)
    return path


def shape_sheet(out_dir, tmp, naming="jali", names=None, cols=6, fname="rig_visemes.png"):
    import bpy
    from . import demo_face
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    _setup_render(scene)
    ob = demo_face.build(scene, naming=naming, controller=False)
    kbs = ob.data.shape_keys.key_blocks
    names = names or [k.name for k in kbs[1:]]
    tiles = []
    for i, n in enumerate(["Basis"] + list(names)):
        for k in kbs[1:]:
            k.value = 1.0 if k.name == n else 0.0
        lab = _label(scene, "rest" if n == "Basis" else n)
        tiles.append(_render(scene, os.path.join(tmp, f"t{i}.png")))
        bpy.data.objects.remove(lab)
    return _sheet(tiles, cols, os.path.join(out_dir, fname))


def lipsync_strip(out_dir, tmp, audio, animation=None, n=12, cols=6):
    import bpy
    from . import demo_face, rigs, sound
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.render.fps = 24
    _setup_render(scene)
    ob = demo_face.build(scene)                     # the JALI rig with JA/LI drivers
    s = scene.lipsync
    s.target, s.source, s.filepath, s.file_frame = ob, "FILE", os.path.abspath(audio), 1
    s.animation_path = os.path.abspath(animation) if animation else ""
    bpy.ops.lipsync.generate()
    strip = sound.find_strip(scene, bpy.context.window_manager.lipsync_state.last_strip)
    frames = np.linspace(strip.frame_final_start + 6, strip.frame_final_end - 6, n).astype(int)
    tiles = []
    names = rigs.shape_key_names(ob)
    for i, f in enumerate(frames):
        scene.frame_set(int(f))
        kb = ob.data.shape_keys.key_blocks
        top = max(names, key=lambda k: kb[k].value)
        lab = _label(scene, f"frame {f}: {top} {kb[top].value:.2f}")
        tiles.append(_render(scene, os.path.join(tmp, f"f{i}.png")))
        bpy.data.objects.remove(lab)
    return _sheet(tiles, cols, os.path.join(out_dir, "blender_lipsync_strip.png"))


def _procedural(text, tmp):
    import wave
    from visemenet_core.procedural import animator
    from visemenet_core.training.tts import flite
    x, sr, phones = flite.synthesize(text)
    wav = os.path.join(tmp, "speech.wav")
    with wave.open(wav, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(sr)
        w.writeframes((np.clip(x, -1, 1) * 32767).astype("<i2").tobytes())
    path = os.path.join(tmp, "speech_anim.json")
    animator.animate(phones, x, sr, source="speech.wav").to_json(path)
    return wav, path


def main(argv=None):
    ap = argparse.ArgumentParser(description="Render demo-face previews to PNG (Workbench, headless)")
    ap.add_argument("--out", default=os.path.join(ROOT, "docs"))
    ap.add_argument("--audio", default=os.path.join(ROOT, "examples", "hello.wav"))
    ap.add_argument("--animation", default=None, help="precomputed animation JSON (else the engine)")
    ap.add_argument("--procedural", metavar="TEXT", default=None,
                    help="speak TEXT with flite and animate its phone timings with the procedural "
                         "animator (instead of --audio/--animation)")
    a = ap.parse_args(argv)
    import tempfile
    import bpy
    if not hasattr(bpy.types.Scene, "lipsync"):
        sys.path.insert(0, ROOT)
        import blender_addon
        blender_addon.register()
    os.makedirs(a.out, exist_ok=True)
    tmp = tempfile.mkdtemp()
    if a.procedural:
        a.audio, a.animation = _procedural(a.procedural, tmp)
    print(shape_sheet(a.out, tmp))
    from .demo_face import ARKIT_POSES, OCULUS_POSES
    ak = ["jawOpen", "mouthClose", "mouthFunnel", "mouthPucker", "mouthPressLeft", "mouthRollLower",
          "mouthSmileLeft", "mouthStretchRight", "mouthUpperUpLeft", "mouthLowerDownRight", "tongueOut"]
    assert all(k in ARKIT_POSES for k in ak)
    print(shape_sheet(a.out, tmp, "arkit52", ak, 6, "rig_arkit.png"))
    print(shape_sheet(a.out, tmp, "oculus15", list(OCULUS_POSES)[1:], 8, "rig_oculus.png"))
    print(lipsync_strip(a.out, tmp, a.audio, a.animation))


if __name__ == "__main__":
    try:
        main()
        rc = 0
    except Exception as ex:  # a preview failure is one line, like the batch CLI
        import traceback
        traceback.print_exc()
        print(f"preview: error: {ex}", file=sys.stderr)
        rc = 1
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(rc)
