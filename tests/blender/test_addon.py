"""The add-on in real Blender (bpy module): installed from the built zip, keys on the demo face,
values vs the core's curves, regenerate, undo, save/reload, errors, batch CLI, templates."""
import os
import subprocess
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from visemenet_core import rigmap  # noqa: E402
from visemenet_core.keys import bezier, reduce as keyreduce  # noqa: E402
from visemenet_core.schema import COARTIC, VISEMES  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
TOL = 0.03          # the NORMAL density


# --- helpers ---------------------------------------------------------------------------------
def add_strip(scene, addon, path, frame=1, name="ada"):
    strip = addon.compat.strips_top(scene).new_sound(name=name, filepath=path, channel=1, frame_start=frame)
    return strip


def setup(scene, addon, speech, naming="jali", controller=False, fps=24, fps_base=1.0, frame=1):
    scene.render.fps, scene.render.fps_base = fps, fps_base
    ob = addon.demo_face.build(scene, naming=naming, controller=controller)
    strip = add_strip(scene, addon, speech["wav"], frame)
    s = scene.lipsync
    s.target, s.source, s.strip_name = ob, "STRIP", strip.name
    s.animation_path = speech["anim_path"]
    s.template = "AUTO"
    return ob, strip


def fcurves(addon, id_data):
    ad = id_data.animation_data
    return addon.compat.action_fcurves(ad.action, id_data) if ad and ad.action else []


def keys_of(fc):
    n = len(fc.keyframe_points)
    co = np.zeros(2 * n, np.float32)
    fc.keyframe_points.foreach_get("co", co)
    return co.reshape(-1, 2)


def snapshot(addon):
    """Everything an error must leave alone."""
    out = {"actions": sorted(a.name for a in bpy.data.actions),
           "objects": sorted(o.name for o in bpy.data.objects)}
    for sc in bpy.data.scenes:
        out["strips:" + sc.name] = sorted(s.name for s in addon.compat.strips(sc))
    for k in bpy.data.shape_keys:
        ad = k.animation_data
        out["drivers:" + k.name] = len(ad.drivers) if ad else 0
        out["keys:" + k.name] = [(fc.data_path, len(fc.keyframe_points)) for fc in fcurves(addon, k)]
    return out


def expected_at(values, key_start, frames, fps, fps_base):
    """Template values (100 fps from the played window's start) at scene frames."""
    t = (np.asarray(frames, float) - key_start) * fps_base / fps
    grid = np.arange(values.shape[0]) / 100.0
    return np.stack([np.interp(t, grid, values[:, j]) for j in range(values.shape[1])], 1)


def tol_of(scene):
    """The max deviation the scene's Key Density promises."""
    return keyreduce.DENSITIES[scene.lipsync.density].tolerance


def job_and_result(addon, scene):
    s = scene.lipsync
    job = addon.job.prepare(scene, s.target, s.to_settings(), strip_name=s.strip_name)
    return job, addon.job.compute(job)


# --- tests -------------------------------------------------------------------------------------
def test_installed_zip_is_enabled(addon):
    assert addon.name in bpy.context.preferences.addons
    assert addon.pkg.__file__.startswith(os.environ["BLENDER_USER_RESOURCES"])
    # the engine and templates come from inside the extension, not from the source tree
    assert addon.rigs.rigmap.__name__ == addon.name + ".visemenet_core.rigmap"
    assert set(addon.rigs.templates()) >= {"jali", "arkit52", "oculus15", "rhubarb", "preston_blair",
                                           "vowels", "hand_named", "character_creator", "iclone_direct"}
    assert set(rigmap.load_all(addon.rigs.rigmap.template_dir())) == {
        "jali", "arkit52", "oculus15", "rhubarb", "preston_blair", "vowels", "hand_named",
        "character_creator", "iclone_direct"}
    assert hasattr(bpy.types, "VIEW3D_PT_lipsync") and hasattr(bpy.types, "SEQUENCER_PT_lipsync")
    assert bpy.types.VIEW3D_PT_lipsync.bl_category == "Lip Sync"
    # numpy engine only (no torch/training code) and the model weights when the tree has them
    core_dir = os.path.dirname(sys.modules[addon.name + ".visemenet_core"].__file__)
    assert not os.path.exists(os.path.join(core_dir, "nets.py"))
    assert not os.path.exists(os.path.join(core_dir, "train.py"))
    src_models = sorted(f for f in os.listdir(os.path.join(ROOT, "visemenet_core", "models")) if f.endswith((".npz", ".json")))
    assert sorted(f for f in os.listdir(os.path.join(core_dir, "models")) if f.endswith((".npz", ".json"))) == src_models


def test_panel_reports_what_will_be_keyed(scene, addon):
    ob = addon.demo_face.build(scene, controller=False)
    m = addon.rigs.resolve(ob, "AUTO")
    lines = addon.rigs.describe(m)
    assert lines[:2] == ["20 of 20 visemes matched", "9 of 9 co-articulation matched"]
    ob.shape_key_remove(ob.data.shape_keys.key_blocks["Eh"])
    lines = addon.rigs.describe(addon.rigs.resolve(ob, "jali"))
    assert lines[0] == "19 of 20 visemes matched" and lines[-1] == "Missing: Eh"


@pytest.mark.parametrize("fps,fps_base,density", [(24, 1.0, "NORMAL"), (24, 1.001, "NORMAL"),
                                                (24, 1.0, "POSES"), (30, 1.001, "POSES")])
