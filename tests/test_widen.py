"""visemenet widen: a wider copy of a model that computes the same outputs, saved as a checked model
file, whose new units (fresh, or copies of old ones) can learn something of their own."""
import json
import os

import numpy as np
import pytest
import torch

from visemenet_core import audio, cli, engine, features, model_io, nets
from visemenet_core.training import widen as wd

TINY = os.path.join(os.path.dirname(__file__), "fixtures", "tiny_model.json")
HELLO = os.path.join(os.path.dirname(__file__), "..", "examples", "hello.wav")


@pytest.fixture(scope="module")
def hello_feats():
    return features.compute(audio.load(HELLO).samples)


@pytest.mark.parametrize("units", ["fresh", "copy"])
def test_the_widened_model_gives_the_original_outputs(tmp_path, hello_feats, units):
    out = str(tmp_path / "wide" / "w.json")                  # a new run folder is made
    rc = cli.main(["widen", out, TINY, "--hidden", "20", "--viseme-hidden", "31", "--fc", "24",
                   "--units", units, "--noise", "0"])
    assert rc == 0
    wide, tiny = model_io.load(out), model_io.load(TINY)       # checksum and schema hold
    assert (wide.config["hidden"], wide.config["viseme_hidden"], wide.config["fc"]) == (20, 31, 24)
    assert wide.weights["shared.weight_hh_l1"].shape == (80, 20)
    assert wide.weights["act_dec.0.weight"].shape == (24, 31)
    want = engine.Engine(tiny).run(hello_feats)
    got = engine.Engine(wide).run(hello_feats)
    # fp16 storage of the split weights is the only difference
    for field in ("activations", "values", "groups"):
        a, b = getattr(want, field), getattr(got, field)
        assert np.abs(a - b).max() < 2e-3 * max(1.0, np.abs(a).max()), field
    np.testing.assert_array_equal(wide.thresholds, tiny.thresholds)
    assert wide.feature_norm == tiny.feature_norm
    src = wide.meta["widened_from"]
    assert src["sha256"] == json.load(open(TINY))["sha256"] and src["widths"]["fc"] == 24
    assert src["units"] == units


def test_fresh_units_are_unseen_by_the_old_ones_and_learn_at_once(tmp_path, hello_feats):
    out = str(tmp_path / "w.json")
    wide = wd.widen(out, TINY, wd.Widths(hidden=24, viseme_hidden=12, fc=12))
    tiny = model_io.load(TINY)
    hh = wide.weights["shared.weight_hh_l0"].reshape(4, 24, 24)
    np.testing.assert_array_equal(hh[:, :12, 12:], 0)             # no old unit reads a new one ...
    assert np.abs(hh[:, 12:, 12:]).min() > 0                     # (the new ones read each other)
    np.testing.assert_array_equal(wide.weights["shared.weight_ih_l1"].reshape(4, 24, 24)[:, :12, 12:], 0)
    np.testing.assert_array_equal(wide.weights["group_dec.0.weight"][:, 12:], 0)
    new = wide.weights["shared.weight_ih_l0"].reshape(4, 24, -1)[:, 12:]
    old = tiny.weights["shared.weight_ih_l0"].reshape(4, 12, -1)
    assert 0.8 / np.sqrt(24) < np.abs(new).max() <= 1 / np.sqrt(24)   # drawn as torch draws them
    for u in range(12):                                                 # ... and none is a copy
        assert np.abs(new[:, u:u + 1] - old).max(axis=(0, 2)).min() > 1e-2
    # one backward pass: the weights that read the new units get gradients at once
    net = nets.from_model(model_io.load(out)).train()
    x = torch.from_numpy(engine.Engine(wide).normalise(hello_feats).astype(np.float32))[None]
    o = net(nets.window(x), x)
    (o["z"].square().mean() + o["q"].square().mean()).backward()
    assert net.group_dec[0].weight.grad[:, 12:].abs().max() > 0
    assert net.shared.weight_ih_l1.grad.reshape(4, 24, 24)[:, :, 12:].abs().max() > 0


def test_noise_moves_only_the_copies_and_the_copies_learn_apart(tmp_path, hello_feats):
    out = str(tmp_path / "w.json")
    wide = wd.widen(out, TINY, wd.Widths(hidden=24, viseme_hidden=12, fc=12), noise=0.05, units="copy")
    tiny = model_io.load(TINY)
    w_new, w_old = wide.weights["shared.weight_ih_l0"], tiny.weights["shared.weight_ih_l0"]
    new4, old4 = w_new.reshape(4, 24, -1), w_old.reshape(4, 12, -1)
    np.testing.assert_allclose(new4[:, :12], old4, atol=1e-3)   # the original units: fp16 only
    assert np.abs(new4[:, 12:] - old4).max() > 1e-3             # their copies: noisy
    # one backward pass: a copy and its original get different gradients on their input rows
    net = nets.from_model(model_io.load(out)).train()
    x = torch.from_numpy(engine.Engine(wide).normalise(hello_feats).astype(np.float32))[None]
    out_t = net(nets.window(x), x)
    (out_t["z"].square().mean() + out_t["a"].square().mean()).backward()
    g = net.shared.weight_ih_l0.grad.reshape(4, 24, -1)
    assert not torch.allclose(g[:, 3], g[:, 15], rtol=0.05, atol=0.0)


