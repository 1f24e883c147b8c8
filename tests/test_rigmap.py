"""Rig templates: names are their ecosystem's, validation errors are clear, applying gives the
expected values (MBP closes the mouth in every template), auto-detection picks the right one."""
import json
import os

import numpy as np
import pytest

from visemenet_core import rigmap
from visemenet_core.schema import CHANNELS, COARTIC, VISEMES

ARKIT52 = """eyeBlinkLeft eyeLookDownLeft eyeLookInLeft eyeLookOutLeft eyeLookUpLeft eyeSquintLeft
eyeWideLeft eyeBlinkRight eyeLookDownRight eyeLookInRight eyeLookOutRight eyeLookUpRight
eyeSquintRight eyeWideRight jawForward jawLeft jawRight jawOpen mouthClose mouthFunnel mouthPucker
mouthLeft mouthRight mouthSmileLeft mouthSmileRight mouthFrownLeft mouthFrownRight mouthDimpleLeft
mouthDimpleRight mouthStretchLeft mouthStretchRight mouthRollLower mouthRollUpper mouthShrugLower
mouthShrugUpper mouthPressLeft mouthPressRight mouthLowerDownLeft mouthLowerDownRight
mouthUpperUpLeft mouthUpperUpRight browDownLeft browDownRight browInnerUp browOuterUpLeft
browOuterUpRight cheekPuff cheekSquintLeft cheekSquintRight noseSneerLeft noseSneerRight tongueOut""".split()
OCULUS = "sil PP FF TH DD kk CH SS nn RR aa E ih oh ou".split()
VRC = ["vrc.v_" + n.lower() for n in OCULUS]


@pytest.fixture(scope="module")
def T():
    return rigmap.load_all()


def test_names_are_the_ecosystems(T):
    assert set(T) == {"jali", "arkit52", "oculus15", "rhubarb", "preston_blair", "vowels", "hand_named",
                      "character_creator", "iclone_direct"}
    assert list(T["jali"].targets) == list(VISEMES + COARTIC)
    assert sorted(T["arkit52"].names) == sorted(ARKIT52) and len(ARKIT52) == 52
    assert "ARFaceAnchor.BlendShapeLocation" in T["arkit52"].source
    assert list(T["oculus15"].names) == OCULUS
    assert sorted(T["oculus15"].name_sets["vrc"].values()) == sorted(VRC)
    assert list(T["rhubarb"].names) == list("ABCDEFGHX")
    assert sorted(T["preston_blair"].names) == sorted("AI E etc FV L MBP O U rest".split())
    assert T["rhubarb"].constant and T["preston_blair"].constant
    assert not T["arkit52"].constant


def anim_with(**vals):
    d = np.zeros((50, len(CHANNELS)))
    d[:, CHANNELS.index("JA")] = 0.5
    d[:, CHANNELS.index("LI")] = 0.5
    for k, v in vals.items():
        d[10:40, CHANNELS.index(k)] = v
    return d


def test_mbp_drives_closure_in_every_template(T):
    d = anim_with(MBP=1.0, lips_MMM=1.0)
    closure = {"jali": ["MBP", "lips_MMM"], "arkit52": ["mouthClose", "mouthPressLeft", "mouthPressRight"],
               "oculus15": ["PP"], "rhubarb": ["A"], "preston_blair": ["MBP"]}
    for name, targets in closure.items():
        out = T[name].apply(d)
        for tg in targets:
            j = T[name].targets.index(tg)
            assert out[25, j] >= 0.8, (name, tg, out[25, j])
            assert out[5, j] <= 1e-9 or T[name].constant, (name, tg)
    # the closing lips are not an open jaw
    ak = T["arkit52"]
    assert ak.apply(d)[25, ak.targets.index("jawOpen")] == 0


