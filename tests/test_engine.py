"""numpy engine vs torch; chunked vs one sequence; streaming vs offline; model-file checks;
a few training steps lower the loss."""
import json
import os
import shutil

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from visemenet_core import engine, features as F, landmarks, model_io
from visemenet_core.procedural import animator
from visemenet_core.training import train
from visemenet_core.nets import NetConfig, VisemeNet
from visemenet_core.training.tts import Voice, synthesize


@pytest.fixture(scope="module")
def speech():
    r = synthesize(Voice("flite", "rms"), "Please pass the bread and the butter, my friend.")
    return r


@pytest.fixture(scope="module")
def model_file(tmp_path_factory, speech):
    torch.manual_seed(0)
    net = VisemeNet(NetConfig()).eval()           # paper sizes
    train.round_to_fp16_(net)
    feats = F.compute(speech.samples)
    mean, std = train.norm_stats(feats)
    path = str(tmp_path_factory.mktemp("m") / "m.json")
    train.save_model(net, path, np.full(29, 0.5), mean, std, {"name": "test"})
    return net, path, feats, mean, std


def test_numpy_matches_torch_fp32(model_file):
    net, path, feats, mean, std = model_file
    ref = train.predict(net, (feats - mean) / std)
    eng = engine.Engine(model_io.load(path))
    got = eng.run_sequence(feats)
    ref["a"] = 1 / (1 + np.exp(-ref["a"]))
    for k in ("z", "q", "a", "v", "j"):
        assert np.abs(got[k] - ref[k]).max() <= 1e-4, k
    chunked = eng.run(feats, chunk=80, warmup=40)
    for k in ("z", "q", "a", "v", "j"):
        assert np.abs(chunked[k] - ref[k]).max() <= 1e-4, k


def test_streaming_equals_offline_with_12_frame_lag(model_file, speech):
    net, path, feats, mean, std = model_file
    eng = engine.Engine(model_io.load(path))
    offline = eng.run_sequence(feats)
    st = eng.streamer()
    rows = []
    x = speech.samples
    for i in range(0, len(x) - 160, 160):           # 10 ms pushes
        rows += st.push(x[i:i + 160])
        n = i + 160
        available = 0 if n < 400 else 1 + (n - 400) // 160
        # frame t comes out as soon as frame t+11's features exist: the paper's 120 ms lag
        assert len(rows) == max(0, available - 11)
    rows += st.push(x[i + 160:])
    rows += st.flush()
    assert len(rows) == len(feats)
    for k in ("z", "v", "j"):
        got = np.stack([r[k] for r in rows])
        assert np.abs(got - offline[k]).max() <= 1e-4, k


