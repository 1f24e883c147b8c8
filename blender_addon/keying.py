"""Lip-sync job: prepare (main thread: checks, audio) -> compute (any thread: numpy only) ->
write (main thread: keys, drivers). The operator, the batch CLI and the tests all use these.

Units: the engine's dense curves are 100 fps (sample k at k/100 s of the sound); keys are written
on whole scene frames, frame = play_frame + t * fps / fps_base (keyreduce.to_scene_frames).
"""
from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Tuple

import bpy
import numpy as np
from mathutils import Vector

from . import compat
from .core import animation, key_frames, keyreduce, module, rigmap, schema

ACTION_PREFIX = "LipSync_"
MARK = "visemenet_lipsync"          # custom property on our Actions and controllers
TRACK = "LipSync"                   # NLA track used when the Key already has the animator's action
CTRL_SUFFIX = "_LipSync"
STYLE_PROPS = ("strength", "ja_gain", "li_gain")
GROUPS = {"viseme": "Visemes", "coartic": "Co-articulation", "field": "JA/LI"}
SAMPLE_RATE = 16000
LAST: Dict = {}                      # summary of the last write (for the batch CLI)


class LipSyncError(Exception):
    """A user-facing problem; the message says what to do."""


@dataclass
class Settings:
    template: str = "AUTO"
    strength: float = 1.0
    ja_gain: float = 1.0
    li_gain: float = 1.0
    # the default Key Density: pose keys (onset, apex, release), and their max deviation
    tolerance: float = keyreduce.DENSITIES[keyreduce.DEFAULT_DENSITY].tolerance
    poses: bool = keyreduce.DENSITIES[keyreduce.DEFAULT_DENSITY].poses
    frame_offset: int = 0
    use_drivers: bool = False        # key a controller's custom properties, drive the shape keys
    animation_path: str = ""         # precomputed Animation JSON instead of the neural engine
    model: Optional[str] = None

    @classmethod
    def for_density(cls, density: str, **kw) -> "Settings":
        """Settings with the tolerance and key mode of a keyreduce.DENSITIES preset."""
        d = keyreduce.DENSITIES[density]
        return cls(tolerance=d.tolerance, poses=d.poses, **kw)


# --- templates and matching -------------------------------------------------------------------
_templates = None


TEMPLATE_PATH_ENV = "VISEMENET_RIG_TEMPLATES"   # extra template folders (os.pathsep-separated)


def templates() -> Dict[str, "rigmap.Template"]:
    """The bundled templates plus those in the folders of $VISEMENET_RIG_TEMPLATES (which may
    replace a bundled one of the same name)."""
    global _templates
    if _templates is None:
        t = rigmap.load_all()
        for d in filter(None, os.environ.get(TEMPLATE_PATH_ENV, "").split(os.pathsep)):
            if os.path.isdir(d):
                t.update(rigmap.load_all(d))
        _templates = t
    return _templates


def reload_templates():
    global _templates
    _templates = None
    return templates()


def rig_armature(obj):
    """The armature that deforms/parents the face (for bone targets), or None."""
    if obj is None:
        return None
    if obj.type == 'ARMATURE':
        return obj
    for md in getattr(obj, "modifiers", ()):
        if md.type == 'ARMATURE' and md.object is not None:
            return md.object
    p = obj.parent
    return p if p is not None and p.type == 'ARMATURE' else None


def shape_key_names(obj) -> List[str]:
    if obj is None or obj.type != 'MESH' or obj.data.shape_keys is None:
        return []
    kb = obj.data.shape_keys.key_blocks
    return [k.name for k in kb[1:]]          # the first block is the basis


