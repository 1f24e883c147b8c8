"""The animation result every mode produces (network, transcript mode, procedural animator).

JSON contract ("visemenet.animation/1"):
  {"schema": "visemenet.animation/1", "source": <audio file name or null>, "duration": <seconds>,
   "fps": 100, "channels": [names], "dense": [[value per channel] per frame],
   "keys": {channel: [[time_seconds, value], ...]}}
Values are in [0, 1]. Extra fields are allowed (we add "activations", "phoneme_groups", "meta").
CSV: a header "time,<channels...>", one row per dense frame.

Reading checks the whole contract and raises AnimationFormatError naming the file and the field:
channels a list of distinct names; fps a number in (0, MAX_FPS]; duration in [0, MAX_DURATION] and
within DURATION_SLACK of frames / fps; dense (frames, channels) of finite numbers; keys a mapping
from known channels to (n, 2) finite (time, value) rows with times inside the clip (+- slack);
activations (frames, k) finite and phoneme_groups (frames,) integers in range, when present.
Writing streams the dense rows (a one-hour clip never holds its JSON text or the Python lists of
all rows) through safe_io.atomic_write, and never writes NaN or inf (not JSON).
"""
from __future__ import annotations

import csv
import io
import json
import numbers
from dataclasses import dataclass, field
from typing import IO, Dict, Optional, Sequence

import numpy as np

from . import safe_io
from .schema import (ACTIVE_THRESHOLD, ANIMATION_SCHEMA, CHANNELS, DENSE_FPS, PHONEME_GROUPS,
                     RIG_CONTROLS)

