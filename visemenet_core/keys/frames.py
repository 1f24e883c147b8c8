"""Seconds of a sound <-> frames of the scene that plays it (Blender's sound strips)."""
from __future__ import annotations

import numpy as np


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


def hold_frames(onehot, fps_in: float, grid_s, frame_s: float) -> np.ndarray:
    """Held shapes (one-hot rows, or all zero for none, at fps_in: sample i covers
    [i / fps_in, (i + 1) / fps_in)) -> the shape each frame of a grid shows, (len(grid_s), C).

    Frame k of the grid (seconds: the scene's whole frames, scene_grid) holds from grid_s[k] for
    frame_s seconds (fps_base / fps), as a constant key there does in Blender or in a Moho switch.
    It shows the shape that covers most of that time (a tie: the one that starts later). A run
    of a shape that wins no frame (shorter than a frame, or split across two) then takes the
    frame it covers most, if the run showing there keeps another frame, so a 30 ms lip closure
    at 24 fps still shows (issue 13, round 29: on the real-speech dev set at 24 fps, reading the
    shape in effect at each frame's start gave the Rhubarb chart shape agreement 0.864 and 192
    closed bilabials of 197, against its 100 fps cues' 0.881 and 194; this gives 0.879 and 194)."""
    v = np.asarray(onehot, np.float64)
    g = np.asarray(grid_s, np.float64)
    T, C = v.shape
    out = np.zeros((len(g), C))
    if T == 0 or len(g) == 0 or C == 0:
        return out
    lab = np.where(v.max(axis=1) > 0.5, np.argmax(v, axis=1), -1)
    first = np.flatnonzero(np.r_[True, lab[1:] != lab[:-1]])
    r0 = first / float(fps_in)                                   # run start (s)
    r1 = np.r_[first[1:], T] / float(fps_in)                     # run end (s)
    f1 = g + float(frame_s)
    win = np.zeros(len(g), np.int64)                             # the run each frame shows
    cover = [[] for _ in r0]                                     # per run: (seconds, frame)
    r = 0
    for k in range(len(g)):
        while r < len(r0) - 1 and r1[r] <= g[k]:
            r += 1
        best, q = -1.0, r
        while q < len(r0) and r0[q] < f1[k]:
            c = min(r1[q], f1[k]) - max(r0[q], g[k])
            if c > 0:
                cover[q].append((c, k))
                if c >= best - 1e-9:                             # a tie: the later run
                    best, win[k] = c, q
            q += 1
        if best < 0:                                             # past the curve's end
            win[k] = len(r0) - 1
    shown = np.bincount(win, minlength=len(r0))
    for q in np.flatnonzero((shown == 0) & (lab[first] >= 0)):    # no shape (a rig lacks it): no rescue
        for c, k in sorted(cover[q], reverse=True):
            if shown[win[k]] > 1:
                shown[win[k]] -= 1
                win[k], shown[q] = q, 1
                break
    rows = lab[first[win]]
    out[np.flatnonzero(rows >= 0), rows[rows >= 0]] = 1.0
    return out
