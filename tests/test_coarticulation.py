"""One test per co-articulation rule, on constructed alignments; the animator's range and determinism."""
import numpy as np
import pytest

from visemenet_core.procedural import animator, coarticulation as co
from visemenet_core.phones import Phone, segments
from visemenet_core.schema import CHANNEL_INDEX as C, VISEME_INDEX as V


def seq(*items, start=0.3):
    """("m", 0.08), ("a", 0.2) ... -> IPA phones back to back, from `start` seconds."""
    out, t = [], start
    for label, dur in items:
        out.append(Phone(label, t, t + dur, "ipa"))
        t += dur
    return out


def curves(phones, end=None):
    an = animator.animate(phones, n_frames=int(((end or phones[-1].end) + 0.5) * 100))
    return an.dense


def at(t):
    return int(round(t * 100))


def test_lip_heavy_starts_early_ends_late_and_takes_over_neighbours():
    # "s u s": the rounded U colours the S's lips; "m u m" keeps its closures
    ph = seq(("a", 0.2), ("s", 0.1), ("u", 0.15), ("s", 0.1), ("a", 0.2))
    d = curves(ph)
    s1, u = ph[1], ph[2]
    mid_s = at(s1.start + 0.05)
    assert d[mid_s, V["U"]] > 0.2                           # U already on during the S ...
    assert d[mid_s, C["lips_WA_PEDAL"]] > 0.5               # ... its rounding well on ...
    assert np.argmax(d[mid_s, :20]) == V["S"]               # ... but the S's own mouth shows
    assert d[mid_s, V["S"]] <= co.NEIGHBOUR_LIP_AMP + 1e-6  # the S's own lip shape damped
    ev = co.place_apex(co.events_from_segments(segments(ph)))
    lh = co.lip_heavy(ev)
    assert lh[2].onset > ev[2].onset and lh[2].decay > ev[2].decay     # early and late
    assert lh[1].amp == co.NEIGHBOUR_LIP_AMP and lh[0].amp == 1.0      # vowel neighbours untouched


def test_lip_heavy_does_not_take_over_closures():
    ph = seq(("a", 0.2), ("m", 0.08), ("u", 0.15), ("m", 0.08), ("a", 0.2))
    ev = co.lip_heavy(co.place_apex(co.events_from_segments(segments(ph))))
    assert ev[1].amp == 1.0 and ev[3].amp == 1.0
    d = curves(ph)
    assert d[at(ph[1].start + 0.04), V["MBP"]] == pytest.approx(1.0)


def test_tongue_only_leaves_lips_to_neighbours_and_drives_tongue():
    ph = seq(("a", 0.2), ("l", 0.1), ("a", 0.2))
    d = curves(ph)
    mid_l = at(ph[1].start + 0.05)
    # the Ah holds on through the L (no dip to rest), the tongue control is fully on, and at the
    # L's middle its own mouth shows (the kit: L shows H, B or C, never Ah's open D)
    assert d[mid_l - 3:mid_l + 4, V["Ah"]].min() > 0.3
    assert d[mid_l, C["tongue_LNTD"]] == pytest.approx(1.0, abs=0.02)
    assert d[mid_l, V["LNTD"]] <= co.TONGUE_ONLY_AMP + 1e-6
    assert np.argmax(d[mid_l, :20]) == V["LNTD"]
    assert d[at(ph[0].start + 0.1), V["Ah"]] == pytest.approx(1.0)   # vowels keep full shape


@pytest.mark.parametrize("dur", [0.015, 0.03, 0.06, 0.2])
def test_closures_always_reach_full_contact_inside_the_phone(dur):
    for label, vis, ctl in (("m", "MBP", "lips_MMM"), ("f", "FV", "lips_FFF")):
        ph = seq(("a", 0.2), (label, dur), ("a", 0.2))
        d = curves(ph)
        full = np.flatnonzero(d[:, V[vis]] >= 0.999)
        assert len(full) >= 1, (label, dur)
        t = full / 100.0
        assert t.min() >= ph[1].start - 0.0056 and t.max() <= ph[1].end + 0.0056
        assert d[:, C[ctl]].max() == pytest.approx(1.0)