def test_keys_land_and_match_dense(scene, addon, speech, fps, fps_base, density):
    ob, strip = setup(scene, addon, speech, fps=fps, fps_base=fps_base, frame=11)
    scene.lipsync.density = density
    tol = keyreduce.DENSITIES[density].tolerance
    assert bpy.ops.lipsync.generate() == {'FINISHED'}
    key = ob.data.shape_keys
    act = key.animation_data.action
    assert act.name == "LipSync_ada" and act.get("visemenet_lipsync")
    fcs = fcurves(addon, key)
    want = {f'key_blocks["{n}"].value' for n in VISEMES + COARTIC}
    assert {fc.data_path for fc in fcs} == want
    groups = {fc.data_path: fc.group.name for fc in fcs}
    assert groups['key_blocks["Ah"].value'] == "Visemes"
    assert groups['key_blocks["lips_MMM"].value'] == "Co-articulation"
    E = bpy.types.Keyframe.bl_rna.properties
    for fc in fcs:
        k = keys_of(fc)
        assert np.allclose(k[:, 0], np.round(k[:, 0]), atol=1e-3)           # whole frames
        assert k[0, 0] >= strip.frame_final_start - 1e-3
        kp = fc.keyframe_points[len(fc.keyframe_points) // 2]
        assert kp.interpolation == 'BEZIER' and kp.handle_left_type == 'AUTO_CLAMPED'
    # evaluated shape-key values on scene frames vs the template applied to the core's dense curves
    job, res = job_and_result(addon, scene)
    t = job.match.template
    frames = np.arange(int(strip.frame_final_start), int(strip.frame_final_end), 2)
    exp = expected_at(res.values, res.key_start, frames, fps, fps_base)
    got = np.zeros_like(exp)
    names = [c.target for c in t.controls]
    for i, f in enumerate(frames):
        scene.frame_set(int(f))
        got[i] = [key.key_blocks[n].value for n in names]
    err = np.abs(got - exp).max()
    assert err <= tol + 1e-4, f"max deviation {err:.4f} at tolerance {tol}"
    # Blender draws exactly the curve the core's evaluator computes from the keys it wrote
    for (kind, path, group, kf, kv, interp) in res.curves:
        fc = next(fc for fc in fcs if fc.data_path == path)
        for f in frames[::7]:
            assert fc.evaluate(float(f)) == pytest.approx(
                float(bezier.evaluate_keys(np.stack([kf, kv], 1), np.array([float(f)]))[0]), abs=1e-3)
    # the closure really closes: MBP reaches >= 0.8 somewhere, where the dense curve does
    j = names.index("MBP")
    assert got[:, j].max() > 0.8 and exp[:, j].max() > 0.8


def test_key_density(scene, addon, speech):
    ob, strip = setup(scene, addon, speech)
    assert scene.lipsync.density == "POSES"                    # the default
    bpy.ops.lipsync.generate()
    n = sum(len(fc.keyframe_points) for fc in fcurves(addon, ob.data.shape_keys))
    scene.lipsync.density = "NORMAL"
    bpy.ops.lipsync.generate()
    n_normal = sum(len(fc.keyframe_points) for fc in fcurves(addon, ob.data.shape_keys))
    frames = (strip.frame_final_end - strip.frame_final_start)
    # far sparser than per-frame baking (29 curves x every frame); poses well under tolerance keys
    assert n_normal < 0.25 * 29 * frames, (n_normal, frames)
    assert n < 0.6 * n_normal, (n, n_normal)
    print(f"\nkey density: poses {n / speech['seconds']:.1f}, tolerance {TOL}: "
          f"{n_normal / speech['seconds']:.1f} keys/s of audio over 29 curves")


@pytest.mark.xfail(strict=True, reason="goal of <=40 keys/s at 0.03 not met: at 0.03 speech curves "
                   "need ~145 keys/s at 24 fps; pose keys (the default) need ~55-62, near the floor "
                   "of ~3 keys (onset, apex, release) per shape at ~15 shapes/s, see docs/keys.md")
def test_key_density_goal(scene, addon, speech):
    ob, _ = setup(scene, addon, speech)
    bpy.ops.lipsync.generate()
    n = sum(len(fc.keyframe_points) for fc in fcurves(addon, ob.data.shape_keys))
    assert n / speech["seconds"] <= 40


def test_drivers_follow_controller(scene, addon, speech):
    ob, strip = setup(scene, addon, speech, controller=True)     # the demo rig with JA/LI drivers
    assert bpy.ops.lipsync.generate() == {'FINISHED'}
    key = ob.data.shape_keys
    ctrl = addon.drivers.controller_of(ob)
    assert ctrl is not None and ctrl.animation_data.action.name == "LipSync_ada"
    paths = {fc.data_path for fc in fcurves(addon, ctrl)}
    assert {'["JA"]', '["LI"]', '["Ah"]', '["lips_MMM"]'} <= paths and len(paths) == 31
    assert not key.animation_data.action                             # the keys live on the controller
    drv = {fc.data_path: fc.driver for fc in key.animation_data.drivers}
    assert len(drv) == 29 and all(d.is_simple_expression for d in drv.values())
    job, res = job_and_result(addon, scene)
    t = job.match.template
    frames = np.arange(int(strip.frame_final_start), int(strip.frame_final_end), 3)
    base_exp = expected_at(t.base(res.dense), res.key_start, frames, 24, 1)
    names = [c.target for c in t.controls]
    for i, f in enumerate(frames):
        scene.frame_set(int(f))
        b = np.array([ctrl[n] for n in names])
        assert np.abs(b - base_exp[i]).max() <= tol_of(scene) + 1e-4
        ja, li = ctrl["JA"], ctrl["LI"]
        want = rigmap.finish(t, b[None], np.array([ja]), np.array([li]), ctrl["strength"],
                             ctrl["ja_gain"], ctrl["li_gain"])[0]
        got = np.array([key.key_blocks[n].value for n in names])
        assert np.abs(got - want).max() < 1e-4                       # drivers = rigmap.finish
    # restyle after generation: a bigger jaw gain opens the jaw visemes more
    f = int(frames[np.argmax(base_exp[:, names.index("Ah")])])
    scene.frame_set(f)
    before = key.key_blocks["Ah"].value
    ctrl["ja_gain"] = 1.5
    scene.frame_set(f)
    assert key.key_blocks["Ah"].value > before + 0.01 or key.key_blocks["Ah"].value == 1.0


def test_trimmed_strip_offsets(scene, addon, speech):
    ob, strip = setup(scene, addon, speech, frame=101)
    strip.frame_offset_start = 12                                   # trims 0.5 s at 24 fps
    scene.lipsync.frame_offset = -2
    bpy.ops.lipsync.generate()
    assert strip.frame_final_start == 113
    first = min(keys_of(fc)[0, 0] for fc in fcurves(addon, ob.data.shape_keys))
    assert first == pytest.approx(111)                              # trim start + offset
    job, res = job_and_result(addon, scene)
    assert job.t0 == pytest.approx(0.5) and res.key_start == pytest.approx(111)


def test_regenerate_is_idempotent(scene, addon, speech):
    ob, _ = setup(scene, addon, speech)
    bpy.ops.lipsync.generate()
    key = ob.data.shape_keys
    a = {fc.data_path: keys_of(fc) for fc in fcurves(addon, key)}
    n_actions = len(bpy.data.actions)
    bpy.ops.lipsync.generate()
    b = {fc.data_path: keys_of(fc) for fc in fcurves(addon, key)}
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    assert len(bpy.data.actions) == n_actions and key.animation_data.action.name == "LipSync_ada"
    # other settings replace the keys in the same action
    scene.lipsync.strength = 0.5
    bpy.ops.lipsync.generate()
    c = {fc.data_path: keys_of(fc) for fc in fcurves(addon, key)}
    assert c['key_blocks["Ah"].value'][:, 1].max() < a['key_blocks["Ah"].value'][:, 1].max()
    assert len(bpy.data.actions) == n_actions


def test_animators_action_untouched(scene, addon, speech):
    ob, _ = setup(scene, addon, speech)
    key = ob.data.shape_keys
    blink = ob.shape_key_add(name="Blink", from_mix=False)
    blink.value = 0.0
    blink.keyframe_insert("value", frame=1)
    blink.value = 1.0
    blink.keyframe_insert("value", frame=30)
    mine = key.animation_data.action
    mine.name = "AnimatorKeys"
    before = {fc.data_path: keys_of(fc) for fc in fcurves(addon, key)}
    assert bpy.ops.lipsync.generate() == {'FINISHED'}
    assert key.animation_data.action == mine                        # still the animator's action
    after = {fc.data_path: keys_of(fc) for fc in fcurves(addon, key)}
    assert before.keys() == after.keys() and all(np.array_equal(before[k], after[k]) for k in before)
    track = key.animation_data.nla_tracks["LipSync"]
    assert track.strips[0].action.name == "LipSync_ada"
    # both play: the animator's blink and our mouth
    job, res = job_and_result(addon, scene)
    names = [c.target for c in job.match.template.controls]
    frames = np.arange(10, 130, 7)
    exp = expected_at(res.values, res.key_start, frames, 24, 1)
    for i, f in enumerate(frames):
        scene.frame_set(int(f))
        got = np.array([key.key_blocks[n].value for n in names])
        assert np.abs(got - exp[i]).max() <= tol_of(scene) + 1e-4
    scene.frame_set(30)
    assert key.key_blocks["Blink"].value == pytest.approx(1.0)


def test_undo_restores(scene, addon, speech):
    ob, _ = setup(scene, addon, speech, controller=True)
    bpy.ops.ed.undo_push(message="scene set up")
    before = snapshot(addon)
    # undo=True: an undo step as when the button is clicked (Python calls skip it by default)
    assert bpy.ops.lipsync.generate('EXEC_DEFAULT', True) == {'FINISHED'}
    assert snapshot(addon) != before
    bpy.ops.ed.undo()
    assert snapshot(addon) == before
    assert bpy.data.actions.get("LipSync_ada") is None


def test_save_reload_keeps_everything(scene, addon, speech, tmp_path):
    ob, _ = setup(scene, addon, speech, controller=True)
    s = scene.lipsync
    s.source, s.filepath, s.file_frame = "FILE", speech["wav"], 5       # the operator adds the strip
    for st in list(addon.compat.strips(scene)):
        addon.compat.strips_top(scene).remove(st)
    bpy.ops.lipsync.generate()
    ctrl = addon.drivers.controller_of(ob)
    keys = {fc.data_path: keys_of(fc) for fc in fcurves(addon, ctrl)}
    exprs = sorted((fc.data_path, fc.driver.expression) for fc in ob.data.shape_keys.animation_data.drivers)
    path = str(tmp_path / "saved.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    ob = bpy.data.objects["Face"]
    ctrl = bpy.data.objects["Face_LipSync"]
    keys2 = {fc.data_path: keys_of(fc) for fc in fcurves(addon, ctrl)}
    assert keys.keys() == keys2.keys() and all(np.array_equal(keys[k], keys2[k]) for k in keys)
    assert sorted((fc.data_path, fc.driver.expression) for fc in ob.data.shape_keys.animation_data.drivers) == exprs
    strips = [st for st in addon.compat.strips(bpy.context.scene) if st.type == 'SOUND']
    assert len(strips) == 1 and strips[0].frame_start == 5
    assert os.path.samefile(bpy.path.abspath(strips[0].sound.filepath), speech["wav"])


def _bad_sound(tmp):
    p = os.path.join(tmp, "broken.wav")
    with open(p, "wb") as f:
        f.write(b"RIFF\x00\x00\x00\x00WAVEjunkjunkjunk" * 10)
    return p


def _corrupt_model(tmp):
    p = os.path.join(tmp, "bad_model.json")
    with open(p, "w") as f:
        f.write('{"schema": "visemenet.model/1", "weights_file": "nothere.npz", "sha256": "0"}')
    return p


@pytest.mark.parametrize("case,message", [
    ("no_target", "No target: pick the face mesh"),
    ("no_matching_keys", "has no shape keys of the JALI template; missing: Ah, Aa, Eh"),
    ("no_sound", "No sound: pick a sound strip"),
    ("unreadable_sound", "Cannot read sound 'broken.wav'"),
    ("missing_file", "Sound file not found"),
    ("corrupt_model", "model is missing or corrupt"),
])
def test_errors_leave_file_unchanged(scene, addon, speech, tmp_path, case, message):
    ob, strip = setup(scene, addon, speech, controller=True)
    s = scene.lipsync
    if case == "no_target":
        s.target = None
    elif case == "no_matching_keys":
        me = bpy.data.meshes.new("Plain")
        me.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [], [(0, 1, 2)])
        other = bpy.data.objects.new("Plain", me)
        scene.collection.objects.link(other)
        other.shape_key_add(name="Basis")
        other.shape_key_add(name="Smile")
        s.target, s.template = other, "jali"
    elif case == "no_sound":
        s.strip_name = ""
    elif case == "unreadable_sound":
        s.source, s.filepath = "FILE", _bad_sound(str(tmp_path))
    elif case == "missing_file":
        s.source, s.filepath = "FILE", str(tmp_path / "nope.wav")
    elif case == "corrupt_model":
        s.animation_path = ""
        s.model_path = _corrupt_model(str(tmp_path))
    before = snapshot(addon)
    with pytest.raises(RuntimeError) as e:
        bpy.ops.lipsync.generate()
    assert message in str(e.value)
    assert snapshot(addon) == before


@pytest.mark.parametrize("naming,template,closure", [
    ("arkit52", "arkit52", ["mouthClose", "mouthPressLeft"]),
    ("oculus15", "oculus15", ["PP"]),
])
def test_templates_on_demo_meshes(scene, addon, speech, naming, template, closure):
    ob, strip = setup(scene, addon, speech, naming=naming)
    m = addon.rigs.resolve(ob, "AUTO")
    assert m.template.name == template and not m.missing
    bpy.ops.lipsync.generate()
    key = ob.data.shape_keys
    paths = {fc.data_path for fc in fcurves(addon, key)}
    assert {f'key_blocks["{c}"].value' for c in closure} <= paths
    job, res = job_and_result(addon, scene)
    names = [c.target for c in m.template.controls]
    j = names.index(closure[0])
    f = res.key_start + np.argmax(res.values[:, j]) * 24 / 100.0   # the strongest closure
    scene.frame_set(int(round(f)))
    assert key.key_blocks[closure[0]].value > 0.4


def test_closure_between_frames_reaches_full_contact_on_a_frame(scene, addon, speech, tmp_path):
    """A lip closure whose 30 ms of full contact lies between two 24 fps frames keys full contact
    on the frame nearest it (keys.reduce.frames_on_contacts), on the demo face's MBP shape key."""
    from visemenet_core.result import Animation
    from visemenet_core.schema import CHANNELS
    a = speech["anim"]
    d = np.array(a.dense)
    d[95:120, :len(VISEMES)] = 0.0
    d[102:111, CHANNELS.index("MBP")] = [0.33, 0.67, 0.9, 1.0, 1.0, 1.0, 0.9, 0.67, 0.33]
    path = str(tmp_path / "closure.json")      # full contact 1.05-1.07 s: frames 26 and 27 are
    Animation(dense=d, fps=a.fps, source=a.source).to_json(path)    # at 1.042 and 1.083 s
    ob, strip = setup(scene, addon, speech)
    scene.lipsync.animation_path = path
    bpy.ops.lipsync.generate()
    kb = ob.data.shape_keys.key_blocks["MBP"]
    seen = []
    for f in (25, 26, 27, 28):
        scene.frame_set(f)
        seen.append(kb.value)
    assert max(seen) >= 0.99, seen


def test_2d_mouth_chart_holds(scene, addon, speech):
    scene.render.fps = 24
    me = bpy.data.meshes.new("Mouth2D")
    me.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [], [(0, 1, 2)])
    ob = bpy.data.objects.new("Mouth2D", me)
    scene.collection.objects.link(ob)
    ob.shape_key_add(name="Basis")
    for n in "ABCDEFGHX":
        ob.shape_key_add(name=n).value = 0.0
    strip = add_strip(scene, addon, speech["wav"])
    s = scene.lipsync
    s.target, s.strip_name, s.animation_path, s.template = ob, strip.name, speech["anim_path"], "AUTO"
    assert addon.rigs.resolve(ob, "AUTO").template.name == "rhubarb"
    bpy.ops.lipsync.generate()
    fcs = fcurves(addon, ob.data.shape_keys)
    assert all(kp.interpolation == 'CONSTANT' for fc in fcs for kp in fc.keyframe_points)
    seen = set()
    for f in range(1, int(strip.frame_final_end), 2):
        scene.frame_set(f)
        vals = [ob.data.shape_keys.key_blocks[n].value for n in "ABCDEFGHX"]
        assert sorted(vals)[-1] == 1.0 and sum(vals) == 1.0           # one mouth shape at a time
        seen.add("ABCDEFGHX"[int(np.argmax(vals))])
    assert {"A", "X"} <= seen and len(seen) >= 5