def test_arkit_values_follow_weights(T):
    ak = T["arkit52"]
    d = anim_with(Ah=0.8)
    out = ak.apply(d)
    ctrl = ak.controls[ak.targets.index("jawOpen")]
    w = dict(ctrl.inputs)["Ah"]
    assert out[25, ak.targets.index("jawOpen")] == pytest.approx(0.8 * w)   # JA at neutral 0.5
    # style: JA doubles jaw opening (clamped), strength and gains scale it
    d[:, CHANNELS.index("JA")] = 1.0
    assert ak.apply(d)[25, ak.targets.index("jawOpen")] == pytest.approx(min(1, 0.8 * w * 2))
    assert ak.apply(d, ja_gain=0.5)[25, ak.targets.index("jawOpen")] == pytest.approx(0.8 * w)


def test_oculus_rest_and_vowel(T):
    oc = T["oculus15"]
    out = oc.apply(anim_with(Ah=1.0))
    assert out[25, oc.targets.index("aa")] == 1.0
    assert out[25, oc.targets.index("sil")] == 0.0 and out[2, oc.targets.index("sil")] == 1.0


def test_rhubarb_one_shape_at_a_time(T):
    rh = T["rhubarb"]
    assert rh.select["min_hold_s"] == pytest.approx(0.04)
    d = anim_with(Ah=0.9)
    d[40:43, CHANNELS.index("FV")] = 1.0          # 30 ms: shorter than the 40 ms minimum hold
    d[20:23, CHANNELS.index("MBP")] = 1.0         # 30 ms too, but a closure always shows
    out = rh.apply(d)
    assert np.all(out.sum(axis=1) == 1)
    seq = rigmap.shape_sequence(rh, d)
    # the short A stays; the short G shows for the minimum hold, over the start of the rest
    assert seq == [(0.0, "X"), (pytest.approx(0.10), "D"), (pytest.approx(0.20), "A"),
                   (pytest.approx(0.23), "D"), (pytest.approx(0.40), "G"), (pytest.approx(0.44), "X")]


def test_rhubarb_short_shape_between_two_others(T):
    """A 20 ms shape between two longer ones shows for the minimum hold, centred on its own
    frames (one frame of the shape before it, one of the shape after it); before a closure, which
    must not lose frames, it takes them all from the shape before it."""
    rh = T["rhubarb"]
    d = anim_with(Ah=0.9)                             # D over frames 10-40
    d[25:27, CHANNELS.index("Eh")] = 1.0              # 20 ms of C inside it
    seq = rigmap.shape_sequence(rh, d)
    assert (pytest.approx(0.24), "C") in seq and (pytest.approx(0.28), "D") in seq
    d[27:30, CHANNELS.index("MBP")] = 1.0             # a closure right after the C
    seq = rigmap.shape_sequence(rh, d)
    assert (pytest.approx(0.23), "C") in seq and (pytest.approx(0.27), "A") in seq


def test_rhubarb_shape_is_the_strongest_input_not_the_sum(T):
    # B is fed by many tongue visemes; their sum must not outvote one clear C (Eh)
    rh = T["rhubarb"]
    d = anim_with(Eh=0.6, S=0.4, LNTD=0.4, GK=0.4)
    assert rigmap.shape_sequence(rh, d)[1] == (pytest.approx(0.10), "C")


def test_detect_each_ecosystem(T):
    assert rigmap.detect(["Basis"] + list(VISEMES + COARTIC), T).template.name == "jali"
    m = rigmap.detect(["Basis"] + ARKIT52, T)
    assert m.template.name == "arkit52" and not m.missing
    assert rigmap.detect(["Basis"] + OCULUS, T).template.name == "oculus15"
    m = rigmap.detect(["Basis"] + VRC + ["Blink"], T)
    assert m.template.name == "oculus15" and m.name_set == "vrc" and m.name_map["aa"] == "vrc.v_aa"
    assert rigmap.detect(list("ABCDEFGHX"), T).template.name == "rhubarb"
    m = rigmap.detect(["Basis", "Ah", "MBP", "jawOpen"], T)
    assert m.summary().startswith(f"{m.matched} of {len(m.required)}")
    part = rigmap.match(T["jali"], ["Ah", "MBP", "ShChZh"])
    assert part.matched == 3 and "Eh" in part.missing and len(part.missing) == 26


