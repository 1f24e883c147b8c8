"""train --distil-clean: the teacher hears each augmented utterance's clean copy (training/clean_twins,
train.stack_utterances(twins=...), the Sampler's Batch.teacher_feats), frame for frame."""
import numpy as np
import pytest

torch = pytest.importorskip("torch")

from visemenet_core.training import clean_twins, train  # noqa: E402
from visemenet_core.training.corpus.dataset import Utterance  # noqa: E402


def line(prompt, voice="LibriSpeech-1", n=40, aug=None):
    return {"prompt": prompt, "voice": voice, "n_frames": n, "augmentation": aug or {}}


NOISY = {"noise": {"kind": "white", "snr_db": 20.0}}


def test_an_augmented_line_is_paired_with_the_first_clean_copy_of_its_recording():
    lines = [line("a.flac", aug=NOISY),            # 0: clean copy at 2
             line("b.flac"),                        # 1: clean
             line("a.flac"),                        # 2: clean
             line("a.flac"),                        # 3: a second clean copy (2 comes first)
             line("a.flac", n=37, aug={"tempo": 0.93}),   # 4: tempo moved its phones: no twin
             line("a.flac", voice="LibriSpeech-2", aug=NOISY),  # 5: another voice: no twin
             line("c.flac", aug=NOISY)]             # 6: no clean copy stacked
    assert clean_twins.twin_indices(lines).tolist() == [2, -1, -1, -1, -1, -1, -1]


def utt(uid, n, base, group=0):
    """An utterance whose features carry base + its frame index, whose phoneme-group track is
    `group` and whose first landmark is its frame index (targets are not augmented: they say
    where a batch's frame came from)."""
    f = np.zeros((n, 65), np.float32)
    f[:, 0] = base + np.arange(n)
    lmk = np.zeros((n, 76), np.float16)
    lmk[:, 0] = np.arange(n)
    return Utterance(f, np.full(n, group, np.int8), np.zeros((n, 31), np.float16),
                     np.zeros((n, 29), np.uint8), lmk, uid)


def test_the_teacher_hears_the_twins_frames_unwarped_and_the_others_as_the_student_does():
    utts = [utt("noisy", 30, 1000.0, 1), utt("clean", 30, 2000.0, 2), utt("alone", 30, 3000.0, 3)]
    d = train.stack_utterances(utts, twins=[1, -1, -1])
    assert d.teacher_frames.tolist() == list(range(30, 60)) + [-1] * 60
    d.norm_mean, d.norm_std = np.zeros(65, np.float32), np.ones(65, np.float32)
    b = train.Sampler(d, 10, 64, 0, warp=0.1, tilt=0.5, time_mask=3)()
    student, teacher = b.feats[..., 0].numpy(), b.teacher_feats[..., 0].numpy()
    twinned = (b.groups == 1).numpy()
    assert twinned.any() and (~twinned).any()
    # at a twinned frame: the clean twin's same frame, exactly (no warp, no mask) ...
    assert np.array_equal(teacher[twinned], 2000 + b.lmk[..., 0].numpy()[twinned])
    assert not np.isclose(teacher[twinned], student[twinned]).any()
    # ... elsewhere what the student hears, warp and mask included
    assert np.array_equal(teacher[~twinned], student[~twinned])
    assert not np.array_equal(student[~twinned], 1000 * b.groups.numpy()[~twinned]
                              + b.lmk[..., 0].numpy()[~twinned])        # the warp did act
    assert b.teacher_feats.shape == b.feats.shape
    assert train.Sampler(train.stack_utterances(utts), 10, 4, 0)().teacher_feats is None


def test_a_twin_of_another_length_and_tempo_crops_are_refused():
    utts = [utt("noisy", 30, 0.0), utt("clean", 29, 0.0)]
    with pytest.raises(ValueError, match="noisy: its twin clean has 29 frames"):
        train.stack_utterances(utts, twins=[1, -1])
    d = train.stack_utterances([utt("noisy", 30, 0.0), utt("clean", 30, 0.0)], twins=[1, -1])
    with pytest.raises(ValueError, match="drop --tempo or --distil-clean"):
        train.Sampler(d, 10, 4, 0, tempo=0.2)()
    with pytest.raises(ValueError, match="teacher_frames go together"):
        train.train(train.stack_utterances(utts), train.TrainConfig(distil_clean=True, distil_weight=1.0),
                    teacher=object())


def test_each_stacked_utterance_gets_the_manifest_line_of_its_own_corpus(tmp_path):
    """Ids count within one build, so two seeds' builds reuse them for other recordings: the line
    of an utterance is looked up in its own corpus, and its twin may come from another."""
    import json
    from visemenet_core.training import cli as train_cli

    def corpus(name, lines):
        d = tmp_path / name
        d.mkdir()
        (d / "manifest.jsonl").write_text("".join(
            json.dumps(dict(ln, id=f"realspeech_train-{i:06d}-human-x", split="realspeech_train")) + "\n"
            for i, ln in enumerate(lines)))
        return str(d)
    s0 = corpus("rs_s0", [line("a.flac", aug=NOISY), line("b.flac")])
    s1 = corpus("rs_s1", [line("a.flac"), line("b.flac", aug=NOISY), line("a.flac", n=41, aug={"tempo": 0.98})])
    ids = [f"realspeech_train-{i:06d}-human-x" for i in range(3)]
    stack = [(s0, [utt(ids[0], 40, 0.0), utt(ids[1], 40, 0.0)]),
             (s1, [utt(ids[0], 40, 0.0), utt(ids[1], 40, 0.0), utt(ids[2], 41, 0.0)])]
    lines = train_cli._manifest_lines(stack)
    assert [(ln["prompt"], bool(ln["augmentation"])) for ln in lines] == [
        ("a.flac", True), ("b.flac", False), ("a.flac", False), ("b.flac", True), ("a.flac", True)]
    # s0's noisy a.flac is twinned with s1's clean one, s1's noisy b.flac with s0's; no tempo twin
    assert clean_twins.twin_indices(lines).tolist() == [2, -1, -1, 1, -1]