def resolve(obj, template: str = "AUTO"):
    """Template match on the shape-key names, plus the template's custom-property targets found on
    the object and bone targets found in its armature (Match.extra: target -> kind)."""
    names = shape_key_names(obj)
    if template in ("AUTO", "", None):
        m = rigmap.detect(names, templates())
    elif template not in templates():
        raise LipSyncError(f"Unknown rig template '{template}'; choose one of {', '.join(templates())}")
    else:
        m = rigmap.match(templates()[template], names)
    m.extra = {}
    m.extra_missing = []
    arm = rig_armature(obj)
    for c in m.template.controls:
        if c.kind == "custom_property":
            if obj is not None and c.target in obj.keys():
                m.name_map[c.target] = c.target
                m.extra[c.target] = c.kind
            else:
                m.extra_missing.append(c.target)
        elif c.kind == "bone":
            if arm is not None and c.bone in arm.pose.bones:
                m.name_map[c.target] = c.bone
                m.extra[c.target] = c.kind
            else:
                m.extra_missing.append(c.target)
    return m


def _category(ctrl) -> str:
    ch, _ = max(ctrl.inputs, key=lambda x: abs(x[1]))
    if ch in schema.COARTIC:
        return "coartic"
    if ch in schema.JALI_FIELD:
        return "field"
    return "viseme"


def describe(m) -> List[str]:
    """What will be keyed, for the panel: e.g. '20 of 20 visemes matched'."""
    t = m.template
    lines = []
    if t.name == "jali":
        for cat, names in (("visemes", schema.VISEMES), ("co-articulation", schema.COARTIC)):
            lines.append(f"{sum(1 for n in names if n in m.name_map)} of {len(names)} {cat} matched")
    else:
        lines.append(m.summary())
    n_other = len([c for c in t.controls if c.kind != "shape_key"])
    if n_other:
        lines.append(f"{len(getattr(m, 'extra', {}))} of {n_other} property/bone controls matched")
    missing = list(m.missing) + list(getattr(m, "extra_missing", []))
    if missing:
        more = f" (+{len(missing) - 6} more)" if len(missing) > 6 else ""
        lines.append("Missing: " + ", ".join(missing[:6]) + more)
    return lines


# --- sound --------------------------------------------------------------------------------------
def find_strip(scene, name):
    for s in compat.strips(scene):
        if s.name == name:
            return s
    return None


def sound_strips(scene):
    return [s for s in compat.strips(scene) if s.type == 'SOUND']


def _strip_file(strip) -> str:
    snd = strip.sound
    if snd is None:
        raise LipSyncError(f"Sound strip '{strip.name}' has no sound; pick another strip")
    if snd.packed_file is not None:          # packed sound: decode a temporary copy
        fd, tmp = tempfile.mkstemp(suffix=os.path.splitext(snd.filepath)[1] or ".wav")
        with os.fdopen(fd, "wb") as f:
            f.write(snd.packed_file.data)
        return tmp
    return bpy.path.abspath(snd.filepath, library=snd.library)


def read_audio(path: str) -> Tuple[np.ndarray, int]:
    """Any sound Blender can play -> mono float32 at 16 kHz. aud first (Blender's own decoder);
    the bpy 4.2 wheel has no aud: soundfile (bundled wheel), then WAV through the stdlib."""
    shown = os.path.basename(path) or path
    if not path or not os.path.isfile(path):
        raise LipSyncError(f"Sound file not found: {path or '(empty)'}; pick an existing audio file")
    try:
        import aud
    except ImportError:
        aud = None
    try:
        if aud is not None:
            snd = aud.Sound(path)
            # probe first: .specs raises aud.error for an unreadable file, while .data() on a
            # resampled unreadable file aborts the whole process (uncaught C++ exception)
            specs = snd.specs
            if snd.length == 0:
                raise LipSyncError(f"Sound '{shown}' is empty: pick a dialogue recording")
            x = snd.rechannel(1).resample(SAMPLE_RATE, True).data()[:, 0]
            x = np.asarray(x, np.float32)
        else:
            x, rate = _read_without_aud(path)
            if rate != SAMPLE_RATE:
                x = _resample(x, rate, SAMPLE_RATE)
    except LipSyncError:
        raise
    except Exception as ex:
        raise LipSyncError(f"Cannot read sound '{shown}' ({str(ex).strip() or type(ex).__name__}): "
                           f"use a WAV, FLAC, OGG or MP3 file") from None
    if x.size < int(0.025 * SAMPLE_RATE) or not np.isfinite(x).all():
        raise LipSyncError(f"Sound '{shown}' is empty or too short (under 25 ms): pick a dialogue recording")
    return x, SAMPLE_RATE