def test_case_insensitive_names(T):
    m = rigmap.match(T["arkit52"], [n.upper() for n in ARKIT52])
    assert not m.missing and m.name_map["jawOpen"] == "JAWOPEN"


def write(tmp_path, d):
    p = tmp_path / "t.json"
    p.write_text(json.dumps(d))
    return str(p)


GOOD = {"format": "visemenet.rig_template/1", "name": "mine", "controls": [{"target": "Open", "from": {"Ah": 1}}]}


@pytest.mark.parametrize("patch,msg", [
    ({"format": "x"}, "'format'"),
    ({"name": "Bad Name"}, "'name'"),
    ({"controls": []}, "'controls'"),
    ({"controls": [{"target": "Open", "from": {"Nope": 1}}]}, "unknown channel 'Nope'"),
    ({"controls": [{"target": "Open", "from": {"Ah": "x"}}]}, "weight of 'Ah'"),
    ({"controls": [{"target": "Open", "from": {"Ah": 1}, "kind": "mesh"}]}, "'kind'"),
    ({"controls": [{"target": "Open", "from": {"Ah": 1}, "clamp": [1, 0]}]}, "'clamp'"),
    ({"controls": [{"target": "Open", "from": {"Ah": 1}, "kind": "bone"}]}, "needs 'bone'"),
    ({"controls": [{"target": "Open", "from": {"Ah": 1}, "wat": 1}]}, "unknown field"),
    ({"controls": [{"target": "O", "from": {"Ah": 1}}, {"target": "O", "from": {"Aa": 1}}]}, "twice"),
    ({"interpolation": "constant"}, "needs 'select'"),
])
def test_validation_errors(tmp_path, patch, msg):
    with pytest.raises(rigmap.RigTemplateError) as e:
        rigmap.load(write(tmp_path, dict(GOOD, **patch)))
    assert msg in str(e.value) and "t.json" in str(e.value)


def test_custom_template_bone_and_gamma(tmp_path):
    d = dict(GOOD, controls=[
        {"target": "Open", "from": {"Ah": 1}, "gamma": 2.0},
        {"target": "jaw", "kind": "bone", "bone": "jaw", "property": "rotation_euler", "index": 0,
         "scale": 0.4, "from": {"Ah": 0.5, "Aa": 0.5}}])
    t = rigmap.load(write(tmp_path, d))
    out = t.apply(anim_with(Ah=0.5))
    assert out[25, 0] == pytest.approx(0.25) and out[25, 1] == pytest.approx(0.25)
    assert t.controls[1].scale == 0.4 and t.controls[1].bone == "jaw"


def test_broken_json(tmp_path):
    p = tmp_path / "b.json"
    p.write_text("{oops")
    with pytest.raises(rigmap.RigTemplateError, match="not valid JSON"):
        rigmap.load(str(p))


VROID = "Fcl_MTH_A Fcl_MTH_I Fcl_MTH_U Fcl_MTH_E Fcl_MTH_O Fcl_MTH_Close Fcl_MTH_Joy Fcl_EYE_Close".split()


@pytest.mark.parametrize("names,template,name_set", [
    (["Basis"] + VROID, "vowels", None),
    (["Basis", "A", "I", "U", "E", "O", "M"], "vowels", "vowels"),          # not the 2D chart
    (["Basis", "aa", "ih", "ou", "ee", "oh", "Blink"], "vowels", "VRM 1.0"),
    (["Basis", "あ", "い", "う", "え", "お"], "vowels", "MMD"),
    (["Basis", "MouthOpen", "Smile", "LipsTogether", "OO", "Wide"], "hand_named", None),
    (["Basis", "mouth_open", "lips closed", "PUCKER", "spread"], "hand_named", None),
])
def test_detect_vowel_vrm_and_hand_named_rigs(T, names, template, name_set):
    m = rigmap.detect(names, T)
    assert (m.template.name, m.name_set) == (template, name_set)
    assert not m.template.constant
    if template == "vowels" and name_set not in ("VRM 1.0", "MMD"):     # those presets have no closure
        assert m.covers_mouth and m.name_map["Fcl_MTH_Close"] in ("Fcl_MTH_Close", "M")
    if template == "hand_named":
        assert m.covers_mouth and m.matched >= 4


