"""The Animation JSON contract (result.py), values worked by hand: keys survive a round trip to
4 decimals, a duration that disagrees with frames / fps is refused, channel order is the file's."""
import json

import numpy as np
import pytest

from visemenet_core.result import Animation, AnimationFormatError, DURATION_SLACK
from visemenet_core.schema import CHANNELS


def test_keys_round_trip_to_four_decimals(tmp_path):
    dense = np.zeros((50, len(CHANNELS)), np.float32)
    keys = {"Ah": np.array([[0.0, 0.0], [0.1234, 0.56789], [0.4, 0.98761]])}
    p = str(tmp_path / "a.json")
    Animation(dense=dense, keys=keys).to_json(p)
    d = json.load(open(p))
    assert d["keys"]["Ah"] == [[0.0, 0.0], [0.1234, 0.5679], [0.4, 0.9876]]
    back = Animation.load(p)
    assert np.allclose(back.keys["Ah"], [[0.0, 0.0], [0.1234, 0.5679], [0.4, 0.9876]], atol=1e-12)


def test_duration_must_match_frames(tmp_path):
    base = {"schema": "visemenet.animation/1", "fps": 100, "channels": ["Ah", "MBP"],
            "dense": [[0.1, 0.2]] * 50}                     # 50 frames: 0.5 s
    p = tmp_path / "a.json"
    p.write_text(json.dumps({**base, "duration": 0.5 + DURATION_SLACK - 0.01}))
    assert Animation.load(str(p)).duration == pytest.approx(0.5 + DURATION_SLACK - 0.01)
    p.write_text(json.dumps({**base, "duration": 0.5 + DURATION_SLACK + 0.5}))
    with pytest.raises(AnimationFormatError, match="does not match 50 frames"):
        Animation.load(str(p))


def test_channel_order_is_the_files(tmp_path):
    chans = ["MBP", "Ah", "JA"]
    p = str(tmp_path / "a.json")
    dense = np.array([[1.0, 0.5, 0.25]] * 10, np.float32)
    Animation(dense=dense, channels=chans).to_json(p)
    d = json.load(open(p))
    assert d["channels"] == chans and d["dense"][0] == [1.0, 0.5, 0.25]
    a = Animation.load(p)
    assert a.channel("MBP")[0] == 1.0 and a.channel("JA")[0] == 0.25
