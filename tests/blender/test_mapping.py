"""The shape-key mapping table (issue 14): a rig that matches no template gets the table, the
animator maps its shape keys (here through the property and operator API, as the panel does),
Generate keys the mapped shapes, Save as Template writes a template file that auto-detection
and the batch CLI (--template PATH.json) then use with the same keys."""
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from visemenet_core import rigmap  # noqa: E402

from test_rigs import generate, named_mesh  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
# names no template knows (not even hand_named's aliases)
ODD = ["Jaw_Drop", "Lips_Seal", "Ooh", "Ee_Spread", "Brow_Up"]


def run_cli(args):
    env = dict(os.environ, PYTHONPATH=ROOT)
    env.pop("BLENDER_USER_RESOURCES", None)
    return subprocess.run([sys.executable, "-m", "blender_addon.cli"] + args, cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=180)


def row(s, control):
    return next(r for r in s.table().rows if r.control == control)


def keys_by_shape(addon, key):
    out = {}
    for fc in addon.compat.action_fcurves(key.animation_data.action, key):
        co = np.zeros(2 * len(fc.keyframe_points), np.float32)
        fc.keyframe_points.foreach_get("co", co)
        out[fc.data_path.split('"')[1]] = co.reshape(-1, 2)
    return out


def map_odd_rig(s):
    # the operator (as a script would) and the row properties (as the panel's fields do)
    assert bpy.ops.lipsync.mapping_set(control="MouthOpen", shape_key="Jaw_Drop") == {'FINISHED'}
    assert bpy.ops.lipsync.mapping_set(control="LipsTogether", shape_key="Lips_Seal") == {'FINISHED'}
    row(s, "OO").shape_key = "Ooh"
    row(s, "Wide").shape_key = "Ee_Spread"
    row(s, "Wide").weight = 0.5
    row(s, "Smile").enabled = False


def test_unmatched_rig_mapped_saved_and_used_by_the_cli(scene, addon, speech, tmp_path):
    ob = named_mesh(scene, "Char", ODD)
    assert addon.rigs.resolve(ob, "AUTO").matched == 0          # really unmatched
    s = scene.lipsync
    s.template = "AUTO"
    s.target = ob                                                 # picking it fills the table
    t = ob.lipsync_mapping                                        # the table lives on the face
    assert s.table() == t and s.table_is_current() and t.unmatched and t.template == "hand_named"
    assert [r.control for r in t.rows] == [c.target for c in rigmap.get("hand_named").controls]
    assert all(r.shape_key == "" for r in t.rows) and not t.edited
    # nothing mapped yet: one line that points at the table, nothing written
    strip = addon.compat.strips_top(scene).new_sound(name="ada", filepath=speech["wav"], channel=1,
                                                     frame_start=1)
    s.source, s.strip_name, s.animation_path = "STRIP", strip.name, speech["anim_path"]
    with pytest.raises(RuntimeError) as e:
        bpy.ops.lipsync.generate()
    msg = str(e.value).strip()
    assert "Mapping table" in msg and "\n" not in msg and ob.data.shape_keys.animation_data is None
    for st in list(addon.compat.strips(scene)):
        addon.compat.strips_top(scene).remove(st)

    map_odd_rig(s)
    assert t.edited
    peaks = generate(scene, addon, speech, ob)                    # Generate through the operator
    assert set(peaks) == {"Jaw_Drop", "Lips_Seal", "Ooh", "Ee_Spread"}       # Brow_Up, Smile: not keyed
    assert peaks["Lips_Seal"] > 0.5 and peaks["Jaw_Drop"] > 0.3 and peaks["Ooh"] > 0.1
    assert 0.05 < peaks["Ee_Spread"] <= 0.5 + 1e-6                # weight 0.5: at most half way
    # the weight halves the control exactly (same job with weight 1 for comparison)
    job = addon.job.prepare(scene, ob, s.to_settings(), strip_name=s.strip_name)
    half = addon.job.compute(job)
    row(s, "Wide").weight = 1.0
    full = addon.job.compute(addon.job.prepare(scene, ob, s.to_settings(), strip_name=s.strip_name))
    j = [c.target for c in job.match.template.controls].index("Wide")
    assert full.values[:, j].max() > 0.3
    np.testing.assert_allclose(half.values[:, j], 0.5 * full.values[:, j], atol=1e-9)
    row(s, "Wide").weight = 0.5
    panel_keys = keys_by_shape(addon, ob.data.shape_keys)

    # Save as Template: a valid template of the rig's own names in the user's template folder
    assert bpy.ops.lipsync.mapping_save(name="odd_char", label="Odd character") == {'FINISHED'}
    path = bpy.context.window_manager.lipsync_state.last_template_file
    assert os.path.dirname(path) == addon.rigs.user_template_dir()
    assert path.startswith(os.environ["BLENDER_USER_RESOURCES"])
    saved = rigmap.load(path)
    assert json.load(open(path, encoding="utf-8"))["format"] == "visemenet.rig_template/1"
    assert {c.target for c in saved.controls} == {"Jaw_Drop", "Lips_Seal", "Ooh", "Ee_Spread"}
    assert saved.label == "Odd character" and "hand_named" in saved.source
    assert not [f for f in os.listdir(os.path.dirname(path)) if f.endswith(".tmp")]
    # from now on auto-detection knows this rig, and the panel uses the saved template
    m = addon.rigs.resolve(ob, "AUTO")
    assert m.template.name == "odd_char" and m.match.covers_mouth and not m.missing
    assert s.template == "odd_char" and t.template == "odd_char"
    assert all(r.shape_key == r.control for r in t.rows)

    # the batch CLI with that file gives the same keys as the panel's table
    for st in list(addon.compat.strips(scene)):
        addon.compat.strips_top(scene).remove(st)
    ob.data.shape_keys.animation_data_clear()
    scene_path = str(tmp_path / "odd.blend")
    bpy.ops.wm.save_as_mainfile(filepath=scene_path)
    out = str(tmp_path / "odd_out.blend")
    r = run_cli(["--blend", scene_path, "--object", "Char", "--audio", speech["wav"],
                 "--animation", speech["anim_path"], "--template", path, "-o", out])
    assert r.returncode == 0, r.stderr
    assert "(odd_char)" in r.stdout
    bpy.ops.wm.open_mainfile(filepath=out)
    cli_keys = keys_by_shape(addon, bpy.data.objects["Char"].data.shape_keys)
    assert cli_keys.keys() == panel_keys.keys()
    for k in panel_keys:
        np.testing.assert_array_equal(cli_keys[k], panel_keys[k])


