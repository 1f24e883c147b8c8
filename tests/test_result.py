"""The Animation JSON reader: every violation of the contract is an AnimationFormatError that
names the file (never a numpy/KeyError/RecursionError traceback, never NaN accepted)."""
import copy
import json
import random

import numpy as np
import pytest

from visemenet_core.result import Animation, AnimationFormatError
from visemenet_core.schema import CHANNELS


def _good():
    a = Animation(np.random.default_rng(0).random((100, 31)).astype(np.float32), source="x.wav",
                  keys={"MBP": np.array([[0.0, 0.0], [0.5, 1.0]])},
                  activations=np.zeros((100, 29), np.float32),
                  phoneme_groups=np.zeros(100, np.int64))
    return json.loads(a.to_json())


def _set(d, path, value):
    d = copy.deepcopy(d)
    *head, last = path
    t = d
    for k in head:
        t = t[k]
    t[last] = value
    return d


BAD = [
    (("channels",), 31, "channels must be a list"),
    (("channels",), ["Ah"] * 31, "duplicate"),
    (("keys",), [[0, 1]], "keys must be an object"),
    (("fps",), "100", "fps must be a number"),
    (("fps",), True, "fps must be a number"),
    (("fps",), 0, "fps is 0.0"),
    (("fps",), -100, "fps is"),
    (("fps",), float("nan"), "fps is nan"),
    (("duration",), -1, "duration is"),
    (("duration",), 1e12, "duration is"),
    (("duration",), 10 ** 400, "duration is inf"),
    (("duration",), 50.0, "does not match"),
    (("dense", 3, 4), float("nan"), "NaN or infinite"),
    (("dense", 3, 4), float("inf"), "NaN or infinite"),
    (("dense", 3, 4), "0.5", "not numbers"),
    (("dense", 3), [0.5], "not a rectangular array"),
    (("dense",), [[[0.1] * 31]], "dimensions"),
    (("keys", "MBP"), [[1e9, 1.0]], "outside the clip"),
    (("keys", "MBP"), [0.0, 1.0], "dimensions"),
    (("keys", "MBP"), [[0.0, 1.0, 2.0]], "rows must be [time, value]"),
    (("keys", "MBP"), [[0.0, float("nan")]], "NaN"),
    (("keys", "NoSuchShape"), [[0.0, 1.0]], "unknown channel"),
    (("activations",), [[0.1] * 29] * 3, "activations has 3 frames"),
    (("phoneme_groups",), [99] * 100, "phoneme_groups must be"),
    (("phoneme_groups",), [0.5] * 100, "not numbers"),
    (("source",), 7, "source must be"),
    (("meta",), [], "meta must be an object"),
]


@pytest.mark.parametrize("path, value, msg", BAD, ids=[f"{p[0]}-{i}" for i, (p, _, _) in enumerate(BAD)])
def test_bad_fields_are_refused_naming_the_file(tmp_path, path, value, msg):
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(_set(_good(), path, value)))
    with pytest.raises(AnimationFormatError) as ei:
        Animation.load(str(f))
    assert str(f) in str(ei.value) and msg in str(ei.value), str(ei.value)


def test_missing_fields_and_deep_nesting(tmp_path):
    for k in ("channels", "dense", "fps"):
        d = _good()
        del d[k]
        with pytest.raises(AnimationFormatError, match=f"missing field '{k}'"):
            Animation.from_dict(d, "f.json")
    f = tmp_path / "deep.json"
    f.write_text('{"dense": ' + "[" * 50000 + "]" * 50000 + "}")
    with pytest.raises(AnimationFormatError, match="nested too deeply"):
        Animation.load(str(f))


def test_good_file_round_trips_and_empty_lists_are_fine(tmp_path):
    d = _good()
    a = Animation.from_dict(d, "x")
    assert a.n_frames == 100 and a.keys["MBP"].shape == (2, 2)
    d["keys"] = {"MBP": []}
    d["dense"] = []
    d["duration"] = 0.0
    del d["activations"], d["phoneme_groups"]
    b = Animation.from_dict(d, "x")
    assert b.n_frames == 0 and b.keys["MBP"].shape == (0, 2)


def test_writer_streams_the_same_text_and_refuses_nan(tmp_path):
    a = Animation.from_dict(_good())
    assert a.to_json() == json.dumps(a.to_dict(), separators=(",", ":"))
    a.dense[5, 5] = np.nan
    p = tmp_path / "o.json"
    p.write_text("earlier output")
    with pytest.raises(ValueError, match="NaN"):
        a.to_json(str(p))
    assert p.read_text() == "earlier output"


def test_fuzz_reader_raises_only_format_errors():
    """Random mutations of a valid file: the reader accepts it or raises AnimationFormatError."""
    rng = random.Random(15)
    base = _good()
    values = [None, True, -1, 0, 1e308, float("nan"), float("inf"), "x", [], {}, [[]], [1, "a"],
              [[0.0, 0.1]], {"a": 1}, 10 ** 30, [[1e9, 0.0]], [None]]

    def paths(d, prefix=()):
        yield prefix
        if isinstance(d, dict):
            for k, v in d.items():
                yield from paths(v, prefix + (k,))
        elif isinstance(d, list) and d:
            i = rng.randrange(len(d))
            yield from paths(d[i], prefix + (i,))

    all_paths = [p for p in paths(base) if p]
    for _ in range(600):
        d = base
        for _ in range(rng.randint(1, 3)):
            try:
                d = _set(d, rng.choice(all_paths), rng.choice(values))
            except (IndexError, KeyError, TypeError):
                pass                       # an earlier mutation removed that path
        try:
            Animation.from_dict(d, "fuzz.json")
        except AnimationFormatError as ex:
            assert "fuzz.json" in str(ex)
