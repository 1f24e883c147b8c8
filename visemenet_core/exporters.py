"""Exports beside Blender: Rhubarb-compatible mouth cues (TSV, JSON), Moho/OpenToonz switch
files (.dat), a Live Link Face CSV (ARKit 52) and per-frame rig values, from an Animation (dense
JALI curves).

The mouth shape per moment comes from the `rhubarb` rig template (rigmap: one shape at a time,
rest X below a threshold, minimum hold), turned into hold keys by keys/reduce.py (constant
interpolation), so the exports and the add-on's 2D templates show the same shapes.

Formats (as Rhubarb Lip Sync writes them):
  rhubarb-tsv:  "start_seconds<TAB>shape" per cue; a last line at the end of the sound with X.
  rhubarb-json: {"metadata": {"soundFile", "duration"}, "mouthCues": [{"start", "end", "value"}]},
                times in seconds with 2 decimals.
  moho:         "MohoSwitch1" then "frame shape" per cue; frames are 1-based at --fps (24 by
                default); --preston-blair writes Preston Blair names (MBP, etc, E, AI, O, U, FV, L, rest).
  livelink-csv: what Epic's Live Link Face app records and Unreal's LiveLinkFaceImporter (MetaHuman)
                reads: "Timecode,BlendShapeCount," then the 52 ARKit coefficients in the app's order
                and 9 head/eye rotations; one row per frame at --fps (60 by default, as the app
                records), Timecode HH:MM:SS:FF.mmm (FF the frame within the second, mmm 000),
                BlendShapeCount 61. The coefficients are the `arkit52` rig template's values;
                the rotations and the coefficients it does not drive (eyes, brows) are 0.
  rig-json:     {"format": "visemenet.rig_frames/1", "template", "fps", "names": [the rig's own
                control names], "frames": [[one value per name] per frame]}: frame i at i / fps
                seconds, from 0 to the end of the sound; --template picks the rig (a name or a
                template .json path, default jali).
Per-frame values are the dense 100 fps curves sampled linearly at each frame's time, except a 2D
chart (one shape per frame: keys.frames.hold_frames) and a lip closure's full contact between two
frames (on the nearer one: keys.reduce.frames_on_contacts), as the add-on keys them.
"""
from __future__ import annotations

import json
import math
from typing import Callable, Dict, List, NamedTuple, Optional, Tuple

import numpy as np

from . import rigmap, safe_io
from .keys import reduce as keyreduce
from .keys.frames import hold_frames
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
    """Moho switch data: "frame shape" at each change, frames 1-based at fps. Each frame shows
    the shape that covers most of it, and a shape shorter than a frame still gets one
    (keys.frames.hold_frames), so a 30 ms closure is not lost between two 24 fps frames."""
    t = rigmap.get("rhubarb")
    per = frame_values(anim, t, fps)                      # one shape per frame (hold_frames)
    shapes = np.where(per.max(axis=1) > 0, np.argmax(per, axis=1), t.targets.index(t.select["rest"]))
    out = ["MohoSwitch1"]
    for k in np.flatnonzero(np.r_[True, shapes[1:] != shapes[:-1]]) if len(shapes) else []:
        v = t.targets[shapes[k]]
        out.append(f"{k + 1} {PRESTON_BLAIR[v] if preston_blair else v}")
    return "\n".join(out) + "\n"


