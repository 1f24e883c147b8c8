"""The lip-sync job: prepare (main thread: checks, audio) -> compute (any thread: numpy only) ->
writing.write (main thread: keys, drivers). The operator, the batch CLI and the tests all use these.

Units: the engine's dense curves are 100 fps (sample k at k/100 s of the sound); keys are written
on whole scene frames, frame = play_frame + t * fps / fps_base (keys.frames.to_scene_frames).
"""
from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from typing import Callable, List, NamedTuple, Optional

import bpy
import numpy as np

from visemenet_core import audio as core_audio
from visemenet_core import model_io, rigmap, schema
from visemenet_core.inference import check_cancel
from visemenet_core.keys import frames as key_frames
from visemenet_core.keys import reduce as keyreduce
from visemenet_core.result import Animation, AnimationFormatError

from . import rigs, sound
from .drivers import controller_of, key_path, prop_path
from .rigs import RigMatch, category, resolve
from .settings import LipSyncError, Settings

GROUPS = {"viseme": "Visemes", "coartic": "Co-articulation", "field": "JA/LI"}


@dataclass
class Job:
    scene_name: str
    obj_name: str
    match: RigMatch
    settings: Settings               # as asked, with use_drivers and animation_path resolved
    samples: np.ndarray              # mono float32 at `rate`
    rate: int
    sound_name: str
    strip_name: Optional[str]        # existing strip, or None: add `filepath` at `file_frame`
    filepath: Optional[str]
    file_frame: int
    frame_start: float               # scene frame where the sound's t=0 plays
    t0: float                        # played part of the sound, seconds (strip trims)
    t1: float
    fps: float
    fps_base: float


class Curve(NamedTuple):
    """One F-Curve to write."""
    owner: str                       # "KEY" (the face's shape keys) or "CTRL" (the controller)
    data_path: str                   # e.g. 'key_blocks["Ah"].value' or '["Ah"]'
    group: str                       # F-Curve group name (GROUPS)
    frames: np.ndarray               # (n,) scene frames of the keys
    values: np.ndarray               # (n,) key values
    interpolation: str               # 'BEZIER' or 'CONSTANT' (2D mouth charts)


@dataclass
class Result:
    anim: Animation
    dense: np.ndarray                # the played part, 100 fps, (n, 31)
    key_start: float                 # scene frame of dense sample 0
    curves: List[Curve] = field(default_factory=list)
    values: Optional[np.ndarray] = None   # the template's final values on the played part (T, n)


def _check_editable(obj) -> None:
    """Keys on a linked face (or its linked mesh / shape keys under an object-only library
    override) are not saved with this file: refuse, saying how to make it editable."""
    key = obj.data.shape_keys
    for idd, what in ((obj, "object"), (obj.data, "mesh"), (key, "shape keys")):
        lib = getattr(idd, "library", None) if idd is not None else None
        if lib is not None:
            raise LipSyncError(
                f"'{obj.name}' ({what}) is linked from {lib.filepath}, so keys written here would "
                f"not be saved. Make it local (Object > Relation > Make Local > Selected Objects and "
                f"Data), or edit it in {lib.filepath}")


