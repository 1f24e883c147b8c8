"""bench/tune_post.py's closure-gate fit (round 23): a network that peaks low at its bilabials gets
the lower closure-event gate that closes them, not one that buys them with false closures; the
copy it writes carries the gates, and the engine's post-processing uses them."""
import json
import os
import subprocess
import sys

import numpy as np

from bench.tune_post import Cached, CorpusCached, fit_gates, kit
from visemenet_core import model_io, pipeline, postprocess as P
from visemenet_core.phones import Phone
from visemenet_core.schema import CHANNEL_INDEX as C

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
T = 100
ACT = 0.4                      # the network's MBP activation at its bumps (under the 0.72 threshold)


def _logit(posterior):
    """The MBP group logit giving this posterior against 20 other groups at logit 0."""
    return float(np.log(20 * posterior / (1 - posterior)))


def _row(bumps):
    """One 1 s utterance, AA M AA T AA, whose MBP activation is ACT at the M (frames 30-33) and
    the T (frames 70-73), with the group stage's MBP posterior making activation x posterior
    bumps[0] at the M and bumps[1] at the T (None: no bump there)."""
    o = {"a": np.zeros((T, 29)), "v": np.zeros((T, 29)), "j": np.full((T, 2), 0.4),
         "z": np.zeros((T, 21))}
    o["v"][:, C["MBP"]] = 0.95
    o["v"][:, C["Ah"]] = 0.8
    o["a"][:, C["Ah"]] = 0.9
    for lo, joint in zip((30, 70), bumps):
        if joint is not None:
            o["a"][lo:lo + 4, C["MBP"]] = ACT
            o["z"][lo - 2:lo + 6, P.MBP_GROUP] = _logit(joint / ACT)
    phones = [Phone(*p, "arpabet") for p in (("AA", 0.0, 0.3), ("M", 0.3, 0.34), ("AA", 0.34, 0.7),
                                            ("T", 0.7, 0.74), ("AA", 0.74, 1.0))]
    return Cached(phones, o, np.full(29, 0.72), P.DEFAULT_CLOSURES, None, "s")


def test_a_low_peaking_bilabial_gets_the_gate_that_closes_it_and_no_false_closure():
    # the M's joint evidence 0.09 is under the shipped gate (0.12); the T's 0.07 is a trap
    cache = [_row((0.09, 0.07))]
    assert kit(cache)["closure"] == 0.0
    got = fit_gates(cache, P.DEFAULT_CLOSURES, log=lambda *_: None).closures
    s = kit(cache, closures=got)
    assert s["closure"] == 1.0 and s["false_closure"] == 0.0
    assert 0.07 < got.event_joint <= 0.09 and got.event_act <= ACT
    assert got._replace(event_act=0.3, event_joint=0.12) == P.DEFAULT_CLOSURES   # only the gates
    # nothing to gain: the model's own gates stay
    assert fit_gates([_row((0.2, None))], P.DEFAULT_CLOSURES, log=lambda *_: None).closures == P.DEFAULT_CLOSURES
    # a record from before the lead events (round 33) gets them with its own gates, even where
    # the fit's truth has no clip-start bilabial to show them (the English dev set has none)
    old = P.DEFAULT_CLOSURES._replace(lead_frames=0)
    assert fit_gates([_row((0.2, None))], old, log=lambda *_: None).closures == P.DEFAULT_CLOSURES


def test_a_model_file_carries_its_gates_and_the_pipeline_applies_them(tmp_path):
    src = model_io.default_path()
    # gates at 0: all of the clip is one run of closure evidence, closed at its most confident frame
    cp = model_io.save_copy(src, str(tmp_path / "m.json"),
                            {"closures": P.DEFAULT_CLOSURES._replace(event_act=0.0, event_joint=0.0)._asdict()},
                            {"closures": "test"})
    assert cp.closures.event_joint == 0.0 and cp.closures.min_run == P.DEFAULT_CLOSURES.min_run
    assert cp.meta["sha256"] == model_io.load(src).meta["sha256"] and "closures" not in cp.meta
    assert json.load(open(tmp_path / "m.json"))["tuning"]["closures"] == "test"
    wav = os.path.join(ROOT, "examples", "hello.wav")
    dense = lambda m: pipeline.animate(wav, model=m, keys=False).dense
    got, shipped = dense(str(tmp_path / "m.json")), dense(src)
    # the same weights and thresholds: only the closure-event channels move, and they do
    differ = np.flatnonzero(np.abs(got - shipped).max(axis=0) > 1e-6)
    assert set(differ) == {C["MBP"], C["lips_MMM"]}, differ
    # never onto the model itself; and a model file without "closures" (every model before
    # round 23) has the defaults
    import pytest
    with pytest.raises(ValueError, match="not the model itself"):
        model_io.save_copy(src, src, {})
    doc = json.load(open(src))
    doc.pop("closures", None)
    (tmp_path / "old.json").write_text(json.dumps(doc))
    assert model_io.load(str(tmp_path / "old.json")).closures == P.DEFAULT_CLOSURES


