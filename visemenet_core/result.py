"""The animation result every mode produces (network, transcript mode, procedural animator).

JSON contract ("visemenet.animation/1"):
  {"schema": "visemenet.animation/1", "source": <audio file name or null>, "duration": <seconds>,
   "fps": 100, "channels": [names], "dense": [[value per channel] per frame],
   "keys": {channel: [[time_seconds, value], ...]}}
Values are in [0, 1]. Extra fields are allowed (we add "activations", "phoneme_groups", "meta").
CSV: a header "time,<channels...>", one row per dense frame.
"""
from __future__ import annotations

import csv
import io
import json
import os
from dataclasses import dataclass, field
from typing import Dict, Optional, Sequence

import numpy as np

from .schema import ANIMATION_SCHEMA, CHANNELS, DENSE_FPS, RIG_CONTROLS, ACTIVE_THRESHOLD


class AnimationFormatError(ValueError):
    """An Animation JSON file that does not follow the contract (names the file and the field)."""


@dataclass
class Animation:
    """Dense 100 fps rig curves plus optional sparse keys.

    dense: float32 (n_frames, len(channels)); frame t is at t / fps seconds.
    keys: channel -> (n, 2) array of (time_seconds, value), from keys/reduce.py.
    activations: optional float32 (n_frames, 29) activation probabilities/indicators.
    phoneme_groups: optional int (n_frames,) phoneme-group index per frame.
    """
    dense: np.ndarray
    channels: Sequence[str] = CHANNELS
    fps: float = DENSE_FPS
    source: Optional[str] = None
    duration: Optional[float] = None
    keys: Dict[str, np.ndarray] = field(default_factory=dict)
    activations: Optional[np.ndarray] = None
    phoneme_groups: Optional[np.ndarray] = None
    meta: Dict = field(default_factory=dict)

    def __post_init__(self):
        self.dense = np.clip(np.asarray(self.dense, np.float32), 0.0, 1.0)
        self.channels = tuple(self.channels)
        if self.dense.ndim != 2 or self.dense.shape[1] != len(self.channels):
            raise ValueError(f"dense must be (frames, {len(self.channels)}), got {self.dense.shape}")
        if self.duration is None:
            self.duration = self.dense.shape[0] / float(self.fps)

    @property
    def n_frames(self) -> int:
        return self.dense.shape[0]

    def channel(self, name: str) -> np.ndarray:
        return self.dense[:, self.channels.index(name)]

    def active(self) -> np.ndarray:
        """Boolean (n_frames, 29) activity of the rig controls (value above ACTIVE_THRESHOLD)."""
        idx = [self.channels.index(c) for c in RIG_CONTROLS]
        return self.dense[:, idx] > ACTIVE_THRESHOLD

    # --- JSON ---
    def to_dict(self, dense_decimals: int = 4) -> Dict:
        d = {
            "schema": ANIMATION_SCHEMA,
            "source": self.source,
            "duration": round(float(self.duration), 4),
            "fps": self.fps,
            "channels": list(self.channels),
            "dense": np.round(self.dense.astype(np.float64), dense_decimals).tolist(),
            "keys": {c: np.round(np.asarray(k, np.float64), 4).tolist() for c, k in self.keys.items()},
        }
        if self.activations is not None:
            d["activations"] = np.round(np.asarray(self.activations, np.float64), 3).tolist()
        if self.phoneme_groups is not None:
            d["phoneme_groups"] = np.asarray(self.phoneme_groups).astype(int).tolist()
        if self.meta:
            d["meta"] = self.meta
        return d

    def to_json(self, path: Optional[str] = None) -> str:
        text = json.dumps(self.to_dict(), separators=(",", ":"))
        if path:
            with open(path, "w", encoding="utf-8") as f:
                f.write(text)
        return text

    @classmethod
    def from_dict(cls, d: Dict, where: str = "animation") -> "Animation":
        if not isinstance(d, dict):
            raise AnimationFormatError(f"{where}: not a JSON object")
        if d.get("schema") != ANIMATION_SCHEMA:
            raise AnimationFormatError(f"{where}: schema is {d.get('schema')!r}, expected {ANIMATION_SCHEMA!r}")
        for k in ("channels", "dense", "fps"):
            if k not in d:
                raise AnimationFormatError(f"{where}: missing field {k!r}")
        dense = np.asarray(d["dense"], np.float32)
        if dense.size == 0:
            dense = dense.reshape(0, len(d["channels"]))
        if dense.ndim != 2 or dense.shape[1] != len(d["channels"]):
            raise AnimationFormatError(f"{where}: dense is not (frames, {len(d['channels'])})")
        keys = {c: np.asarray(v, np.float64).reshape(-1, 2) for c, v in d.get("keys", {}).items()}
        act = d.get("activations")
        pg = d.get("phoneme_groups")
        return cls(dense=dense, channels=d["channels"], fps=d["fps"], source=d.get("source"),
                   duration=d.get("duration"), keys=keys,
                   activations=None if act is None else np.asarray(act, np.float32),
                   phoneme_groups=None if pg is None else np.asarray(pg, np.int64),
                   meta=d.get("meta", {}))

    @classmethod
    def load(cls, path: str) -> "Animation":
        if not os.path.exists(path):
            raise AnimationFormatError(f"{path}: file not found")
        try:
            with open(path, encoding="utf-8") as f:
                d = json.load(f)
        except (json.JSONDecodeError, UnicodeDecodeError) as ex:
            raise AnimationFormatError(f"{path}: not valid JSON ({ex})") from None
        return cls.from_dict(d, path)

    # --- CSV ---
    def to_csv(self, path: Optional[str] = None) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["time"] + list(self.channels))
        t = np.arange(self.n_frames) / float(self.fps)
        for i in range(self.n_frames):
            w.writerow([f"{t[i]:.2f}"] + [f"{v:.4f}" for v in self.dense[i]])
        text = buf.getvalue()
        if path:
            with open(path, "w", encoding="utf-8") as f:
                f.write(text)
        return text

    def save(self, path: str, fmt: Optional[str] = None) -> None:
        fmt = fmt or ("csv" if path.lower().endswith(".csv") else "json")
        if fmt == "csv":
            self.to_csv(path)
        elif fmt == "json":
            self.to_json(path)
        else:
            raise ValueError(f"unknown format {fmt!r} (json or csv)")

    def with_keys(self, density: Optional[str] = None, tolerance: Optional[float] = None) -> "Animation":
        """Fill `keys` from the dense curves with the shared key reducer: a keys.reduce.DENSITIES
        preset (default POSES: onset/apex/release keys), its tolerance optionally overridden.
        The choice is recorded in meta["keys"]."""
        from .keys.reduce import DEFAULT_DENSITY, DENSITIES, reduce_animation
        density = density or DEFAULT_DENSITY
        if density not in DENSITIES:
            raise ValueError(f"unknown key density {density!r} (one of {', '.join(DENSITIES)})")
        d = DENSITIES[density]
        tol = d.tolerance if tolerance is None else float(tolerance)
        if not 0 < tol <= 1:
            raise ValueError(f"key tolerance must be in (0, 1], got {tol}")
        self.keys = reduce_animation(self.dense, self.channels, self.fps, tol, poses=d.poses)
        self.meta = {**self.meta, "keys": {"density": density, "tolerance": tol}}
        return self
