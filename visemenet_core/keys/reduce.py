"""Dense 100 fps curves -> sparse keys an animator can edit (numpy only; used by every exporter
and the Blender add-on).

Keys are (time_seconds, value) pairs. Between keys the curve is what Blender draws for Bezier keys
with AUTO_CLAMPED handles (F-Curve auto smoothing "None", constant extrapolation); keys/bezier.py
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

from ..schema import DENSE_FPS
from . import poses as pose_keys
from .bezier import evaluate_joined, evaluate_keys
from .frames import hold_frames, scene_grid

DEFAULT_TOLERANCE = 0.03
POSE_TOLERANCE = 0.3         # poses: a key is added only where the ease misses by more


@dataclass(frozen=True)
class Density:
    """A Key Density preset (the add-on's menu, `visemenet infer --density`, the batch CLI)."""
    poses: bool         # pose keys (onset, apex, release) instead of keys within a tolerance
    tolerance: float    # max deviation, 0-1 of a control's range: of the keys from the curve,
                        # or (poses) of Blender's ease between pose keys
    label: str          # the menu name
    what: str           # what the preset gives, one phrase without the tolerance

    @property
    def help(self) -> str:
        """One line for menus and --help, with the tolerance of a tolerance preset."""
        if self.poses:
            return self.what
        return f"{self.what}: max deviation {self.tolerance:g} from the engine's curves"


# the presets the add-on's Key Density menu and the CLIs' --density offer (docs/keys.md)
DENSITIES: Dict[str, Density] = {
    "POSES": Density(True, POSE_TOLERANCE, "Poses",
                     "An animator's keys: onset, apex and release of each mouth shape "
                     "(about 3 a shape; Blender's ease in between)"),
    "SPARSE": Density(False, 0.06, "Sparse", "Fewest keys"),
    "NORMAL": Density(False, DEFAULT_TOLERANCE, "Normal", "Balanced"),
    "DENSE": Density(False, 0.015, "Dense", "Most keys, closest to the curves"),
}
DEFAULT_DENSITY = "POSES"
JOINT_SAMPLES = 1 << 20      # grid samples reduced together (memory bound of the joint reducer)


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
    plateaus = pose_keys.turning_plateaus(v)
    if plateaus is None:
        return np.array(sorted(feats), np.int64)
    # the first sample of every flat top/bottom; a turning point counts once the curve has moved
    # away from it by >= tol, the start follows the curve until then
    pivots = pose_keys.zigzag(v, tol, np.r_[0, plateaus[0]], start_follows=True, end_must_turn=True)
    band = 0.25 * tol
    if pivots:
        feats.update(_plateau_ends(v, pivots, band, -1).tolist())
        feats.update(_plateau_ends(v, pivots, band, 1).tolist())
    f = sorted(feats)
    # a curve that starts (ends) flat needs no key at its first (last) sample: the onset (release)
    # key holds the value outwards, and a key one frame away would shorten its Bezier handles
    # (Blender limits a handle to 5x the other side's interval)
    if len(f) > 2 and np.all(np.abs(v[:f[1] + 1] - v[f[1]]) <= band):
        f = f[1:]
    if len(f) > 2 and np.all(np.abs(v[f[-2]:] - v[f[-2]]) <= band):
        f = f[:-1]
    return np.array(f, np.int64)


def _reduce_grids(gt: np.ndarray, gv: np.ndarray, tol: float, poses: bool = False) -> List[np.ndarray]:
    """Key indices into the grid gt for each column of gv (n, C), all columns reduced together.
    poses: start from the pose keys of poses.py instead of the tolerance features (then tol only
    bounds how far Blender's ease between them may miss the curve).

    The curves are laid end to end on one time axis (each shifted past the previous one) and
    evaluated as one array with breaks between them, so every step of the reduction is one numpy
    evaluation for all channels instead of one per channel (31 channels: ~5x faster)."""
    n, C = gv.shape
    out: List[Optional[np.ndarray]] = [None] * C
    joint = []
    quiet = min(tol, pose_keys.REST) if poses else tol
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
        feats = [pose_keys.pose_indices(V[k * n:(k + 1) * n], step) for k in range(m)]
    else:
        feats = [_feature_indices(V[k * n:(k + 1) * n], tol) for k in range(m)]
    feats = np.concatenate([f + k * n for k, f in enumerate(feats)])

    def err_of(idx: np.ndarray, at: Optional[np.ndarray] = None) -> np.ndarray:
        """|curve through keys idx - V|, at all samples or at the samples `at`."""
        if at is None:
            return evaluate_joined(T[idx], V[idx], T, curve[idx], curve, V, tol)
        return evaluate_joined(T[idx], V[idx], T[at], curve[idx], curve[at], V[at], tol)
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


CONTACT = 0.95   # frames_on_contacts: a closure's contact is where the curve is within 5% of its peak


def frames_on_contacts(v: np.ndarray, fps_in: float, gt: np.ndarray, gv: np.ndarray) -> np.ndarray:
    """gv (a dense curve v read at the grid times gt, ascending) with each contact no grid time
    reads put on the grid time nearest its middle, at the contact's peak value. A contact is a
    run of v within CONTACT of the peak of a run at or above 0.5 (a lip closure snapped to full
    contact); two contacts in one such run are two. Issue 13, round 29: keyed at 24 fps, 189 of
    the dev set's 194 closed bilabials reached 0.95 on a frame (within the phone +-30 ms and half
    a frame), 193 with this: a 30-50 ms contact can fall between two frames."""
    out = np.array(gv, np.float64)
    if len(gt) == 0:
        return out
    for a, b in zip(*pose_keys.true_runs(v >= 0.5)):
        peak = float(v[a:b].max())
        for c0, c1 in zip(*pose_keys.true_runs(v[a:b] >= CONTACT * peak)):
            t0, t1 = (a + c0) / fps_in, (a + c1 - 1) / fps_in
            i = int(np.searchsorted(gt, t0 - 1e-9))
            if i < len(gt) and gt[i] <= t1 + 1e-9:
                continue                                 # a frame reads the contact already
            mid = 0.5 * (t0 + t1)
            k = i if i == 0 or (i < len(gt) and gt[i] - mid < mid - gt[i - 1]) else i - 1
            out[k] = max(out[k], float(v[a + c0:a + c1].max()))
    return out


def _one_hot(v: np.ndarray) -> bool:
    """Whether (T, k) held values are one shape at a time: 0/1, at most one 1 per row."""
    return bool(np.all((v == 0) | (v == 1)) and np.all(v.sum(axis=1) <= 1))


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
                  frame_start: float = 0.0, constant=False, poses: bool = False,
                  contacts=False) -> List[np.ndarray]:
    """Dense curves (T, C) sampled at fps_in (sample i at i / fps_in seconds) -> one (n, 2) key
    array of (time_seconds, value) per column, whose auto-clamped Bezier (or hold, for columns
    with constant=True; a bool or one per column) stays within `tolerance` of the curve on the
    candidate grid.

    poses: key each shape at its onset, apex (hold) and release (poses.py) and add keys only
    where Blender's ease between them misses the curve by more than `tolerance` (use
    POSE_TOLERANCE): 2-3x fewer keys, each an animator's pose. The curve is first settled at
    rest (pose_keys.settle_rest: below 0.05 it holds its lowest value), which the tolerance also
    measures against.

    scene_fps/fps_base/frame_start: put keys on whole scene frames of a sound strip starting at
    `frame_start`; without scene_fps keys are on dense samples. Held columns that are one shape
    at a time (a 2D chart's one-hot rows) are put on the frames together (frames.hold_frames:
    each frame shows the shape covering most of it; a shape shorter than a frame still shows);
    other held columns read the sample in effect at each frame.

    contacts: columns (a bool or one per column: the rig's lip-closure controls) whose every
    contact reaches a frame: where a closure's contact (the curve within CONTACT of a peak of at
    least 0.5) lies between two scene frames, the frame nearest its middle takes the peak value
    (frames_on_contacts), at most half a frame from where the curve has it.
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
    if scene_fps:
        touch = np.broadcast_to(np.asarray(contacts, bool), (C,))
        for j in np.flatnonzero(touch & ~const):
            gvs[j] = frames_on_contacts(d[:, j], fps_in, gt, gvs[j])
    held = np.flatnonzero(const)
    if scene_fps and len(held) and _one_hot(d[:, held]):
        # a 2D chart's shapes go onto the frames together: each frame shows the shape that covers
        # it most, and a closure shorter than a frame still gets one (frames.hold_frames)
        for j, col in zip(held, hold_frames(d[:, held], fps_in, gt, fps_base / scene_fps).T):
            gvs[j] = col
    if poses:
        gvs = [g if const[j] else pose_keys.settle_rest(g) for j, g in enumerate(gvs)]
    idx: List[Optional[np.ndarray]] = [None] * C
    smooth = [j for j in range(C) if not const[j]]
    # channels are reduced together in groups of at most JOINT_SAMPLES grid samples: one
    # numpy pass per step for the group, with temporaries bounded for long clips (an hour at
    # 100 fps is 360k samples a channel: 2 channels a group)
    per = max(1, JOINT_SAMPLES // max(len(gt), 1))
    tol = max(tolerance - pose_keys.REST, 0.5 * tolerance) if poses else tolerance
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
                     constant: Sequence[str] = (), poses: bool = False,
                     contacts: Sequence[str] = ()) -> Dict[str, np.ndarray]:
    """(T, C) dense curves at `fps` -> {channel: (n, 2) keys (time_seconds, value)}.

    constant: names of channels keyed as holds (2D mouth shapes); poses, contacts (names): see
    reduce_curves."""
    dense = np.asarray(dense, np.float64)
    if dense.ndim != 2 or dense.shape[1] != len(channels):
        raise ValueError(f"dense must be (frames, {len(channels)}), got {dense.shape}")
    const, touch = set(constant), set(contacts)
    keys = reduce_curves(dense, fps, tolerance, scene_fps=scene_fps, fps_base=fps_base,
                         frame_start=frame_start, constant=[c in const for c in channels],
                         poses=poses, contacts=[c in touch for c in channels])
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
    return float(np.max(np.abs(evaluate_keys(keys, gt, interpolation) - gv)))


def key_count(keys) -> int:
    """Keys over all channels: of {channel: (n, 2) keys} or of a list of (n, 2) key arrays."""
    return int(sum(len(k) for k in (keys.values() if isinstance(keys, dict) else keys)))


def density_help() -> str:
    """The presets for a --density help: 'POSES (default): ...; SPARSE: ...'."""
    return "; ".join(f"{name}{' (default)' if name == DEFAULT_DENSITY else ''}: {d.help}"
                     for name, d in DENSITIES.items())