def prepare(scene, obj, settings: Settings, strip_name: Optional[str] = None,
            filepath: Optional[str] = None, file_frame: int = 1) -> Job:
    """Main thread: every check that can fail before anything is written, and the audio.
    `settings` is left as it is; the job carries a resolved copy."""
    if obj is None:
        raise LipSyncError("No target: pick the face mesh in the Lip Sync panel (Target)")
    if obj.type != 'MESH':
        raise LipSyncError(f"Target '{obj.name}' is a {obj.type.lower()}, not a mesh: pick the face mesh")
    _check_editable(obj)
    if settings.mapping is not None:
        # the panel's table: the rig's shape key per control, with weights and enables
        m = rigs.mapped_match(obj, rigs.template_of(settings.mapping_template, settings.template_file),
                                 settings.mapping)
    else:
        m = resolve(obj, settings.template, settings.template_file)
    if (controller_of(obj) is not None or m.extra) and not m.template.constant:
        # properties/bones, and rigs with our controller: drivers
        settings = dataclasses.replace(settings, use_drivers=True)
    # a table keys what its rows name (even one optional shape); a plain match needs a required one
    if not m.extra and (not m.match.name_map or (settings.mapping is None and m.matched == 0)):
        if obj.data.shape_keys is None or len(obj.data.shape_keys.key_blocks) < 2:
            raise LipSyncError(f"'{obj.name}' has no shape keys: add the mouth shapes to it (or run "
                               f"Add Demo Face for a rigged demo face)")
        missing = m.missing or [c.target for c in m.template.controls if c.kind == "shape_key"]
        raise LipSyncError(
            f"'{obj.name}' has no shape keys of the {m.template.label} template; missing: "
            f"{', '.join(missing[:12])}{f' (+{len(missing) - 12} more)' if len(missing) > 12 else ''}. "
            f"Pick its shape keys in the Mapping table of the Lip Sync panel, or choose the rig "
            f"template that matches its names")
    if settings.animation_path:
        # resolved here: compute() runs in a worker thread and must not touch bpy
        settings = dataclasses.replace(settings, animation_path=bpy.path.abspath(settings.animation_path))
        if not os.path.isfile(settings.animation_path):
            raise LipSyncError(f"Animation file not found: {settings.animation_path}")
    if settings.tolerance <= 0:
        raise LipSyncError("Key tolerance must be above 0")
    fps, base = float(scene.render.fps), float(scene.render.fps_base)
    if strip_name:
        strip = sound.find_strip(scene, strip_name)
        if strip is None or strip.type != 'SOUND':
            raise LipSyncError(f"No sound strip named '{strip_name}' in scene '{scene.name}': pick one "
                               f"in the Sequencer or choose a sound file")
        path = sound.strip_file(strip)
        try:
            samples, rate = sound.read_audio(path, settings.channel)
        finally:
            if sound.is_temporary(strip):
                os.remove(path)
        dur = len(samples) / rate
        rate_f = fps / base
        frame_start = float(strip.frame_start)
        t0 = max(0.0, (strip.frame_final_start - frame_start) / rate_f)
        # up to the strip's end (or the sound's, if sooner): the rest pose lands where it stops
        t1 = min(dur, (strip.frame_final_end - frame_start) / rate_f)
        name = strip.sound.name if strip.sound else strip.name
        fp = None
    elif filepath:
        fp = bpy.path.abspath(filepath)
        samples, rate = sound.read_audio(fp, settings.channel)
        frame_start, t0, t1 = float(file_frame), 0.0, len(samples) / rate
        name = os.path.basename(fp)
    else:
        raise LipSyncError("No sound: pick a sound strip, or choose a sound file to add as a strip")
    if t1 - t0 < core_audio.WINDOW_SECONDS:
        raise LipSyncError(f"The sound strip is trimmed to under {core_audio.WINDOW_SECONDS * 1000:g} ms: "
                           f"extend it in the Sequencer")
    return Job(scene.name, obj.name, m, settings, samples, rate, os.path.splitext(name)[0],
               strip_name, fp, int(file_frame), frame_start, t0, t1, fps, base)


def run_engine(job: Job, progress=None, cancel=None) -> Animation:
    """The Animation for the job's audio (numpy only; safe off the main thread)."""
    s = job.settings
    if s.animation_path:
        try:
            return Animation.load(s.animation_path)
        except AnimationFormatError as ex:
            raise LipSyncError(f"Animation file unusable: {ex}") from None
    try:
        from visemenet_core import pipeline
    except ImportError as ex:
        raise LipSyncError(f"The VisemeNet engine is missing from the add-on ({ex}): reinstall the "
                           f"extension") from None
    try:
        # keys=False: the add-on reduces keys itself, on the scene's own frames
        return pipeline.animate(job.samples, job.rate, model=s.model, keys=False,
                                progress=progress, cancel=cancel)
    except model_io.ModelError as ex:
        raise LipSyncError(f"The lip-sync model is missing or corrupt ({ex}). Reinstall the "
                           f"VisemeNet extension to restore it") from None
    except core_audio.AudioError as ex:
        raise LipSyncError(f"Cannot use the sound: {ex}") from None


