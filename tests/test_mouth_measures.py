"""The real-speech kit's three measures on constructed alignments, expectations worked by hand."""
import numpy as np
import pytest

from visemenet_core import mouth_measures as mm
from visemenet_core.align import _MODEL_PHONES
from visemenet_core.phones import Phone
from visemenet_core.schema import VISEMES

V = {n: i for i, n in enumerate(VISEMES)}


def ph(*items):
    """("SIL", 0.5), ("M", 0.1) ... -> ARPAbet phones back to back from 0 s."""
    out, t = [], 0.0
    for label, dur in items:
        out.append(Phone(label, round(t, 3), round(t + dur, 3), "arpabet"))
        t += dur
    return out


# SIL 0-0.5 | M 0.5-0.6 (frames 50-59) | AA 0.6-0.8 (60-79) | SIL 0.8-1.5 (80-149)
PHONES = ph(("SIL", 0.5), ("M", 0.1), ("AA", 0.2), ("SIL", 0.7))
T = 150


def curves(**spans):
    d = np.zeros((T, 31))
    for name, (a, b, v) in spans.items():
        d[a:b, V[name]] = v
    return d


def test_perfect_curves_score_one():
    c = mm.measure_curves(PHONES, curves(MBP=(50, 60, 1.0), Ah=(60, 80, 1.0))).scores()
    assert (c["shape"], c["closure"], c["rest"], c["false_closure"]) == (1.0, 1.0, 1.0, 0.0)
    assert (c["frames"], c["bilabials"], c["pause_frames"]) == (30, 1, 30 + 50)


def test_shape_uses_the_mouth_tables():
    # Eh shows C only; AA accepts D only: all 20 AA frames fail
    c = mm.measure_curves(PHONES, curves(MBP=(50, 60, 1.0), Eh=(60, 80, 1.0)))
    assert (c.shape_ok, c.shape_n) == (10, 30)
    # Ah (C or D) on AA agrees
    assert mm.measure_curves(PHONES, curves(MBP=(50, 60, 1.0), Ah=(60, 80, 1.0))).shape_ok == 30


def test_shape_slack_is_four_frames():
    # A shows only from frame 63: of the M frames 50-59 only frame 59 (window 55-63) agrees
    d = curves(MBP=(63, 80, 1.0))
    assert mm.measure_curves(PHONES, d).shape_ok == 1
    d = curves(MBP=(64, 80, 1.0))
    assert mm.measure_curves(PHONES, d).shape_ok == 0


def test_rest_mouth_below_threshold():
    # all visemes under 0.15 is X, which no AA accepts; at 0.15 the Ah counts
    assert mm.measure_curves(PHONES, curves(Ah=(60, 80, 0.149))).shape_ok == 0
    assert mm.measure_curves(PHONES, curves(Ah=(60, 80, 0.15))).shape_ok == 20


def test_closure_window_is_30_ms_either_side():
    # M 0.50-0.60 s: frames 47..62 count
    assert mm.measure_curves(PHONES, curves(MBP=(62, 63, 1.0))).closure_hit == 1
    assert mm.measure_curves(PHONES, curves(MBP=(63, 64, 1.0))).closure_hit == 0
    assert mm.measure_curves(PHONES, curves(MBP=(47, 48, 1.0))).closure_hit == 1
    assert mm.measure_curves(PHONES, curves(MBP=(46, 47, 1.0))).closure_hit == 0
    assert mm.measure_curves(PHONES, curves(MBP=(50, 60, 0.49))).closure_hit == 0


def test_rest_in_pauses_and_false_closures():
    # Ah leaks at 0.25 through frames 80-99: the scored part of the pause (90-139) loses 90-99;
    # a closure at 120-125 meets no M/B/P (and is not rest either: 6 more frames lost)
    d = curves(MBP=(50, 60, 1.0), Ah=(60, 100, 0.25))
    d[120:126, V["MBP"]] = 1.0
    c = mm.measure_curves(PHONES, d)
    assert (c.rest_ok, c.rest_n) == (30 + 40 - 6, 80)
    assert (c.false_closure, c.closure_runs) == (1, 2)


