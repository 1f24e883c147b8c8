"""Landmark model: layout, and that rig values move the landmarks the way the face should."""
import numpy as np

from visemenet_core import landmarks as L
from visemenet_core.schema import CHANNEL_INDEX as C


def frame(**vals):
    d = np.zeros((1, 31), np.float32)
    d[0, C["JA"]] = d[0, C["LI"]] = 0.5
    for k, v in vals.items():
        d[0, C[k]] = v
    return d


def inner_gap(p):        # inner upper lip middle minus inner lower lip middle
    return p[32, 1] - p[36, 1]


def width(p):
    return p[24, 0] - p[18, 0]


def test_layout_and_neutral():
    n = L.neutral()
    assert n.shape == (38, 2) and L.N_COORDS == 76
    assert n[4, 1] == n[:9, 1].min()                       # chin is the lowest jaw point
    assert np.all(n[9:13, 0] == 0) and n[9, 1] > n[12, 1]  # nose bridge top to tip
    assert n[18, 0] < 0 < n[24, 0] and n[21, 1] > 0 > n[27, 1]
    assert np.abs(L.rig_to_landmarks(frame())).max() == 0.0  # rest = no displacement


def test_visemes_move_landmarks_plausibly():
    rest = L.neutral()
    ah = L.absolute(L.rig_to_landmarks(frame(Ah=1)))[0]
    mbp = L.absolute(L.rig_to_landmarks(frame(MBP=1)))[0]
    u = L.absolute(L.rig_to_landmarks(frame(U=1)))[0]
    ee = L.absolute(L.rig_to_landmarks(frame(Ee=1)))[0]
    assert inner_gap(ah) > inner_gap(rest) + 0.15 and ah[4, 1] < rest[4, 1] - 0.15   # jaw drops
    assert abs(inner_gap(mbp)) < 1e-6                                               # lips meet
    assert width(u) < width(rest) - 0.05 < width(ee) - 0.1                           # round vs spread


def test_ja_li_scale_the_motion():
    low = L.rig_to_landmarks(frame(Ah=1, JA=0.1, LI=0.1))
    high = L.rig_to_landmarks(frame(Ah=1, JA=0.9, LI=0.9))
    assert np.abs(high).max() > 1.5 * np.abs(low).max()