def _run_cli(args):
    env = dict(os.environ, PYTHONPATH=ROOT)
    env.pop("BLENDER_USER_RESOURCES", None)
    return subprocess.run([sys.executable, "-m", "blender_addon.cli"] + args, cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=120)


def test_cli_forms_give_the_same_keys(scene, addon, speech, tmp_path):
    ob, strip = setup(scene, addon, speech)
    for st in list(addon.compat.strips(scene)):
        addon.compat.strips_top(scene).remove(st)
    scene_path = str(tmp_path / "scene.blend")
    bpy.ops.wm.save_as_mainfile(filepath=scene_path)
    outs = {}
    for form, extra in (("audio", ["--audio", speech["wav"]]), ("strip", None)):
        out = str(tmp_path / f"out_{form}.blend")
        if extra is None:
            # a scene with the strip already in it
            bpy.ops.wm.open_mainfile(filepath=scene_path)
            add_strip(bpy.context.scene, addon, speech["wav"], name="voice")
            p2 = str(tmp_path / "scene_strip.blend")
            bpy.ops.wm.save_as_mainfile(filepath=p2)
            r = _run_cli(["--blend", p2, "--object", "Face", "--strip", "voice", "--template", "auto",
                          "--animation", speech["anim_path"], "-o", out])
        else:
            r = _run_cli(["--blend", scene_path, "--object", "Face"] + extra +
                         ["--template", "auto", "--animation", speech["anim_path"], "-o", out])
        assert r.returncode == 0, r.stderr
        assert "keys on 29 curves (jali)" in r.stdout
        bpy.ops.wm.open_mainfile(filepath=out)
        key = bpy.data.objects["Face"].data.shape_keys
        outs[form] = {fc.data_path: keys_of(fc) for fc in fcurves(addon, key)}
    assert outs["audio"].keys() == outs["strip"].keys()
    assert all(np.array_equal(outs["audio"][k], outs["strip"][k]) for k in outs["audio"])
    # the CLI offers exactly the core's density presets, POSES by default
    from blender_addon import cli
    act = next(a for a in cli.build_parser()._actions if a.dest == "density")
    assert tuple(act.choices) == tuple(keyreduce.DENSITIES) and act.default == "POSES"
    # without a scene: --demo-face builds the demo rig first
    r = _run_cli(["--demo-face", "--audio", speech["wav"], "--animation", speech["anim_path"],
                  "-o", str(tmp_path / "demo.blend")])
    assert r.returncode == 0, r.stderr
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "demo.blend"))
    key = bpy.data.objects["Face"].data.shape_keys
    ctrl = bpy.data.objects["Face_LipSync"]                 # the demo face is keyed via its controller
    assert len(fcurves(addon, ctrl)) == 31 and len(key.animation_data.drivers) == 29
    # and a failure is one line with a non-zero exit
    r = _run_cli(["--blend", scene_path, "--object", "Face", "--strip", "nope", "-o", str(tmp_path / "x.blend")])
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1].startswith("visemenet-blender: error: No sound strip named 'nope'")
    assert not os.path.exists(tmp_path / "x.blend")


