"""Speaker/channel normalisation (channel_norm.RunningCMN): streaming equals offline, bit for bit;
it removes a recording channel (gain and a static EQ) that the raw features carry; silence before
the first word does not count; a model file asking for it runs the same in the numpy engine's
offline, chunked and streaming modes. Audio: the bundled examples/hello.wav."""
import json
import os
import shutil

import numpy as np
import pytest

from visemenet_core import audio, engine, features as F, model_io
from visemenet_core.channel_norm import LOG_DIMS, RunningCMN

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TINY = os.path.join(ROOT, "tests", "fixtures", "tiny_model.json")
HELLO = os.path.join(ROOT, "examples", "hello.wav")


@pytest.fixture(scope="module")
def hello():
    return audio.load(HELLO).samples


@pytest.fixture(scope="module")
def prior():
    return model_io.load(TINY).norm_mean


def test_blocks_of_any_size_equal_one_call(hello, prior):
    f = F.compute(np.concatenate([hello, hello]))
    whole = RunningCMN(prior)(f)
    cmn, parts, i = RunningCMN(prior), [], 0
    for n in [1, 7, 1, 100, 3] * 1000:
        if i >= len(f):
            break
        parts.append(cmn(f[i:i + n]))
        i += n
    assert np.array_equal(np.concatenate(parts), whole)
    assert np.array_equal(whole[:, LOG_DIMS:], f[:, LOG_DIMS:])      # SSC (Hz) untouched
    assert not np.allclose(whole[:, :LOG_DIMS], f[:, :LOG_DIMS])


def test_removes_a_recording_channel(hello, prior):
    """The same speech 20 dB quieter through a first-order low-pass: the raw log features move by
    a near-constant offset; after CMN the two recordings' features agree several times closer once
    a second of speech has been heard."""
    y = 0.1 * hello.copy()
    y[1:] = 0.6 * y[1:] + 0.4 * y[:-1]
    clip_a, clip_b = np.concatenate([hello] * 3), np.concatenate([y] * 3)
    fa, fb = F.compute(clip_a), F.compute(clip_b)
    na, nb = RunningCMN(prior)(fa), RunningCMN(prior)(fb)
    late = slice(len(fa) // 2, None)
    speech = fa[late, 0] > np.percentile(fa[:, 0], 40)
    raw = np.abs(fa[late][speech, :LOG_DIMS] - fb[late][speech, :LOG_DIMS]).mean()
    normed = np.abs(na[late][speech, :LOG_DIMS] - nb[late][speech, :LOG_DIMS]).mean()
    assert raw > 1.0
    assert normed < raw / 3, (raw, normed)


@pytest.mark.parametrize("noise", [0.0, 0.00016])
def test_leading_silence_does_not_count(hello, prior, noise):
    """41 s of digital silence or of room tone (noise at the level a quiet studio's pause has, log
    energy about -11.5) before the speech leave its normalised features as they are without it:
    those frames are not speech, so the running mean never sees them. (655360 samples: a whole
    number of frames and of features.DITHER's table, so both clips get the same dither.)"""
    n = 655360
    lead = noise * np.random.default_rng(1).standard_normal(n).astype(np.float32)
    pad = np.concatenate([lead, hello])
    f0, f1 = F.compute(hello), F.compute(pad)
    lag = len(f1) - len(f0)
    assert lag == n // 160
    assert -15 < np.median(f1[:lag, 0]) < -10
    n0, n1 = RunningCMN(prior)(f0), RunningCMN(prior)(f1)
    assert np.abs(n1[lag + 5:, :LOG_DIMS] - n0[5:, :LOG_DIMS]).max() < 1e-3


@pytest.fixture(scope="module")
def cmn_engine(tmp_path_factory):
    d = tmp_path_factory.mktemp("cmn_model")
    doc = json.load(open(TINY))
    doc["feature_norm"] = "running_cmn"
    json.dump(doc, open(d / "m.json", "w"))
    shutil.copy(os.path.splitext(TINY)[0] + ".npz", d / doc["weights_file"])
    m = model_io.load(str(d / "m.json"))
    assert m.feature_norm == "running_cmn"
    return engine.Engine(m)


def test_cmn_model_streaming_equals_offline(cmn_engine, hello):
    x = np.concatenate([hello, hello])
    feats = F.compute(x)
    offline = cmn_engine.run_sequence(feats)
    chunked = cmn_engine.run(feats, chunk=100, warmup=100, batch=4)
    assert np.abs(chunked.activations - offline.activations).max() <= 1e-5
    st = cmn_engine.streamer()
    rows = []
    for i in range(0, len(x), 1000):
        rows += st.push(x[i:i + 1000])
    rows += st.flush()
    assert len(rows) == len(feats)
    got = np.stack([r.activations for r in rows])
    assert np.abs(got - offline.activations).max() <= 1e-4
    # and the normalisation changed what the network saw
    plain = engine.Engine(model_io.load(TINY)).run_sequence(feats)
    assert np.abs(plain.activations - offline.activations).max() > 1e-3


def test_unknown_feature_norm_is_refused(tmp_path):
    doc = json.load(open(TINY))
    doc["feature_norm"] = "per_speaker_magic"
    json.dump(doc, open(tmp_path / "m.json", "w"))
    shutil.copy(os.path.splitext(TINY)[0] + ".npz", tmp_path / doc["weights_file"])
    with pytest.raises(model_io.ModelError, match="feature_norm 'per_speaker_magic'"):
        model_io.load(str(tmp_path / "m.json"))