def _read_without_aud(path):
    try:
        import soundfile as sf
        x, rate = sf.read(path, dtype="float32", always_2d=True)
        return x.mean(axis=1), rate
    except ImportError:
        import wave
        with wave.open(path, "rb") as w:
            n, ch, width, rate = w.getnframes(), w.getnchannels(), w.getsampwidth(), w.getframerate()
            raw = w.readframes(n)
        if width != 2:
            raise ValueError("only 16-bit WAV can be read without Blender's audio module")
        x = np.frombuffer(raw, "<i2").reshape(-1, ch).mean(axis=1) / 32768.0
        return x.astype(np.float32), rate


def _resample(x, rate_in, rate_out):
    # fallback only (no aud): box low-pass then linear interpolation
    if rate_in > rate_out:
        k = int(round(rate_in / rate_out))
        if k > 1:
            x = np.convolve(x, np.ones(k) / k, mode="same")
    t = np.arange(int(len(x) * rate_out / rate_in)) / rate_out
    return np.interp(t, np.arange(len(x)) / rate_in, x).astype(np.float32)


# --- job ----------------------------------------------------------------------------------------
@dataclass
class Job:
    scene_name: str
    obj_name: str
    match: object
    settings: Settings
    samples: np.ndarray
    rate: int
    sound_name: str
    strip_name: Optional[str]        # existing strip, or None: add `filepath` at `file_frame`
    filepath: Optional[str]
    file_frame: int
    frame_start: float               # scene frame where the sound's t=0 plays
    t0: float                        # played window of the sound, seconds (strip trims)
    t1: float
    fps: float
    fps_base: float


@dataclass
class Result:
    anim: object
    dense: np.ndarray                # the played window, 100 fps, (n, 31)
    key_start: float                 # scene frame of dense sample 0
    curves: List[Tuple[str, str, str, np.ndarray, np.ndarray, str]] = field(default_factory=list)
    # (id kind "KEY"/"CTRL", data path, group, frames, values, interpolation)
    values: Optional[np.ndarray] = None   # the template's final values on the window (T, n)


def prepare(scene, obj, settings: Settings, strip_name: Optional[str] = None,
            filepath: Optional[str] = None, file_frame: int = 1) -> Job:
    """Main thread: every check that can fail before anything is written, and the audio."""
    if obj is None:
        raise LipSyncError("No target: pick the face mesh in the Lip Sync panel (Target)")
    if obj.type != 'MESH':
        raise LipSyncError(f"Target '{obj.name}' is a {obj.type.lower()}, not a mesh: pick the face mesh")
    m = resolve(obj, settings.template)
    if (controller_of(obj) is not None or getattr(m, "extra", None)) and not m.template.constant:
        settings.use_drivers = True         # properties/bones, and rigs with our controller: drivers
    if m.matched == 0 and not getattr(m, "extra", None):
        raise LipSyncError(
            f"'{obj.name}' has no shape keys of the {m.template.label} template; missing: "
            f"{', '.join(m.missing[:12])}{' ...' if len(m.missing) > 12 else ''}. Add them (or run "
            f"Add Demo Face), or pick the rig template that matches its shape-key names")
    if settings.animation_path:
        # resolved here: compute() runs in a worker thread and must not touch bpy
        settings.animation_path = bpy.path.abspath(settings.animation_path)
        if not os.path.isfile(settings.animation_path):
            raise LipSyncError(f"Animation file not found: {settings.animation_path}")
    if settings.tolerance <= 0:
        raise LipSyncError("Key tolerance must be above 0")
    fps, base = float(scene.render.fps), float(scene.render.fps_base)
    if strip_name:
        strip = find_strip(scene, strip_name)
        if strip is None or strip.type != 'SOUND':
            raise LipSyncError(f"No sound strip named '{strip_name}' in scene '{scene.name}': pick one "
                               f"in the Sequencer or choose a sound file")
        path = _strip_file(strip)
        try:
            samples, rate = read_audio(path)
        finally:
            if strip.sound is not None and strip.sound.packed_file is not None:
                os.remove(path)             # the temporary copy of a packed sound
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
        samples, rate = read_audio(fp)
        frame_start, t0, t1 = float(file_frame), 0.0, len(samples) / rate
        name = os.path.basename(fp)
    else:
        raise LipSyncError("No sound: pick a sound strip, or choose a sound file to add as a strip")
    if t1 - t0 < 0.025:
        raise LipSyncError("The sound strip is trimmed to under 25 ms: extend it in the Sequencer")
    return Job(scene.name, obj.name, m, settings, samples, rate, os.path.splitext(name)[0],
               strip_name, fp, int(file_frame), frame_start, t0, t1, fps, base)