def test_vowel_rig_drives_open_spread_and_closure(T):
    """A I U E O M: A opens on Ah, I spreads on Ee, M closes on MBP (the 2D chart drove none)."""
    m = rigmap.detect(["A", "I", "U", "E", "O", "M"], T)
    t = m.template
    vals = t.apply(anim_with(Ah=1.0))[25]
    assert vals[t.targets.index("Fcl_MTH_A")] > 0.9
    assert t.apply(anim_with(Ee=1.0))[25][t.targets.index("Fcl_MTH_I")] > 0.5
    assert t.apply(anim_with(MBP=1.0))[25][t.targets.index("Fcl_MTH_Close")] == 1.0


def test_every_template_covers_the_mouth_on_its_own_names(T):
    """Each template's closure and open controls exist and are found on its own names; a 2D chart
    never wins a 3D rig by a few shared letters."""
    for t in T.values():
        assert rigmap.closure_targets(t) and rigmap.open_targets(t), t.name
        assert rigmap.match(t, t.names).covers_mouth, t.name
    m = rigmap.detect(["E", "O", "U", "Blink"], T)           # a partial vowel rig, no closure/open
    assert not m.covers_mouth


def test_aliases_validated(tmp_path):
    d = {"format": rigmap.TEMPLATE_FORMAT, "name": "x", "controls": [{"target": "a", "from": {"Ah": 1}, "aliases": "b"}]}
    with pytest.raises(rigmap.RigTemplateError, match="aliases"):
        rigmap.parse(d, "x.json")


def _shapes(T, letters):
    """The rhubarb template's choice for a frame-per-letter base (one input at 1 per frame)."""
    rh = T["rhubarb"]
    base = np.zeros((len(letters), len(rh.controls)))
    for i, ch in enumerate(letters):
        base[i, rh.targets.index(ch)] = 1.0
    return "".join(rh.targets[k] for k in rigmap.select_shapes(rh, base, 100.0).argmax(axis=1))


def test_rhubarb_short_shape_grows_centred_on_where_it_was(T):
    """A shape shorter than the hold (4 frames at 100 fps) takes half the missing frames from the
    run before it and half from the run after it, so it stays where the sound was."""
    assert _shapes(T, "DDDDDDDDBBCCCCCCCC") == "DDDDDDDBBBBCCCCCCC"
    assert _shapes(T, "DDDDDDDDBCCCCCCCC") == "DDDDDDDBBBBCCCCCC"     # 3 missing: 1 before, 2 after


def test_rhubarb_hold_takes_from_the_side_that_can_give(T):
    """A closure never gives frames, a run before keeps a hold, the clip's last run keeps a hold;
    when one side cannot give, the other gives all; when neither can, the short run merges into
    the run before it."""
    assert _shapes(T, "DDDDDDDDAABCCCCCCCC") == "DDDDDDDDAABBBBCCCCC"     # after a closure: all after
    assert _shapes(T, "XXXXXXXXXXBCCCC") == "XXXXXXXBBBBCCCC"         # before the clip's last run
    assert _shapes(T, "DDDDDBAAAAAA") == "DDDDDDAAAAAA"               # neither side: merged
    assert _shapes(T, "DDDDDDDDAACCCCCC") == "DDDDDDDDAACCCCCC"       # a short closure shows as it is


