"""The activation loss's closure weights (training/train.losses): a missed closure costs
closure_weight times more; a false closure on N/T/D/L, TH/DH, F/V frames costs confuser_weight
times more, and on other phones as before; on silver frames (labels from recognised words) the
closure controls' "lips open" targets weigh silver_negatives."""
import pytest

torch = pytest.importorskip("torch")

from visemenet_core.schema import CHANNEL_INDEX, N_RIG, PHONEME_GROUPS  # noqa: E402
from visemenet_core.training import train  # noqa: E402

T = 4
MBP = CHANNEL_INDEX["MBP"]


def batch(group: str, mbp_on: bool, mbp_logit: float):
    """One crop of T frames of one phoneme group; the network says mbp_logit for MBP, -9 for the rest."""
    out = {"z": torch.zeros(1, T, len(PHONEME_GROUPS)), "q": torch.zeros(1, T, 76),
           "a": torch.full((1, T, N_RIG), -9.0), "v": torch.zeros(1, T, N_RIG), "j": torch.zeros(1, T, 2)}
    out["a"][..., MBP] = mbp_logit
    groups = torch.full((1, T), PHONEME_GROUPS.index(group), dtype=torch.long)
    act = torch.zeros(1, T, N_RIG)
    act[..., MBP] = float(mbp_on)
    rig = torch.zeros(1, T, N_RIG + 2)
    return out, groups, rig, act, torch.zeros(1, T, 76)


def la(group, mbp_on, logit, **kw):
    out, groups, rig, act, lmk = batch(group, mbp_on, logit)
    return float(train.losses(out, groups, rig, act, lmk, joint=True, **kw)["a"])


def test_false_closure_on_a_nasal_costs_the_confuser_weight():
    base = la("LNTD", False, 2.0)
    assert la("LNTD", False, 2.0, confuser_weight=4.0) > 3.0 * base
    assert la("Ah", False, 2.0, confuser_weight=4.0) == pytest.approx(la("Ah", False, 2.0), rel=1e-3)
    # a true closure on those groups (an M next to an N) is not a confuser frame
    assert la("LNTD", True, -2.0, confuser_weight=4.0) == pytest.approx(la("LNTD", True, -2.0), rel=1e-3)


def test_missed_closure_costs_the_closure_weight():
    assert la("MBP", True, -2.0, closure_weight=5.0) > 4.0 * la("MBP", True, -2.0)


def test_silver_frames_weigh_their_open_lips_less():
    silver = torch.ones(1, T, dtype=torch.bool)
    gold = torch.zeros(1, T, dtype=torch.bool)
    base = la("Ah", False, 2.0)
    # MBP (and only the closure controls) lose their "lips open" target on silver frames ...
    assert la("Ah", False, 2.0, silver=silver, silver_negatives=0.0) < 0.05 * base
    assert la("Ah", False, 2.0, silver=silver, silver_negatives=0.5) == pytest.approx(0.5 * base, rel=0.05)
    assert la("Ah", False, 2.0, silver=gold, silver_negatives=0.0) == pytest.approx(base, rel=1e-4)
    # ... and a closure they do show is still taught in full
    assert la("MBP", True, -2.0, silver=silver, silver_negatives=0.0) == pytest.approx(
        la("MBP", True, -2.0), rel=1e-4)