def run_engine(job: Job, progress=None, cancel=None):
    """The Animation for the job's audio (numpy only; safe off the main thread)."""
    s = job.settings
    if s.animation_path:
        try:
            return animation.Animation.load(s.animation_path)
        except animation.AnimationFormatError as ex:
            raise LipSyncError(f"Animation file unusable: {ex}") from None
    try:
        pipeline = module("pipeline")
        audio = module("audio")
        model_io = module("model_io")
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
    except audio.AudioError as ex:
        raise LipSyncError(f"Cannot use the sound: {ex}") from None


def window(anim, t0: float, t1: float) -> np.ndarray:
    """Dense curves of the played part [t0, t1] s, resampled at t0 + k/100 s."""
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
    """Engine -> template -> sparse keys per control. numpy only: runs in a worker thread."""
    s = job.settings
    anim = run_engine(job, (lambda f: progress(0.9 * f)) if progress else None, cancel)
    dense = window(anim, job.t0, job.t1)
    key_start = job.frame_start + job.t0 * job.fps / job.fps_base + s.frame_offset
    t = job.match.template
    interp = 'CONSTANT' if t.constant else 'BEZIER'
    res = Result(anim, dense, key_start)
    cols = [j for j, c in enumerate(t.controls) if c.target in job.match.name_map]
    if s.use_drivers and not t.constant:
        base = t.base(dense)
        series = [("CTRL", f'["{t.controls[j].target}"]', GROUPS[_category(t.controls[j])], base[:, j])
                  for j in cols]
        for f in schema.JALI_FIELD:
            series.append(("CTRL", f'["{f}"]', GROUPS["field"], dense[:, schema.CHANNEL_INDEX[f]]))
        ja, li = rigmap.style_field(t, dense)
        res.values = rigmap.finish(t, base, ja, li, s.strength, s.ja_gain, s.li_gain)
    else:
        vals = t.apply(dense, s.strength, s.ja_gain, s.li_gain)
        res.values = vals
        series = [("KEY", f'key_blocks["{job.match.name_map[t.controls[j].target]}"].value',
                   GROUPS[_category(t.controls[j])], vals[:, j]) for j in cols]
    if cancel and cancel():
        raise InterruptedError("cancelled")
    # all curves reduced together (one numpy pass per step for every control)
    all_keys = keyreduce.reduce_curves(np.stack([v for *_, v in series], 1) if series else
                                       np.zeros((len(dense), 0)), schema.DENSE_FPS, s.tolerance,
                                       scene_fps=job.fps, fps_base=job.fps_base,
                                       frame_start=key_start, constant=t.constant,
                                       poses=s.poses)
    if cancel and cancel():
        raise InterruptedError("cancelled")
    for (kind, path, group, v), keys in zip(series, all_keys):
        frames = key_frames.to_scene_frames(keys[:, 0], job.fps, job.fps_base, key_start)
        res.curves.append((kind, path, group, np.round(frames, 4), keys[:, 1], interp))
    if progress:
        progress(1.0)
    return res


# --- writing ------------------------------------------------------------------------------------
def _our_action(name: str, owner: str):
    act = bpy.data.actions.get(name)
    if act is not None and act.get(MARK) == owner:
        compat.clear_fcurves(act)
        return act
    act = bpy.data.actions.new(name)
    act[MARK] = owner
    return act


