"""Blender's F-Curve Bezier in numpy: the curve Blender draws through keys with AUTO_CLAMPED
handles (F-Curve auto smoothing "None", constant extrapolation), so the reducer and the tests can
measure the real deviation of keys from a dense curve without Blender.

Keys are (n, 2) arrays of (time, value); times in any unit (the reducer uses seconds).
"""
from __future__ import annotations

import numpy as np

HANDLE_DIV = 2.5614          # Blender's handle length divisor for auto handles (curve.cc)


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


def evaluate_keys(keys: np.ndarray, times: np.ndarray, interpolation: str = "BEZIER") -> np.ndarray:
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
    return evaluate_joined(kt, kv, times)


def evaluate_joined(kt, kv, times, key_curve=None, time_curve=None, ref=None,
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
