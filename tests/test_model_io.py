"""Model files: every broken or hostile model is a ModelError naming the file, checked before the
weights are decompressed or used."""
import hashlib
import json
import os
import random
import shutil
import zipfile

import numpy as np
import pytest

from visemenet_core import postprocess as P, model_io
from visemenet_core.model_io import ModelError


@pytest.fixture
def model(tmp_path):
    """A copy of the packaged model: (json path, its document)."""
    src = model_io.default_path()
    js = tmp_path / "m.json"
    doc = json.loads(open(src).read())
    shutil.copy(os.path.splitext(src)[0] + ".npz", tmp_path / doc["weights_file"])
    js.write_text(json.dumps(doc))
    return js, doc


def _write(js, doc):
    js.write_text(json.dumps(doc))


def _err(js):
    with pytest.raises(ModelError) as ei:
        model_io.load(str(js))
    return str(ei.value)


def _resign(js, doc, npz):
    doc["sha256"] = hashlib.sha256(npz.read_bytes()).hexdigest()
    _write(js, doc)


def test_the_packaged_model_loads(model):
    js, _ = model
    m = model_io.load(str(js))
    assert set(m.weights) == set(model_io.expected_shapes(m.config))


@pytest.mark.parametrize("field", ["thresholds", "config", "norm_std", "sha256", "weights_file"])
def test_missing_fields(model, field):
    js, doc = model
    del doc[field]
    _write(js, doc)
    msg = _err(js)
    assert str(js) in msg and repr(field) in msg


def test_json_that_is_not_an_object(model):
    js, _ = model
    js.write_text("[1, 2, 3]")
    assert "not a JSON object" in _err(js)


@pytest.mark.parametrize("field, value, msg", [
    ("thresholds", [float("nan")] * 29, "NaN"),
    ("thresholds", [2.0] * 29, "[0, 1]"),
    ("thresholds", [0.5] * 3, "expected 29 thresholds"),
    ("norm_std", [0.0] * 65, "norm_std has values <= 0"),
    ("norm_mean", [float("inf")] * 65, "NaN or infinite"),
    ("norm_mean", "abc", "not a list of numbers"),
    ("weights_file", "../../elsewhere.npz", "beside it"),
    ("config", [], "config is not an object"),
    ("config", {"hidden": -1}, "hidden"),
    ("config", {"cell": "transformer"}, "cell"),
    ("closures", [0.1], "closures is not an object"),
    ("closures", {"event_jont": 0.1}, "unknown settings event_jont"),
    ("closures", {"event_joint": -0.1}, "closures event_joint = -0.1 must be a number >= 0"),
    ("closures", {"event_joint": True}, "must be a number"),
    ("closures", {"event_ramp": 2.5}, "must be a whole number"),
])
def test_bad_values(model, field, value, msg):
    js, doc = model
    doc[field] = value
    _write(js, doc)
    got = _err(js)
    assert str(js) in got and msg in got, got


def test_a_closures_record_from_before_the_dip_events_keeps_them_off(model):
    """Round 30 added the dip events (postprocess step 4b) and round 33 the lead events (step 4c)
    with defaults that are on; a model whose closures were tuned before them keeps its curves: a
    record without dip_db or lead_frames loads with 0, a record with them as written, and a
    file with no record gets the defaults (a fresh model)."""
    js, doc = model
    doc["closures"] = {"event_act": 0.4, "event_joint": 0.1}
    _write(js, doc)
    old = model_io.load(str(js)).closures
    assert old.dip_db == 0.0 and old.lead_frames == 0 and (old.event_act, old.event_joint) == (0.4, 0.1)
    assert old._replace(dip_db=P.DIP_DB, lead_frames=P.LEAD_FRAMES, event_act=P.CLOSURE_EVENT_ACT,
                        event_joint=P.CLOSURE_EVENT_JOINT) == P.DEFAULT_CLOSURES
    doc["closures"] = {"event_act": 0.4, "dip_db": 6.5, "dip_act": 0.4}
    _write(js, doc)
    assert model_io.load(str(js)).closures == P.DEFAULT_CLOSURES._replace(event_act=0.4, dip_act=0.4,
                                                                          lead_frames=0)
    doc["closures"] = {"event_act": 0.4, "dip_db": 6.5, "lead_frames": 5}
    _write(js, doc)
    assert model_io.load(str(js)).closures == P.DEFAULT_CLOSURES._replace(event_act=0.4, lead_frames=5)
    del doc["closures"]
    _write(js, doc)
    assert model_io.load(str(js)).closures == P.DEFAULT_CLOSURES