def _have_model():
    from visemenet_core import model_io
    return model_io.available()


@pytest.mark.skipif(not _have_model(), reason="no trained model in visemenet_core/models/ yet "
                    "(runs once visemenet_default.json/.npz is committed)")
def test_end_to_end_neural_engine(scene, addon):
    """examples/hello.wav through the bundled model, as an animator clicks it: every frame's
    shape-key values equal the jali template applied to the pipeline's own dense curves (not the
    add-on's compute) within the density's tolerance, and the lips close on the clip's M/B/P
    (a forced alignment of its transcript)."""
    from visemenet_core import align, audio as core_audio, mouth_measures as mm, pipeline
    wav = os.path.join(ROOT, "examples", "hello.wav")
    scene.render.fps, scene.render.fps_base = 24, 1.0
    ob = addon.demo_face.build(scene, controller=False)
    s = scene.lipsync
    s.target, s.source, s.filepath, s.file_frame = ob, "FILE", wav, 1
    assert bpy.ops.lipsync.generate() == {'FINISHED'}
    key = ob.data.shape_keys
    assert len(fcurves(addon, key)) == 29
    t = rigmap.get("jali")
    names = [c.target for c in t.controls]
    anim = pipeline.animate(wav, keys=False)
    vals = t.apply(np.asarray(anim.dense, np.float64))
    grid = np.arange(len(vals)) / float(anim.fps)
    frames = np.arange(1, 1 + int(grid[-1] * 24))          # sound time 0 plays at frame 1
    exp = np.stack([np.interp((frames - 1) / 24.0, grid, vals[:, j]) for j in range(len(names))], 1)
    got = np.zeros_like(exp)
    for i, f in enumerate(frames):
        scene.frame_set(int(f))
        got[i] = [key.key_blocks[n].value for n in names]
    err = np.abs(got - exp).max(0)
    assert err.max() <= tol_of(scene) + 1e-4, (names[int(err.argmax())], float(err.max()))
    assert exp.max() > 0.5                                # not a comparison of rest poses
    # the lips close on the clip's bilabials: the closure shape at mm.CLOSED within the kit's
    # slack of each aligned M/B/P, on at least test_packaged_model's MIN_CLOSURES of the 6
    a = core_audio.load(wav)
    phones = align.align(a.samples, open(os.path.join(ROOT, "examples", "hello.txt")).read().strip())
    bil = [p for p in phones if p.label in mm.CLOSURE_PHONES]
    assert len(bil) == 6
    mbp = names.index("MBP")
    hits = 0
    for p in bil:
        near = (frames - 1) / 24.0
        near = (near >= p.start - mm.CLOSURE_SLACK_S - 1 / 24) & (near <= p.end + mm.CLOSURE_SLACK_S + 1 / 24)
        hits += bool(near.any() and got[near, mbp].max() >= mm.CLOSED)
    assert hits >= 4, hits


