"""nets.warm_start: a student with fewer viseme layers than its teacher keeps every teacher weight
that fits (shared stage, decoders, each viseme stack's first layer); the numpy engine, run on the
teacher with its viseme stacks cut to that many layers, gives the student's outputs."""
import os

from dataclasses import replace

import numpy as np

from visemenet_core import audio, engine, features, model_io, nets
from visemenet_core.training import train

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
