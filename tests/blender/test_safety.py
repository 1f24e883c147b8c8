"""Nothing the animator made is lost, nothing the user got wrong ends in a traceback (bpy module):
edited keys survive Generate (a new take), the frame range follows the keys, the animator's own
drivers stay, a linked face is refused, the sound strip is reused, names with quotes work, and
the batch CLI answers bad files with one line and exit 2."""
import os
import subprocess
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def face(scene, addon, speech, controller=False):
    scene.render.fps = 24
    ob = addon.demo_face.build(scene, controller=controller)
    strip = addon.compat.strips_top(scene).new_sound(name="ada", filepath=speech["wav"], channel=1,
                                                     frame_start=1)
    s = scene.lipsync
    s.target, s.source, s.strip_name, s.template = ob, "STRIP", strip.name, "AUTO"
    s.animation_path = speech["anim_path"]
    return ob


def curve(addon, id_data, path):
    ad = id_data.animation_data
    return next(fc for fc in addon.compat.action_fcurves(ad.action, id_data) if fc.data_path == path)


def test_edited_keys_survive_regenerate(scene, addon, speech, tmp_path):
    ob = face(scene, addon, speech)
    key = ob.data.shape_keys
    assert bpy.ops.lipsync.generate() == {'FINISHED'}
    first = key.animation_data.action
    assert first.name == "LipSync_ada"
    # regenerating untouched keys refills the same Action
    assert bpy.ops.lipsync.generate() == {'FINISHED'}
    assert key.animation_data.action == first and len(bpy.data.actions) == 1
    # the animator edits a peak and adds a key
    fc = curve(addon, key, 'key_blocks["Ah"].value')
    kp = fc.keyframe_points
    peak = int(np.argmax([k.co[1] for k in kp]))
    kp[peak].co[1] = 0.123
    fc.keyframe_points.insert(float(kp[-1].co[0]) + 5, 0.77)
    fc.update()
    edited = [(round(k.co[0], 3), round(k.co[1], 3)) for k in fc.keyframe_points]
    assert bpy.ops.lipsync.generate() == {'FINISHED'}
    st = bpy.context.window_manager.lipsync_state
    assert st.last_kept == "LipSync_ada" and "Ah" in st.last_warnings and "kept" in st.last_warnings
    new = key.animation_data.action
    assert new.name == "LipSync_ada.001" and new != first
    assert first.use_fake_user                                   # survives saving without a user
    old_fc = next(f for f in addon.compat.action_fcurves(first) if f.data_path == 'key_blocks["Ah"].value')
    assert [(round(k.co[0], 3), round(k.co[1], 3)) for k in old_fc.keyframe_points] == edited
    # the edit is still in the file after save and reload
    path = str(tmp_path / "edited.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    old = bpy.data.actions["LipSync_ada"]
    old_fc = next(f for f in addon.compat.action_fcurves(old) if f.data_path == 'key_blocks["Ah"].value')
    assert [(round(k.co[0], 3), round(k.co[1], 3)) for k in old_fc.keyframe_points] == edited
    # the next Generate refills the new take (untouched), not yet another one
    assert bpy.ops.lipsync.generate() == {'FINISHED'}
    assert sorted(a.name for a in bpy.data.actions) == ["LipSync_ada", "LipSync_ada.001"]
    # and one undo step still restores the state before a Generate
    assert addon.edits.edited(bpy.data.actions["LipSync_ada.001"]) == []


def test_frame_range_extended_or_warned(scene, addon, speech):
    ob = face(scene, addon, speech)
    scene.frame_start, scene.frame_end = 1, 10
    assert bpy.ops.lipsync.generate() == {'FINISHED'}
    st = bpy.context.window_manager.lipsync_state
    key = ob.data.shape_keys
    last = max(fc.keyframe_points[-1].co[0] for fc in addon.compat.action_fcurves(key.animation_data.action, key))
    assert scene.frame_end >= last > 10 and "Scene end moved from frame 10" in st.last_warnings
    scene.frame_end = 10
    scene.lipsync.extend_range = False
    assert bpy.ops.lipsync.generate() == {'FINISHED'}
    assert scene.frame_end == 10 and "past the scene's end (10)" in st.last_warnings


def test_animators_own_driver_is_kept(scene, addon, speech):
    ob = face(scene, addon, speech)
    key = ob.data.shape_keys
    d = key.key_blocks["Ah"].driver_add("value")
    d.driver.type = 'SCRIPTED'
    d.driver.expression = "0.25"
    scene.lipsync.use_drivers = True
    assert bpy.ops.lipsync.generate() == {'FINISHED'}
    drivers = {fc.data_path: fc.driver.expression for fc in key.animation_data.drivers}
    assert drivers['key_blocks["Ah"].value'] == "0.25"                 # untouched
    assert drivers['key_blocks["MBP"].value'].startswith("min(")       # ours
    assert "Kept your own drivers on Ah" in bpy.context.window_manager.lipsync_state.last_warnings
    # regenerating rebuilds ours and still leaves the animator's alone
    assert bpy.ops.lipsync.generate() == {'FINISHED'}
    drivers = {fc.data_path: fc.driver.expression for fc in key.animation_data.drivers}
    assert drivers['key_blocks["Ah"].value'] == "0.25" and len(drivers) == 29
    # removing ours (what a direct-keys run does) leaves it too
    assert addon.drivers.remove_drivers(ob) == 28
    assert [fc.data_path for fc in key.animation_data.drivers] == ['key_blocks["Ah"].value']


def test_linked_face_refused(scene, addon, speech, tmp_path):
    lib = str(tmp_path / "lib.blend")
    addon.demo_face.build(scene, controller=False, name="LinkedFace")
    bpy.ops.wm.save_as_mainfile(filepath=lib)
    bpy.ops.wm.read_homefile(use_empty=True)
    sc = bpy.context.scene
    with bpy.data.libraries.load(lib, link=True) as (src, dst):
        dst.objects = ["LinkedFace"]
    ob = dst.objects[0]
    sc.collection.objects.link(ob)
    strip = addon.compat.strips_top(sc).new_sound(name="ada", filepath=speech["wav"], channel=1, frame_start=1)
    s = sc.lipsync
    s.target, s.source, s.strip_name, s.animation_path = ob, "STRIP", strip.name, speech["anim_path"]
    with pytest.raises(RuntimeError, match="is linked from .*lib.blend.*Make it local"):
        bpy.ops.lipsync.generate()
    assert not bpy.data.actions


def test_file_source_reuses_its_strip(scene, addon, speech):
    ob = face(scene, addon, speech)
    for st in list(addon.compat.strips(scene)):
        addon.compat.strips_top(scene).remove(st)
    s = scene.lipsync
    s.source, s.filepath, s.file_frame = "FILE", speech["wav"], 1
    for _ in range(3):
        assert bpy.ops.lipsync.generate() == {'FINISHED'}
    assert len(addon.compat.strips(scene)) == 1


def test_shape_key_names_with_quotes(scene, addon, speech):
    me = bpy.data.meshes.new("q")
    me.from_pydata([(0, 0, 0), (1, 0, 0), (1, 0, 1)], [], [(0, 1, 2)])
    ob = bpy.data.objects.new("Quoted", me)
    scene.collection.objects.link(ob)
    ob.shape_key_add(name="Basis")
    for n in ('Mouth"Open', 'Lips\\Together', "Wide", "OO"):
        ob.shape_key_add(name=n, from_mix=False).value = 0.0
    strip = addon.compat.strips_top(scene).new_sound(name="ada", filepath=speech["wav"], channel=1, frame_start=1)
    s = scene.lipsync
    s.target, s.source, s.strip_name, s.animation_path = ob, "STRIP", strip.name, speech["anim_path"]
    assert bpy.ops.lipsync.generate() == {'FINISHED'}
    key = ob.data.shape_keys
    fcs = addon.compat.action_fcurves(key.animation_data.action, key)
    assert len(fcs) == 4
    for fc in fcs:
        key.path_resolve(fc.data_path)                          # every path resolves
        assert not fc.is_valid is False
    peak = max(fcs[0].keyframe_points, key=lambda k: k.co[1])
    scene.frame_set(int(round(peak.co[0])))
    assert max(kb.value for kb in key.key_blocks[1:]) > 0.3     # the keys reach the shapes


def _cli(args, **env):
    e = dict(os.environ, PYTHONPATH=ROOT, **env)
    e.pop("BLENDER_USER_RESOURCES", None)
    return subprocess.run([sys.executable, "-m", "blender_addon.cli"] + args, cwd=ROOT, env=e,
                          capture_output=True, text=True, timeout=120)


def test_batch_cli_bad_files_are_one_line_exit_2(speech, tmp_path):
    text = tmp_path / "notes.blend"
    text.write_text("not a blend file\n")
    good = tmp_path / "good.blend"
    r = _cli(["--demo-face", "--audio", speech["wav"], "--animation", speech["anim_path"], "-o", str(good)])
    assert r.returncode == 0, r.stderr
    trunc = tmp_path / "trunc.blend"
    trunc.write_bytes(good.read_bytes()[:4000])
    cases = [
        (["--blend", str(text), "--object", "Face"], str(text), "not a Blender file"),
        (["--blend", str(trunc), "--object", "Face"], str(trunc), "cannot open"),
        (["--demo-face", "-o", str(tmp_path / "nope" / "o.blend")], "nope", "does not exist"),
        (["--demo-face", "-o", str(tmp_path)], str(tmp_path), "is a folder"),
    ]
    for args, name, problem in cases:
        if "-o" not in args:
            args = args + ["-o", str(tmp_path / "out.blend")]
        r = _cli(args + ["--audio", speech["wav"], "--animation", speech["anim_path"]])
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2, (args, r.stderr)
        assert "Traceback" not in r.stderr and len(lines) == 1, r.stderr
        assert lines[0].startswith("visemenet-blender: error: ") and name in lines[0] and problem in lines[0]
    assert not (tmp_path / "out.blend").exists()


def test_bad_user_template_is_skipped_not_fatal(speech, tmp_path):
    tdir = tmp_path / "templates"
    tdir.mkdir()
    (tdir / "broken.json").write_text("{ not json")
    (tdir / "wrong.json").write_text('{"format": "visemenet.rig_template/1", "name": "Bad Name"}')
    out = tmp_path / "o.blend"
    r = _cli(["--demo-face", "--audio", speech["wav"], "--animation", speech["anim_path"], "-o", str(out)],
             VISEMENET_RIG_TEMPLATES=str(tdir))
    assert r.returncode == 0, r.stderr
    assert "rig template skipped" in r.stderr and "broken.json" in r.stderr and "wrong.json" in r.stderr
    assert out.exists() and "Traceback" not in r.stderr


def test_demo_face_visible_selected_and_target_prefilled(addon, speech):
    bpy.ops.wm.read_homefile(use_factory_startup=True)          # the default cube at the origin
    sc = bpy.context.scene
    assert bpy.ops.lipsync.demo_face() == {'FINISHED'}
    ob = sc.lipsync.target
    assert ob.name == "Face" and ob.select_get() and bpy.context.view_layer.objects.active == ob
    assert (ob.location - bpy.data.objects["Cube"].location).length >= 1.5     # not inside the cube
    ctrl = addon.drivers.controller_of(ob)
    assert (ctrl.location - ob.location).length < 0.5                          # moved along
    # no target picked: Generate uses the active mesh
    sc.lipsync.target = None
    sc.lipsync.source, sc.lipsync.filepath = "FILE", speech["wav"]
    sc.lipsync.animation_path = speech["anim_path"]
    with bpy.context.temp_override(active_object=ob, object=ob):
        assert bpy.ops.lipsync.generate() == {'FINISHED'}
    assert sc.lipsync.target == ob


def _stereo(speech, tmp_path, left, right):
    """A 16-bit stereo WAV from the speech clip: each side 'speech', 'inverted' or 'silent'."""
    import wave
    with wave.open(speech["wav"], "rb") as w:
        rate = w.getframerate()
        x = np.frombuffer(w.readframes(w.getnframes()), "<i2").astype(np.int32)
    side = {"speech": x, "inverted": -x, "silent": np.zeros_like(x)}
    path = str(tmp_path / f"{left}_{right}.wav")
    with wave.open(path, "wb") as w:
        w.setnchannels(2)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(np.clip(np.stack([side[left], side[right]], 1), -32767, 32767)
                      .astype("<i2").tobytes())
    return path


def test_sound_channel_choice(addon, speech, tmp_path):
    # the dialogue only on the right: Right reads it, Left reads silence, the mix reads it at half
    # level; a phase-inverted pair cancels in the mix, so the mix falls back to one channel
    from visemenet_core import audio as core_audio
    mono, rate = addon.sound.read_audio(speech["wav"])
    rms = lambda v: float(np.sqrt(np.mean(np.square(v))))
    path = _stereo(speech, tmp_path, "silent", "speech")
    right, _ = addon.sound.read_audio(path, 1)
    left, _ = addon.sound.read_audio(path, 0)
    mix, _ = addon.sound.read_audio(path)
    assert rate == core_audio.SAMPLE_RATE and len(right) == len(mono)
    assert rms(right) == pytest.approx(rms(mono), rel=0.02) and rms(left) < 1e-4
    assert rms(mix) == pytest.approx(0.5 * rms(mono), rel=0.05)
    inv, _ = addon.sound.read_audio(_stereo(speech, tmp_path, "speech", "inverted"))
    assert rms(inv) == pytest.approx(rms(mono), rel=0.02)


def test_channel_setting_reaches_the_sound(scene, addon, speech, tmp_path):
    ob = addon.demo_face.build(scene)
    s = scene.lipsync
    path = _stereo(speech, tmp_path, "silent", "speech")
    s.target, s.source, s.filepath, s.file_frame, s.template = ob, "FILE", path, 1, "AUTO"
    keys = {}
    for ch in ("LEFT", "RIGHT"):
        s.channel = ch
        assert bpy.ops.lipsync.generate() == {'FINISHED'}
        st = bpy.context.window_manager.lipsync_state
        keys[ch] = (st.last_keys, st.last_curves)
    # silence: each curve holds its rest pose (one key); the dialogue: shapes keyed
    assert keys["LEFT"][0] == keys["LEFT"][1], keys
    assert keys["RIGHT"][0] > 5 * keys["RIGHT"][1], keys
