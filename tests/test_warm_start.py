"""nets.warm_start: a student with fewer viseme layers than its teacher keeps every teacher weight
that fits (shared stage, decoders, each viseme stack's first layer); the numpy engine, run on the
teacher with its viseme stacks cut to that many layers, gives the student's outputs."""
import os

from dataclasses import replace

import numpy as np

from visemenet_core import audio, engine, features, model_io, nets
from visemenet_core.training import train
from visemenet_core.training.corpus.dataset import Utterance

TINY = os.path.join(os.path.dirname(__file__), "fixtures", "tiny_model.json")
HELLO = os.path.join(os.path.dirname(__file__), "..", "examples", "hello.wav")


def test_a_student_with_fewer_viseme_layers_keeps_every_teacher_weight_that_fits():
    teacher = model_io.load(TINY)
    cfg = replace(nets.NetConfig.from_dict(teacher.config), viseme_layers=1)
    student, fresh = nets.warm_start(teacher, cfg)
    assert fresh == ()                                   # nothing the student has is new
    state = student.state_dict()
    viseme = [k for k in state if k.split(".")[0] in ("act_rnn", "val_rnn", "jali_rnn")]
    assert viseme and not any("_l1" in k for k in viseme)     # the stacks' second layers are gone
    assert any(k.startswith("shared.") and "_l1" in k for k in state)   # the shared stage's stay
    for k, v in state.items():
        assert np.array_equal(v.numpy(), np.asarray(teacher.weights[k], np.float32)), k
    # the numpy engine on the teacher, viseme stacks cut to one layer, is the student
    eng = engine.Engine(teacher)
    eng.viseme.layers = eng.viseme.layers[:1]
    raw = features.compute(audio.load(HELLO).samples)
    want = eng.run_sequence(raw)
    got = train.predict(student, eng.normalise(raw))
    assert np.abs(1 / (1 + np.exp(-got["a"])) - want.activations).max() < 1e-4
    assert np.abs(got["v"] - want.values).max() < 1e-4


def test_a_weight_whose_shape_changed_starts_fresh():
    teacher = model_io.load(TINY)
    cfg = replace(nets.NetConfig.from_dict(teacher.config), fc=16)       # decoders wider
    student, fresh = nets.warm_start(teacher, cfg)
    assert fresh and all("_dec." in k for k in fresh), fresh
    assert np.array_equal(student.state_dict()["shared.weight_hh_l0"].numpy(),
                          np.asarray(teacher.weights["shared.weight_hh_l0"], np.float32))


def _student_of_tiny():
    teacher = model_io.load(TINY)
    cfg = replace(nets.NetConfig.from_dict(teacher.config), viseme_layers=1)
    return teacher, nets.warm_start(teacher, cfg)[0]


def test_the_distillation_loss_pulls_a_student_towards_its_teacher_and_only_there():
    torch = __import__("torch")
    teacher, student = _student_of_tiny()
    eng = engine.Engine(teacher)
    x = torch.from_numpy(eng.normalise(features.compute(audio.load(HELLO).samples)))[None]
    xw = nets.window(x, student.cfg.context_before, student.cfg.context_after)
    with torch.no_grad():
        want = nets.from_model(teacher)(xw, x)
    # the teacher's own outputs in the student's place: nothing to learn
    same = {k: v.clone().requires_grad_(True) for k, v in want.items()}
    train.distillation_loss(same, want).backward()
    for k in "zavj":
        assert same[k].grad.abs().max() < 1e-6, k
    # the student's outputs: every term has somewhere to go, and a step downhill comes closer
    out = student(xw, x)
    loss = train.distillation_loss(out, want)
    assert float(loss.detach()) > float(train.distillation_loss(want, want)) + 1e-4
    loss.backward()
    assert all(p.grad is not None for p in student.act_rnn.parameters())


def test_training_with_a_teacher_brings_the_student_closer_to_it():
    torch = __import__("torch")
    teacher, student = _student_of_tiny()
    eng = engine.Engine(teacher)
    feats = eng.normalise(features.compute(audio.load(HELLO).samples))
    t_net = nets.from_model(teacher)
    want = train.predict(t_net, feats)
    # corpus targets that the teacher never gave (all rest) and a strong distillation weight: the
    # student must follow the teacher, not the corpus
    n = len(feats)
    utt = Utterance(feats, np.zeros(n, np.int64), np.zeros((n, 31), np.float32),
                    np.zeros((n, 29), np.float32), np.zeros((n, 76), np.float32), "hello")
    data = train.stack_utterances([utt])

    def gap():
        got = train.predict(student, feats)
        return float(np.abs(1 / (1 + np.exp(-got["a"])) - 1 / (1 + np.exp(-want["a"]))).mean())
    before = gap()
    cfg = train.TrainConfig(pretrain_steps=0, joint_steps=30, batch=4, crop=60, lr=3e-3,
                            threads=1, log_every=1000, distil_weight=50.0, net=student.cfg)
    train.train(data, cfg, model=student, teacher=t_net)
    assert gap() < 0.85 * before, (before, gap())     # without the teacher it grows 3-fold
    cfg.distil_weight = 1.0
    with __import__("pytest").raises(ValueError, match="needs a teacher"):
        train.train(data, cfg, model=student)
