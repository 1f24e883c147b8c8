"""bench/fail_frames.py: its failing runs are exactly the frames the shape measure counts wrong."""
import os
import sys

import numpy as np

from visemenet_core import mouth_measures as mm
from visemenet_core.phones import Phone
from visemenet_core.schema import VISEMES

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(__file__)), "bench"))
import fail_frames  # noqa: E402

V = {n: i for i, n in enumerate(VISEMES)}
# SIL 0-0.3 | D 0.3-0.4 (frames 30-39) | UW 0.4-0.6 (40-59) | SIL 0.6-1.0
PHONES = [Phone("SIL", 0.0, 0.3, "arpabet"), Phone("D", 0.3, 0.4, "arpabet"),
          Phone("UW", 0.4, 0.6, "arpabet"), Phone("SIL", 0.6, 1.0, "arpabet")]
T = 100


def _runs(dense):
    """fail_frames' runs of the curves, and the shape measure's own scored / agreeing frames."""
    truth = mm.truth_track(PHONES, T)
    scored, ok = mm.shape_frames(truth, mm.mouth_track(dense))
    runs = fail_frames.fail_runs("x.flac", truth, mm.dominant_names(dense), ok, scored)
    return runs, scored, ok


def test_a_fronted_uw_shown_as_ih_fails_outside_the_slack():
    # "do" with the vowel shown as Ih throughout (p334's failure): D accepts Ih (B/C), UW only F
    d = np.zeros((T, 31))
    d[30:60, V["Ih"]] = 0.9
    runs, scored, ok = _runs(d)
    assert [(r.first, r.end, r.phones, r.shown) for r in runs] == [(40, 60, ["UW"], ["Ih"])]
    assert sum(r.end - r.first for r in runs) == int((scored & ~ok).sum())


def test_a_short_rounding_inside_the_vowel_mends_the_frames_within_the_slack():
    d = np.zeros((T, 31))
    d[30:60, V["Ih"]] = 0.9
    d[48:52, V["U"]] = 1.0           # frames 48-51 show F: UW frames 44-55 agree (+-4 frames)
    runs, scored, ok = _runs(d)
    assert [(r.first, r.end) for r in runs] == [(40, 44), (56, 60)]
    assert all(r.shown == ["Ih"] for r in runs)
    assert sum(r.end - r.first for r in runs) == int((scored & ~ok).sum())


def test_rest_is_shown_as_x_and_silence_is_not_scored():
    d = np.zeros((T, 31))            # nothing above REST_SHOW: every speech frame shows X
    runs, _, _ = _runs(d)
    assert [(r.first, r.end, r.phones, r.shown) for r in runs] == [(30, 60, ["D", "UW"], ["X"])]
