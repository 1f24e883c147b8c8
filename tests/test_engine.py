"""numpy engine vs torch (paper sizes, random weights): one sequence and chunked, each against
torch run on the whole sequence (no chunk plan on the reference side); a few training steps lower
the loss; a resumed run continues from its checkpoint's weights. The torch-free engine tests
(chunking, streaming, model files, progress) are in test_engine_numpy.py."""
import numpy as np
import pytest
import torch                    # a test dependency (pip install -e ".[train]"): never skipped

from visemenet_core import engine, features as F, landmarks, model_io
from visemenet_core.procedural import animator
from visemenet_core.training import train
from visemenet_core.training.corpus.dataset import Utterance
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


def test_a_few_training_steps_lower_the_loss(speech):
    utts = []
    for v in ("slt", "awb"):
        for t in ("Bob made a map of the moon.", "She sells sea shells.", "Five frogs flew fast."):
            r = synthesize(Voice("flite", v), t)
            a = animator.animate(r.phones, r.samples)
            utts.append(Utterance(F.compute(r.samples), a.phoneme_groups, a.dense, a.activations,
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
            return float(train.losses(out, *batch[1:5], joint=True)["total"])
    before = loss_now()
    train.train(data, cfg, model=net)
    after = loss_now()
    assert after < 0.8 * before, (before, after)


def _weights(net):
    return {k: v.detach().clone() for k, v in net.state_dict().items()}


def test_training_resumes_from_its_checkpoint(tmp_path, speech):
    a = animator.animate(speech.phones, speech.samples)
    f = F.compute(speech.samples)
    data = train.stack_utterances([Utterance(f, a.phoneme_groups, a.dense, a.activations,
                                             landmarks.rig_to_landmarks(a.dense), "u")])
    net = NetConfig(hidden=16, viseme_hidden=8, fc=8, layers=1, viseme_layers=1)
    cfg = train.TrainConfig(pretrain_steps=4, joint_steps=4, batch=2, crop=50, ckpt_every=2, threads=1,
                            log_every=1, net=net)
    w8 = _weights(train.train(data, cfg, str(tmp_path)))
    first = torch.load(tmp_path / "ckpt.pt", weights_only=True)    # plain data, no pickled code
    assert first["step"] == 8
    assert all(torch.equal(first["model"][k], w8[k]) for k in w8)
    torch.manual_seed(cfg.seed)
    w0 = _weights(VisemeNet(net))                  # what a fresh start would begin from
    assert max(float((w0[k] - w8[k]).abs().max()) for k in w8) > 1e-3
    # resumed with nothing left to do: the checkpoint's weights come back exactly
    again = _weights(train.train(data, cfg, str(tmp_path)))
    assert all(torch.equal(again[k], w8[k]) for k in w8)
    # resumed for 4 more steps: the weights continue from step 8 (a few small Adam steps away),
    # not from a fresh initialisation
    cfg.joint_steps = 8
    w12 = _weights(train.train(data, cfg, str(tmp_path)))
    log = (tmp_path / "train.log").read_text()
    assert "resumed at step 8" in log and "step 12/12" in log
    assert torch.load(tmp_path / "ckpt.pt", weights_only=True)["step"] == 12
    moved = sum(float((w12[k] - w8[k]).norm() ** 2) for k in w8) ** 0.5
    fresh = sum(float((w0[k] - w8[k]).norm() ** 2) for k in w8) ** 0.5
    assert 0 < moved < 0.75 * fresh, (moved, fresh)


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
    data = train.stack_utterances([Utterance(f, a.phoneme_groups, a.dense, a.activations,
                                             landmarks.rig_to_landmarks(a.dense), "u")])
    cfg = train.TrainConfig(pretrain_steps=1, joint_steps=1, batch=1, crop=50, threads=1,
                            net=NetConfig(hidden=8, viseme_hidden=8, fc=8, layers=1, viseme_layers=1))
    with pytest.raises(ValueError, match="ckpt.pt: cannot resume from this checkpoint"):
        train.train(data, cfg, str(tmp_path))
    assert not marker.exists()


def test_torch_backend_matches_numpy_engine(model_file):
    """The optional torch backend (pipelines), chunked: fp32 equals torch on the whole sequence
    (the reference never goes through engine.plan) and the numpy engine; bf16 autocast stays
    close (its rounding, not a different computation)."""
    from visemenet_core.torch_engine import TorchEngine
    net, path, feats, mean, std = model_file
    m = model_io.load(path)
    ref = train.predict(net, (feats - mean) / std)
    ref["a"] = 1 / (1 + np.exp(-ref["a"]))
    fp32 = TorchEngine(m, bf16=False).run(feats, chunk=80, warmup=40, batch=2)
    for k in ("z", "q", "a", "v", "j"):
        assert np.abs(fp32[k] - ref[k]).max() <= 1e-4, k
    num = engine.Engine(m).run(feats, chunk=80, warmup=40)
    for k in ("z", "q", "a", "v", "j"):
        assert np.abs(fp32[k] - num[k]).max() <= 1e-4, k
    bf16 = TorchEngine(m).run(feats, chunk=80, warmup=40, outputs=("activations", "values"))
    assert {f for f in bf16._fields if getattr(bf16, f) is not None} == {"activations", "values"}
    for k in ("a", "v"):
        assert np.abs(bf16[k] - ref[k]).mean() <= 0.02, k