def is_ours(action) -> bool:
    return action is not None and action.get(MARK) is not None


def controller_of(obj):
    c = bpy.data.objects.get(obj.name + CTRL_SUFFIX)
    return c if c is not None and c.get(MARK) == obj.name else None


def ensure_controller(scene, obj, template, settings: Optional[Settings] = None):
    """An Empty next to the face with one custom property per template control (the keyed base
    values), JA/LI, and the style gains (strength, ja_gain, li_gain: edit them to restyle)."""
    ctrl = controller_of(obj)
    if ctrl is None:
        ctrl = bpy.data.objects.new(obj.name + CTRL_SUFFIX, None)
        ctrl[MARK] = obj.name
        ctrl.empty_display_type = 'CIRCLE'
        ctrl.empty_display_size = 0.05
        ctrl.location = obj.matrix_world.translation + obj.matrix_world.to_3x3() @ Vector((0, -0.3, 0))
        (obj.users_collection[0] if obj.users_collection else scene.collection).objects.link(ctrl)
    for c in template.controls:
        if c.target not in ctrl:
            ctrl[c.target] = 0.0
            ctrl.id_properties_ui(c.target).update(min=c.clamp[0], max=c.clamp[1], soft_min=c.clamp[0],
                                                   soft_max=c.clamp[1], description="Lip-sync control")
    for f in schema.JALI_FIELD:
        if f not in ctrl:
            ctrl[f] = template.style_neutral
            ctrl.id_properties_ui(f).update(min=0.0, max=1.0, description=f"JALI {'jaw' if f == 'JA' else 'lip'} field")
    s = settings or Settings()
    for p, v in zip(STYLE_PROPS, (s.strength, s.ja_gain, s.li_gain)):
        ctrl[p] = float(v)
        ctrl.id_properties_ui(p).update(min=0.0, max=4.0, soft_max=2.0,
                                        description="Lip-sync style gain (drives the shape keys)")
    return ctrl


def _driven_by(fc, ctrl) -> bool:
    return any(t.id == ctrl for v in fc.driver.variables for t in v.targets)


def remove_drivers(obj):
    """Our drivers (those reading our controller) on the face's shape keys, the face and its armature."""
    ctrl = controller_of(obj)
    if ctrl is None:
        return 0
    n = 0
    for idd in (obj.data.shape_keys, obj, rig_armature(obj)):
        if idd is None or idd.animation_data is None:
            continue
        for fc in list(idd.animation_data.drivers):
            if _driven_by(fc, ctrl):
                idd.animation_data.drivers.remove(fc)
                n += 1
    return n


def ensure_drivers(obj, ctrl, m):
    """Shape key value = clamp(base * strength [* gain * field / neutral]) as simple expressions."""
    t = m.template
    key = obj.data.shape_keys
    arm = rig_armature(obj)
    for c in t.controls:
        if c.target not in m.name_map:
            continue
        if c.kind == "shape_key":
            kb = key.key_blocks[m.name_map[c.target]]
            kb.driver_remove("value")
            fc = kb.driver_add("value")
        elif c.kind == "custom_property":
            path = f'["{c.target}"]'
            obj.driver_remove(path)
            fc = obj.driver_add(path)
        else:                                   # bone transform channel
            pb = arm.pose.bones[c.bone]
            pb.driver_remove(c.prop, c.index)
            fc = pb.driver_add(c.prop, c.index)
        d = fc.driver
        d.type = 'SCRIPTED'
        for vname, prop in (("c", c.target), ("s", "strength")) + (
                (("g", "ja_gain"), ("f", "JA")) if c.style == "jaw" else
                (("g", "li_gain"), ("f", "LI")) if c.style == "lip" else ()):
            v = d.variables.new()
            v.name = vname
            v.type = 'SINGLE_PROP'
            v.targets[0].id_type = 'OBJECT'
            v.targets[0].id = ctrl
            v.targets[0].data_path = f'["{prop}"]'
        prod = "c * s" + (f" * g * f / {t.style_neutral!r}" if c.style else "")
        lo, hi = c.clamp
        d.expression = f"min({hi!r}, max({lo!r}, {prod}))"
        if c.kind == "bone" and c.scale != 1.0:
            d.expression += f" * {c.scale!r}"      # control value -> radians / metres
    return key


