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
    torch = pytest.importorskip("torch")
    from visemenet_core import features as F
    from visemenet_core.training import train
    from visemenet_core.nets import NetConfig, VisemeNet
    torch.manual_seed(0)
    net = VisemeNet(NetConfig(hidden=32, viseme_hidden=16, fc=16, layers=1, viseme_layers=1))
    f = F.compute(flite_sentence.samples)
    m, s = train.norm_stats(f)
    model = str(tmp_path / "tiny.json")
    train.save_model(net, model, np.full(29, 0.5), m, s)
    audio_dir = tmp_path / "in"
    audio_dir.mkdir()
    sf.write(audio_dir / "a.wav", flite_sentence.samples, 16000)
    sf.write(audio_dir / "b.flac", flite_sentence.samples, 16000)
    r = run("infer", str(audio_dir), "--out-dir", str(tmp_path / "out"), "--model", model)
    assert r.returncode == 0, r.stderr
    d = json.loads((tmp_path / "out" / "a.json").read_text())
    assert d["schema"] == "visemenet.animation/1" and d["source"] == "a.wav"
    assert len(d["dense"]) == len(f) and set(d["keys"]) <= set(d["channels"])
    assert (tmp_path / "out" / "b.json").exists()
    assert d["meta"]["keys"]["density"] == "POSES"                # the default
    r = run("infer", str(audio_dir / "a.wav"), "-o", str(tmp_path / "n.json"), "--model", model,
            "--density", "NORMAL", "--tolerance", "0.02")
    assert r.returncode == 0, r.stderr
    n = json.loads((tmp_path / "n.json").read_text())
    assert n["meta"]["keys"] == {"density": "NORMAL", "tolerance": 0.02}
    assert n["dense"] == d["dense"]                                 # keys differ, curves do not
    r = run("infer", str(audio_dir / "a.wav"), "-o", str(tmp_path / "a.csv"), "--format", "csv",
            "--model", model)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "a.csv").read_text().startswith("time,Ah,Aa")