def _blender_binary():
    import shutil
    exe = shutil.which("blender")
    if not exe:
        return None
    try:
        out = subprocess.run([exe, "-b", "--factory-startup", "--version"], capture_output=True,
                             text=True, timeout=60).stdout
    except (OSError, subprocess.TimeoutExpired):
        return None
    return exe if "Blender" in out else None


BLENDER = _blender_binary()


@pytest.mark.skipif(BLENDER is None, reason="no `blender` binary on PATH (Debian: apt-get install blender)")
def test_blender_b_form_matches_bpy_module_form(addon, speech, tmp_path):
    """`blender -b scene.blend --python blender_addon/cli.py -- ...` and `python -m
    blender_addon.cli --blend scene.blend ...` give the same keys and drivers."""
    scene_path = str(tmp_path / "scene_bin.blend")
    mk = ("import sys; sys.path.insert(0, %r); import bpy, blender_addon; blender_addon.register(); "
          "from blender_addon import demo_face; [bpy.data.objects.remove(o) for o in list(bpy.data.objects)]; "
          "demo_face.build(bpy.context.scene); bpy.ops.wm.save_as_mainfile(filepath=%r)") % (ROOT, scene_path)
    r = subprocess.run([BLENDER, "-b", "--factory-startup", "--python-exit-code", "1", "--python-expr", mk],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    args = ["--object", "Face", "--audio", speech["wav"], "--template", "auto", "--animation", speech["anim_path"]]
    out_bin, out_mod = str(tmp_path / "out_bin.blend"), str(tmp_path / "out_mod.blend")
    r = subprocess.run([BLENDER, "-b", scene_path, "--factory-startup", "--python-exit-code", "1", "--python",
                        os.path.join(ROOT, "blender_addon", "cli.py"), "--"] + args + ["-o", out_bin],
                       capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    r = _run_cli(["--blend", scene_path] + args + ["-o", out_mod])
    assert r.returncode == 0, r.stderr
    got = {}
    for name, path in (("bin", out_bin), ("mod", out_mod)):
        bpy.ops.wm.open_mainfile(filepath=path)
        ctrl = bpy.data.objects["Face_LipSync"]
        got[name] = ({fc.data_path: keys_of(fc) for fc in fcurves(addon, ctrl)},
                     sorted((fc.data_path, fc.driver.expression)
                            for fc in bpy.data.objects["Face"].data.shape_keys.animation_data.drivers))
    assert got["bin"][0].keys() == got["mod"][0].keys() and len(got["bin"][0]) == 31
    assert all(np.array_equal(got["bin"][0][k], got["mod"][0][k]) for k in got["bin"][0])
    assert got["bin"][1] == got["mod"][1]
    # an error is a non-zero exit there too
    r = subprocess.run([BLENDER, "-b", scene_path, "--factory-startup", "--python-exit-code", "1", "--python",
                        os.path.join(ROOT, "blender_addon", "cli.py"), "--", "--object", "Nope", "--strip", "x",
                        "-o", str(tmp_path / "no.blend")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "visemenet-blender: error: no object named 'Nope'" in r.stderr


def _ui_run(tmp_path, wav, esc=False):
    blend = str(tmp_path / "ui.blend")
    prep = ("import sys; sys.path.insert(0, %r); import bpy, blender_addon; blender_addon.register(); "
            "from blender_addon import demo_face; sc = bpy.context.scene; "
            "[bpy.data.objects.remove(o) for o in list(bpy.data.objects)]; ob = demo_face.build(sc); "
            "s = sc.lipsync; s.target, s.source, s.filepath = ob, 'FILE', %r; "
            "bpy.ops.wm.save_as_mainfile(filepath=%r)") % (ROOT, wav, blend)
    r = subprocess.run([BLENDER, "-b", "--factory-startup", "--python-exit-code", "1", "--python-expr", prep],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    out = str(tmp_path / "ui.json")
    r = subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 1200x800x24", BLENDER, blend, "--python",
                        os.path.join(ROOT, "tests", "blender", "ui_modal_check.py"), "--", out]
                       + (["esc"] if esc else []), capture_output=True, text=True, timeout=240)
    import json
    return json.load(open(out))


UI_OK = BLENDER is not None and __import__("shutil").which("xvfb-run") and _have_model()


@pytest.mark.skipif(not UI_OK, reason="needs a `blender` binary, xvfb-run and a trained model")
def test_ui_button_runs_in_a_worker_thread(tmp_path):
    """In a real Blender UI the button's invoke returns at once (RUNNING_MODAL), the progress
    moves while the engine runs off the main thread, and the keys arrive at the end."""
    log = _ui_run(tmp_path, os.path.join(ROOT, "examples", "hello.wav"))
    assert log["invoke"] == ["RUNNING_MODAL"] and log["seen_running"]
    # the UI's timers kept running while the worker computed, and progress only moves forward
    assert len(log["progress"]) >= 2 and log["progress"] == sorted(log["progress"])
    assert log["action"] == "LipSync_hello" and log["keys"] > 29


def test_custom_template_property_and_bone_targets(scene, addon, speech, tmp_path, monkeypatch):
    """A user template (from $VISEMENET_RIG_TEMPLATES) with a custom-property and a bone target:
    both are driven from the keyed controller, the bone with the template's scale."""
    import json
    tdir = tmp_path / "templates"
    tdir.mkdir()
    (tdir / "my_rig.json").write_text(json.dumps({
        "format": "visemenet.rig_template/1", "name": "my_rig", "label": "My rig",
        "controls": [
            {"target": "MBP", "from": {"MBP": 1.0}},
            {"target": "mouth_open", "kind": "custom_property", "from": {"Ah": 1.0, "Oh": 0.6}, "style": "jaw"},
            {"target": "jaw_rot", "kind": "bone", "bone": "jaw", "property": "rotation_euler",
             "index": 0, "scale": -0.35, "from": {"Ah": 0.8, "Oh": 0.5, "U": 0.2}}]}))
    monkeypatch.setenv("VISEMENET_RIG_TEMPLATES", str(tdir))       # read again when it changes
    try:
        ob, strip = setup(scene, addon, speech)
        arm = bpy.data.objects.new("Rig", bpy.data.armatures.new("Rig"))
        scene.collection.objects.link(arm)
        bpy.context.view_layer.objects.active = arm
        bpy.ops.object.mode_set(mode='EDIT')
        b = arm.data.edit_bones.new("jaw")
        b.head, b.tail = (0, 0.4, 0.1), (0, 0.0, -0.1)
        bpy.ops.object.mode_set(mode='OBJECT')
        ob.parent = arm
        ob["mouth_open"] = 0.0
        scene.lipsync.template = "my_rig"
        m = addon.rigs.resolve(ob, "my_rig")
        assert addon.rigs.describe(m)[:2] == ["1 of 1 My rig controls matched",
                                                "2 of 2 property/bone controls matched"]
        assert bpy.ops.lipsync.generate() == {'FINISHED'}
        ctrl = addon.drivers.controller_of(ob)
        assert {fc.data_path for fc in fcurves(addon, ctrl)} >= {'["MBP"]', '["mouth_open"]', '["jaw_rot"]'}
        pb = arm.pose.bones["jaw"]
        job, res = job_and_result(addon, scene)
        t = job.match.template
        names = [c.target for c in t.controls]
        frames = np.arange(int(strip.frame_final_start), int(strip.frame_final_end), 4)
        base_exp = expected_at(t.base(res.dense), res.key_start, frames, 24, 1)
        for i, f in enumerate(frames):
            scene.frame_set(int(f))
            b = np.array([ctrl[n] for n in names])
            assert np.abs(b - base_exp[i]).max() <= tol_of(scene) + 1e-4             # keyed controls
            want = rigmap.finish(t, b[None], np.array([ctrl["JA"]]), np.array([ctrl["LI"]]))[0]
            got = [ob.data.shape_keys.key_blocks["MBP"].value, ob["mouth_open"], pb.rotation_euler[0] / -0.35]
            assert np.abs(np.array(got) - want).max() < 1e-4               # drivers, bone scale
        assert base_exp[:, names.index("jaw_rot")].max() > 0.3             # the jaw really moves
    finally:
        monkeypatch.delenv("VISEMENET_RIG_TEMPLATES")


def test_demo_meshes_deterministic_and_named(scene, addon):
    def coords(ob):
        out = []
        for kb in ob.data.shape_keys.key_blocks:
            co = np.zeros(len(kb.data) * 3, np.float32)
            kb.data.foreach_get("co", co)
            out.append(co)
        return np.stack(out)
    a = addon.demo_face.build(scene, controller=False)
    b = addon.demo_face.build(scene, controller=False)
    assert np.array_equal(coords(a), coords(b))
    # every viseme really moves the mouth, and differently from the others
    c = coords(a)
    moved = np.abs(c[1:] - c[0]).max(axis=1)
    assert (moved > 0.005).all()
    assert len({tuple(np.round(x, 4)) for x in c[1:]}) == len(c) - 1
    ak = addon.demo_face.build(scene, naming="arkit52")
    assert set(addon.rigs.shape_key_names(ak)) == set(addon.rigs.templates()["arkit52"].names)
    oc = addon.demo_face.build(scene, naming="oculus15", vrc=True)
    m = addon.rigs.resolve(oc, "AUTO")
    assert m.template.name == "oculus15" and m.name_set == "vrc" and not m.missing


def full_snapshot(addon, scene):
    """Everything a cancelled generate must leave exactly as it was: every Action with its
    F-curves' keys, shape-key values, drivers, NLA tracks, sound strips, the scene's range."""
    out = {"range": (scene.frame_start, scene.frame_end, scene.frame_current),
           "objects": sorted(o.name for o in bpy.data.objects)}
    for a in bpy.data.actions:
        out["action:" + a.name] = (a.users, a.use_fake_user, sorted(
            (fc.data_path, fc.array_index, keys_of(fc).round(5).tobytes())
            for fc in addon.compat.action_fcurves(a)))
    for sc in bpy.data.scenes:
        out["strips:" + sc.name] = sorted((s.name, getattr(s, "sound", None) and s.sound.filepath,
                                           s.channel, s.frame_start, s.frame_offset_start)
                                          for s in addon.compat.strips(sc))
    for k in bpy.data.shape_keys:
        ad = k.animation_data
        out["values:" + k.name] = [(b.name, round(b.value, 6)) for b in k.key_blocks]
        out["anim:" + k.name] = (ad.action.name if ad and ad.action else None,
                                 len(ad.drivers) if ad else 0,
                                 [t.name for t in ad.nla_tracks] if ad else [])
    return out


@pytest.mark.parametrize("source", ["STRIP", "FILE"])
def test_cancel_writes_nothing(scene, addon, speech, monkeypatch, source):
    """A cancel seen at the job's last check (the engine, template and key reduction all done,
    only the writing left) ends the Generate operator with nothing changed: the Action, its
    F-curves, the shape-key values, the sound strips and the scene's frame range are exactly
    the snapshot taken before. The same Generate uncancelled changes that snapshot (so the
    comparison can fail)."""
    ob, strip = setup(scene, addon, speech)
    s = scene.lipsync
    if source == "FILE":                      # writing would add a strip for the file
        addon.compat.strips_top(scene).remove(strip)
        s.source, s.filepath, s.file_frame = "FILE", speech["wav"], 5
    scene.frame_end = 10                      # writing would extend the range to the last key
    ob.data.shape_keys.key_blocks["MBP"].value = 0.25
    # an earlier take of ours with its own keys: a cancel must keep it as it is
    assert bpy.ops.lipsync.generate() == {'FINISHED'}
    if source == "FILE":                      # the take's keys stay; its strip goes
        top = addon.compat.strips_top(scene)
        top.remove(next(st for st in addon.compat.strips(scene)))
    s.strength = 0.5
    scene.frame_end = 10
    scene.frame_set(3)
    before = full_snapshot(addon, scene)
    import importlib
    ops, real = importlib.import_module(addon.name + ".ops"), addon.job.compute
    polls = []
    real(addon.job.prepare(scene, ob, s.to_settings(), **({"strip_name": s.strip_name}
         if source == "STRIP" else {"filepath": s.filepath, "file_frame": s.file_frame})),
         cancel=lambda: polls.append(1) and False)
    n = len(polls)
    assert n >= 2                             # after the template and after the key reduction
    seen = []

    def cancelled(job, progress=None, cancel=None):
        return real(job, progress, cancel=lambda: (seen.append(1), len(seen) >= n)[1])
    monkeypatch.setattr(ops, "compute", cancelled)
    with pytest.raises(RuntimeError, match="InterruptedError"):    # the operator's error report
        bpy.ops.lipsync.generate()
    assert len(seen) == n                     # the cancel came at the last check, not earlier
    assert full_snapshot(addon, scene) == before
    monkeypatch.setattr(ops, "compute", real)
    assert bpy.ops.lipsync.generate() == {'FINISHED'}
    after = full_snapshot(addon, scene)
    assert after != before and after["range"][1] > 10
    if source == "FILE":
        assert after["strips:" + scene.name] != before["strips:" + scene.name]


@pytest.mark.skipif(not (UI_OK and __import__("ctypes.util").util.find_library("Xtst")),
                    reason="needs a `blender` binary, xvfb-run, libXtst (the key event) and a trained model")
def test_ui_escape_cancels(tmp_path):
    """Escape pressed while the engine runs on a 10-minute clip (the machine busy with this test
    suite, and in CI whatever else runs): the operator cancels at the key press, within 0.5 s
    plus the longest stall of Blender's own event loop in the same run (on an idle machine
    0.17-0.18 s in all: docs/addon.md), not when the engine's work ends, and writes nothing."""
    import wave
    with wave.open(os.path.join(ROOT, "examples", "hello.wav"), "rb") as w:
        params, frames = w.getparams(), w.readframes(w.getnframes())
        secs = w.getnframes() / w.getframerate()
    long_wav = str(tmp_path / "long.wav")
    reps = int(np.ceil(600 / secs))
    with wave.open(long_wav, "wb") as w:            # 10 minutes: the engine is busy at the key press
        w.setparams(params)
        w.writeframes(frames * reps)
    log = _ui_run(tmp_path, long_wav, esc=True)
    assert log["invoke"] == ["RUNNING_MODAL"] and "esc_at" in log
    assert log["actions"] == [] and not log["running"] and log["keys"] is None
    # the modal ends at the key press, not when the engine's chunk finishes; and says so. The
    # loop's own stall is added: two training jobs on both cores stall it 0.5-1 s, and a timer
    # cannot see the end sooner than the loop comes round (the 0.5 s goal itself: docs/addon.md)
    assert log["cancel_latency"] < 0.5 + log["loop_stall"], log
    assert log["report"] == "Lip-sync cancelled: nothing was changed"


def test_numpy_evaluator_matches_blender_fcurves(scene, addon):
    """bezier.evaluate_keys (what the reducer and these tests measure deviation with) is Blender's
    own F-Curve evaluation of AUTO_CLAMPED Bezier keys, incl. extrema, uneven spacing (the 5x
    handle limit) and sub-frame keys."""
    # the cases of the core suite's fixture (tests/fixtures/make_bezier_fcurves.py), written
    # here through the add-on's own key writer
    import importlib.util
    spec = importlib.util.spec_from_file_location(
        "make_bezier_fcurves", os.path.join(ROOT, "tests", "fixtures", "make_bezier_fcurves.py"))
    fixture = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fixture)
    ob = bpy.data.objects.new("probe", None)
    scene.collection.objects.link(ob)
    worst = 0.0
    for trial, (_, fr, v) in enumerate(fixture.cases()):
        fr, v = np.asarray(fr, float), np.asarray(v, float)
        prop = f"p{trial}"
        ob[prop] = 0.0
        ob.keyframe_insert(f'["{prop}"]', frame=1)           # creates the action/slot/F-Curve
        fc = next(f for f in fcurves(addon, ob) if f.data_path == f'["{prop}"]')
        addon.compat.write_keys(fc, fr, v)
        q = np.linspace(fr[0] - 2, fr[-1] + 2, 400)
        got = np.array([fc.evaluate(x) for x in q])
        keys = np.stack([fr.astype(np.float32), v.astype(np.float32)], 1).astype(float)
        worst = max(worst, float(np.abs(got - bezier.evaluate_keys(keys, q)).max()))
    assert worst < 1e-4, worst


@pytest.mark.skipif(BLENDER is None, reason="no `blender` binary on PATH (Debian: apt-get install blender)")
def test_both_batch_forms_read_a_44k_stereo_file_the_same(addon, speech, tmp_path):
    """The network path from the sound file itself (no precomputed animation): a 44.1 kHz stereo
    WAV through `blender -b` (Blender 3.4's audio module) and through the bpy 5.0 module gives the
    same keys: both decode and resample with Blender's own audio module (aud), so the batch
    forms and the UI (the same code in the same binary) give one answer."""
    import wave
    from visemenet_core import audio as core_audio
    x = core_audio.load(speech["wav"]).samples
    y = core_audio.resample(x, 16000, 44100)
    st = np.stack([y, 0.5 * y], axis=1)
    wav = str(tmp_path / "voice44k.wav")
    with wave.open(wav, "wb") as w:
        w.setnchannels(2)
        w.setsampwidth(2)
        w.setframerate(44100)
        w.writeframes((np.clip(st, -1, 1) * 32767).astype("<i2").tobytes())
    args = ["--demo-face", "--audio", wav, "--template", "auto"]
    out_bin, out_mod = str(tmp_path / "bin.blend"), str(tmp_path / "mod.blend")
    r = subprocess.run([BLENDER, "-b", "--factory-startup", "--python-exit-code", "1", "--python",
                        os.path.join(ROOT, "blender_addon", "cli.py"), "--"] + args + ["-o", out_bin],
                       capture_output=True, text=True, timeout=180, cwd=ROOT)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    r = _run_cli(args + ["-o", out_mod])
    assert r.returncode == 0, r.stderr
    got = {}
    for name, path in (("bin", out_bin), ("mod", out_mod)):
        bpy.ops.wm.open_mainfile(filepath=path)
        ctrl = bpy.data.objects["Face_LipSync"]
        got[name] = {fc.data_path: keys_of(fc) for fc in fcurves(addon, ctrl)}
    assert got["bin"].keys() == got["mod"].keys() and len(got["bin"]) == 31
    n = sum(len(v) for v in got["bin"].values())
    assert n > 50
    # the same keys on the same frames; values agree to float rounding (Blender 3.4 and the bpy
    # module bundle different numpy/BLAS builds, so the network's sums round differently)
    for k in got["bin"]:
        a, b = got["bin"][k], got["mod"][k]
        assert a.shape == b.shape, (k, a.shape, b.shape)
        assert np.array_equal(a[:, 0], b[:, 0]), k
        assert np.abs(a[:, 1] - b[:, 1]).max() <= 1e-3, (k, np.abs(a[:, 1] - b[:, 1]).max())
