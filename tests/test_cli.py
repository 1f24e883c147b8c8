"""The `visemenet` command line on real audio."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest
import soundfile as sf


def run(*args):
    return subprocess.run([sys.executable, "-m", "visemenet_core", *args], capture_output=True,
                          text=True, timeout=300)


def test_help_lists_subcommands():
    r = run("--help")
    assert r.returncode == 0
    for c in ("features", "infer", "align", "eval"):
        assert c in r.stdout


def test_features_reports_frames_and_timing(tmp_path, flite_sentence):
    p = tmp_path / "s.wav"
    sf.write(p, flite_sentence.samples, 16000)
    r = run("features", str(p))
    assert r.returncode == 0, r.stderr
    from visemenet_core.features import n_frames
    assert f"{n_frames(len(flite_sentence.samples))} frames x 65" in r.stdout
    assert "[160 t, 160 t + 400)" in r.stdout


def test_bad_audio_is_one_clear_line(tmp_path):
    r = run("features", str(tmp_path / "missing.wav"))
    assert r.returncode == 2 and "missing.wav: file not found" in r.stderr
    assert "Traceback" not in r.stderr


def test_infer_without_a_model_says_so(tmp_path, flite_sentence):
    p = tmp_path / "s.wav"
    sf.write(p, flite_sentence.samples, 16000)
    r = run("infer", str(p), "--model", str(tmp_path / "none.json"), "-o", str(tmp_path / "o.json"))
    assert r.returncode == 2 and "no trained model" in r.stderr
    assert not (tmp_path / "o.json").exists()


def test_infer_writes_animation_json_and_csv(tmp_path, flite_sentence):
    """The committed tiny test model (no torch): the JSON's curves are the numpy engine's outputs
    post-processed, the CSV holds the same values, and the keys meet their tolerance."""
    from visemenet_core import engine, features as F, model_io, postprocess
    from visemenet_core.keys import bezier
    model = os.path.join(os.path.dirname(__file__), "fixtures", "tiny_model.json")
    f = F.compute(flite_sentence.samples)
    audio_dir = tmp_path / "in"
    audio_dir.mkdir()
    sf.write(audio_dir / "a.wav", flite_sentence.samples, 16000, subtype="FLOAT")
    sf.write(audio_dir / "b.flac", flite_sentence.samples, 16000)
    r = run("infer", str(audio_dir), "--out-dir", str(tmp_path / "out"), "--model", model)
    assert r.returncode == 0, r.stderr
    d = json.loads((tmp_path / "out" / "a.json").read_text())
    assert d["schema"] == "visemenet.animation/1" and d["source"] == "a.wav"
    assert len(d["dense"]) == len(f) and set(d["keys"]) <= set(d["channels"])
    assert (tmp_path / "out" / "b.json").exists()
    assert d["meta"]["keys"]["density"] == "POSES"                # the default
    m = model_io.load(model)
    want = postprocess.to_dense(engine.Engine(m).run(f), m.thresholds, level=F.level(f))
    dense = np.array(d["dense"])
    assert dense.shape == want.shape and np.abs(dense - want).max() <= 1e-3    # JSON rounding
    assert dense.max() > 0.1                                      # not an all-zero animation
    r = run("infer", str(audio_dir / "a.wav"), "-o", str(tmp_path / "n.json"), "--model", model,
            "--density", "NORMAL", "--tolerance", "0.02")
    assert r.returncode == 0, r.stderr
    n = json.loads((tmp_path / "n.json").read_text())
    assert n["meta"]["keys"] == {"density": "NORMAL", "tolerance": 0.02}
    assert n["dense"] == d["dense"]                                 # keys differ, curves do not
    t = np.arange(len(dense)) / 100.0
    for name, keys in n["keys"].items():
        j = n["channels"].index(name)
        err = np.abs(bezier.evaluate_keys(np.array(keys, float), t) - dense[:, j]).max()
        assert err <= 0.02 + 2e-4, (name, err)                    # + the JSON's 4-decimal rounding
    r = run("infer", str(audio_dir / "a.wav"), "-o", str(tmp_path / "a.csv"), "--format", "csv",
            "--model", model)
    assert r.returncode == 0, r.stderr
    text = (tmp_path / "a.csv").read_text()
    assert text.startswith("time,Ah,Aa")
    rows = np.loadtxt(text.splitlines()[1:], delimiter=",")
    assert np.allclose(rows[:, 0], t, atol=1e-6)
    assert np.abs(rows[:, 1:] - dense).max() <= 1e-3


# --- safe outputs and one-line errors (issue 15) ---

HELLO = os.path.join(os.path.dirname(__file__), "..", "examples", "hello.wav")


def _one_line_error(r, *needles):
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    for n in needles:
        assert str(n) in r.stderr, (n, r.stderr)


@pytest.fixture
def clip(tmp_path):
    """A copy of the example recording, and its bytes to check it is never touched."""
    p = tmp_path / "same.wav"
    p.write_bytes(open(HELLO, "rb").read())
    return p, p.read_bytes()


def test_outputs_that_would_destroy_an_input_are_refused(tmp_path, clip):
    wav, data = clip
    _one_line_error(run("infer", str(wav), "-o", str(wav)), wav, "is also an input")
    assert wav.read_bytes() == data
    r = run("infer", str(wav), "-o", str(tmp_path / "a.json"))
    assert r.returncode == 0, r.stderr
    anim = (tmp_path / "a.json").read_bytes()
    _one_line_error(run("export", str(tmp_path / "a.json"), "-f", "moho", "-o", str(tmp_path / "a.json")),
                    "a.json", "is also an input")
    _one_line_error(run("eval", str(tmp_path / "a.json"), str(tmp_path / "a.json"),
                        "--json", str(tmp_path / "a.json")), "a.json", "is also an input")
    assert (tmp_path / "a.json").read_bytes() == anim


def test_unwritable_outputs_are_one_line_before_any_work(tmp_path, clip):
    wav, data = clip
    (tmp_path / "plain").write_text("keep")
    (tmp_path / "folder").mkdir()
    _one_line_error(run("infer", str(wav), "-o", str(tmp_path / "folder")), "folder", "is a folder")
    _one_line_error(run("infer", str(wav), "--out-dir", str(tmp_path / "plain")),
                    "plain", "is a file, not a folder")
    # root ignores permissions, so "unwritable" is a path under a file
    _one_line_error(run("infer", str(wav), "-o", str(tmp_path / "plain" / "x.json")),
                    "x.json", "is a file, not a folder")
    _one_line_error(run("infer", str(wav), "-o", str(tmp_path / "nowhere" / "x.json")),
                    "x.json", "does not exist")
    assert wav.read_bytes() == data and (tmp_path / "plain").read_text() == "keep"
    assert sorted(os.listdir(tmp_path)) == ["folder", "plain", "same.wav"]


def test_batch_names_that_collide_are_refused_before_any_work(tmp_path):
    d = tmp_path / "in"
    d.mkdir()
    x = np.random.default_rng(0).normal(0, 0.1, 16000).astype(np.float32)
    sf.write(d / "d.wav", x, 16000)
    sf.write(d / "d.flac", x, 16000)
    out = tmp_path / "out"
    _one_line_error(run("infer", str(d), "--out-dir", str(out)), "d.json", "d.wav", "d.flac")
    assert not out.exists()                      # nothing made, nothing half done
    _one_line_error(run("infer", str(d)), "d.json", "d.wav", "d.flac")
    assert sorted(os.listdir(d)) == ["d.flac", "d.wav"]


def test_a_bad_file_in_a_batch_is_skipped_and_reported(tmp_path, clip):
    wav, _ = clip
    (tmp_path / "broken.wav").write_text("not audio")
    out = tmp_path / "out"
    r = run("infer", str(tmp_path), "--out-dir", str(out))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "broken.wav: not a readable audio file" in r.stderr and "1 of 2 files failed" in r.stderr
    assert sorted(os.listdir(out)) == ["same.json"]


@pytest.mark.parametrize("opt", [("--tolerance", "nan"), ("--tolerance", "-5"),
                                 ("--tolerance", "inf"), ("--channel", "0")])
def test_options_are_checked_before_inference(tmp_path, clip, opt):
    wav, _ = clip
    _one_line_error(run("infer", str(wav), "-o", str(tmp_path / "o.json"), *opt), opt[0])
    assert not (tmp_path / "o.json").exists()


def test_export_fps_and_bad_animation_are_one_line(tmp_path):
    p = tmp_path / "a.json"
    p.write_text(json.dumps({"schema": "visemenet.animation/1", "channels": 31, "dense": [], "fps": 100}))
    before = p.read_bytes()
    for fps in ("nan", "0", "-24", "1e300"):
        _one_line_error(run("export", str(p), "-f", "moho", "--fps", fps, "-o", str(tmp_path / "m.dat")),
                        "--fps")
    _one_line_error(run("export", str(p), "-f", "moho", "-o", str(tmp_path / "m.dat")),
                    "a.json", "channels must be a list")
    deep = tmp_path / "deep.json"
    deep.write_text('{"schema": "visemenet.animation/1", "fps": 100, "channels": [], "dense": '
                    + "[" * 100000 + "]" * 100000 + "}")
    _one_line_error(run("eval", str(deep), str(deep)), "deep.json", "nested too deeply")
    assert p.read_bytes() == before and not (tmp_path / "m.dat").exists()


def test_fifo_input_is_not_a_regular_file(tmp_path):
    fifo = tmp_path / "pipe.wav"
    os.mkfifo(fifo)
    _one_line_error(run("features", str(fifo)), "pipe.wav", "not a regular file")
    _one_line_error(run("export", str(fifo), "-f", "moho", "-o", str(tmp_path / "m.dat")),
                    "pipe.wav", "not a regular file")


def test_eval_never_prints_nan(tmp_path):
    from visemenet_core.result import Animation
    quiet = Animation(np.zeros((50, 31), np.float32))       # nothing active: ratios are 0/0
    quiet.to_json(str(tmp_path / "p.json"))
    quiet.to_json(str(tmp_path / "t.json"))
    r = run("eval", str(tmp_path / "p.json"), str(tmp_path / "t.json"), "--json", str(tmp_path / "s.json"))
    assert r.returncode == 0, r.stderr
    assert "nan%" not in r.stdout and "precision n/a" in r.stdout
    s = json.loads((tmp_path / "s.json").read_text())            # strict JSON: no NaN tokens
    assert s["overall"]["precision"] is None
    nan = tmp_path / "nan.json"
    nan.write_text((tmp_path / "p.json").read_text().replace('"dense":[[0.0', '"dense":[[NaN', 1))
    _one_line_error(run("eval", str(nan), str(tmp_path / "t.json")), "nan.json", "NaN")
    empty = Animation(np.zeros((0, 31), np.float32))
    empty.to_json(str(tmp_path / "e.json"))
    _one_line_error(run("eval", str(tmp_path / "e.json"), str(tmp_path / "e.json")), "no frames")


def test_warnings_reach_the_cli(tmp_path):
    x = np.random.default_rng(1).normal(0, 0.2, 16000).astype(np.float32)
    p = tmp_path / "inv.wav"
    sf.write(p, np.stack([x, -x], 1), 16000)
    r = run("infer", str(p), "-o", str(tmp_path / "inv.json"))
    assert r.returncode == 0, r.stderr
    assert "warning:" in r.stderr and "inv.wav" in r.stderr and "cancel" in r.stderr
    assert "using channel 1 alone" in r.stderr
    d = json.loads((tmp_path / "inv.json").read_text())
    assert any("cancel" in w for w in d["meta"]["warnings"])


# a bug (not a user error) inside the real CLI: the child process patches one function to raise,
# the rest of `visemenet features` runs as shipped
_BUG = ("import sys\n"
        "from visemenet_core import features\n"
        "def boom(*a, **k):\n"
        "    raise RuntimeError('boom in compute')\n"
        "features.compute = boom\n"
        "from visemenet_core.cli import main\n"
        "sys.argv = ['visemenet', *sys.argv[1:]]\n"
        "sys.exit(main())\n")


def test_a_bug_is_one_line_with_a_debug_hint_exit_1(tmp_path):
    def bug(*args):
        return subprocess.run([sys.executable, "-c", _BUG, *args], capture_output=True, text=True,
                              timeout=300, cwd=os.path.join(os.path.dirname(__file__), ".."))
    r = bug("features", HELLO)
    assert r.returncode == 1, (r.returncode, r.stderr)
    assert r.stderr.strip() == ("visemenet features: error: RuntimeError: boom in compute "
                                "(rerun with --debug for the traceback)"), r.stderr
    r = bug("--debug", "features", HELLO)
    assert r.returncode == 1 and "Traceback" in r.stderr and "boom in compute" in r.stderr
    assert "in boom" in r.stderr                                  # the whole traceback


def _overflowing_model(tmp_path):
    """The committed test model with two weights of the values decoder scaled by 1e20, stored as
    float32: finite, right shapes and names, so model_io accepts it, but the decoder's two layers
    multiply to ~1e39, past float32's 3.4e38 (inf, and NaN where infs meet)."""
    import hashlib
    fixtures = os.path.join(os.path.dirname(__file__), "fixtures")
    doc = json.load(open(os.path.join(fixtures, "tiny_model.json")))
    w = {k: v.astype(np.float32) for k, v in np.load(os.path.join(fixtures, "tiny_model.npz")).items()}
    for k in ("val_dec.0.weight", "val_dec.2.weight"):
        w[k] = w[k] * np.float32(1e20)
    assert all(np.isfinite(v).all() for v in w.values())
    npz = tmp_path / "huge.npz"
    np.savez(npz, **w)
    doc.update(weights_file="huge.npz", sha256=hashlib.sha256(npz.read_bytes()).hexdigest())
    path = tmp_path / "huge.json"
    path.write_text(json.dumps(doc))
    return path


def test_non_finite_engine_outputs_are_a_model_error_before_any_write(tmp_path, clip):
    from visemenet_core import model_io, pipeline
    wav, data = clip
    model = _overflowing_model(tmp_path)
    model_io.load(str(model))                            # passes the loader's own checks
    with pytest.raises(model_io.ModelError, match="non-finite values") as ex:
        pipeline.animate(str(wav), model=str(model))
    assert "huge.json" in str(ex.value) and "values" in str(ex.value)
    out = tmp_path / "o.json"
    out.write_text("earlier output")
    _one_line_error(run("infer", str(wav), "--model", str(model), "-o", str(out)),
                    "huge.json", "non-finite values", "reinstall the model or retrain it")
    assert out.read_text() == "earlier output" and wav.read_bytes() == data
    assert not [n for n in os.listdir(tmp_path) if n.endswith(".tmp")]
