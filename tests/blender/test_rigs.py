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
# Character Creator 4 / CC3+ and CC3 lip shapes as CC/iC Blender Tools lists them (vars.py), with a
# few of the other morphs such a head has; iClone's 15 '1:1 Direct' visemes
CC4 = ["V_Open", "V_Explosive", "V_Dental_Lip", "V_Tight_O", "V_Tight", "V_Wide", "V_Affricate",
       "V_Lip_Open", "V_Tongue_up", "V_Tongue_Out", "Jaw_Open", "Mouth_Smile_L", "Eye_Blink_L"]
CC3 = ["Open", "Explosive", "Dental_Lip", "Tight-O", "Tight", "Wide", "Affricate", "Lip_Open",
       "Tongue_up", "Tongue_Curl-U", "Eye_Blink_L"]
DIRECT = ["AE", "Ah", "B_M_P", "Ch_J", "EE", "Er", "F_V", "IH", "K_G_H_NG", "Oh", "R", "S_Z",
          "T_L_D_N", "TH", "W_OO"]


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
    (CC4, "character_creator", "V_Explosive", "V_Open"),
    (CC3, "character_creator", "Explosive", "Open"),
    (DIRECT, "iclone_direct", "B_M_P", "Ah"),
    (["あ", "い", "う", "え", "お", "ん", "まばたき"], "vowels", "ん", "あ"),   # an MMD model with ん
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
    if template in ("vowels", "character_creator"):
        assert peaks[keys[1 if template == "vowels" else 5]] > 0.1      # I / Wide (spread) driven too
        assert "Fcl_EYE_Close" not in peaks and "Joy" not in str(peaks)
    fc = next(iter(addon.compat.action_fcurves(ob.data.shape_keys.animation_data.action, ob.data.shape_keys)))
    assert fc.keyframe_points[0].interpolation == 'BEZIER'


@pytest.mark.parametrize("keys,name_set", [(["aa", "ih", "ou", "ee", "oh", "blink"], "VRM 1.0"),
                                           (["あ", "い", "う", "え", "お", "まばたき"], "MMD")])
def test_vowel_sets_without_a_closure(scene, addon, speech, keys, name_set):
    """VRM 1.0 expressions and MMD vowel morphs have no closure shape: detected as the vowels
    template, the vowels keyed, and the panel says the lips will not close (no check mark)."""
    ob = named_mesh(scene, "Char", keys)
    m = addon.rigs.resolve(ob, "AUTO")
    assert m.template.name == "vowels" and m.name_set == name_set and m.matched == 5
    assert not m.match.covers_mouth and "No lip-closure shape: M/B/P stay open" in addon.rigs.describe(m)
    peaks = generate(scene, addon, speech, ob)
    assert set(peaks) == set(keys[:5]) and peaks[keys[0]] > 0.3 and peaks[keys[1]] > 0.1