def test_shapes_are_checked_against_the_config(model):
    js, doc = model
    doc["config"]["hidden"] = 64                 # the weights are for 128
    _write(js, doc)
    assert "shape" in _err(js)


def _rewrite_npz(npz, change):
    with np.load(npz) as z:
        arrays = {k: z[k] for k in z.files}
    change(arrays)
    with open(npz, "wb") as f:
        np.savez(f, **arrays)


def test_nan_weights_and_wrong_names(model, tmp_path):
    js, doc = model
    npz = tmp_path / doc["weights_file"]

    def nan(a):
        a["act_dec.2.bias"] = a["act_dec.2.bias"].copy()
        a["act_dec.2.bias"][0] = np.nan
    _rewrite_npz(npz, nan)
    _resign(js, doc, npz)
    msg = _err(js)
    assert str(npz) in msg and "act_dec.2.bias contains NaN" in msg
    _rewrite_npz(npz, lambda a: a.pop("jali_dec.2.bias"))
    _resign(js, doc, npz)
    assert "missing jali_dec.2.bias" in _err(js)


def test_zip_bomb_is_refused_from_the_header(model, tmp_path):
    """A member declaring far more bytes than its shape needs (the issue's 6.2 MB npz inflated to
    4.45 GB) is refused from the zip directory, never decompressed; a 2 MB member stands in."""
    js, doc = model
    npz = tmp_path / doc["weights_file"]
    with np.load(npz) as z:
        arrays = {k: z[k] for k in z.files}
    big = np.zeros((1 << 20,), np.float16)      # 2 MB member instead of a (2,) bias
    arrays["jali_dec.2.bias"] = big
    with zipfile.ZipFile(npz, "w", zipfile.ZIP_DEFLATED) as zf:
        for k, v in arrays.items():
            with zf.open(k + ".npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, v)
    _resign(js, doc, npz)
    msg = _err(js)
    assert str(npz) in msg and "declares" in msg and "jali_dec.2.bias" in msg


def test_npy_header_shape_is_checked_before_reading(model, tmp_path):
    """A member whose .npy header claims a huge shape (with a small declared zip size) is refused
    from the header, not allocated."""
    js, doc = model
    npz = tmp_path / doc["weights_file"]
    with np.load(npz) as z:
        arrays = {k: z[k] for k in z.files}
    with zipfile.ZipFile(npz, "w", zipfile.ZIP_DEFLATED) as zf:
        for k, v in arrays.items():
            with zf.open(k + ".npy", "w") as f:
                if k == "jali_dec.2.bias":
                    np.lib.format.write_array_header_1_0(
                        f, {"descr": "<f2", "fortran_order": False, "shape": (1 << 40,)})
                else:
                    np.lib.format.write_array(f, v)
    _resign(js, doc, npz)
    assert "has shape (1099511627776,)" in _err(js)


def test_expected_shapes_match_the_torch_network():
    torch = pytest.importorskip("torch")
    from visemenet_core.nets import NetConfig, VisemeNet
    for cfg in (NetConfig(hidden=16, viseme_hidden=8, fc=8, layers=2, viseme_layers=1),
                NetConfig(hidden=16, viseme_hidden=8, fc=8, cell="gru", viseme_inputs="zx"),
                NetConfig(hidden=16, viseme_hidden=8, fc=8, cell="mlp", viseme_inputs="q")):
        want = {k: tuple(v.shape) for k, v in VisemeNet(cfg).state_dict().items()}
        assert model_io.expected_shapes(cfg.to_dict()) == want


def test_fuzz_loader_raises_only_model_errors(model):
    """Random field replacements in the model JSON: it loads or raises ModelError."""
    js, base = model
    rng = random.Random(15)
    values = [None, True, -1, 0, 3.5, float("nan"), "x", [], {}, [0.5] * 29, [1.0] * 65,
              {"hidden": "big"}, [[1]], 10 ** 30]
    for _ in range(150):
        doc = json.loads(json.dumps(base))
        for _ in range(rng.randint(1, 2)):
            k = rng.choice(sorted(doc))
            if isinstance(doc[k], dict) and doc[k] and rng.random() < 0.5:
                doc[k][rng.choice(sorted(doc[k]))] = rng.choice(values)
            else:
                doc[k] = rng.choice(values)
        _write(js, doc)
        try:
            model_io.load(str(js))
        except ModelError as ex:
            assert str(js) in str(ex) or ".npz" in str(ex)