def test_corrupt_or_wrong_model_is_refused(model_file, tmp_path):
    _, path, *_ = model_file
    d = tmp_path / "copy"
    d.mkdir()
    js, npz = d / "m.json", d / "m.npz"
    shutil.copy(path, js)
    shutil.copy(os.path.splitext(path)[0] + ".npz", npz)
    model_io.load(str(js))
    data = bytearray(npz.read_bytes())
    data[len(data) // 2] ^= 0xFF
    npz.write_bytes(bytes(data))
    with pytest.raises(model_io.ModelError, match="checksum mismatch"):
        model_io.load(str(js))
    doc = json.loads(js.read_text())
    doc["schema"] = "visemenet.model/99"
    js.write_text(json.dumps(doc))
    with pytest.raises(model_io.ModelError, match="schema"):
        model_io.load(str(js))
    js.write_text("{")
    with pytest.raises(model_io.ModelError, match="corrupt"):
        model_io.load(str(js))
    with pytest.raises(model_io.ModelError, match="no trained model"):
        model_io.load(str(tmp_path / "missing.json"))


def test_a_few_training_steps_lower_the_loss(speech):
    utts = []
    for v in ("slt", "awb"):
        for t in ("Bob made a map of the moon.", "She sells sea shells.", "Five frogs flew fast."):
            r = synthesize(Voice("flite", v), t)
            a = animator.animate(r.phones, r.samples)
            utts.append((F.compute(r.samples), a.phoneme_groups, a.dense, a.activations,
                         landmarks.rig_to_landmarks(a.dense), f"{v}:{t}"))
    data = train.stack_utterances(utts)
    mean, std = train.norm_stats(data.feats)
    data.feats = (data.feats - mean) / std
    cfg = train.TrainConfig(pretrain_steps=15, joint_steps=25, batch=8, crop=100, lr=3e-3,
                            log_every=1000, threads=1, net=NetConfig(hidden=48, viseme_hidden=32, fc=32, layers=2,
                                                          viseme_layers=2))
    torch.manual_seed(0)
    net = VisemeNet(cfg.net)
    sampler = train.Sampler(data, 100, 32, seed=123)
    batch = sampler()

    def loss_now():
        net.eval()
        with torch.no_grad():
            x = batch[0]
            out = net(train.window(x), x)
            return float(train.losses(out, *batch[1:], joint=True)["total"])
    before = loss_now()
    train.train(data, cfg, model=net)
    after = loss_now()
    assert after < 0.8 * before, (before, after)


def test_training_resumes_from_its_checkpoint(tmp_path, speech):
    a = animator.animate(speech.phones, speech.samples)
    f = F.compute(speech.samples)
    data = train.stack_utterances([(f, a.phoneme_groups, a.dense, a.activations,
                                    landmarks.rig_to_landmarks(a.dense), "u")])
    net = NetConfig(hidden=16, viseme_hidden=8, fc=8, layers=1, viseme_layers=1)
    cfg = train.TrainConfig(pretrain_steps=4, joint_steps=4, batch=2, crop=50, ckpt_every=2, threads=1,
                            log_every=1, net=net)
    train.train(data, cfg, str(tmp_path))
    first = torch.load(tmp_path / "ckpt.pt", weights_only=True)    # plain data, no pickled code
    assert first["step"] == 8
    cfg.joint_steps = 8
    train.train(data, cfg, str(tmp_path))
    log = (tmp_path / "train.log").read_text()
    assert "resumed at step 8" in log and "step 12/12" in log
    assert torch.load(tmp_path / "ckpt.pt", weights_only=True)["step"] == 12


class _RunsCode:
    """A pickle that would run code when loaded with weights_only=False."""
    def __reduce__(self):
        return (exec, ("open(__import__('os').environ['PWNED'], 'w').write('ran')",))


def test_resume_never_runs_code_from_a_checkpoint(tmp_path, speech, monkeypatch):
    marker = tmp_path / "pwned"
    monkeypatch.setenv("PWNED", str(marker))
    torch.save({"model": {}, "opt": {}, "step": 1, "evil": _RunsCode()}, tmp_path / "ckpt.pt")
    f = F.compute(speech.samples)
    a = animator.animate(speech.phones, speech.samples)
    data = train.stack_utterances([(f, a.phoneme_groups, a.dense, a.activations,
                                    landmarks.rig_to_landmarks(a.dense), "u")])
    cfg = train.TrainConfig(pretrain_steps=1, joint_steps=1, batch=1, crop=50, threads=1,
                            net=NetConfig(hidden=8, viseme_hidden=8, fc=8, layers=1, viseme_layers=1))
    with pytest.raises(ValueError, match="ckpt.pt: cannot resume from this checkpoint"):
        train.train(data, cfg, str(tmp_path))
    assert not marker.exists()


def test_progress_is_fine_grained_and_cancel_is_prompt(model_file):
    _, path, feats, *_ = model_file
    eng = engine.Engine(model_io.load(path))
    long = np.concatenate([feats] * 4)
    seen = []
    eng.run(long, progress=seen.append)
    assert len(seen) > 20 and seen[-1] == 1.0 and all(a <= b for a, b in zip(seen, seen[1:]))
    calls = []

    def cancel():
        calls.append(1)
        return len(calls) > 3
    with pytest.raises(InterruptedError):
        eng.run(long, cancel=cancel)
    assert len(calls) == 4          # stopped at the first check that said cancel


def test_torch_backend_matches_numpy_engine(model_file):
    """The optional torch backend (pipelines) runs the same chunking: fp32 equals the numpy
    engine; bf16 autocast stays close (its rounding, not a different computation)."""
    from visemenet_core.torch_engine import TorchEngine
    net, path, feats, mean, std = model_file
    m = model_io.load(path)
    ref = engine.Engine(m).run(feats, chunk=80, warmup=40)
    fp32 = TorchEngine(m, bf16=False).run(feats, chunk=80, warmup=40)
    for k in ("z", "q", "a", "v", "j"):
        assert np.abs(fp32[k] - ref[k]).max() <= 1e-4, k
    bf16 = TorchEngine(m).run(feats, chunk=80, warmup=40, outputs=("activations", "values"))
    assert {f for f in bf16._fields if getattr(bf16, f) is not None} == {"activations", "values"}
    for k in ("a", "v"):
        assert np.abs(bf16[k] - ref[k]).mean() <= 0.02, k