def played_part(anim: Animation, t0: float, t1: float) -> np.ndarray:
    """Dense curves of the part of the sound the strip plays, [t0, t1] s, resampled at
    t0 + k/100 s: (n, channels) with n reaching t1."""
    d = np.asarray(anim.dense, np.float64)
    src_t = np.arange(len(d)) / float(anim.fps)
    n = int(np.ceil((t1 - t0) * schema.DENSE_FPS - 1e-6)) + 1      # reaches t1 (last frame)
    t = t0 + np.arange(n) / schema.DENSE_FPS
    idx = np.clip(np.searchsorted(src_t, t) - 1, 0, max(len(d) - 2, 0))
    if len(d) < 2:
        return np.repeat(d[:1], n, axis=0)
    w = np.clip((t - src_t[idx]) * anim.fps, 0, 1)[:, None]
    return d[idx] * (1 - w) + d[idx + 1] * w


def compute(job: Job, progress: Optional[Callable[[float], None]] = None,
            cancel: Optional[Callable[[], bool]] = None) -> Result:
    """Engine -> template -> sparse keys per control. numpy only: runs in a worker thread.
    InterruptedError once cancel() returns True."""
    s = job.settings
    anim = run_engine(job, (lambda f: progress(0.9 * f)) if progress else None, cancel)
    dense = played_part(anim, job.t0, job.t1)
    key_start = job.frame_start + job.t0 * job.fps / job.fps_base + s.frame_offset
    t = job.match.template
    interp = 'CONSTANT' if t.constant else 'BEZIER'
    res = Result(anim, dense, key_start)
    cols = [j for j, c in enumerate(t.controls) if c.target in job.match.name_map]
    if s.use_drivers and not t.constant:
        base = t.base(dense)
        series = [("CTRL", prop_path(t.controls[j].target), GROUPS[category(t.controls[j])], base[:, j])
                  for j in cols]
        for f in schema.JALI_FIELD:
            series.append(("CTRL", prop_path(f), GROUPS["field"], dense[:, schema.CHANNEL_INDEX[f]]))
        ja, li = rigmap.style_field(t, dense)
        res.values = rigmap.finish(t, base, ja, li, s.strength, s.ja_gain, s.li_gain)
    else:
        vals = t.apply(dense, s.strength, s.ja_gain, s.li_gain)
        res.values = vals
        series = [("KEY", key_path(job.match.name_map[t.controls[j].target]),
                   GROUPS[category(t.controls[j])], vals[:, j]) for j in cols]
    check_cancel(cancel)
    # all curves reduced together (one numpy pass per step for every control)
    # every lip closure's contact reaches a scene frame (keys.reduce.frames_on_contacts); the
    # series are the controls of cols, then (drivers) the JALI fields
    closing = set(rigmap.closure_targets(t))
    contacts = [t.controls[j].target in closing for j in cols]
    contacts += [False] * (len(series) - len(contacts))
    all_keys = keyreduce.reduce_curves(np.stack([v for *_, v in series], 1) if series else
                                       np.zeros((len(dense), 0)), schema.DENSE_FPS, s.tolerance,
                                       scene_fps=job.fps, fps_base=job.fps_base,
                                       frame_start=key_start, constant=t.constant,
                                       poses=s.poses,
                                       contacts=contacts)
    check_cancel(cancel)
    for (owner, path, group, _), keys in zip(series, all_keys):
        frames = key_frames.to_scene_frames(keys[:, 0], job.fps, job.fps_base, key_start)
        res.curves.append(Curve(owner, path, group, np.round(frames, 4), keys[:, 1], interp))
    if progress:
        progress(1.0)
    return res