def test_cli_template_file_errors_are_one_line(tmp_path, speech):
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "visemenet.rig_template/1", "name": "Bad Name", "controls": []}')
    for arg, want in ((str(tmp_path / "none.json"), "template file not found"),
                      (str(bad), "'name' must be a lower-case identifier")):
        r = run_cli(["--demo-face", "--audio", speech["wav"], "--template", arg,
                     "-o", str(tmp_path / "x.blend")])
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(lines) == 1 and want in lines[0], r.stderr
        assert lines[0].startswith("visemenet-blender: error: ") and "Traceback" not in r.stderr
    assert not os.path.exists(tmp_path / "x.blend")


def test_table_prefilled_by_detection_and_user_errors(scene, addon, speech):
    # a detected rig: the table holds the template's controls with the rig's names
    ob = addon.demo_face.build(scene, naming="arkit52", controller=False)
    s = scene.lipsync
    s.template, s.target = "AUTO", ob
    assert s.table().template == "arkit52" and not s.table().unmatched
    assert row(s, "jawOpen").shape_key == "jawOpen" and row(s, "mouthClose").shape_key == "mouthClose"
    # the keys of an untouched table are exactly those of plain detection
    table = addon.job.prepare(scene, ob, s.to_settings(), filepath=speech["wav"])
    plain = addon.job.prepare(scene, ob, s.to_settings().__class__(template="AUTO"), filepath=speech["wav"])
    assert table.match.name_map == plain.match.name_map
    assert [c for c in table.match.template.controls] == [c for c in plain.match.template.controls]
    # mistakes the animator can make: one line each, nothing written
    s.source, s.filepath, s.animation_path = "FILE", speech["wav"], speech["anim_path"]
    row(s, "mouthFunnel").shape_key = "jawOpen"                   # the same key twice
    with pytest.raises(RuntimeError) as e:
        bpy.ops.lipsync.generate()
    assert "picked for both" in str(e.value) and "\n" not in str(e.value).strip()
    row(s, "mouthFunnel").shape_key = "noSuchKey"
    with pytest.raises(RuntimeError) as e:
        bpy.ops.lipsync.generate()
    assert "'noSuchKey' (for mouthFunnel) is not a shape key of" in str(e.value)
    with pytest.raises(RuntimeError) as e:
        bpy.ops.lipsync.mapping_set(control="NoSuchControl", shape_key="jawOpen")
    assert "No row 'NoSuchControl'" in str(e.value)
    with pytest.raises(RuntimeError) as e:
        bpy.ops.lipsync.mapping_set(control="jawOpen", shape_key="Typo")
    assert "'Typo' is not a shape key of" in str(e.value)
    with pytest.raises(RuntimeError) as e:
        bpy.ops.lipsync.mapping_save(name="jali")                 # a bundled name
    assert "bundled" in str(e.value)
    assert ob.data.shape_keys.animation_data is None and not bpy.data.actions
    # Detect Mapping puts the detected names back
    assert bpy.ops.lipsync.mapping_detect() == {'FINISHED'}
    assert row(s, "mouthFunnel").shape_key == "mouthFunnel" and not s.table().edited
    assert bpy.ops.lipsync.generate() == {'FINISHED'}