def test_identical_neighbours_merge_without_a_dip():
    ph = seq(("a", 0.2), ("s", 0.12), ("z", 0.12), ("a", 0.2))      # s and z: both S
    ev = co.merge_identical(co.events_from_segments(segments(ph)))
    assert [e.name for e in ev] == ["Ah", "S", "Ah"]
    d = curves(ph)
    v = d[at(ph[1].start + 0.06):at(ph[2].end - 0.06), V["S"]]
    assert v.min() == pytest.approx(v.max(), abs=1e-6)


def test_short_obstruents_and_nasals_move_the_jaw_less():
    ev = co.short_obstruent_jaw(co.events_from_segments(segments(
        seq(("a", 0.2), ("t", 0.04), ("a", 0.2), ("t", 0.15), ("a", 0.2), ("n", 0.05)))))
    assert [round(e.jaw, 2) for e in ev] == [1.0, co.JAW_CLOSE_SHORT, 1.0, co.JAW_CLOSE, 1.0,
                                             co.JAW_CLOSE_SHORT]
    # in the JA field a short T hardly closes the jaw between its vowels; a long one does
    short_ph = seq(("a", 0.2), ("t", 0.04), ("a", 0.2))
    long_ph = seq(("a", 0.2), ("t", 0.2), ("a", 0.2))
    ja_short = curves(short_ph)[at(short_ph[1].start + 0.02), C["JA"]]
    ja_long = curves(long_ph)[at(long_ph[1].start + 0.1), C["JA"]]
    assert ja_short > ja_long + 0.05


def test_pauses_return_to_rest_and_nothing_stays_on_through_silence():
    ph = seq(("u", 0.2), ("m", 0.1)) + seq(("u", 0.2), start=1.5)
    d = curves(ph)
    mid = at((ph[1].end + ph[2].start) / 2)
    assert np.all(d[mid, :29] == 0.0)
    # natural decay, not a cut: the closure is still partly on just after the M ...
    assert 0.0 < d[at(ph[1].end + 0.02), V["MBP"]] < 1.0
    # ... and 80 ms into the pause the face is at rest (the kit scores rest from 100 ms in)
    assert np.all(d[at(ph[1].end + 0.08):at(ph[2].start - 0.08), :29] == 0.0)
    ev = co.pause_rest(co.lip_heavy(co.place_apex(co.events_from_segments(segments(ph)))),
                       co.pauses(segments(ph), 2.0))
    assert ev[1].right <= ph[1].end + 0.08 + 1e-9 and ev[2].left >= ph[2].start - 0.08 - 1e-9


def test_no_rule_reaches_across_a_pause():
    # "is <pause> a": before the fix the vowel after the pause held from the middle of the Z
    # through the whole pause (tongue-only neighbours were found across silence)
    ph = seq(("i", 0.2), ("z", 0.2)) + seq(("ʌ", 0.1), ("n", 0.05), start=1.0)
    d = curves(ph)
    assert np.all(d[at(0.7 + 0.08):at(1.0 - 0.08), :29] == 0.0)
    assert d[at(0.6), V["S"]] > 0.3          # the Z itself is still shown


def test_animator_range_shapes_and_determinism(flite_sentence):
    r = flite_sentence
    a1 = animator.animate(r.phones, r.samples)
    a2 = animator.animate(r.phones, r.samples)
    assert a1.dense.shape == (len(a1.phoneme_groups), 31) and a1.activations.shape[1] == 29
    assert np.array_equal(a1.dense, a2.dense)
    assert a1.dense.min() >= 0.0 and a1.dense.max() <= 1.0
    assert a1.dense[:, C["JA"]].max() > 0.3 and a1.dense[:, C["LI"]].max() > 0.2
