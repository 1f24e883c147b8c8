"""Exports beside Blender: Rhubarb-compatible mouth cues (TSV, JSON) and Moho/OpenToonz switch
files (.dat), from an Animation (dense JALI curves).

The mouth shape per moment comes from the `rhubarb` rig template (rigmap: one shape at a time,
rest X below a threshold, minimum hold), turned into hold keys by keys/reduce.py (constant
interpolation), so the exports and the add-on's 2D templates show the same shapes.

Formats (as Rhubarb Lip Sync writes them):
  rhubarb-tsv:  "start_seconds<TAB>shape" per cue; a last line at the end of the sound with X.
  rhubarb-json: {"metadata": {"soundFile", "duration"}, "mouthCues": [{"start", "end", "value"}]},
                times in seconds with 2 decimals.
  moho:         "MohoSwitch1" then "frame shape" per cue; frames are 1-based at --fps (24 by
                default); --preston-blair writes Preston Blair names (MBP, etc, E, AI, O, U, FV, L, rest).
"""
from __future__ import annotations

import json
import math
from typing import Callable, Dict, List, Optional, Tuple

import numpy as np

from . import rigmap, safe_io
from .keys import reduce as keyreduce
from .keys.frames import to_scene_frames
from .result import Animation

MAX_FPS = 1000.0             # a Moho frame rate above this is a typo
PRESTON_BLAIR = {"A": "MBP", "B": "etc", "C": "E", "D": "AI", "E": "O", "F": "U", "G": "FV",
                 "H": "L", "X": "rest"}


def mouth_cues(anim: Animation, template: Optional[rigmap.Template] = None
               ) -> List[Tuple[float, float, str]]:
    """[(start_s, end_s, shape)] covering [0, duration]; consecutive cues differ in shape."""
    t = template or rigmap.get("rhubarb")
    onehot = rigmap.apply_template(t, anim.dense, channels=anim.channels, fps=anim.fps)
    dur = float(anim.duration)
    if len(onehot) == 0:
        return [(0.0, dur, t.select["rest"])]
    keys = keyreduce.reduce_animation(onehot, t.targets, anim.fps, 0.0, constant=t.targets)
    starts = sorted((float(k[0]), name) for name, ks in keys.items() for k in ks if k[1] >= 0.5)
    cues = []
    for i, (s, name) in enumerate(starts):
        e = starts[i + 1][0] if i + 1 < len(starts) else dur
        if e > s:
            cues.append((s, e, name))
    return cues


def to_rhubarb_tsv(anim: Animation) -> str:
    cues = mouth_cues(anim)
    lines = [f"{s:.2f}\t{v}" for s, _, v in cues]
    lines.append(f"{float(anim.duration):.2f}\tX")     # Rhubarb ends with the rest shape
    return "\n".join(lines) + "\n"


def to_rhubarb_json(anim: Animation) -> str:
    cues = mouth_cues(anim)
    d = {"metadata": {"soundFile": anim.source or "", "duration": round(float(anim.duration), 2)},
         "mouthCues": [{"start": round(s, 2), "end": round(e, 2), "value": v} for s, e, v in cues]}
    return json.dumps(d, indent=2) + "\n"


def to_moho(anim: Animation, fps: float = 24.0, preston_blair: bool = False) -> str:
    """Moho switch data; cue starts land on whole frames (keys.frames.to_scene_frames, 1-based)."""
    cues = mouth_cues(anim)
    out = ["MohoSwitch1"]
    last = None
    for s, _, v in cues:
        frame = int(np.floor(to_scene_frames(s, fps, 1.0, 1.0) + 1e-6))
        name = PRESTON_BLAIR[v] if preston_blair else v
        if out and last == frame:
            out[-1] = f"{frame} {name}"       # two cues in one frame: the later one shows
        else:
            out.append(f"{frame} {name}")
        last = frame
    return "\n".join(out) + "\n"


# the export formats (`visemenet export --format`): name -> (anim, fps, preston_blair) -> file text
FORMATS: Dict[str, Callable[[Animation, float, bool], str]] = {
    "rhubarb-tsv": lambda anim, fps, pb: to_rhubarb_tsv(anim),
    "rhubarb-json": lambda anim, fps, pb: to_rhubarb_json(anim),
    "moho": to_moho,
}


def export(anim: Animation, fmt: str, path: str, fps: float = 24.0, preston_blair: bool = False) -> None:
    """Write `anim` as FORMATS[fmt] to path (fps and preston_blair: Moho only)."""
    if fmt not in FORMATS:
        raise ValueError(f"unknown export format {fmt!r}; one of {', '.join(FORMATS)}")
    text = FORMATS[fmt](anim, fps, preston_blair)
    safe_io.write_text(path, text)       # atomic: an earlier export survives a failed one


def _run(args) -> int:
    # options and the output first: a bad one fails before the animation is read
    if not (math.isfinite(args.fps) and 0 < args.fps <= MAX_FPS):
        raise ValueError(f"--fps must be a number in (0, {MAX_FPS:g}], got {args.fps}")
    safe_io.check_output(args.output, [args.animation])
    anim = Animation.load(args.animation)
    export(anim, args.format, args.output, args.fps, args.preston_blair)
    print(f"wrote {args.output} ({args.format}, {len(mouth_cues(anim))} mouth cues)")
    return 0


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "export", help="export an animation as Rhubarb mouth cues or a Moho switch file",
        description="Export ANIM.json (from `visemenet infer`) as Rhubarb-compatible mouth cues "
                    "(TSV or JSON, shapes A-H and X) or a Moho/OpenToonz switch .dat.")
    p.add_argument("animation", metavar="ANIM.json")
    p.add_argument("--format", "-f", required=True, choices=tuple(FORMATS))
    p.add_argument("-o", "--output", required=True, metavar="OUT")
    p.add_argument("--fps", type=float, default=24.0, help="frame rate of a Moho .dat (default 24)")
    p.add_argument("--preston-blair", action="store_true",
                   help="Moho: Preston Blair shape names instead of Rhubarb letters")
    p.set_defaults(func=_run)