def test_short_pauses_are_not_scored():
    p = ph(("M", 0.1), ("SIL", 0.29), ("AA", 0.2))
    assert mm.measure_curves(p, np.zeros((60, 31))).rest_n == 0
    p = ph(("M", 0.1), ("SIL", 0.3), ("AA", 0.2))
    assert mm.measure_curves(p, np.zeros((60, 31))).rest_n == 10


def test_mouth_tracks_from_cues():
    m = mm.mouths_from_cues([(0.0, 0.5, "X"), (0.5, 0.6, "A"), (0.6, 0.8, "D"), (0.8, 1.5, "X")], T)
    c = mm.measure_mouths(PHONES, m).scores()
    assert (c["shape"], c["closure"], c["rest"]) == (1.0, 1.0, 1.0)
    m = mm.mouths_from_cues([(0.0, 0.55, "X"), (0.55, 1.5, "C")], T)
    c = mm.measure_mouths(PHONES, m)
    assert c.closure_hit == 0 and c.shape_ok == 0 and c.rest_ok == 30 + 0


def test_every_aligner_phone_has_a_rule():
    assert set(_MODEL_PHONES) <= set(mm.PHONE_MOUTHS)
    assert set(mm.PHONE_MOUTHS["HH"]) == set(mm.MOUTHS)
    with pytest.raises(ValueError, match="no mouth rule"):
        mm.measure_curves(ph(("QQ", 0.1)), np.zeros((10, 31)))


def test_counts_pool_over_utterances():
    a = mm.measure_curves(PHONES, curves(MBP=(50, 60, 1.0), Ah=(60, 80, 1.0)))
    b = mm.measure_curves(PHONES, curves(MBP=(50, 60, 1.0), Eh=(60, 80, 1.0)))
    s = mm.MouthCounts().add(a).add(b).scores()
    assert s["shape"] == pytest.approx(40 / 60, abs=1e-4) and s["bilabials"] == 2


def test_false_closures_are_named_by_the_phone_under_them():
    # SIL | M 50-59 | AA 60-79 | SIL: a closure on the M is true; one inside the AA (66-70) and one
    # in the pause (100-104) are false; a separate run at 62-64 still meets the M's +-30 ms span
    d = curves(MBP=(50, 60, 1.0), Ah=(60, 80, 1.0))
    d[62:64, V["MBP"]] = 1.0
    d[66:70, V["MBP"]] = 1.0
    d[100:104, V["MBP"]] = 1.0
    assert mm.false_closure_phones(PHONES, d) == ["AA", ""]
    c = mm.measure_curves(PHONES, d)
    assert (c.closure_runs, c.false_closure) == (4, 2)


def test_closures_against_a_frame_truth_count_as_against_the_alignment():
    # the M of PHONES as a per-frame truth (frames 50-59, a built corpus's MBP group track):
    # hits, misses and false closures come out as measure_curves counts them
    bilabial = np.zeros(T, bool)
    bilabial[50:60] = True
    for hit_at in ((62, 63), (63, 64), (47, 48), (46, 47), (120, 126)):
        d = curves(MBP=(*hit_at, 1.0))
        got, want = mm.measure_closures_at_frames(bilabial, d), mm.measure_curves(PHONES, d)
        assert (got.closure_hit, got.closure_n, got.false_closure, got.closure_runs) == \
            (want.closure_hit, want.closure_n, want.false_closure, want.closure_runs), hit_at
        assert got.shape_n == got.rest_n == 0          # only the closure counts
    # two bilabial runs, one closed, one not; one closure on neither
    bilabial[100:104] = True
    d = curves(MBP=(52, 56, 1.0))
    d[130:134, V["MBP"]] = 1.0
    s = mm.measure_closures_at_frames(bilabial, d).scores()
    assert (s["closure"], s["false_closure"], s["bilabials"], s["closed_bilabials"]) == (0.5, 0.5, 2, 1)
