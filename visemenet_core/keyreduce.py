"""Dense 100 fps curves -> sparse keys an animator can edit (numpy only; used by every exporter
and the Blender add-on).

Keys are (time_seconds, value) pairs. Between keys the curve is what Blender draws for Bezier keys
with AUTO_CLAMPED handles (F-Curve auto smoothing "None", constant extrapolation); `evaluate`
reproduces that in numpy so the reducer, and the tests, can measure the real deviation.

Reduction (per channel):
  1. Candidate key times: the dense samples (fps_in), or the scene's frames when scene_fps is given
     (times where frame_start + t * scene_fps / fps_base is a whole frame), so keys land on frames.
  2. Feature keys an animator expects: onsets (last rest sample before a rise) and releases
     (first rest sample after a fall), apexes and dips whose prominence is at least the tolerance,
     both ends of their holds (a closure's contact), and the first/last sample unless the curve
     is flat there.
  3. Greedy refinement: evaluate the Bezier curve through the keys and, in every key interval whose
     max deviation from the reference exceeds the tolerance, add a key at the worst sample.
  4. Pruning: drop non-feature keys whose removal keeps the curve within tolerance.
The max deviation is measured on the candidate grid (the frames Blender shows).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence

import numpy as np

from . import posekeys
from .schema import DENSE_FPS

HANDLE_DIV = 2.5614          # Blender's handle length divisor for auto handles (curve.cc)
DEFAULT_TOLERANCE = 0.03
POSE_TOLERANCE = 0.3         # poses: a key is added only where the ease misses by more


@dataclass(frozen=True)
class Density:
    """A key-density preset: pose keys or tolerance keys, and the tolerance (0-1 of the range)."""
    poses: bool
    tolerance: float


# the presets the add-on's Key Density menu and the CLI's --density offer (docs/keys.md)
DENSITIES: Dict[str, Density] = {
    "POSES": Density(True, POSE_TOLERANCE),
    "SPARSE": Density(False, 0.06),
    "NORMAL": Density(False, DEFAULT_TOLERANCE),
    "DENSE": Density(False, 0.015),
}
DEFAULT_DENSITY = "POSES"
JOINT_SAMPLES = 1 << 20      # grid samples reduced together (memory bound of the joint reducer)


# --- Blender F-Curve Bezier (AUTO_CLAMPED) in numpy ---------------------------------------------
def _end_masks(n: int, first=None, last=None):
    if first is None:
        first = np.zeros(n, bool)
        first[:1] = True
    if last is None:
        last = np.zeros(n, bool)
        last[-1:] = True
    return first, last


def auto_clamped_handles(t: np.ndarray, v: np.ndarray, first=None, last=None):
    """Handles Blender computes for AUTO_CLAMPED keys of an F-Curve (auto smoothing 'NONE').

    Returns (left_t, left_v, right_t, right_v). First/last keys get flat handles (constant
    extrapolation); interior extrema get flat handles; others get the average of the adjacent
    slopes, clamped so a handle never passes the neighbouring key's value.
    first/last: boolean masks of the keys that begin/end a curve, for several curves laid end to
    end (default: one curve, keys 0 and n-1).
    """
    t = np.asarray(t, np.float64)
    v = np.asarray(v, np.float64)
    n = len(t)
    lt, rt = t.copy(), t.copy()
    lv, rv = v.copy(), v.copy()
    if n < 2:
        return lt, lv, rt, rv
    first, last = _end_masks(n, first, last)
    dt = np.diff(t)
    la = np.ones(n)
    lb = np.ones(n)
    la[1:] = dt
    lb[:-1] = dt
    la = np.where(first, lb, la)          # end keys mirror their one neighbour
    lb = np.where(last, la, lb)
    la = np.where(la == 0, 1.0, la)
    lb = np.where(lb == 0, 1.0, lb)
    # slope of the tangent: mean of the two adjacent slopes (tvec / 2 in Blender's terms)
    dv = np.diff(v)
    sa = np.zeros(n)
    sb = np.zeros(n)
    sa[1:] = dv / la[1:]
    sb[:-1] = dv / lb[:-1]
    sa = np.where(first, sb, sa)
    sb = np.where(last, sa, sb)
    slope = 0.5 * (sa + sb)
    la_c = np.minimum(la, 5.0 * lb)       # handle lengths limited to 5x the other side
    lb_c = np.minimum(lb, 5.0 * la)
    hl = la_c / HANDLE_DIV
    hr = lb_c / HANDLE_DIV
    lt = t - hl
    rt = t + hr
    lv = v - slope * hl
    rv = v + slope * hr
    # clamping of interior keys
    prev_v = np.r_[v[:1], v[:-1]]
    next_v = np.r_[v[1:], v[-1:]]
    prev_v = np.where(first, v, prev_v)
    next_v = np.where(last, v, next_v)
    y1 = prev_v - v
    y2 = next_v - v
    inner = ~first & ~last
    extremum = inner & (((y1 <= 0) & (y2 <= 0)) | ((y1 >= 0) & (y2 >= 0)))
    rising = y1 <= 0               # prev below (or equal): the curve rises through this key
    left_over = inner & ~extremum & np.where(rising, prev_v > lv, prev_v < lv)
    right_over = inner & ~extremum & np.where(rising, next_v < rv, next_v > rv)
    lv = np.where(extremum, v, np.where(left_over, prev_v, lv))
    rv = np.where(extremum, v, np.where(right_over, next_v, rv))
    # re-align the other handle (collinear): left wins when it was clamped
    h1x = lt - t
    h2x = t - rt
    fix_r = left_over | extremum
    fix_l = right_over & ~fix_r
    rv = np.where(fix_r, v + ((v - lv) / np.where(h1x == 0, 1, h1x)) * h2x, rv)
    lv = np.where(fix_l, v + ((v - rv) / np.where(h2x == 0, 1, h2x)) * h1x, lv)
    # end keys: flat (constant extrapolation)
    ends = first | last
    lv = np.where(ends, v, lv)
    rv = np.where(ends, v, rv)
    return lt, lv, rt, rv


def evaluate(keys: np.ndarray, times: np.ndarray, interpolation: str = "BEZIER") -> np.ndarray:
    """Value of the F-Curve through `keys` ((n, 2): time, value) at `times` (same unit as keys).

    interpolation: 'BEZIER' (auto-clamped handles, Blender's F-Curve evaluation), 'CONSTANT'
    (hold) or 'LINEAR'. Outside the keys the first/last value holds.
    """
    keys = np.asarray(keys, np.float64).reshape(-1, 2)
    times = np.asarray(times, np.float64)
    n = len(keys)
    if n == 0:
        return np.zeros_like(times)
    kt, kv = keys[:, 0], keys[:, 1]
    if n == 1:
        return np.full_like(times, kv[0])
    if interpolation == "CONSTANT":
        out = kv[np.clip(np.searchsorted(kt, times, side="right") - 1, 0, n - 1)]
        return np.where(times < kt[0], kv[0], out)
    if interpolation == "LINEAR":
        seg = np.clip(np.searchsorted(kt, times, side="right") - 1, 0, n - 2)
        t0, t1, v0, v1 = kt[seg], kt[seg + 1], kv[seg], kv[seg + 1]
        u = np.clip((times - t0) / np.where(t1 > t0, t1 - t0, 1), 0, 1)
        out = v0 + (v1 - v0) * u
        out = np.where(times <= kt[0], kv[0], out)
        return np.where(times >= kt[-1], kv[-1], out)
    return _evaluate_bezier(kt, kv, times)


def _evaluate_bezier(kt, kv, times, key_curve=None, time_curve=None, ref=None,
                     tol: float = 0.0) -> np.ndarray:
    """Auto-clamped Bezier through keys (kt, kv) at `times`. Several curves may be laid end to end
    on one time axis (each in its own time range): key_curve/time_curve give the curve of every
    key/time; a time outside its curve's keys holds that curve's first/last value.

    With `ref` (the wanted values at `times`) it returns |curve - ref| instead, and a segment whose
    error is provably at most tol/2 (its control values and its ref values lie in a band that
    narrow; a Bezier stays inside its control values) gets that bound instead of a solve: the
    reducer only compares errors with tol and picks the worst sample of segments above it."""
    n = len(kt)
    first = last = None
    if key_curve is not None:
        first = np.r_[True, key_curve[1:] != key_curve[:-1]]
        last = np.r_[key_curve[1:] != key_curve[:-1], True]
    first, last = _end_masks(n, first, last)
    seg = np.clip(np.searchsorted(kt, times, side="right") - 1, 0, n - 2)
    lt, lv, rt, rv = auto_clamped_handles(kt, kv, first, last)
    out = kv[seg].copy()
    # segments whose four control values are equal are flat (a rest between two shapes): their
    # value needs no solve; a segment from one curve's last key to the next curve's first is no
    # segment at all
    seg_flat = ((kv[:-1] == kv[1:]) & (rv[:-1] == kv[:-1]) & (lv[1:] == kv[1:])) | last[:-1]
    skip = seg_flat[seg]
    bound = None
    if ref is not None and len(times):
        ylo = np.minimum(np.minimum(kv[:-1], kv[1:]), np.minimum(rv[:-1], lv[1:]))
        yhi = np.maximum(np.maximum(kv[:-1], kv[1:]), np.maximum(rv[:-1], lv[1:]))
        starts = np.r_[0, np.flatnonzero(np.diff(seg)) + 1]
        useg = seg[starts]
        rlo = np.minimum.reduceat(ref, starts)
        rhi = np.maximum.reduceat(ref, starts)
        b = np.maximum(yhi[useg] - rlo, rhi - ylo[useg])
        quiet = (b <= 0.5 * tol) & ~last[:-1][useg]
        bound = np.repeat(np.where(quiet, b, np.nan), np.diff(np.r_[starts, len(times)]))
        skip = skip | ~np.isnan(bound)
    w = np.flatnonzero(~skip)
    if len(w):
        # per segment: power-basis coefficients of x(s) and y(s), and the table row of its
        # handle fractions; per sample only gathers and Horner steps
        cx = _power_basis(kt[:-1], rt[:-1], lt[1:], kt[1:])
        cy = _power_basis(kv[:-1], rv[:-1], lv[1:], kv[1:])
        sw = seg[w]
        xq = np.clip(times[w], kt[sw], kt[sw + 1])
        s = _solve_x(cx[:, sw], _table_row(kt, rt, lt)[sw], xq)
        c3, c2, c1, c0 = cy[:, sw]
        out[w] = ((c3 * s + c2) * s + c1) * s + c0
    if key_curve is not None:
        # between two curves: the time's own curve holds (its last value, or its next curve's first)
        cross = np.flatnonzero(last[:-1][seg])
        nxt = time_curve[cross] != key_curve[seg[cross]]
        out[cross] = np.where(nxt, kv[seg[cross] + 1], kv[seg[cross]])
    out = np.where(times <= kt[0], kv[0], out)
    out = np.where(times >= kt[-1], kv[-1], out)
    if ref is None:
        return out
    err = np.abs(out - ref)
    if bound is not None:
        q = ~np.isnan(bound) & (times > kt[0]) & (times < kt[-1])
        err[q] = bound[q]
    return err


_HMAX = 1.0 / HANDLE_DIV     # the longest handle, as a fraction of its segment
_NH, _NU = 12, 257           # table resolution: handle fractions, normalised time


def _inverse_tables():
    """s(u) for x(s) = 3(1-s)^2 s a + 3(1-s) s^2 (1-b) + s^3 (a segment normalised to [0, 1], with
    handle fractions a, b in [0, 1/HANDLE_DIV]), tabulated for _NH x _NH pairs (a, b)."""
    hs = np.linspace(0.0, _HMAX, _NH)
    s = np.linspace(0.0, 1.0, 8 * _NU)
    m = 1 - s
    grid = np.linspace(0.0, 1.0, _NU)
    tab = np.empty((_NH, _NH, _NU))
    for i, a in enumerate(hs):
        for j, b in enumerate(hs):
            u = 3 * m * m * s * a + 3 * m * s * s * (1 - b) + s ** 3
            tab[i, j] = np.interp(grid, u, s)
    return tab.reshape(_NH * _NH, _NU)


_S_TABLE = _inverse_tables()


def _power_basis(p0, p1, p2, p3) -> np.ndarray:
    """Bezier control values -> (4, n) coefficients (c3, c2, c1, c0) of c3 s^3 + c2 s^2 + c1 s + c0."""
    return np.stack([p3 - p0 + 3 * (p1 - p2), 3 * (p0 - 2 * p1 + p2), 3 * (p1 - p0), p0])


def _table_row(kt, rt, lt) -> np.ndarray:
    """Per segment: the row of _S_TABLE for its handle fractions (nearest tabulated pair)."""
    span = np.diff(kt)
    span = np.where(span > 0, span, 1.0)
    k = (_NH - 1) / _HMAX
    ia = np.clip(np.rint((rt[:-1] - kt[:-1]) / span * k), 0, _NH - 1).astype(np.int64)
    ib = np.clip(np.rint((kt[1:] - lt[1:]) / span * k), 0, _NH - 1).astype(np.int64)
    return ia * _NH + ib


def _solve_x(cx: np.ndarray, row: np.ndarray, xq: np.ndarray) -> np.ndarray:
    """s in [0, 1] with x(s) = xq, x(s) a strictly increasing cubic with power-basis coefficients
    cx (4, n) (x(0) = c0, x(1) = sum). The guess comes from the table of the nearest handle
    fractions; two Newton steps then reach ~1e-12 on almost every sample (a plain linear guess needs
    up to ten); the rare rest get more steps."""
    c3, c2, c1, c0 = cx
    span = c3 + c2 + c1
    span = np.where(span > 0, span, 1.0)
    pos = np.clip((xq - c0) / span, 0.0, 1.0) * (_NU - 1)
    j = np.minimum(pos.astype(np.int64), _NU - 2)
    f = pos - j
    flat = row * _NU + j
    tab = _S_TABLE.ravel()
    s = tab[flat] * (1 - f) + tab[flat + 1] * f
    for _ in range(2):
        x = ((c3 * s + c2) * s + c1) * s + c0
        dx = (3 * c3 * s + 2 * c2) * s + c1
        s = np.clip(s - (x - xq) / np.where(dx > 0, dx, 1.0), 0.0, 1.0)
    x = ((c3 * s + c2) * s + c1) * s + c0
    bad = np.flatnonzero(np.abs(x - xq) > 1e-10 * span)
    for _ in range(20):
        if len(bad) == 0:
            break
        b3, b2, b1, b0, q, sb = c3[bad], c2[bad], c1[bad], c0[bad], xq[bad], s[bad]
        x = ((b3 * sb + b2) * sb + b1) * sb + b0
        dx = (3 * b3 * sb + 2 * b2) * sb + b1
        sb = np.clip(sb - (x - q) / np.where(dx > 0, dx, 1.0), 0.0, 1.0)
        s[bad] = sb
        x = ((b3 * sb + b2) * sb + b1) * sb + b0
        bad = bad[np.abs(x - q) > 1e-10 * span[bad]]
    return s


# --- frame grids ------------------------------------------------------------------------------
def to_scene_frames(times_s, fps: float, fps_base: float = 1.0, frame_start: float = 1.0) -> np.ndarray:
    """Seconds from the start of the sound -> scene frames (float), as Blender plays a sound strip
    starting at `frame_start`: frame = frame_start + t * fps / fps_base (23.976 = 24000/1001 is
    fps=24, fps_base=1.001)."""
    return float(frame_start) + np.asarray(times_s, np.float64) * (float(fps) / float(fps_base))


def scene_grid(duration_s: float, fps: float, fps_base: float = 1.0, frame_start: float = 1.0) -> np.ndarray:
    """Times (seconds from the sound's start) of the whole scene frames within [0, duration_s]."""
    rate = float(fps) / float(fps_base)
    f0 = np.ceil(frame_start - 1e-9)
    f1 = np.floor(frame_start + duration_s * rate + 1e-9)
    frames = np.arange(f0, f1 + 1)
    return (frames - frame_start) / rate


# --- reduction ------------------------------------------------------------------------------------
def _plateau_ends(v: np.ndarray, pivots: np.ndarray, band: float, step: int) -> np.ndarray:
    """For each pivot p: the last index from p in direction step (-1/+1) whose run of samples
    stays within band of v[p]. All pivots at once, in windows growing x4 (a long rest is a few
    numpy calls, not a Python loop over its samples)."""
    n = len(v)
    p = np.asarray(pivots, np.int64)
    out = np.where(step < 0, 0, n - 1) * np.ones(len(p), np.int64)
    todo = np.arange(len(p))
    done_k = 0                                   # offsets 1..done_k already checked
    w = 16
    while len(todo):
        k = np.arange(done_k + 1, done_k + w + 1)
        idx = p[todo, None] + step * k[None, :]
        valid = (idx >= 0) & (idx < n)
        far = valid & (np.abs(v[np.clip(idx, 0, n - 1)] - v[p[todo], None]) > band)
        hit = far.any(1)
        first = np.argmax(far, 1)
        out[todo[hit]] = p[todo[hit]] + step * (k[first[hit]] - 1)
        todo = todo[~hit & valid[:, -1]]         # rows that left the array keep the array's end
        done_k += w
        w *= 4
    return out


def _feature_indices(v: np.ndarray, tol: float) -> np.ndarray:
    """Every apex and dip whose prominence is at least `tol`, as the two ends of its plateau
    (samples within tol/4 of the extreme): for a dip at rest these ends are the release of the
    previous shape and the onset of the next; for an apex, the start and end of the hold (a lip
    closure's contact). Plus the first and last sample, unless the curve is flat up to (from) the
    first (last) feature."""
    n = len(v)
    feats = {0, n - 1}
    d = np.diff(v)
    nz = np.flatnonzero(d != 0)
    if len(nz) < 2:
        return np.array(sorted(feats), np.int64)
    sgn = np.sign(d[nz])
    turn = np.flatnonzero(sgn[1:] != sgn[:-1])
    cand = nz[turn] + 1          # where the slope flips (the first sample of a flat top/bottom)
    # zigzag filter: a turning point counts once the curve has moved away from it by >= tol
    pivots = []
    piv_i, piv_v = 0, v[0]
    direction = 0                # +1: looking for a maximum, -1: a minimum
    for i in cand:
        x = v[i]
        if direction == 0:
            if abs(x - piv_v) >= tol:
                direction = 1 if x > piv_v else -1
                piv_i, piv_v = i, x
            elif x > piv_v and x - v[0] > 0 or x < piv_v and v[0] - x > 0:
                piv_i, piv_v = i, x
            continue
        if (direction > 0 and x >= piv_v) or (direction < 0 and x <= piv_v):
            piv_i, piv_v = i, x
        elif abs(x - piv_v) >= tol:
            pivots.append(piv_i)
            direction = -direction
            piv_i, piv_v = i, x
    if direction != 0 and abs(v[-1] - piv_v) >= tol:
        pivots.append(piv_i)
    band = 0.25 * tol
    if pivots:
        feats.update(_plateau_ends(v, pivots, band, -1).tolist())
        feats.update(_plateau_ends(v, pivots, band, 1).tolist())
    f = sorted(feats)
    # a curve that starts (ends) flat needs no key at its first (last) sample: the onset (release)
    # key holds the value outwards, and a key one frame away would shorten its Bezier handles
    # (Blender limits a handle to 5x the other side's interval)
    band = 0.25 * tol
    if len(f) > 2 and np.all(np.abs(v[:f[1] + 1] - v[f[1]]) <= band):
        f = f[1:]
    if len(f) > 2 and np.all(np.abs(v[f[-2]:] - v[f[-2]]) <= band):
        f = f[:-1]
    return np.array(f, np.int64)


def _reduce_grids(gt: np.ndarray, gv: np.ndarray, tol: float, poses: bool = False) -> List[np.ndarray]:
    """Key indices into the grid gt for each column of gv (n, C), all columns reduced together.
    poses: start from posekeys' pose keys instead of the tolerance features (then tol only
    bounds how far Blender's ease between them may miss the curve).

    The curves are laid end to end on one time axis (each shifted past the previous one) and
    evaluated as one array with breaks between them, so every step of the reduction is one numpy
    evaluation for all channels instead of one per channel (31 channels: ~5x faster)."""
    n, C = gv.shape
    out: List[Optional[np.ndarray]] = [None] * C
    joint = []
    quiet = min(tol, posekeys.REST) if poses else tol
    for j in range(C):
        v = gv[:, j]
        if n == 0:
            out[j] = np.zeros(0, np.int64)
        elif float(np.ptp(v)) <= 1e-7:
            out[j] = np.array([0], np.int64)                 # a flat curve: one key holds it
        elif n <= 2:
            out[j] = np.arange(n)
        elif v.max() <= quiet and v.min() >= 0:
            out[j] = np.array([int(np.argmin(v))], np.int64)  # never leaves rest
        else:
            joint.append(j)
    if not joint:
        return out
    m = len(joint)
    shift = 2.0 * (gt[-1] - gt[0]) + 1.0
    T = (gt[None, :] + shift * np.arange(m)[:, None]).ravel()
    V = np.ascontiguousarray(gv[:, joint].T).ravel()
    curve = np.repeat(np.arange(m), n)
    if poses:
        step = float(gt[1] - gt[0])
        feats = [posekeys.pose_indices(V[k * n:(k + 1) * n], step) for k in range(m)]
    else:
        feats = [_feature_indices(V[k * n:(k + 1) * n], tol) for k in range(m)]
    feats = np.concatenate([f + k * n for k, f in enumerate(feats)])

    def err_of(idx: np.ndarray, at: Optional[np.ndarray] = None) -> np.ndarray:
        """|curve through keys idx - V|, at all samples or at the samples `at`."""
        if at is None:
            return _evaluate_bezier(T[idx], V[idx], T, curve[idx], curve, V, tol)
        return _evaluate_bezier(T[idx], V[idx], T[at], curve[idx], curve[at], V[at], tol)
    keys = _refine(err_of, feats, tol, len(V))
    keys = _prune(err_of, keys, feats, tol)
    cut = np.searchsorted(keys, np.arange(m + 1) * n)
    for k, j in enumerate(joint):
        out[j] = keys[cut[k]:cut[k + 1]] - k * n
    return out


def _covered(lo: np.ndarray, hi: np.ndarray, n: int) -> np.ndarray:
    """Sorted sample indices in the union of the spans [lo, hi) (n samples in all)."""
    mark = np.zeros(n + 1, np.int32)
    np.add.at(mark, lo, 1)
    np.add.at(mark, hi, -1)
    return np.flatnonzero(np.cumsum(mark[:-1]) > 0)


def _refine(err_of, keyset: np.ndarray, tol: float, n: int) -> np.ndarray:
    """Greedy: in every key interval whose max deviation exceeds tol, add a key at the worst sample.
    A new key changes the curve only between its second neighbours, so after the first pass only
    those samples are evaluated again."""
    err = err_of(keyset)
    for _ in range(n):
        seg_max = np.maximum.reduceat(err, keyset[:-1]) if len(keyset) > 1 else np.zeros(0)
        bad = np.flatnonzero(seg_max > tol)
        if len(bad) == 0:
            break
        # the worst sample of every bad interval (its first maximum), found for all at once
        inside = _covered(keyset[bad], keyset[bad + 1], n)
        owner = np.searchsorted(keyset, inside, side="right") - 1
        top = inside[err[inside] == seg_max[owner]]
        _, first_top = np.unique(np.searchsorted(keyset, top, side="right") - 1, return_index=True)
        new = top[first_top]
        new = new[~np.isin(new, keyset)]
        if len(new) == 0:
            break
        keyset = np.union1d(keyset, new)
        pos = np.searchsorted(keyset, new)
        lo = keyset[np.maximum(pos - 2, 0)]
        hi = keyset[np.minimum(pos + 2, len(keyset) - 1)]
        at = _covered(lo, hi + 1, n)
        err[at] = err_of(keyset, at)
    return keyset


def _prune(err_of, keys, protected, tol, passes: int = 2):
    """Drop keys whose removal keeps the curve within tol. Removing key i changes the handles of
    i-1 and i+1, so the error can change only between keys i-2 and i+2: candidates 4 keys apart
    are independent and are tried together with one evaluation of the whole curve."""
    keys = np.asarray(keys, np.int64)
    prot = np.asarray(protected, np.int64)
    for _ in range(passes):
        changed = False
        for r in range(4):
            n = len(keys)
            idx = np.arange(1, n - 1)
            cand = idx[(idx % 4 == r) & ~np.isin(keys[idx], prot)]
            if len(cand) == 0:
                continue
            trial = np.delete(keys, cand)
            err = err_of(trial)
            lo = keys[np.maximum(cand - 2, 0)]
            hi = keys[np.minimum(cand + 2, n - 1)]
            bounds = np.stack([lo, hi], 1).ravel()          # non-decreasing: spans only touch
            span_max = np.maximum.reduceat(np.r_[err, 0.0], bounds)[0::2]
            ok = (span_max <= tol) & (hi > lo)
            if ok.any():
                keys = np.delete(keys, cand[ok])
                changed = True
        if not changed:
            break
    return keys


def _reduce_constant(gv: np.ndarray, tol: float) -> np.ndarray:
    """Hold keys: a key where the value moves more than tol from the held value (steps: exact)."""
    if len(gv) == 0:
        return np.zeros(0, np.int64)
    out = [0]
    held = gv[0]
    for i in np.flatnonzero(np.abs(np.diff(gv)) > 0) + 1:
        if abs(gv[i] - held) > tol or tol == 0:
            out.append(int(i))
            held = gv[i]
    return np.array(out, np.int64)


def _on_grid(v: np.ndarray, fps_in: float, gt: np.ndarray, hold: bool) -> np.ndarray:
    """Dense curve at grid times: linear between samples, or the sample in effect (holds: a
    one-hot mouth shape stays 0/1 on every frame)."""
    if hold:
        return v[np.clip(np.floor(gt * fps_in + 1e-6).astype(np.int64), 0, len(v) - 1)]
    return np.interp(gt, np.arange(len(v)) / float(fps_in), v)


def _grid(n: int, fps_in: float, scene_fps: Optional[float], fps_base: float, frame_start: float):
    """Candidate key times (seconds): the dense samples, or the scene's whole frames."""
    if not scene_fps:
        return np.arange(n) / float(fps_in)
    gt = scene_grid((n - 1) / float(fps_in), scene_fps, fps_base, frame_start)
    return gt if len(gt) else np.array([0.0])


def reduce_curves(values, fps_in: float = DENSE_FPS, tolerance: float = DEFAULT_TOLERANCE, *,
                  scene_fps: Optional[float] = None, fps_base: float = 1.0,
                  frame_start: float = 0.0, constant=False, poses: bool = False) -> List[np.ndarray]:
    """Dense curves (T, C) sampled at fps_in (sample i at i / fps_in seconds) -> one (n, 2) key
    array of (time_seconds, value) per column, whose auto-clamped Bezier (or hold, for columns
    with constant=True; a bool or one per column) stays within `tolerance` of the curve on the
    candidate grid.

    poses: key each shape at its onset, apex (hold) and release (posekeys) and add keys only
    where Blender's ease between them misses the curve by more than `tolerance` (use
    POSE_TOLERANCE): 2-3x fewer keys, each an animator's pose. The curve is first settled at
    rest (posekeys.settle_rest: below 0.05 it holds its lowest value), which the tolerance also
    measures against.

    scene_fps/fps_base/frame_start: put keys on whole scene frames of a sound strip starting at
    `frame_start`; without scene_fps keys are on dense samples.
    """
    d = np.asarray(values, np.float64)
    if d.ndim == 1:
        d = d[:, None]
    T, C = d.shape
    const = np.broadcast_to(np.asarray(constant, bool), (C,))
    if T == 0:
        return [np.zeros((0, 2)) for _ in range(C)]
    gt = _grid(T, fps_in, scene_fps, fps_base, frame_start)
    gvs = [_on_grid(d[:, j], fps_in, gt, bool(const[j])) for j in range(C)]
    if poses:
        gvs = [g if const[j] else posekeys.settle_rest(g) for j, g in enumerate(gvs)]
    idx: List[Optional[np.ndarray]] = [None] * C
    smooth = [j for j in range(C) if not const[j]]
    # channels are reduced together in groups of at most JOINT_SAMPLES grid samples: one
    # numpy pass per step for the group, with temporaries bounded for long clips (an hour at
    # 100 fps is 360k samples a channel: 2 channels a group)
    per = max(1, JOINT_SAMPLES // max(len(gt), 1))
    tol = max(tolerance - posekeys.REST, 0.5 * tolerance) if poses else tolerance
    for g0 in range(0, len(smooth), per):
        cols = smooth[g0:g0 + per]
        for j, k in zip(cols, _reduce_grids(gt, np.stack([gvs[j] for j in cols], 1), tol, poses)):
            idx[j] = k
    for j in range(C):
        if const[j]:
            idx[j] = _reduce_constant(gvs[j], tolerance)
    return [np.stack([gt[idx[j]], gvs[j][idx[j]]], 1) for j in range(C)]


def reduce_curve(values, fps_in: float = DENSE_FPS, tolerance: float = DEFAULT_TOLERANCE, *,
                 scene_fps: Optional[float] = None, fps_base: float = 1.0, frame_start: float = 0.0,
                 constant: bool = False, poses: bool = False) -> np.ndarray:
    """One dense curve -> (n, 2) keys (time_seconds, value); see reduce_curves."""
    v = np.asarray(values, np.float64).ravel()
    if v.size == 0:
        return np.zeros((0, 2))
    return reduce_curves(v[:, None], fps_in, tolerance, scene_fps=scene_fps, fps_base=fps_base,
                         frame_start=frame_start, constant=constant, poses=poses)[0]


def reduce_animation(dense, channels: Sequence[str], fps: float = DENSE_FPS,
                     tolerance: float = DEFAULT_TOLERANCE, *, scene_fps: Optional[float] = None,
                     fps_base: float = 1.0, frame_start: float = 0.0,
                     constant: Sequence[str] = (), poses: bool = False) -> Dict[str, np.ndarray]:
    """(T, C) dense curves at `fps` -> {channel: (n, 2) keys (time_seconds, value)}.

    constant: names of channels keyed as holds (2D mouth shapes); poses: see reduce_curves."""
    dense = np.asarray(dense, np.float64)
    if dense.ndim != 2 or dense.shape[1] != len(channels):
        raise ValueError(f"dense must be (frames, {len(channels)}), got {dense.shape}")
    const = set(constant)
    keys = reduce_curves(dense, fps, tolerance, scene_fps=scene_fps, fps_base=fps_base,
                         frame_start=frame_start, constant=[c in const for c in channels],
                         poses=poses)
    return dict(zip(channels, keys))


def max_deviation(keys: np.ndarray, values, fps_in: float = DENSE_FPS, *,
                  scene_fps: Optional[float] = None, fps_base: float = 1.0,
                  frame_start: float = 0.0, interpolation: str = "BEZIER") -> float:
    """Max |curve through keys - dense curve| on the same grid reduce_curve checks."""
    v = np.asarray(values, np.float64).ravel()
    if len(v) == 0:
        return 0.0
    gt = _grid(len(v), fps_in, scene_fps, fps_base, frame_start)
    gv = _on_grid(v, fps_in, gt, interpolation == "CONSTANT")
    return float(np.max(np.abs(evaluate(keys, gt, interpolation) - gv)))


def key_count(keys: Dict[str, np.ndarray]) -> int:
    return int(sum(len(k) for k in keys.values()))