MAX_FPS = 1000.0                 # dense frames per second a file may declare
MAX_DURATION = 24 * 3600.0       # seconds; longer is a corrupt or hostile file, not dialogue
DURATION_SLACK = 1.0             # seconds: duration vs frames / fps, and key times outside the clip
_ROWS_PER_CHUNK = 2000           # dense rows formatted at once by the streaming writer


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
    def _header(self) -> Dict:
        """Every field but the per-frame arrays, in the file's field order."""
        return {"schema": ANIMATION_SCHEMA, "source": self.source,
                "duration": round(float(self.duration), 4), "fps": self.fps,
                "channels": list(self.channels)}

    def _keys_dict(self) -> Dict:
        return {c: np.round(np.asarray(k, np.float64), 4).tolist() for c, k in self.keys.items()}

    def to_dict(self, dense_decimals: int = 4) -> Dict:
        d = self._header()
        d["dense"] = np.round(self.dense.astype(np.float64), dense_decimals).tolist()
        d["keys"] = self._keys_dict()
        if self.activations is not None:
            d["activations"] = np.round(np.asarray(self.activations, np.float64), 3).tolist()
        if self.phoneme_groups is not None:
            d["phoneme_groups"] = np.asarray(self.phoneme_groups).astype(int).tolist()
        if self.meta:
            d["meta"] = self.meta
        return d

    def write_json(self, f: IO[str]) -> None:
        """Stream the JSON contract to a text file object: the same text as to_json(), with the
        per-frame arrays formatted a chunk of rows at a time (memory: one chunk, not the clip).
        Raises ValueError on NaN or inf (not JSON) before writing the array that holds it."""
        def dump(x) -> str:
            return json.dumps(x, separators=(",", ":"), allow_nan=False)

        def rows(name: str, a: np.ndarray, decimals: Optional[int]) -> None:
            if decimals is not None and not np.isfinite(a).all():
                raise ValueError(f"{self.source or 'animation'}: {name} contains NaN or infinite "
                                 f"values; nothing written (the model or the input is broken)")
            f.write(f',"{name}":[')
            for i in range(0, len(a), _ROWS_PER_CHUNK):
                part = a[i:i + _ROWS_PER_CHUNK]
                part = (np.round(part.astype(np.float64), decimals) if decimals is not None
                        else part.astype(int))
                if i:
                    f.write(",")
                f.write(dump(part.tolist())[1:-1])
            f.write("]")

        f.write(dump(self._header())[:-1])
        rows("dense", self.dense, 4)
        f.write(',"keys":' + dump(self._keys_dict()))
        if self.activations is not None:
            rows("activations", np.asarray(self.activations), 3)
        if self.phoneme_groups is not None:
            rows("phoneme_groups", np.asarray(self.phoneme_groups), None)
        if self.meta:
            f.write(',"meta":' + dump(self.meta))
        f.write("}")

    @staticmethod
    def _text_or_file(write, path: Optional[str]) -> Optional[str]:
        """write(f) into a string (returned), or with `path` atomically into that file (None)."""
        if path:
            with safe_io.atomic_write(path) as f:
                write(f)
            return None
        buf = io.StringIO()
        write(buf)
        return buf.getvalue()

    def to_json(self, path: Optional[str] = None) -> Optional[str]:
        """The JSON text; with `path`, streamed to that file atomically (safe_io) and None returned."""
        return self._text_or_file(self.write_json, path)

    @classmethod
    def from_dict(cls, d: Dict, where: str = "animation") -> "Animation":
        """Validate the contract (module docstring) and build the Animation. AnimationFormatError
        names `where` (the file) and the field on any violation."""
        def bad(msg: str) -> AnimationFormatError:
            return AnimationFormatError(f"{where}: {msg}; not a valid visemenet Animation JSON "
                                        f"(re-export it with `visemenet infer`)")

        def number(name: str, v, lo: float, hi: float, lo_open: bool = False) -> float:
            if isinstance(v, bool) or not isinstance(v, numbers.Real):
                raise bad(f"{name} must be a number, got {type(v).__name__} {v!r:.40}")
            try:
                v = float(v)
            except OverflowError:               # a 400-digit JSON integer
                v = float("inf")
            if not np.isfinite(v) or v < lo or v > hi or (lo_open and v == lo):
                raise bad(f"{name} is {v}, expected {'(' if lo_open else '['}{lo:g}, {hi:g}]")
            return v

        def array(name: str, v, ndim: int, kinds: str = "iuf") -> np.ndarray:
            try:
                a = np.asarray(v)
            except (ValueError, TypeError):
                raise bad(f"{name} is not a rectangular array of numbers") from None
            if a.size == 0:
                return a.reshape((0,) * ndim)       # callers give it their column count
            if a.dtype.kind not in kinds:
                raise bad(f"{name} holds {a.dtype.kind!r}-kind values, not numbers")
            if a.ndim != ndim:
                raise bad(f"{name} has {a.ndim} dimensions, expected {ndim}")
            if a.dtype.kind == "f" and not np.isfinite(a).all():
                raise bad(f"{name} contains NaN or infinite values")
            return a

        if not isinstance(d, dict):
            raise AnimationFormatError(f"{where}: not a JSON object")
        if d.get("schema") != ANIMATION_SCHEMA:
            raise AnimationFormatError(f"{where}: schema is {d.get('schema')!r}, expected {ANIMATION_SCHEMA!r}")
        for k in ("channels", "dense", "fps"):
            if k not in d:
                raise bad(f"missing field {k!r}")
        chans = d["channels"]
        if not isinstance(chans, list) or not all(isinstance(c, str) for c in chans):
            raise bad("channels must be a list of names")
        if len(set(chans)) != len(chans):
            raise bad("channels has duplicate names")
        fps = number("fps", d["fps"], 0.0, MAX_FPS, lo_open=True)
        dense = array("dense", d["dense"], 2)
        if dense.size == 0:
            dense = np.zeros((0, len(chans)), np.float32)
        if dense.shape[1] != len(chans):
            raise bad(f"dense is {dense.shape}, not (frames, {len(chans)} channels)")
        n = dense.shape[0]
        clip = n / fps
        duration = d.get("duration")
        if duration is not None:
            duration = number("duration", duration, 0.0, MAX_DURATION)
            if abs(duration - clip) > DURATION_SLACK:
                raise bad(f"duration {duration:g} s does not match {n} frames at {fps:g} fps "
                          f"({clip:g} s)")
        end = max(clip, duration or 0.0)
        raw_keys = d.get("keys", {})
        if not isinstance(raw_keys, dict):
            raise bad("keys must be an object {channel: [[time, value], ...]}")
        keys = {}
        for c, v in raw_keys.items():
            if c not in chans:
                raise bad(f"keys on unknown channel {c!r}")
            k = array(f"keys[{c!r}]", v, 2).astype(np.float64)
            if k.size == 0:
                k = k.reshape(0, 2)
            if k.shape[1] != 2:
                raise bad(f"keys[{c!r}] rows must be [time, value], got shape {k.shape}")
            if len(k) and (k[:, 0].min() < -DURATION_SLACK or k[:, 0].max() > end + DURATION_SLACK):
                raise bad(f"keys[{c!r}] has times outside the clip (0 .. {end:g} s)")
            keys[c] = k
        act = d.get("activations")
        if act is not None:
            act = np.clip(array("activations", act, 2), 0.0, 1.0).astype(np.float32)
            if len(act) != n:
                raise bad(f"activations has {len(act)} frames, dense has {n}")
        pg = d.get("phoneme_groups")
        if pg is not None:
            pg = array("phoneme_groups", pg, 1, kinds="iu").astype(np.int64)
            if len(pg) != n or (len(pg) and (pg.min() < 0 or pg.max() >= len(PHONEME_GROUPS))):
                raise bad(f"phoneme_groups must be {n} integers in 0 .. {len(PHONEME_GROUPS) - 1}")
        source = d.get("source")
        if source is not None and not isinstance(source, str):
            raise bad("source must be a file name or null")
        meta = d.get("meta", {})
        if not isinstance(meta, dict):
            raise bad("meta must be an object")
        # values are in [0, 1] (clipped in float64: 1e308 must not become a float32 inf)
        return cls(dense=np.clip(dense, 0.0, 1.0).astype(np.float32), channels=chans, fps=fps, source=source,
                   duration=duration, keys=keys, activations=act, phoneme_groups=pg, meta=meta)

    @classmethod
    def load(cls, path: str) -> "Animation":
        """Read and validate an Animation JSON file; AnimationFormatError names the file."""
        safe_io.check_input_file(path, AnimationFormatError, "an Animation JSON file",
                                 "give an Animation JSON file")
        try:
            d = safe_io.load_json(path, AnimationFormatError)
        except RecursionError:
            raise AnimationFormatError(f"{path}: not valid Animation JSON (nested too deeply)") from None
        except OSError as ex:
            raise AnimationFormatError(f"{path}: cannot read ({ex.strerror})") from None
        return cls.from_dict(d, path)

    # --- CSV ---
    def write_csv(self, f: IO[str]) -> None:
        """Stream the CSV (header, one row per dense frame) to a text file object."""
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["time"] + list(self.channels))
        t = np.arange(self.n_frames) / float(self.fps)
        for i in range(self.n_frames):
            w.writerow([f"{t[i]:.2f}"] + [f"{v:.4f}" for v in self.dense[i]])

    def to_csv(self, path: Optional[str] = None) -> Optional[str]:
        """The CSV text; with `path`, streamed to that file atomically (safe_io) and None returned."""
        return self._text_or_file(self.write_csv, path)

    def save(self, path: str, fmt: Optional[str] = None) -> None:
        """Write JSON or CSV (by `fmt`, else by the extension) atomically; safe_io.OutputError
        (an OSError, one line naming the file) when it cannot be written."""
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