def test_the_cli_refuses_write_without_a_model_in_one_line(tmp_path):
    r = subprocess.run([sys.executable, os.path.join(ROOT, "bench", "tune_post.py"), "--write",
                        str(tmp_path / "o.json")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "--write needs --model" in r.stderr.strip().splitlines()[-1]
    # a --write folder that does not exist is refused before any scoring, in one line
    r = subprocess.run([sys.executable, os.path.join(ROOT, "bench", "tune_post.py"), "--model",
                        model_io.default_path(), "--write", str(tmp_path / "no" / "o.json")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert "its folder does not exist" in r.stderr.strip().splitlines()[-1]


def _corpus(tmp_path, groups):
    """A one-utterance corpus folder (split test_voices) in the builder's layout: a tone's
    features and the given phoneme-group track; the other targets are zeros."""
    from visemenet_core import features
    sr = 16000
    t = np.arange(len(groups) * 160) / sr
    feats = features.compute((0.1 * np.sin(2 * np.pi * 180 * t)).astype(np.float32))[:len(groups)]
    n = len(feats)
    os.makedirs(tmp_path / "shards")
    np.savez(tmp_path / "shards" / "shard_00000.npz", feats=feats, groups=np.asarray(groups[:n], np.int8),
             rig=np.zeros((n, 31), np.float16), act=np.zeros((n, 29), np.uint8),
             lmk=np.zeros((n, 76), np.float16))
    line = {"id": "test_voices-000000", "split": "test_voices", "n_frames": n,
            "shard": "shards/shard_00000.npz", "offset": 0}
    (tmp_path / "manifest.jsonl").write_text(json.dumps(line) + "\n")
    return str(tmp_path), n


def test_the_corpus_check_reads_each_mbp_run_as_one_bilabial(tmp_path):
    from bench.tune_post import corpus_kit, corpus_outputs
    from visemenet_core.schema import PHONEME_GROUPS
    g = np.full(120, PHONEME_GROUPS.index("sil"))
    g[30:38] = g[80:86] = PHONEME_GROUPS.index("MBP")
    folder, n = _corpus(tmp_path, g)
    rows = list(corpus_outputs(folder, "test_voices", os.path.join(ROOT, "tests", "fixtures", "tiny_model.json")))
    assert len(rows) == 1 and rows[0].bilabial.sum() == 14 and len(rows[0].level) == n
    s = corpus_kit(rows, P.DEFAULT_CLOSURES)
    assert s["bilabials"] == 2 and s["closure"] is not None and s["frames"] == 0


def test_the_cli_names_missing_labels_or_a_bad_corpus_split_in_one_line(tmp_path):
    import soundfile as sf
    folder, _ = _corpus(tmp_path / "c", np.zeros(50, int))
    labels = tmp_path / "labels"
    labels.mkdir()
    sf.write(str(labels / "a.wav"), np.zeros(16000, np.float32) + 0.01, 16000)
    phones = [["SIL", 0.0, 0.3], ["M", 0.3, 0.4], ["AA1", 0.4, 0.7], ["SIL", 0.7, 1.0]]
    line = {"file": "a.wav", "path": str(labels / "a.wav"), "speaker": "S1", "language": "en",
            "split": "realspeech_dev", "route": "transcript", "phones": phones, "gold_phones": phones}
    (labels / "labels.jsonl").write_text(json.dumps(line) + "\n")
    script = os.path.join(ROOT, "bench", "tune_post.py")
    tiny = os.path.join(ROOT, "tests", "fixtures", "tiny_model.json")
    for args, want in (([ "--labels", str(tmp_path / "none")], "no real-speech labels"),
                       (["--labels", str(labels), "--split", "realspeech_dev", "--corpus", folder + ":nosuch"],
                        "unknown split 'nosuch'"),
                       (["--labels", str(labels), "--split", "realspeech_dev", "--corpus", folder + ":test_texts"],
                        "no utterances to check on")):
        r = subprocess.run([sys.executable, script, "--model", tiny, *args], capture_output=True,
                           text=True, timeout=120)
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
        assert want in r.stderr.strip().splitlines()[-1]


def _corpus_row(gap_joint):
    """A corpus utterance (CorpusCached) with two bilabials, MBP-group frames 30-33 and 40-43, at
    joint evidence 0.5, and gap_joint between them: a gate under gap_joint makes one run of
    evidence of both, and one closure event, which cannot close the second."""
    o = {"a": np.zeros((T, 29)), "v": np.zeros((T, 29)), "j": np.full((T, 2), 0.4),
         "z": np.zeros((T, 21))}
    o["v"][:, C["MBP"]] = 0.95
    o["a"][30:44, C["MBP"]] = ACT
    o["z"][30:44, P.MBP_GROUP] = _logit(gap_joint / ACT)
    for lo in (30, 40):
        o["a"][lo:lo + 4, C["MBP"]] = 0.6                   # still under the 0.72 threshold
        o["z"][lo:lo + 4, P.MBP_GROUP] = _logit(0.5 / 0.6)
    bilabial = np.zeros(T, bool)
    bilabial[30:34] = bilabial[40:44] = True
    return CorpusCached(bilabial, o, np.full(29, 0.72), None)


def test_the_corpus_check_refuses_a_gate_that_merges_its_bilabials():
    from bench.tune_post import corpus_kit
    quiet = lambda *_: None
    check = [_corpus_row(0.085)]
    assert corpus_kit(check, P.DEFAULT_CLOSURES)["closure"] == 1.0          # gate 0.12: two events
    low = P.DEFAULT_CLOSURES._replace(event_joint=0.08)
    assert corpus_kit(check, low)["closure"] == 0.5                         # one run, one event
    # the dev row's M (joint 0.09) closes only at a gate the corpus refuses: the fit keeps start
    dev = [_row((0.09, None))]
    assert fit_gates(dev, P.DEFAULT_CLOSURES, log=quiet).closures.event_joint <= 0.09
    fit = fit_gates(dev, P.DEFAULT_CLOSURES, log=quiet, check=check)
    assert fit.closures == P.DEFAULT_CLOSURES
    assert fit.check_start == fit.check_fitted == corpus_kit(check, P.DEFAULT_CLOSURES)
    # where the gap stays under every gate the M's gate is free again
    got = fit_gates(dev, P.DEFAULT_CLOSURES, log=quiet, check=[_corpus_row(0.05)]).closures
    assert got.event_joint <= 0.09 and kit(dev, closures=got)["closure"] == 1.0


def test_the_fit_keeps_the_closures_the_install_guard_scores_under_degradation():
    """--robust (round 28): clean, the M's joint evidence 0.2 closes at any gate of the grid and
    the fit keeps the model's own gates; degraded, three utterances' M falls to 0.09, which the
    own gate (0.12) misses while the packaged model closes all three: the fit must then choose a
    gate that closes at least two of them (ROBUST_SLACK 1), and say so when none does."""
    from bench.tune_post import RobustCheck
    clean = [_row((0.2, None))]
    quiet = lambda *_: None
    assert fit_gates(clean, P.DEFAULT_CLOSURES, log=quiet).closures == P.DEFAULT_CLOSURES
    degraded = RobustCheck("noise", [_row((0.09, None)) for _ in range(3)], 3)
    got = fit_gates(clean, P.DEFAULT_CLOSURES, log=quiet, robust=[degraded]).closures
    assert got.event_joint <= 0.09
    assert kit(degraded.rows, closures=got)["closure"] == 1.0
    # a degradation no gate of the grid survives: no choice, and the log says why
    lost = RobustCheck("telephone", [_row((0.03, None)) for _ in range(3)], 3)
    said = []
    assert fit_gates(clean, P.DEFAULT_CLOSURES, log=said.append, robust=[lost]).closures is None
    assert "refused: telephone: 0 bilabials closed, the packaged model 3" in said[0]
    assert "would refuse this model at any of them" in said[-1]
