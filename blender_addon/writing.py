"""Key writing (main thread): the sound strip for a file source, our Action (or an NLA track under
the animator's own action), the F-Curves and the controller's drivers, the scene's frame range.
An Action of ours that the animator edited is never refilled: it is kept (fake user) and the new
keys go to a new take (edits.py tells)."""
from __future__ import annotations

import math
import os
from typing import NamedTuple, Optional, Tuple

import bpy

from . import compat, edits
from .drivers import MARK, ensure_controller, ensure_drivers, remove_drivers
from .job import Job, Result, compute, prepare
from .settings import LipSyncError, Settings

ACTION_PREFIX = "LipSync_"
TRACK = "LipSync"                   # NLA track used when the Key already has the animator's action


class Summary(NamedTuple):
    """What write() did, for the operator's report and the batch CLI."""
    keys: int                       # keys written over all curves
    curves: int                     # F-Curves written
    action: str                     # our Action's name
    template: str                   # the rig template's name
    strip: Optional[str]            # the sound strip the keys follow (None: no audio support)
    seconds: float                  # length of the played part of the sound
    warnings: Tuple[str, ...]       # what the user should know (no audio, edits kept, range)
    kept: Optional[str]             # the animator's edited Action kept beside ours, or None
    frame_range: Tuple[int, int]    # the scene's frame range after writing
    last_frame: float               # the last key's frame


def _is_take_of(action, name: str, owner: str) -> bool:
    """`action` is ours for `owner`, named `name` or a take of it (`name`.001 ...)."""
    if action is None or action.get(MARK) != owner:
        return False
    return action.name == name or (action.name.startswith(name + ".") and action.name[len(name) + 1:].isdigit())


def _current_take(id_data, name: str, owner: str):
    """Our Action that id_data plays now (active, or on our NLA track), else the one named `name`."""
    ad = id_data.animation_data
    cands = [ad.action] if ad is not None else []
    track = ad.nla_tracks.get(TRACK) if ad is not None else None
    cands += [st.action for st in track.strips] if track is not None else []
    cands.append(bpy.data.actions.get(name))
    return next((a for a in cands if _is_take_of(a, name, owner)), None)


def _our_action(id_data, name: str, owner: str):
    """(our Action to fill, the edited Action kept or None, what was edited). Ours is refilled
    only when nobody changed its keys since we wrote them; an edited one gets a fake user (so it
    survives saving without a user) and a new take of the same base name is made."""
    act = _current_take(id_data, name, owner)
    if act is not None:
        changed = edits.edited(act)
        if not changed:
            compat.clear_fcurves(act)
            return act, None, []
        act.use_fake_user = True
        new = bpy.data.actions.new(name)           # Blender names it <name>.001, .002 ...
        new[MARK] = owner
        return new, act, changed
    act = bpy.data.actions.new(name)
    act[MARK] = owner
    return act, None, []


def is_ours(action) -> bool:
    """An Action this add-on made (it refills those, never the animator's)."""
    return action is not None and action.get(MARK) is not None


def _add_strip(scene, job: Job):
    """The file source as a sound strip: (strip name or None, warning or None). A sound strip of
    the same file at the same frame is reused (a second run must not play the voice twice)."""
    want = os.path.normcase(os.path.abspath(job.filepath))
    for st in compat.strips(scene):
        snd = getattr(st, "sound", None) if st.type == 'SOUND' else None
        if snd is not None and int(st.frame_start) == job.file_frame and \
                os.path.normcase(os.path.abspath(bpy.path.abspath(snd.filepath, library=snd.library))) == want:
            return st.name, None
    top = compat.strips_top(scene)
    chan = 1 + max((st.channel for st in compat.strips(scene)), default=0)
    try:
        strip = top.new_sound(name=job.sound_name, filepath=job.filepath, channel=min(chan, 128),
                              frame_start=job.file_frame)
        return strip.name, None
    except RuntimeError as ex:
        if "audaspace" not in str(ex).lower():
            raise LipSyncError(f"Cannot add a sound strip for '{job.sound_name}': {ex}") from None
        # the bpy 4.2 module has no audio: key anyway, the keys still start at file_frame
        return None, "This Blender has no audio support: keys written, but no sound strip added"


def _fit_range(scene, last: float, extend: bool):
    """Extend the scene's end to the last key (or say it runs past): (range, warning or None)."""
    end = int(math.ceil(last - 1e-6))
    if end <= scene.frame_end:
        return None
    if extend:
        old, scene.frame_end = scene.frame_end, end
        return f"Scene end moved from frame {old} to {end} to cover the lip-sync"
    return (f"The keys run to frame {end}, past the scene's end ({scene.frame_end}): extend the "
            f"frame range to see all of it")


def write(scene, job: Job, res: Result) -> Summary:
    """Main thread: add the strip (file source), fill our Action (or a new take when the animator
    edited ours), (re)build drivers, fit the frame range."""
    obj = bpy.data.objects[job.obj_name]
    key = obj.data.shape_keys
    s = job.settings
    strip_name, warning = _add_strip(scene, job) if job.filepath else (job.strip_name, None)
    warnings = [warning] if warning else []
    name = ACTION_PREFIX + job.sound_name
    nla = False
    if s.use_drivers and not job.match.template.constant:
        ctrl = ensure_controller(scene, obj, job.match.template, s)
        act, kept, changed = _our_action(ctrl, name, ctrl.name)
        if ctrl.animation_data is None or ctrl.animation_data.action is not act:
            compat.assign_action(ctrl, act)
        owner = ctrl
        warnings += ensure_drivers(obj, ctrl, job.match)
    else:
        remove_drivers(obj)                   # a previous driver run would override the keys
        act, kept, changed = _our_action(key, name, key.name)
        cur = key.animation_data.action if key.animation_data else None
        if cur is None or is_ours(cur) or cur is act:
            if cur is not act:
                compat.assign_action(key, act)
        else:
            # the animator's own action stays active; ours plays from an NLA track under it
            nla = True
            compat.ensure_slot_for(act, key)
        owner = key
    n_keys, last = 0, float(scene.frame_start)
    for c in res.curves:
        fc = compat.fcurve_in(act, owner, c.data_path, c.group)
        compat.write_keys(fc, c.frames, c.values, c.interpolation)
        n_keys += len(c.frames)
        if len(c.frames):
            last = max(last, float(c.frames[-1]))
    if nla:
        compat.nla_push(key, act, TRACK)
    act.use_fake_user = False
    edits.stamp(act)                          # what we wrote, to tell the animator's edits later
    if kept is not None:
        warnings.append(f"Your edits in '{kept.name}' ({edits.short_names(changed)}) are kept; "
                        f"the new keys are in '{act.name}'")
    note = _fit_range(scene, last, s.extend_range)
    if note:
        warnings.append(note)
    scene.frame_set(scene.frame_current)      # re-evaluate drivers/values now
    return Summary(n_keys, len(res.curves), act.name, job.match.template.name, strip_name,
                   float(job.t1 - job.t0), tuple(warnings), kept.name if kept is not None else None,
                   (int(scene.frame_start), int(scene.frame_end)), last)


def generate(scene, obj, settings: Settings, strip_name=None, filepath=None, file_frame=1,
             progress=None) -> Summary:
    """Synchronous whole job (batch, tests, the operator's execute)."""
    job = prepare(scene, obj, settings, strip_name, filepath, file_frame)
    res = compute(job, progress)
    return write(scene, job, res)
