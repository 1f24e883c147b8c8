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