# Live Link Face's columns after Timecode and BlendShapeCount (the app's CSV header, as importers
# of its takes read it): 52 ARKit coefficients, then head and eye rotations
LIVE_LINK_FACE_COLUMNS = (
    "EyeBlinkLeft EyeLookDownLeft EyeLookInLeft EyeLookOutLeft EyeLookUpLeft EyeSquintLeft "
    "EyeWideLeft EyeBlinkRight EyeLookDownRight EyeLookInRight EyeLookOutRight EyeLookUpRight "
    "EyeSquintRight EyeWideRight JawForward JawRight JawLeft JawOpen MouthClose MouthFunnel "
    "MouthPucker MouthRight MouthLeft MouthSmileLeft MouthSmileRight MouthFrownLeft MouthFrownRight "
    "MouthDimpleLeft MouthDimpleRight MouthStretchLeft MouthStretchRight MouthRollLower "
    "MouthRollUpper MouthShrugLower MouthShrugUpper MouthPressLeft MouthPressRight "
    "MouthLowerDownLeft MouthLowerDownRight MouthUpperUpLeft MouthUpperUpRight BrowDownLeft "
    "BrowDownRight BrowInnerUp BrowOuterUpLeft BrowOuterUpRight CheekPuff CheekSquintLeft "
    "CheekSquintRight NoseSneerLeft NoseSneerRight TongueOut HeadYaw HeadPitch HeadRoll "
    "LeftEyeYaw LeftEyePitch LeftEyeRoll RightEyeYaw RightEyePitch RightEyeRoll").split()
RIG_FRAMES_FORMAT = "visemenet.rig_frames/1"


class ExportOptions(NamedTuple):
    """What `visemenet export` passes to a format's writer (each format reads what it needs)."""
    fps: float = 24.0                 # frames per second of a per-frame format (Moho, rig-json)
    preston_blair: bool = False       # Moho: Preston Blair shape names instead of Rhubarb letters
    template: Optional[str] = None    # rig-json: template name or .json path (None: the format's own)


class ExportFormat(NamedTuple):
    """One entry of FORMATS: the writer and the line `visemenet export --help` shows."""
    write: Callable[[Animation, ExportOptions], str]   # (animation, options) -> the file's text
    help: str
    default_fps: float                                  # the fps when --fps is not given


def _template(name_or_path: str) -> rigmap.Template:
    return rigmap.load(name_or_path) if rigmap.is_template_path(name_or_path) else rigmap.get(name_or_path)


def frame_values(anim: Animation, template: rigmap.Template, fps: float) -> np.ndarray:
    """(n_frames, len(template.targets)) the template's control values at frames i / fps s,
    i = 0 .. floor(duration * fps): the dense curves through the template, sampled linearly,
    except that a 2D chart shows one shape per frame (keys.frames.hold_frames) and a lip
    closure's full contact that falls between two frames is on the nearer one
    (keys.reduce.frames_on_contacts), as the add-on keys them."""
    vals = rigmap.apply_template(template, anim.dense, channels=anim.channels, fps=anim.fps)
    n = int(np.floor(float(anim.duration) * fps + 1e-9)) + 1
    ts = np.arange(n) / fps                        # seconds
    if len(vals) == 0:
        return np.zeros((n, len(template.targets)), np.float64)
    if template.constant:
        return hold_frames(vals, anim.fps, ts, 1.0 / fps)
    src = np.arange(len(vals)) / float(anim.fps)
    out = np.stack([np.interp(ts, src, vals[:, k]) for k in range(vals.shape[1])], axis=1)
    closing = set(rigmap.closure_targets(template))
    for k, name in enumerate(template.targets):
        if name in closing:
            out[:, k] = keyreduce.frames_on_contacts(vals[:, k], anim.fps, ts, out[:, k])
    return out


def _timecode(i: int, fps: float) -> str:
    whole = int(round(fps)) or 1
    sec, ff = divmod(i, whole)
    return f"{sec // 3600:02d}:{sec // 60 % 60:02d}:{sec % 60:02d}:{ff:02d}.000"


def to_live_link_csv(anim: Animation, fps: float = 60.0) -> str:
    """Live Link Face CSV (see the module docstring) from the arkit52 template."""
    t = rigmap.get("arkit52")
    vals = frame_values(anim, t, fps)
    col = {c.lower(): k for k, c in enumerate(LIVE_LINK_FACE_COLUMNS)}
    rows = np.zeros((len(vals), len(LIVE_LINK_FACE_COLUMNS)))
    for j, name in enumerate(t.targets):
        k = col.get(name.lower())
        if k is not None:                    # a template control that is no ARKit name is skipped
            rows[:, k] = vals[:, j]
    lines = ["Timecode,BlendShapeCount," + ",".join(LIVE_LINK_FACE_COLUMNS)]
    lines += [f"{_timecode(i, fps)},{len(LIVE_LINK_FACE_COLUMNS)}," + ",".join(f"{v:.5f}" for v in r)
              for i, r in enumerate(rows)]
    return "\n".join(lines) + "\n"


