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
    # the student's outputs: above the floor, and each of the four terms reaches its own part of
    # the network (group posterior, activations, rig values, JA/LI)
    out = student(xw, x)
    loss = train.distillation_loss(out, want)
    assert float(loss.detach()) > float(train.distillation_loss(want, want)) + 1e-4
    for key, part in (("z", student.group_dec), ("a", student.act_dec), ("v", student.val_dec),
                      ("j", student.jali_dec)):
        student.zero_grad()
        only = {k: (out[k] if k == key else want[k]) for k in "zavj"}
        train.distillation_loss(only, want).backward(retain_graph=True)
        assert max(float(p.grad.abs().max()) for p in part.parameters()) > 0, key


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

    def gap(net):
        got = train.predict(net, feats)
        return float(np.abs(1 / (1 + np.exp(-got["a"])) - 1 / (1 + np.exp(-want["a"]))).mean())
    before = gap(student)
    t_net.train()                                      # train() must put it in eval mode itself
    t_weights = {k: v.clone() for k, v in t_net.state_dict().items()}
    cfg = train.TrainConfig(pretrain_steps=0, joint_steps=30, batch=4, crop=60, lr=3e-3,
                            threads=1, log_every=1000, bf16=False, distil_weight=50.0,
                            net=student.cfg)
    train.train(data, cfg, model=student, teacher=t_net)
    assert gap(student) < 0.85 * before, (before, gap(student))
    # the teacher learnt nothing and stays frozen
    assert not t_net.training and not any(p.requires_grad for p in t_net.parameters())
    assert all(torch.equal(v, t_weights[k]) for k, v in t_net.state_dict().items())
    # the same steps without the teacher: the corpus's all-rest targets pull the student away
    _, alone = _student_of_tiny()
    train.train(data, replace(cfg, distil_weight=0.0), model=alone)
    assert gap(alone) > before, (before, gap(alone))
    with __import__("pytest").raises(ValueError, match="needs a teacher"):
        train.train(data, cfg, model=student)
    # the same utterance marked as an espeak_dtw voice, with --distil-dtw 0: the teacher has no
    # say there, so the run is the teacher-free one step for step
    dtw_cfg = replace(cfg, distil_dtw=0.0)
    dtw_data = train.stack_utterances([utt], distil_factors=train.distil_factors(dtw_cfg, ["hello"], {}))
    _, freed = _student_of_tiny()
    train.train(dtw_data, dtw_cfg, model=freed, teacher=t_net)
    assert all(torch.equal(v, alone.state_dict()[k]) for k, v in freed.state_dict().items())
    # the same through its language (--distil-language it=0): teacher-free step for step again,
    # and a language factor of 1 is the distilled run's
    it_data = train.stack_utterances([utt], distil_factors={"hello": 0.0})
    _, by_language = _student_of_tiny()
    train.train(it_data, replace(cfg, distil_languages={"it": 0.0}), model=by_language,
                teacher=t_net)
    assert all(torch.equal(v, alone.state_dict()[k]) for k, v in by_language.state_dict().items())
    _, kept = _student_of_tiny()
    train.train(train.stack_utterances([utt], distil_factors={"hello": 1.0}),
                replace(cfg, distil_languages={"it": 1.0}), model=kept, teacher=t_net)
    assert gap(kept) == __import__("pytest").approx(gap(student), rel=1e-4)