def write(scene, job: Job, res: Result) -> Dict:
    """Main thread: add the strip (file source), fill our Action, (re)build drivers."""
    obj = bpy.data.objects[job.obj_name]
    key = obj.data.shape_keys
    s = job.settings
    warning = None
    nla = False
    if job.filepath:
        top = compat.strips_top(scene)
        chan = 1 + max((st.channel for st in compat.strips(scene)), default=0)
        try:
            strip = top.new_sound(name=job.sound_name, filepath=job.filepath, channel=min(chan, 128),
                                  frame_start=job.file_frame)
            job.strip_name = strip.name
        except RuntimeError as ex:
            if "audaspace" not in str(ex).lower():
                raise LipSyncError(f"Cannot add a sound strip for '{job.sound_name}': {ex}") from None
            # the bpy 4.2 module has no audio: key anyway, the keys still start at file_frame
            warning = "This Blender has no audio support: keys written, but no sound strip added"
            job.strip_name = None
    name = ACTION_PREFIX + job.sound_name
    if s.use_drivers and not job.match.template.constant:
        ctrl = ensure_controller(scene, obj, job.match.template, s)
        act = _our_action(name, ctrl.name)
        if ctrl.animation_data is None or ctrl.animation_data.action is not act:
            compat.assign_action(ctrl, act)
        owner = ctrl
        ensure_drivers(obj, ctrl, job.match)
    else:
        remove_drivers(obj)                   # a previous driver run would override the keys
        act = _our_action(name, key.name)
        cur = key.animation_data.action if key.animation_data else None
        if cur is None or is_ours(cur) or cur is act:
            if cur is not act:
                compat.assign_action(key, act)
            nla = False
        else:
            # the animator's own action stays active; ours plays from an NLA track under it
            nla = True
            _ensure_slot_for(act, key)
        owner = key
    n_keys = 0
    for kind, path, group, frames, values, interp in res.curves:
        fc = _fcurve_in(act, owner, path, group)
        compat.write_keys(fc, frames, values, interp)
        n_keys += len(frames)
    if owner is key and nla:
        compat.nla_push(key, act, TRACK)
    act.use_fake_user = False
    scene.frame_set(scene.frame_current)      # re-evaluate drivers/values now
    global LAST
    LAST = {"keys": n_keys, "curves": len(res.curves), "action": act.name,
            "template": job.match.template.name, "strip": job.strip_name,
            "seconds": float(job.t1 - job.t0), "warning": warning}
    return LAST


def _ensure_slot_for(act, id_data):
    if hasattr(act, "slots"):
        if not any(sl.target_id_type in ("UNSPECIFIED", id_data.id_type) for sl in act.slots):
            act.slots.new(id_type=id_data.id_type, name=id_data.name)


def _fcurve_in(act, owner, path, group):
    """F-Curve in `act` for `owner`, also when act is not owner's active action (NLA case)."""
    ad = owner.animation_data
    if ad is not None and ad.action is act:
        return compat.fcurve_new(owner, path, 0, group)
    if hasattr(act, "slots") and compat._layered(act):
        slot = next(sl for sl in act.slots if sl.target_id_type in ("UNSPECIFIED", owner.id_type))
        cb = compat._channelbag(act, slot, create=True)
        fc = cb.fcurves.find(path, index=0) or cb.fcurves.new(path, index=0)
        if group:
            fc.group = cb.groups.get(group) or cb.groups.new(group)
        return fc
    fc = act.fcurves.find(path, index=0)
    return fc or act.fcurves.new(path, index=0, action_group=group or "")


def generate(scene, obj, settings: Settings, strip_name=None, filepath=None, file_frame=1,
             progress=None) -> Dict:
    """Synchronous whole job (batch, tests, the operator's execute)."""
    job = prepare(scene, obj, settings, strip_name, filepath, file_frame)
    res = compute(job, progress)
    return write(scene, job, res)
