"""The schema tables: names, order, counts and phone mappings."""
import json

import numpy as np
import pytest

from visemenet_core import schema as S
from visemenet_core.result import Animation, AnimationFormatError


def test_viseme_order_and_counts():
    assert S.VISEMES == ("Ah", "Aa", "Eh", "Ee", "Ih", "Oh", "Uh", "U", "Eu", "Schwa", "R", "S",
                         "ShChZh", "Th", "JY", "LNTD", "GK", "MBP", "FV", "WA_PEDAL")
    assert len(S.COARTIC) == 9 and len(S.RIG_CONTROLS) == 29 and len(S.CHANNELS) == 31
    assert S.CHANNELS[-2:] == ("JA", "LI") and len(set(S.CHANNELS)) == 31
    assert S.PHONEME_GROUPS[-1] == "sil" and S.N_GROUPS == 21


@pytest.mark.parametrize("phone,pset,groups", [
    ("M", "arpabet", ("MBP",)), ("AY1", "arpabet", ("Ah", "Ih")), ("CH", "arpabet", ("ShChZh",)),
    ("dh", "flite", ("Th",)), ("ng", "festival", ("GK",)), ("pau", "flite", ("sil",)),
    ("tʃ", "ipa", ("ShChZh",)), ("øː", "ipa", ("Eu",)), ("ʁ", "ipa", ("R",)), ("y", "ipa", ("Eu",)),
    ("aI", "espeak", ("Ah", "Ih")), ("S", "espeak", ("ShChZh",)), ("w", "ipa", ("WA_PEDAL",)),
    ("ˈa", "ipa", ("Ah",)), ("ɡ", "ipa", ("GK",)), ("ts", "ipa", ("S",)),
])
def test_phone_to_groups(phone, pset, groups):
    assert tuple(S.PHONEME_GROUPS[g] for g in S.phone_to_groups(phone, pset)) == groups


def test_unknown_phone_is_a_clear_error():
    with pytest.raises(S.PhoneSetError, match="'QQ'.*arpabet"):
        S.phone_to_groups("QQ", "arpabet")
    with pytest.raises(S.PhoneSetError, match="maps to no phoneme group"):
        S.phone_to_groups("☃", "ipa")


def test_every_viseme_has_a_group_and_coartic_targets_exist():
    for v, segs in S.GROUP_IPA.items():
        assert segs, v
        for s in segs:
            assert S.PHONEME_GROUPS[S.phone_to_groups(s, "ipa")[0]] == v
    for v, pairs in S.VISEME_COARTIC.items():
        assert v in S.VISEMES and all(c in S.COARTIC for c, _ in pairs)


def test_animation_json_contract(tmp_path):
    rng = np.random.default_rng(0)
    dense = rng.random((50, 31)).astype(np.float32)
    a = Animation(dense, source="x.wav", keys={"MBP": np.array([[0.0, 0.0], [0.1, 1.0]])})
    p = tmp_path / "a.json"
    a.to_json(str(p))
    d = json.loads(p.read_text())
    assert d["schema"] == "visemenet.animation/1" and d["source"] == "x.wav"
    assert d["fps"] == 100 and d["duration"] == 0.5 and d["channels"] == list(S.CHANNELS)
    assert len(d["dense"]) == 50 and len(d["dense"][0]) == 31
    assert d["keys"]["MBP"] == [[0.0, 0.0], [0.1, 1.0]]
    b = Animation.load(str(p))
    assert np.abs(b.dense - dense).max() < 1e-4 and b.source == "x.wav"
    d["extra_field"] = {"ok": True}                           # extra fields are allowed
    assert Animation.from_dict(d).n_frames == 50


def test_animation_values_clipped_and_csv():
    a = Animation(np.full((3, 31), 1.5, np.float32))
    assert a.dense.max() == 1.0
    lines = a.to_csv().strip().split("\n")
    assert lines[0].split(",") == ["time"] + list(S.CHANNELS) and len(lines) == 4
    assert lines[2].startswith("0.01,1.0000")


def test_animation_bad_files(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    with pytest.raises(AnimationFormatError, match="not valid JSON"):
        Animation.load(str(p))
    p.write_text(json.dumps({"schema": "other/2"}))
    with pytest.raises(AnimationFormatError, match="schema"):
        Animation.load(str(p))