def test_stacked_utterances_mark_their_silver_frames_and_distillation_factors():
    import numpy as np
    from visemenet_core.training.corpus.dataset import Utterance
    utts = [Utterance(np.zeros((n, 65)), np.zeros(n, int), np.zeros((n, 31)), np.zeros((n, 29)),
                      np.zeros((n, 76)), uid) for n, uid in ((3, "gold"), (5, "asr"), (2, "tts"))]
    d = train.stack_utterances(utts, silver_ids=["asr"], distil_factors={"tts": 0.5})
    assert d.silver.tolist() == [False] * 3 + [True] * 5 + [False] * 2
    assert d.distil_factor.tolist() == [1.0] * 8 + [0.5] * 2
    plain = train.stack_utterances(utts)
    assert plain.silver is None and plain.distil_factor is None
    # {} (factors asked for, none of these utterances named) is all ones, not None
    assert train.stack_utterances(utts, distil_factors={}).distil_factor.tolist() == [1.0] * 10
    b = train.Sampler(d, 4, 8, 0)()
    assert b.silver.shape == b.groups.shape and b.silver.dtype == torch.bool
    assert set(b.distil_factor.unique().tolist()) <= {0.5, 1.0}
    assert (train.Sampler(plain, 4, 8, 0)().distil_factor == 1).all()


def test_distillation_factors_multiply_the_dtw_route_and_the_language():
    cfg = train.TrainConfig(distil_dtw=0.5, distil_languages={"it": 0.0, "fr": 2.0})
    got = train.distil_factors(cfg, ["fr1", "it1"], {"it": ["it1", "it2"], "fr": ["fr1"], "en": ["en1"]})
    assert got == {"fr1": 1.0, "it1": 0.0, "it2": 0.0}
    assert train.distil_factors(train.TrainConfig(distil_dtw=0.25), ["d"], {"it": ["i"]}) == {"d": 0.25}
    assert train.distil_factors(train.TrainConfig(distil_languages={"it": 3.0}), ["d"],
                                {"it": ["d"]}) == {"d": 3.0}
    assert train.distil_factors(train.TrainConfig(), ["d"], {"it": ["d"]}) is None


def test_stacked_stream_keeps_the_corpus_dtypes_and_batches_cast_them():
    """The stream stores the corpus's float16 / uint8 / int8 targets (half the memory of float32);
    every batch still gets float32 targets and long groups, frame-aligned with the features."""
    import numpy as np
    from visemenet_core.training.corpus.dataset import Utterance
    n = 60
    t = np.arange(n)
    feats = np.zeros((n, 65), np.float32)
    feats[:, 0] = t                      # each frame carries its own index
    u = Utterance(feats, (t % 21).astype(np.int8), np.repeat((t / 64)[:, None], 31, 1).astype(np.float16),
                  np.repeat((t % 2)[:, None], 29, 1).astype(np.uint8),
                  np.repeat((t / 128)[:, None], 76, 1).astype(np.float16), "u")
    d = train.stack_utterances([u])
    assert (d.rig.dtype, d.act.dtype, d.groups.dtype, d.lmk.dtype) == (np.float16, np.uint8, np.int8, np.float16)
    d.feats -= 0.0                       # writable: the CLI normalises it in place
    b = train.Sampler(d, 8, 4, 0)()
    assert b.rig.dtype == b.act.dtype == b.lmk.dtype == torch.float32 and b.groups.dtype == torch.long
    pos = b.feats[..., 0].long()
    assert torch.equal(b.groups, pos % 21)
    assert torch.equal(b.rig[..., 5], pos.float() / 64) and torch.equal(b.lmk[..., 0], pos.float() / 128)
    assert torch.equal(b.act[..., 3], (pos % 2).float())


def lc(groups_seq, logits_mbp: float, **kw):
    """Lc of one crop whose frames are the groups named; the network gives the MBP group logit
    logits_mbp and 0 to every other group."""
    out, _, rig, act, lmk = batch("Ah", False, 0.0)
    groups = torch.tensor([[PHONEME_GROUPS.index(g) for g in groups_seq]], dtype=torch.long)
    out["z"][..., PHONEME_GROUPS.index("MBP")] = logits_mbp
    return float(train.losses(out, groups, rig, act, lmk, joint=False, **kw)["c"])