def test_each_face_keeps_its_own_table(scene, addon, tmp_path):
    """Two characters in one scene: switching the Target back and forth keeps each face's
    edited rows (the table is saved with the face object), also through save and reload."""
    a = named_mesh(scene, "A", ODD)
    b = named_mesh(scene, "B", ["MouthOpen", "LipsTogether", "Wide", "OO"])
    s = scene.lipsync
    s.template, s.target = "hand_named", a      # (AUTO would find the template saved above)
    map_odd_rig(s)
    s.target = b
    assert s.table().template == "hand_named" and row(s, "MouthOpen").shape_key == "MouthOpen"
    row(s, "OO").enabled = False
    s.target = a
    assert row(s, "MouthOpen").shape_key == "Jaw_Drop" and row(s, "Wide").weight == 0.5
    path = str(tmp_path / "two.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    s = bpy.context.scene.lipsync
    assert s.target.name == "A" and row(s, "LipsTogether").shape_key == "Lips_Seal"
    s.target = bpy.data.objects["B"]
    assert not row(s, "OO").enabled and s.table().edited


def test_template_dict_round_trip():
    """rigmap.template_to_dict is the inverse of parse for every bundled template (what Save as
    Template relies on)."""
    for name, t in rigmap.load_all().items():
        back = rigmap.parse(json.loads(json.dumps(rigmap.template_to_dict(t))))
        back.path = t.path
        assert back == t, name


def test_2d_chart_mapped_and_saved_keeps_one_shape_at_a_time(scene, addon, speech):
    """A 2D mouth chart with its own names, mapped on the Rhubarb template: the saved template's
    rest shape and short-hold list are the rig's names, and it still holds one shape at a time."""
    names = [f"Mouth_{c}" for c in "ABCDEFGHX"]
    ob = named_mesh(scene, "Chart", names)
    s = scene.lipsync
    s.template, s.target = "rhubarb", ob
    for c in "ABCDEFGHX":
        assert bpy.ops.lipsync.mapping_set(control=c, shape_key=f"Mouth_{c}") == {'FINISHED'}
    assert bpy.ops.lipsync.mapping_save(name="chart_2d") == {'FINISHED'}
    saved = rigmap.load(bpy.context.window_manager.lipsync_state.last_template_file)
    assert saved.constant and saved.select["rest"] == "Mouth_X"
    assert set(saved.select.get("keep_short", [])) <= set(names) and saved.select.get("keep_short")
    assert addon.rigs.resolve(ob, "AUTO").template.name == "chart_2d"
    s.source, s.filepath, s.animation_path = "FILE", speech["wav"], speech["anim_path"]
    assert bpy.ops.lipsync.generate() == {'FINISHED'}
    key = ob.data.shape_keys
    for f in range(1, int(speech["seconds"] * 24), 3):
        scene.frame_set(f)
        vals = [key.key_blocks[n].value for n in names]
        assert sorted(vals)[-1] == 1.0 and sum(vals) == 1.0

BLENDER, XVFB = shutil.which("blender"), shutil.which("xvfb-run")


@pytest.mark.skipif(not (BLENDER and XVFB), reason="needs Debian's `blender` binary and xvfb-run")
def test_panel_with_the_table_draws_in_a_real_ui(tmp_path):
    """Debian's Blender 3.4 UI under Xvfb draws the Lip Sync panel of an unmatched rig (the
    table open, one row mapped) without a Python error, and the screenshot is written."""
    script = os.path.join(ROOT, "blender_addon", "screenshot.py")
    blend, out = str(tmp_path / "odd.blend"), tmp_path / "shot"
    out.mkdir()
    env = dict(os.environ)
    env.pop("BLENDER_USER_RESOURCES", None)
    r = subprocess.run([BLENDER, "-b", "--factory-startup", "--python-exit-code", "1", "--python", script,
                        "--", "--prepare", blend, "--audio", os.path.join(ROOT, "examples", "hello.wav"),
                        "--rig", "odd"], capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr[-2000:]
    r = subprocess.run([XVFB, "-a", "-s", "-screen 0 1500x950x24", BLENDER, blend, "-p", "0", "0", "1500",
                        "950", "--python", script, "--", "--out", str(out), "--rig", "odd"],
                       capture_output=True, text=True, timeout=300, env=env)
    log = r.stdout + r.stderr
    assert "screenshots written" in log and "Traceback" not in log and "Error" not in log, log[-3000:]
    assert (out / "blender_mapping.png").stat().st_size > 10000
