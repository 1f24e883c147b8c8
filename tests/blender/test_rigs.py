"""Rigs that match none of the big ecosystems still get a lip-sync: VRoid / VRM vowel faces,
five-vowel + M rigs and hand-named rigs are auto-detected (never as a 2D chart), and their
closure and open shapes are both keyed."""
import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

VROID = ["Fcl_MTH_A", "Fcl_MTH_I", "Fcl_MTH_U", "Fcl_MTH_E", "Fcl_MTH_O", "Fcl_MTH_Close",
         "Fcl_MTH_Joy", "Fcl_EYE_Close", "Fcl_BRW_Angry"]
VOWELS = ["A", "I", "U", "E", "O", "M"]
HAND = ["MouthOpen", "Smile", "LipsTogether", "OO", "Wide"]


def named_mesh(scene, name, keys):
    """A small mesh with the given shape keys (each moves the vertices a little)."""
    me = bpy.data.meshes.new(name)
    me.from_pydata([(0, 0, 0), (1, 0, 0), (1, 0, 1), (0, 0, 1)], [], [(0, 1, 2, 3)])
    ob = bpy.data.objects.new(name, me)
    scene.collection.objects.link(ob)
    ob.shape_key_add(name="Basis", from_mix=False)
    for i, k in enumerate(keys):
        kb = ob.shape_key_add(name=k, from_mix=False)
        kb.data[i % 4].co.y = 0.1
        kb.value = 0.0
    return ob


def generate(scene, addon, speech, ob):
    strip = addon.compat.strips_top(scene).new_sound(name="ada", filepath=speech["wav"], channel=1,
                                                     frame_start=1)
    s = scene.lipsync
    s.target, s.source, s.strip_name, s.template = ob, "STRIP", strip.name, "AUTO"
    s.animation_path = speech["anim_path"]
    assert bpy.ops.lipsync.generate() == {'FINISHED'}
    ad = ob.data.shape_keys.animation_data
    peaks = {}
    for fc in addon.compat.action_fcurves(ad.action, ob.data.shape_keys):
        co = np.zeros(2 * len(fc.keyframe_points), np.float32)
        fc.keyframe_points.foreach_get("co", co)
        peaks[fc.data_path.split('"')[1]] = float(co[1::2].max())
    return peaks


@pytest.mark.parametrize("keys,template,closure,opening", [
    (VROID, "vowels", "Fcl_MTH_Close", "Fcl_MTH_A"),
    (VOWELS, "vowels", "M", "A"),
    (HAND, "hand_named", "LipsTogether", "MouthOpen"),
])
def test_unmatched_rigs_detected_and_driven(scene, addon, speech, keys, template, closure, opening):
    ob = named_mesh(scene, "Char", keys)
    m = addon.rigs.resolve(ob, "AUTO")
    assert m.template.name == template and not m.template.constant and m.match.covers_mouth
    lines = addon.rigs.describe(m)
    assert any(line.startswith("Keys: ") and closure in line and opening in line for line in lines)
    peaks = generate(scene, addon, speech, ob)
    # closure and open both really move; smooth keys (not 0/1 pops)
    assert peaks[closure] > 0.5 and peaks[opening] > 0.3
    if template == "vowels":
        assert peaks[keys[1]] > 0.1                               # I (spread) driven too
        assert "Fcl_EYE_Close" not in peaks and "Joy" not in str(peaks)
    fc = next(iter(addon.compat.action_fcurves(ob.data.shape_keys.animation_data.action, ob.data.shape_keys)))
    assert fc.keyframe_points[0].interpolation == 'BEZIER'
