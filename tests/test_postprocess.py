"""Post-processing: thresholds gate, flicker goes, closures survive smoothing."""
import numpy as np

from visemenet_core import postprocess as P
from visemenet_core.schema import CHANNEL_INDEX as C


def outputs(T=100):
    return {"a": np.zeros((T, 29)), "v": np.zeros((T, 29)), "j": np.full((T, 2), 0.4)}


def test_threshold_gates_values():
    o = outputs()
    o["v"][:, C["Ah"]] = 0.8
    o["a"][20:60, C["Ah"]] = 0.7
    thr = np.full(29, 0.5)
    d = P.to_dense(o, thr)
    assert d[40, C["Ah"]] > 0.75 and d[5, C["Ah"]] == 0 and d[90, C["Ah"]] == 0
    thr[C["Ah"]] = 0.8                      # a stricter threshold turns it off
    assert P.to_dense(o, thr)[:, C["Ah"]].max() == 0


def test_one_frame_flicker_is_removed():
    o = outputs()
    o["v"][:, C["S"]] = 0.9
    o["a"][30:33, C["S"]] = 0.9             # 3 frames: shorter than MIN_RUN
    assert P.to_dense(o, np.full(29, 0.5))[:, C["S"]].max() == 0


def test_short_closure_survives_smoothing_at_full_contact():
    o = outputs()
    o["v"][40:47, C["MBP"]] = 0.8           # 70 ms closure, peak 0.8
    o["a"][40:47, C["MBP"]] = 0.9
    d = P.to_dense(o, np.full(29, 0.5))
    assert d[:, C["MBP"]].max() == 1.0 and d[43, C["MBP"]] == 1.0
    # the same shape on a vowel is smoothed (no snap)
    o2 = outputs()
    o2["v"][40:47, C["Ah"]] = 0.8
    o2["a"][40:47, C["Ah"]] = 0.9
    assert P.to_dense(o2, np.full(29, 0.5))[:, C["Ah"]].max() < 0.8


def test_output_range_and_jali_smooth():
    rng = np.random.default_rng(0)
    o = {"a": rng.random((300, 29)), "v": rng.normal(0.5, 1, (300, 29)), "j": rng.normal(0.5, 1, (300, 2))}
    d = P.to_dense(o, np.full(29, 0.5))
    assert d.min() >= 0 and d.max() <= 1 and d.shape == (300, 31)
    assert np.abs(np.diff(d[:, -2:], axis=0)).max() < 0.2