@pytest.mark.parametrize("args, says", [
    (["--hidden", "8"], "fewer units (8) than the model's (12)"),
    (["--fc", "4"], "fewer units (4)"),
    (["--hidden", "16", "--fc", "0"], "fewer units (0)"),
    (["--hidden", "16", "--units", "copy", "--noise", "nan"], "finite number of 0 or more"),
    (["--hidden", "16", "--units", "copy", "--noise", "-0.1"], "finite number of 0 or more"),
    (["--hidden", "16", "--noise", "0.1"], "give --units copy"),
])
def test_narrower_widths_are_refused_in_one_line(tmp_path, capsys, args, says):
    out = str(tmp_path / "w.json")
    assert cli.main(["widen", out, TINY, *args]) == 2
    err = capsys.readouterr().err.strip()
    assert says in err and len(err.splitlines()) == 1
    assert os.listdir(tmp_path) == []


def test_the_model_itself_may_not_be_the_output(tmp_path, capsys):
    import shutil
    src = tmp_path / "m.json"
    shutil.copy(TINY, src)
    shutil.copy(os.path.join(os.path.dirname(TINY), json.load(open(TINY))["weights_file"]), tmp_path)
    before = {p: os.path.getmtime(tmp_path / p) for p in os.listdir(tmp_path)}
    assert cli.main(["widen", str(src), str(src), "--hidden", "16"]) == 2
    assert "is also an input" in capsys.readouterr().err
    assert {p: os.path.getmtime(tmp_path / p) for p in os.listdir(tmp_path)} == before


def test_new_units_learn_k_times_as_fast_while_the_old_weights_continue(tmp_path):
    from visemenet_core import landmarks
    from visemenet_core.procedural import animator
    from visemenet_core.training import train
    from visemenet_core.training.corpus.dataset import Utterance
    from visemenet_core.training.tts import Voice, synthesize
    out = str(tmp_path / "w.json")
    wide = wd.widen(out, TINY, wd.Widths(hidden=24, viseme_hidden=12, fc=16))
    speech = synthesize(Voice("flite", "rms"), "Please pass the bread and the butter.")
    a = animator.animate(speech.phones, speech.samples)
    f = engine.Engine(wide).normalise(features.compute(speech.samples)).astype(np.float32)
    data = train.stack_utterances([Utterance(f, a.phoneme_groups, a.dense, a.activations,
                                             landmarks.rig_to_landmarks(a.dense), "u")])
    net0 = nets.from_model(wide)
    masks = wd.new_unit_masks({k: tuple(v.shape) for k, v in net0.state_dict().items()},
                              wide.config, wide.meta["widened_from"])
    moved = {}
    for k in (1.0, 10.0):
        cfg = train.TrainConfig(pretrain_steps=0, joint_steps=6, batch=2, crop=50, threads=1,
                                lr=1e-4, new_unit_lr=k, net=net0.cfg)
        net = train.train(data, cfg, model=nets.from_model(wide),
                          new_units=masks if k != 1.0 else None)
        d = {n: (p.detach() - net0.state_dict()[n]).abs().numpy() for n, p in net.state_dict().items()}
        moved[k] = (np.mean([d[n][m].mean() for n, m in masks.items() if m.any()]),
                    np.mean([d[n][~m].mean() for n, m in masks.items() if (~m).any()]))
    new_1, old_1 = moved[1.0]
    new_10, old_10 = moved[10.0]
    assert new_10 > 5 * new_1                       # the new units' weights: about 10 x the step
    assert 0.5 < old_10 / old_1 < 2                 # the model's own weights: about the same
    with pytest.raises(ValueError, match="masks"):
        train.train(data, cfg, model=nets.from_model(wide))


def test_a_new_unit_lr_needs_a_widened_model(tmp_path, capsys):
    rc = cli.main(["train", "--corpus", str(tmp_path), "--run", str(tmp_path / "r"), "--init", TINY,
                   "--new-unit-lr", "10"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1
    assert "made by `visemenet widen`" in err and "tiny_model.json" in err
    assert not os.path.exists(tmp_path / "r")                  # refused before anything is made


def test_the_masks_mark_exactly_the_new_units_weights(tmp_path):
    """Widen a model whose weights are all 1 (fresh units): every weight the widening made (drawn
    or 0) is a new unit's, every weight left at 1 is the model's own."""
    tiny = model_io.load(TINY)
    ones = {k: np.ones_like(v) for k, v in tiny.weights.items()}
    src = str(tmp_path / "ones.json")
    model_io.save(src, ones, tiny.config, tiny.thresholds, tiny.norm_mean, tiny.norm_std,
                  feature_norm=tiny.feature_norm)
    wide = wd.widen(str(tmp_path / "w.json"), src, wd.Widths(hidden=20, viseme_hidden=17, fc=15))
    masks = wd.new_unit_masks({k: v.shape for k, v in wide.weights.items()}, wide.config,
                              wide.meta["widened_from"])
    assert masks.keys() == wide.weights.keys()
    for k, w in wide.weights.items():
        np.testing.assert_array_equal(masks[k], w != 1, err_msg=k)


def test_a_new_unit_lr_does_not_go_with_another_viseme_layer_count(tmp_path, capsys):
    out = str(tmp_path / "w.json")
    wd.widen(out, TINY, wd.Widths(hidden=16, viseme_hidden=12, fc=12))
    rc = cli.main(["train", "--corpus", str(tmp_path), "--run", str(tmp_path / "r"), "--init", out,
                   "--new-unit-lr", "10", "--viseme-layers", "1"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "--viseme-layers 1 do not go together" in err and len(err.splitlines()) == 1
    assert not os.path.exists(tmp_path / "r")
