"""bench/closure_runs.py: each closure run of the curves is true or false as the kit counts it, and
"events only" exactly when the closure events alone close it."""
import os
import sys

import numpy as np

from bench.tune_post import Cached
from visemenet_core import mouth_measures as mm, postprocess as P
from visemenet_core.phones import Phone
from visemenet_core.schema import CHANNEL_INDEX as C

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(__file__)), "bench"))
import closure_runs  # noqa: E402

T = 100


def _row(m_act, t_act, joint=0.2):
    """AA M AA T AA (1 s): the MBP activation is m_act over the M's frames 30-35 and t_act over
    the T's 70-75, with the group stage's MBP posterior making activation x posterior `joint`."""
    o = {"a": np.zeros((T, 29)), "v": np.zeros((T, 29)), "j": np.full((T, 2), 0.4), "z": np.zeros((T, 21))}
    o["v"][:, C["MBP"]] = 0.95
    for lo, act in ((30, m_act), (70, t_act)):
        o["a"][lo:lo + 6, C["MBP"]] = act
        o["z"][lo:lo + 6, P.MBP_GROUP] = np.log(20 * (joint / act) / (1 - joint / act))
    phones = [Phone(*p, "arpabet") for p in (("AA", 0.0, 0.3), ("M", 0.3, 0.36), ("AA", 0.36, 0.7),
                                            ("T", 0.7, 0.76), ("AA", 0.76, 1.0))]
    level = np.full(T, -2.0)
    level[70:76] = -6.0                 # the T's closure is quiet: a dip of 4 nats
    return Cached(phones, o, np.full(29, 0.72), P.DEFAULT_CLOSURES, level, "s")


def test_runs_are_classed_as_the_kit_and_the_event_step_make_them():
    # the M over its threshold (the activation closes it), the T under it (only an event does)
    runs = closure_runs.closure_runs(_row(0.95, 0.5))
    assert [(r.true, r.events_only, r.phone) for r in runs] == [(True, False, "M"), (False, True, "T")]
    m, t = runs
    assert m.act_peak == 0.95 and t.act_peak == 0.5 and abs(t.group_peak - 0.4) < 1e-6
    assert abs(t.dip - 4.0) < 1e-6 and m.dip == 0.0
    # the same counts as the kit's: one hit, one false closure
    dense = P.to_dense(_row(0.95, 0.5).out, np.full(29, 0.72), P.DEFAULT_CLOSURES, level=_row(0.95, 0.5).level)
    k = mm.measure_curves(_row(0.95, 0.5).phones, dense)
    assert (k.closure_hit, k.false_closure, k.closure_runs) == (1, 1, 2)
    # both under the threshold and under the event gates: no run at all
    assert closure_runs.closure_runs(_row(0.5, 0.5, joint=0.05)) == []
    table = closure_runs.table(runs)
    assert "| false, events only | 1 |" in table and "false runs by truth phone: T 1" in table


def test_bilabials_are_placed_by_context_and_flagged_missed_as_the_kit_counts_them():
    ph = lambda *ps: [Phone(*p, "arpabet") for p in ps]
    # a clip trimmed to its P's release; a P after a pause; an M between vowels; an M before a pause
    phones = ph(("P", 0.02, 0.05), ("R", 0.05, 0.1), ("EH", 0.1, 0.3), ("sil", 0.3, 0.5),
                ("P", 0.5, 0.55), ("AA", 0.55, 0.7), ("M", 0.7, 0.75), ("AA", 0.75, 0.9),
                ("M", 0.9, 0.95))
    assert [closure_runs.bilabial_context(phones, i) for i in (0, 4, 6, 8)] == [
        "clip start", "after a pause", "between vowels", "before a pause"]
    # a clip with leading silence: its first P follows a pause, it does not start the clip
    late = ph(("sil", 0.0, 0.3), ("P", 0.3, 0.35), ("S", 0.35, 0.4))
    assert closure_runs.bilabial_context(late, 1) == "after a pause"
    assert closure_runs.bilabial_context(ph(("AA", 0.0, 0.2), ("B", 0.2, 0.25), ("S", 0.25, 0.4)), 1) == "beside a consonant"
    # the M closed by its activation, the T row's lone bilabial missed: the kit's own count
    row = _row(0.95, 0.5)
    found = closure_runs.bilabials(row)
    assert [(b.missed, b.phone, b.context) for b in found] == [(False, "M", "between vowels")]
    weak = _row(0.5, 0.5, joint=0.05)
    [b] = closure_runs.bilabials(weak)
    assert b.missed and abs(b.act_peak - 0.5) < 1e-6 and b.start == 0.3
    k = mm.measure_curves(weak.phones, P.to_dense(weak.out, weak.thresholds, weak.closures, level=weak.level))
    assert k.closure_hit == 0 and k.closure_n == 1
    table = closure_runs.missed_table(found + [b])
    assert "| between vowels | 2 | 1 |" in table
