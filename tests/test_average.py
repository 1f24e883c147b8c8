"""visemenet average: the weighted mean of models of one lineage, saved as a checked model file."""
import json
import os

import numpy as np
import pytest

from visemenet_core import cli, model_io
from visemenet_core.training import average as avg


@pytest.fixture(scope="module")
def packaged():
    return model_io.load()


def _variant(tmp_path, base, name, shift, **changes):
    """A second model of the packaged one's lineage: every weight moved by `shift`."""
    w = {k: v + np.float32(shift) for k, v in base.weights.items()}
    out = str(tmp_path / f"{name}.json")
    model_io.save(out, w, base.config, changes.get("thresholds", base.thresholds),
                  changes.get("norm_mean", base.norm_mean), base.norm_std,
                  meta={"name": name}, feature_norm=base.feature_norm,
                  closures=changes.get("closures"))
    return out


def test_the_weighted_mean_is_saved_with_the_first_models_thresholds_and_sources(tmp_path, packaged):
    from visemenet_core.postprocess import DEFAULT_CLOSURES
    gates = DEFAULT_CLOSURES._replace(event_joint=0.08)
    a = _variant(tmp_path, packaged, "a", 0.0, closures=gates)
    b = _variant(tmp_path, packaged, "b", 0.5, thresholds=np.full(29, 0.9))
    out = str(tmp_path / "mean" / "m.json")
    rc = cli.main(["average", out, a, b + ":3"])
    assert rc == 0
    m = model_io.load(out)                                  # checksum and schema hold
    wa, wb = model_io.load(a).weights, model_io.load(b).weights     # as saved: fp16 values
    for k in packaged.weights:
        want = (0.25 * wa[k].astype(np.float64) + 0.75 * wb[k].astype(np.float64)).astype(np.float16)
        np.testing.assert_array_equal(m.weights[k], want.astype(np.float32))
        assert not np.array_equal(m.weights[k], wa[k])
    np.testing.assert_array_equal(m.thresholds, model_io.load(a).thresholds)
    assert m.closures == gates != model_io.load(b).closures     # the first's closure gates too
    src = m.meta["averaged_from"]
    assert [s["path"] for s in src] == [a, b] and [s["weight"] for s in src] == [0.25, 0.75]
    assert src[1]["sha256"] == json.load(open(b))["sha256"] and m.meta["name"] == "a"


def test_a_model_averaged_with_itself_is_unchanged(tmp_path, packaged):
    out = str(tmp_path / "new_run" / "self.json")           # a new run folder is made
    m = avg.average(out, [avg.Part(model_io.default_path(), 1.0), avg.Part(model_io.default_path(), 2.0)])
    for k, v in packaged.weights.items():
        np.testing.assert_array_equal(m.weights[k], v)


def test_the_npz_beside_the_output_may_not_be_an_inputs(tmp_path, packaged, capsys):
    """A copy written by tune_thresholds --write names its original's .npz: averaging into the
    original's name would overwrite the copy's weights."""
    a = _variant(tmp_path, packaged, "a", 0.0)
    doc = json.load(open(a))
    tuned = tmp_path / "a_tuned.json"
    tuned.write_text(json.dumps(doc))                       # weights_file: a.npz
    b = _variant(tmp_path, packaged, "b", 0.5)
    before = open(tmp_path / "a.npz", "rb").read()
    assert cli.main(["average", str(tmp_path / "a.json"), str(tuned), b]) == 2
    assert "is also an input" in capsys.readouterr().err
    assert open(tmp_path / "a.npz", "rb").read() == before
    model_io.load(str(tuned))


def test_models_that_read_their_inputs_differently_are_refused(tmp_path, packaged, capsys):
    a = _variant(tmp_path, packaged, "a", 0.0)
    b = _variant(tmp_path, packaged, "b", 0.0, norm_mean=packaged.norm_mean + 1.0)
    out = str(tmp_path / "new_run" / "m.json")
    assert cli.main(["average", out, a, b]) == 2
    err = capsys.readouterr().err
    assert "input normalisation differs" in err and b in err and len(err.strip().splitlines()) == 1
    assert not os.path.exists(tmp_path / "new_run")          # refused before any folder is made


@pytest.mark.parametrize("args, says", [
    (["m.json", "a.json"], "at least two models"),
    (["m.json", "a.json:0", "b.json"], "above 0"),
    (["m.json", "a.json:x", "b.json"], "must be a number"),
    (["m.json", "a.json:inf", "b.json"], "finite number above 0"),
    (["m.json", "a.json:1e308", "b.json:1e308"], "add up to inf"),
    (["m.npz", "a.json", "b.json"], "must be a model .json"),
    (["a.json", "a.json", "b.json"], "is also an input"),
    (["a.json/m.json", "a.json", "b.json"], "is a file, not a folder"),
])
def test_bad_arguments_end_in_one_line(tmp_path, packaged, capsys, args, says):
    _variant(tmp_path, packaged, "a", 0.0)
    _variant(tmp_path, packaged, "b", 0.0)
    before = sorted(os.listdir(tmp_path))
    assert cli.main(["average", *[str(tmp_path / x) for x in args]]) == 2
    err = capsys.readouterr().err.strip()
    assert says in err and len(err.splitlines()) == 1
    assert sorted(os.listdir(tmp_path)) == before
