"""Pose keys: the keys an animator sets by hand for lip sync (JALI style), found on a dense curve.

For each shape (a run of a curve above rest):
  - onset: the last rest sample before it rises,
  - apex: its highest sample; a hold (the apex stays within HOLD_BAND for at least MIN_HOLD_S)
    is keyed at both ends (a lip closure's contact),
  - further apexes and dips inside the shape where the curve turns by at least PROMINENCE,
  - release: the first rest sample after it falls.
Two shapes on one channel at most GAP_S apart share one dip key instead of a release and an
onset (JALI merges such repeats too); the mouth then does not fully relax for those 1-3 frames.
A curve that never rests (the JA/LI style field) is keyed at its ends and at its turns of at
least FREE_PROMINENCE.

Below REST a channel is at rest: settle_rest holds it at the run's lowest value.
Between these keys Blender's auto-clamped Bezier draws the ease in and out (every pose key is an
extremum, so its handles are flat). The result is 3-4 keys a shape instead of the 7-10 a
tolerance of 0.03 needs on a 24 fps grid (docs/keys.md), each on a frame an animator would pick.
The shape between keys is Blender's ease, not the network's exact ramp; docs/keys.md measures
what that costs against the ground truth (activation F1, curve difference).

All functions take one curve sampled on a key grid (seconds between samples: step_s) and return
sample indices.
"""
from __future__ import annotations

from typing import List

import numpy as np

from ..schema import ACTIVE_THRESHOLD

REST = ACTIVE_THRESHOLD   # at or below: the control is at rest (the activation measure's level)
PROMINENCE = 0.2          # a turn inside a shape that gets its own key
FREE_PROMINENCE = 0.1     # a turn of a curve that never rests (JA/LI)
HOLD_BAND = 0.02          # samples this close to the apex belong to its hold
MIN_HOLD_S = 0.25         # a hold at least this long is keyed at both ends
GAP_S = 0.13              # shapes on one channel this close share one dip key (3 frames at 24 fps)


def turning_plateaus(v: np.ndarray):
    """Where the slope of v flips: (first, last) index arrays of every flat top or bottom (a
    sharp extreme has first == last), or None when v changes direction fewer than once."""
    nz = np.flatnonzero(np.diff(v) != 0)
    if len(nz) < 2:
        return None
    sgn = np.sign(v[nz + 1] - v[nz])
    flip = np.flatnonzero(sgn[1:] != sgn[:-1])
    return nz[flip] + 1, nz[flip + 1]


def _turns(v: np.ndarray) -> np.ndarray:
    """Indices of local extrema (a flat top or bottom counts once, at its middle), plus the
    first and last sample."""
    n = len(v)
    plateaus = turning_plateaus(v)
    if plateaus is None:
        return np.array([0, n - 1])
    return np.unique(np.r_[0, (plateaus[0] + plateaus[1]) // 2, n - 1])


def zigzag(v: np.ndarray, prominence: float, cand=None, *, start_follows: bool = False,
           end_must_turn: bool = False) -> List[int]:
    """Alternating extrema of v where the curve turns by at least `prominence` (the classic
    zigzag filter), as sample indices, starting from v[cand[0]]. cand: the samples to consider
    (default: every turn of v, _turns).
    start_follows: until the first turn, the start moves to a candidate further out than it on
    the side it has already left v[cand[0]] (the reducer's feature keys); otherwise it stays.
    end_must_turn: the last extreme counts only if v[-1] is at least `prominence` away from it."""
    piv: List[int] = []
    cand = _turns(v) if cand is None else cand
    v0 = v[cand[0]]
    direction, best = 0, cand[0]     # direction +1: looking for a maximum, -1: a minimum
    for i in cand[1:]:
        x = v[i]
        if direction == 0:
            if abs(x - v[best]) >= prominence:
                direction, best = (1 if x > v[best] else -1), i
            elif start_follows and (x > v[best] and x > v0 or x < v[best] and x < v0):
                best = i
            continue
        if (direction > 0 and x >= v[best]) or (direction < 0 and x <= v[best]):
            best = i
        elif abs(x - v[best]) >= prominence:
            piv.append(int(best))
            direction, best = -direction, i
    if direction != 0 and not (end_must_turn and abs(v[-1] - v[best]) < prominence):
        piv.append(int(best))
    return piv


def _hold(v, p: int, band: float, lo: int, hi: int) -> tuple:
    """First and last index in [lo, hi] of the run of samples around p within band of v[p]
    (a plain loop: holds are a few samples, and numpy calls on them cost more)."""
    a = b = p
    while a > lo and abs(v[a - 1] - v[p]) <= band:
        a -= 1
    while b < hi and abs(v[b + 1] - v[p]) <= band:
        b += 1
    return a, b


def true_runs(mask: np.ndarray):
    """(starts, ends): every run of True in a boolean (T,) array is [starts[k], ends[k])."""
    edges = np.flatnonzero(np.diff(np.r_[0, np.asarray(mask, np.int8), 0]))
    return edges[::2], edges[1::2]


def settle_rest(v: np.ndarray, rest: float = REST) -> np.ndarray:
    """v with every run of samples at or below `rest` set to that run's lowest value, so a
    channel at rest holds still (the network's tails hover at 0.01-0.05) and its onset and
    release keys sit at rest, not at 0.04."""
    v = np.asarray(v, np.float64)
    low = v <= rest
    if not low.any():
        return v
    out = v.copy()
    for a, b in zip(*true_runs(low)):
        out[a:b] = v[a:b].min()
    return out


def pose_indices(v: np.ndarray, step_s: float, prominence: float = PROMINENCE,
                 rest: float = REST) -> np.ndarray:
    """Pose-key sample indices of one curve on a grid step_s seconds apart (see module doc)."""
    v = np.asarray(v, np.float64)
    n = len(v)
    if n == 0:
        return np.zeros(0, np.int64)
    if n <= 2 or float(np.ptp(v)) <= 1e-7:
        return np.arange(1 if n and float(np.ptp(v)) <= 1e-7 else n)
    at_rest = v <= rest
    if not at_rest.any():
        return np.unique(np.r_[0, n - 1, zigzag(v, FREE_PROMINENCE)]).astype(np.int64)
    keys = set()
    starts, ends = true_runs(~at_rest)
    min_hold = max(int(round(MIN_HOLD_S / step_s)), 2)
    turns = _turns(v)                                  # once for the curve, then per shape
    vl = v.tolist()
    runs: List[list] = []
    gap = int(round(GAP_S / step_s))
    for a, b in zip(starts.tolist(), ends.tolist()):   # shape = samples [a, b)
        if runs and a - runs[-1][1] <= gap:
            runs[-1][1] = b                            # a short rest: one shape with a dip
        else:
            runs.append([a, b])
    for a, b in runs:
        lo, hi = max(a - 1, 0), min(b, n - 1)          # onset and release (rest samples)
        keys.update((lo, hi))
        inner = turns[np.searchsorted(turns, lo, "right"):np.searchsorted(turns, hi, "left")]
        apexes = set(zigzag(v, prominence, [lo] + inner.tolist() + [hi]))
        apexes.add(lo + int(np.argmax(v[lo:hi + 1])))  # every shape keeps its apex
        for p in sorted(apexes):
            if p in (lo, hi) and at_rest[p]:
                continue                               # a rest end, keyed already
            h0, h1 = _hold(vl, p, HOLD_BAND, lo, hi)
            if h1 - h0 + 1 >= min_hold:
                keys.update((h0, h1))
            else:
                keys.add((h0 + h1) // 2)
    return np.array(sorted(keys), np.int64)