def to_rig_json(anim: Animation, fps: float = 24.0, template: Optional[str] = None) -> str:
    """Per-frame values of a rig's own controls (see the module docstring)."""
    t = _template(template or "jali")
    vals = frame_values(anim, t, fps)
    doc = {"format": RIG_FRAMES_FORMAT, "template": t.name, "fps": fps,
           "duration": round(float(anim.duration), 4), "names": list(t.targets),
           "frames": [[round(float(v), 4) for v in r] for r in vals]}
    return json.dumps(doc, ensure_ascii=False, separators=(",", ":")) + "\n"


# the export formats (`visemenet export --format`): the CLI's choices and help come from here
FORMATS: Dict[str, ExportFormat] = {
    "rhubarb-tsv": ExportFormat(lambda a, o: to_rhubarb_tsv(a), "Rhubarb mouth cues, TSV", 24.0),
    "rhubarb-json": ExportFormat(lambda a, o: to_rhubarb_json(a), "Rhubarb mouth cues, JSON", 24.0),
    "moho": ExportFormat(lambda a, o: to_moho(a, o.fps, o.preston_blair),
                         "Moho / OpenToonz switch data (.dat) at --fps", 24.0),
    "livelink-csv": ExportFormat(lambda a, o: to_live_link_csv(a, o.fps),
                                 "Live Link Face CSV (ARKit 52) for Unreal / MetaHuman, at --fps", 60.0),
    "rig-json": ExportFormat(lambda a, o: to_rig_json(a, o.fps, o.template),
                             "per-frame values of a rig template's own control names, at --fps", 24.0),
}


def export(anim: Animation, fmt: str, path: str, fps: Optional[float] = None,
           preston_blair: bool = False, template: Optional[str] = None) -> None:
    """Write `anim` as FORMATS[fmt] to path (fps None: the format's default)."""
    if fmt not in FORMATS:
        raise ValueError(f"unknown export format {fmt!r}; one of {', '.join(FORMATS)}")
    f = FORMATS[fmt]
    text = f.write(anim, ExportOptions(f.default_fps if fps is None else fps, preston_blair, template))
    safe_io.write_text(path, text)       # atomic: an earlier export survives a failed one


def _run(args) -> int:
    # options and the output first: a bad one fails before the animation is read
    if args.fps is not None and not (math.isfinite(args.fps) and 0 < args.fps <= MAX_FPS):
        raise ValueError(f"--fps must be a number in (0, {MAX_FPS:g}], got {args.fps}")
    if args.template is not None:
        _template(args.template)          # a bad template fails before the animation is read
    safe_io.check_output(args.output, [args.animation])
    anim = Animation.load(args.animation)
    export(anim, args.format, args.output, args.fps, args.preston_blair, args.template)
    print(f"wrote {args.output} ({args.format})")
    return 0


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "export", help="export an animation for other tools (" + ", ".join(FORMATS) + ")",
        description="Export ANIM.json (from `visemenet infer`) as: "
                    + "; ".join(f"{k}: {f.help}" for k, f in FORMATS.items()) + ".")
    p.add_argument("animation", metavar="ANIM.json")
    p.add_argument("--format", "-f", required=True, choices=tuple(FORMATS))
    p.add_argument("-o", "--output", required=True, metavar="OUT")
    p.add_argument("--fps", type=float, default=None,
                   help="frame rate of a per-frame format (default: " + ", ".join(
                       f"{k} {f.default_fps:g}" for k, f in FORMATS.items()
                       if k in ("moho", "livelink-csv", "rig-json")) + ")")
    p.add_argument("--template", default=None, metavar="NAME|PATH.json",
                   help="rig-json: the rig template (a name from rig_templates/ or a .json file; "
                        "default jali)")
    p.add_argument("--preston-blair", action="store_true",
                   help="Moho: Preston Blair shape names instead of Rhubarb letters")
    p.set_defaults(func=_run)