def _old_hold(choice, hold, keep):
    """The minimum hold before round 29 (select_shapes' loop then), for the comparison below."""
    out, T = list(choice), len(choice)

    def run_end(a):
        b = a
        while b < T and out[b] == out[a]:
            b += 1
        return b
    t, prev = 0, None
    while t < T:
        u = run_end(t)
        if u - t >= hold or out[t] in keep or prev is None:
            prev, t = out[t], u
            continue
        v = run_end(u) if u < T else u
        spare = v - t > hold if v < T else v - t >= 2 * hold
        if u < T and out[u] not in keep and spare:
            out[u:t + hold] = [out[t]] * (t + hold - u)
            prev, t = out[t], t + hold
        else:
            out[t:u] = [prev] * (u - t)
            t = run_end(u) if u < T and out[u] == prev else u
    return out


def _random_choices(n, shapes, seed=3):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        runs = rng.integers(1, 9, size=rng.integers(1, 30))
        yield np.repeat(rng.integers(0, shapes, size=len(runs)), runs)


def test_rhubarb_hold_leaves_no_short_run_and_loses_no_long_one(T):
    """On random choices: every run but a closure's and the clip's first is at least the hold,
    every frame keeps a shape that was chosen, and (centred) every run of the input that was at
    least the hold still shows on its own frames (it gives at most hold - 1 of them to a short
    neighbour on either side), a closure on all of them."""
    rh = T["rhubarb"]
    keep = {rh.targets.index("A")}
    for choice in _random_choices(300, len(rh.targets)):
        for centre in (True, False):
            out = rigmap.hold_runs(choice, 4, keep, centre)
            assert out.shape == choice.shape and set(out) <= set(choice)
            edges = np.flatnonzero(np.r_[True, out[1:] != out[:-1], True])
            for a, b in zip(edges[1:-1], edges[2:]):
                assert b - a >= 4 or out[a] in keep, (choice, out)
        out = rigmap.hold_runs(choice, 4, keep)
        edges = np.flatnonzero(np.r_[True, choice[1:] != choice[:-1], True])
        for a, b in zip(edges[:-1], edges[1:]):
            if choice[a] in keep:
                assert np.all(out[a:b] == choice[a]), (choice, out)
            elif b - a >= 4:
                assert np.any(out[a:b] == choice[a]), (choice, out)


def test_rhubarb_hold_without_centring_is_the_old_rule(T):
    """centre=False is the minimum hold as it was before round 29, on random choices."""
    for hold in (1, 3, 4, 6):
        for choice in _random_choices(300, 5, seed=hold):
            assert rigmap.hold_runs(choice, hold, {0}, centre=False).tolist() == _old_hold(choice, hold, {0})


def test_rhubarb_ih_shows_the_mouth_its_neighbour_viseme_agrees_on(T):
    """Ih may show as B or C (the kit's table); it feeds both, and the next strongest viseme
    decides: beside Eh (C only) it is C, beside Ee (B only) B, alone the first (B)."""
    rh = T["rhubarb"]
    assert rigmap.shape_sequence(rh, anim_with(Ih=0.8, Eh=0.3))[1] == (pytest.approx(0.10), "C")
    assert rigmap.shape_sequence(rh, anim_with(Ih=0.8, Ee=0.3))[1] == (pytest.approx(0.10), "B")
    assert rigmap.shape_sequence(rh, anim_with(Ih=0.8))[1] == (pytest.approx(0.10), "B")
    # a stronger Eh is C and a stronger Ee B as before: the runner-up only breaks ties
    assert rigmap.shape_sequence(rh, anim_with(Ih=0.5, Ee=0.8, Eh=0.7))[1] == (pytest.approx(0.10), "B")


def test_runner_up_is_the_second_strongest_weighted_input(T):
    rh = T["rhubarb"]
    d = anim_with(Ih=0.8, Eh=0.3, S=0.5)
    second = rigmap.runner_up_values(rh, d)[20]
    assert second[rh.targets.index("B")] == pytest.approx(0.5)      # S, under Ih
    assert second[rh.targets.index("C")] == pytest.approx(0.3)      # Eh, under Ih
    assert second[rh.targets.index("A")] == 0.0                     # one input: no runner-up