def test_distil_rounded_frees_the_rounded_frames_from_the_teacher():
    """--distil-rounded F: the teacher's weight at the frames labelled with a rounded mouth is F
    (times any other factor); at 0 a crop of rounded frames trains as if there were no teacher."""
    torch = __import__("torch")
    from visemenet_core.schema import PHONEME_GROUPS
    teacher, _ = _student_of_tiny()
    feats = engine.Engine(teacher).normalise(features.compute(audio.load(HELLO).samples))
    n = len(feats)
    rounded, plain = PHONEME_GROUPS.index("U"), PHONEME_GROUPS.index("Ee")
    groups = np.where(np.arange(n) < n // 2, rounded, plain).astype(np.int64)
    u = Utterance(feats, groups, np.zeros((n, 31), np.float32), np.zeros((n, 29), np.float32),
                  np.zeros((n, 76), np.float32), "hello")
    b = train.Sampler(train.stack_utterances([u], distil_factors={"hello": 0.5}), 40, 4, 0)()
    cfg = train.TrainConfig(distil_rounded=0.25, distil_languages={"it": 0.5})
    w = train.distil_frame_weights(b, cfg)
    want = torch.where(b.groups == rounded, 0.125, 0.5)
    assert torch.equal(w, want.to(w.dtype))
    assert train.distil_frame_weights(b, train.TrainConfig()) is None
    # every frame rounded and a factor 0: step for step the run without a teacher
    all_round = Utterance(feats, np.full(n, rounded, np.int64), np.zeros((n, 31), np.float32),
                          np.zeros((n, 29), np.float32), np.zeros((n, 76), np.float32), "hello")
    data = train.stack_utterances([all_round])
    cfg = train.TrainConfig(pretrain_steps=0, joint_steps=5, batch=2, crop=60, lr=3e-3, threads=1,
                            log_every=1000, bf16=False, distil_weight=50.0)
    _, alone = _student_of_tiny()
    train.train(data, replace(cfg, distil_weight=0.0, net=alone.cfg), model=alone)
    _, freed = _student_of_tiny()
    train.train(data, replace(cfg, distil_rounded=0.0, net=freed.cfg), model=freed,
                teacher=nets.from_model(teacher))
    assert all(torch.equal(v, alone.state_dict()[k]) for k, v in freed.state_dict().items())
    _, taught = _student_of_tiny()
    train.train(data, replace(cfg, net=taught.cfg), model=taught, teacher=nets.from_model(teacher))
    assert not all(torch.equal(v, alone.state_dict()[k]) for k, v in taught.state_dict().items())


def test_distillation_frame_weights_free_the_zero_weighted_frames():
    torch = __import__("torch")
    teacher, student = _student_of_tiny()
    x = torch.from_numpy(engine.Engine(teacher).normalise(features.compute(audio.load(HELLO).samples)))[None]
    xw = nets.window(x, student.cfg.context_before, student.cfg.context_after)
    with torch.no_grad():
        want = nets.from_model(teacher)(xw, x)
        got = student(xw, x)
    T = x.shape[1]
    ones = torch.ones(1, T)
    assert float(train.distillation_loss(got, want, ones)) == __import__("pytest").approx(
        float(train.distillation_loss(got, want)), rel=1e-5)
    # the second half weighs 0: no gradient reaches its outputs, the first half's still does
    half = torch.cat([torch.ones(1, T // 2), torch.zeros(1, T - T // 2)], 1)
    out = {k: v.clone().requires_grad_(True) for k, v in got.items()}
    train.distillation_loss(out, want, half).backward()
    for k in "zavj":
        assert out[k].grad[:, T // 2:].abs().max() == 0, k
        assert out[k].grad[:, :T // 2].abs().max() > 0, k


def test_a_distilled_run_resumes_only_with_its_teacher(tmp_path):
    teacher, student = _student_of_tiny()
    feats = engine.Engine(teacher).normalise(features.compute(audio.load(HELLO).samples))
    n = len(feats)
    data = train.stack_utterances([Utterance(feats, np.zeros(n, np.int64), np.zeros((n, 31), np.float32),
                                             np.zeros((n, 29), np.float32), np.zeros((n, 76), np.float32), "u")])
    cfg = train.TrainConfig(pretrain_steps=0, joint_steps=2, batch=2, crop=50, threads=1,
                            log_every=1000, bf16=False, distil_weight=1.0, teacher="a" * 64,
                            net=student.cfg)
    train.train(data, cfg, str(tmp_path), model=student, teacher=nets.from_model(teacher))
    u = Utterance(feats, np.zeros(n, np.int64), np.zeros((n, 31), np.float32),
                  np.zeros((n, 29), np.float32), np.zeros((n, 76), np.float32), "u")
    with __import__("pytest").raises(ValueError, match="--distil-dtw"):
        train.train(train.stack_utterances([u], distil_factors={}), replace(cfg, distil_dtw=0.0),
                    str(tmp_path), model=student, teacher=nets.from_model(teacher))
    it_data = train.stack_utterances([u], distil_factors={"u": 0.0})
    with __import__("pytest").raises(ValueError, match="--distil-language none"):
        train.train(it_data, replace(cfg, distil_languages={"it": 0.0}), str(tmp_path),
                    model=student, teacher=nets.from_model(teacher))
    # the factors asked for and the data's factors go together
    for asked in ({"distil_languages": {"it": 0.0}}, {"distil_dtw": 0.0}):
        with __import__("pytest").raises(ValueError, match="go together"):
            train.train(data, replace(cfg, **asked), str(tmp_path), model=student,
                        teacher=nets.from_model(teacher))
    # a teacher that hears clean twins (--distil-clean) trains, and is part of what a run resumes with
    twinned = train.stack_utterances([u, u], twins=[1, -1])
    (tmp_path / "clean").mkdir()
    train.train(twinned, replace(cfg, distil_clean=True), str(tmp_path / "clean"), model=student,
                teacher=nets.from_model(teacher))
    with __import__("pytest").raises(ValueError, match="and --distil-clean, or use another --run"):
        train.train(twinned, replace(cfg, distil_clean=True), str(tmp_path), model=student,
                    teacher=nets.from_model(teacher))
    cfg.teacher = "b" * 64
    with __import__("pytest").raises(ValueError, match="resume it with the same --teacher"):
        train.train(data, cfg, str(tmp_path), model=student, teacher=nets.from_model(teacher))


def test_the_cli_refuses_a_distil_weight_without_a_teacher_and_a_teacher_that_is_not_a_model(tmp_path):
    import subprocess
    import sys
    run = lambda *a: subprocess.run([sys.executable, "-m", "visemenet_core", "train", "--corpus",
                                     str(tmp_path), "--run", str(tmp_path / "r"), *a],
                                    capture_output=True, text=True, timeout=120)
    r = run("--distil-weight", "2")
    assert r.returncode == 2 and "--distil-weight needs --teacher" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    r = run("--distil-clean")
    assert r.returncode == 2 and "--distil-clean needs --teacher" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    r = run("--distil-clean", "--teacher", str(tmp_path / "t.json"), "--tempo", "0.1")
    assert r.returncode == 2 and "--distil-clean and --tempo do not go together" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    r = run("--distil-dtw", "0")
    assert r.returncode == 2 and "--distil-dtw needs --teacher" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    for flag in ("--distil-rounded", "--distil-dtw"):
        r = run(flag, "-1", "--teacher", str(tmp_path / "t.json"))
        assert r.returncode == 2 and f"{flag} needs --teacher MODEL.json and a factor of 0" in r.stderr, r.stderr
    r = run("--distil-rounded", "0")
    assert r.returncode == 2 and "--distil-rounded needs --teacher" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    for spec, says in (("it", "give LANG=F"), ("it=-1", "give LANG=F"), ("=0", "give LANG=F"),
                       ("it=nan", "give LANG=F"), ("it=0", "--distil-language needs --teacher")):
        r = run("--distil-language", spec)
        assert r.returncode == 2 and says in r.stderr, (spec, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    r = run("--distil-language", "it=0", "--distil-language", "it=1")
    assert r.returncode == 2 and "given twice" in r.stderr, r.stderr
    bad = tmp_path / "teacher.json"
    bad.write_text("{}")
    r = run("--teacher", str(bad))
    assert r.returncode == 2 and "teacher.json" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "r").exists()          # refused before anything was written