def test_group_closure_weight_counts_the_mbp_frames_more_in_the_group_loss():
    mixed = ["MBP", "Ah", "Ah", "Ah"]
    ce_mbp, ce_ah = lc(["MBP"] * T, -3.0), lc(["Ah"] * T, -3.0)   # per-frame losses
    # the network doubts the M/B/P frame (MBP logit -3): it counts 4 times in the mean ...
    assert lc(mixed, -3.0) == pytest.approx((ce_mbp + 3 * ce_ah) / 4)
    assert lc(mixed, -3.0, group_closure_weight=4.0) == pytest.approx((4 * ce_mbp + 3 * ce_ah) / 7)
    # ... a crop without M/B/P is untouched, and an all-MBP crop keeps its scale (weighted mean)
    assert lc(["Ah"] * T, -3.0, group_closure_weight=4.0) == pytest.approx(lc(["Ah"] * T, -3.0))
    assert lc(["MBP"] * T, -3.0, group_closure_weight=4.0) == pytest.approx(lc(["MBP"] * T, -3.0))


def test_rounding_weight_counts_the_rounded_mouths_more_in_both_losses():
    # Lc: an Oh frame the network doubts counts R times in the weighted mean, as an MBP frame
    # does under group_closure_weight; MBP keeps weight 1 unless asked
    ce_oh, ce_ah = lc(["Oh"] * T, -3.0), lc(["Ah"] * T, -3.0)
    mixed = ["Oh", "Ah", "Ah", "Ah"]
    assert lc(mixed, -3.0, rounding_weight=3.0) == pytest.approx((3 * ce_oh + 3 * ce_ah) / 6)
    assert lc(["MBP", "Ah"] * 2, -3.0, rounding_weight=3.0) == pytest.approx(lc(["MBP", "Ah"] * 2, -3.0))
    # La: a missed rounding (U active, the network says no) costs R times more; a false rounding
    # (U inactive, the network says yes: the weight is on active frames only) and a missed MBP
    # cost as before
    U = CHANNEL_INDEX["U"]

    def la_u(u_on: bool, **kw):
        out, groups, rig, act, lmk = batch("U", False, -9.0)
        out["a"][..., U] = -2.0 if u_on else 2.0
        act[..., U] = float(u_on)
        return float(train.losses(out, groups, rig, act, lmk, joint=True, **kw)["a"])
    assert la_u(True, rounding_weight=4.0) > 3.0 * la_u(True)
    assert la_u(False, rounding_weight=4.0) == pytest.approx(la_u(False), rel=1e-4)
    assert la("MBP", True, -2.0, rounding_weight=4.0) == pytest.approx(la("MBP", True, -2.0), rel=1e-4)
    assert train.ROUNDED == ["Oh", "Uh", "U", "Eu", "WA_PEDAL"]


def test_closure_frames_bilabial_weighs_the_m_b_p_frames_only():
    # a co-articulated vowel frame (MBP on beside an M) keeps its plain weight ...
    assert la("Ah", True, -2.0, closure_weight=5.0, closure_frames="bilabial") == pytest.approx(
        la("Ah", True, -2.0), rel=1e-4)
    assert la("Ah", True, -2.0, closure_weight=5.0) > 4.0 * la("Ah", True, -2.0)
    # ... and the bilabial's own frames still weigh closure_weight
    assert la("MBP", True, -2.0, closure_weight=5.0, closure_frames="bilabial") == pytest.approx(
        la("MBP", True, -2.0, closure_weight=5.0), rel=1e-4)
    with pytest.raises(ValueError, match="closure_frames"):
        la("Ah", True, -2.0, closure_frames="vowels")


def test_closure_frames_choices_are_the_cli_s():
    import argparse
    from visemenet_core.training import cli
    ap = argparse.ArgumentParser()
    cli.add_parser(ap.add_subparsers())
    action = next(a for sub in ap._subparsers._group_actions for p in sub.choices.values()
                  for a in p._actions if a.dest == "closure_frames")
    assert tuple(action.choices) == train.CLOSURE_FRAMES
