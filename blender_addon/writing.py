"""Key writing (main thread): the sound strip for a file source, our Action (or an NLA track under
the animator's own action), the F-Curves and the controller's drivers."""
from __future__ import annotations

from typing import NamedTuple, Optional

import bpy

from . import compat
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
    warning: Optional[str]          # something the user should know, or None


def _our_action(name: str, owner: str):
    act = bpy.data.actions.get(name)
    if act is not None and act.get(MARK) == owner:
        compat.clear_fcurves(act)
        return act
    act = bpy.data.actions.new(name)
    act[MARK] = owner
    return act


def is_ours(action) -> bool:
    """An Action this add-on made (it refills those, never the animator's)."""
    return action is not None and action.get(MARK) is not None


def _add_strip(scene, job: Job):
    """The file source as a sound strip: (strip name or None, warning or None)."""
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


def write(scene, job: Job, res: Result) -> Summary:
    """Main thread: add the strip (file source), fill our Action, (re)build drivers."""
    obj = bpy.data.objects[job.obj_name]
    key = obj.data.shape_keys
    s = job.settings
    strip_name, warning = _add_strip(scene, job) if job.filepath else (job.strip_name, None)
    name = ACTION_PREFIX + job.sound_name
    nla = False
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
        else:
            # the animator's own action stays active; ours plays from an NLA track under it
            nla = True
            compat.ensure_slot_for(act, key)
        owner = key
    n_keys = 0
    for c in res.curves:
        fc = compat.fcurve_in(act, owner, c.data_path, c.group)
        compat.write_keys(fc, c.frames, c.values, c.interpolation)
        n_keys += len(c.frames)
    if nla:
        compat.nla_push(key, act, TRACK)
    act.use_fake_user = False
    scene.frame_set(scene.frame_current)      # re-evaluate drivers/values now
    return Summary(n_keys, len(res.curves), act.name, job.match.template.name, strip_name,
                   float(job.t1 - job.t0), warning)


def generate(scene, obj, settings: Settings, strip_name=None, filepath=None, file_frame=1,
             progress=None) -> Summary:
    """Synchronous whole job (batch, tests, the operator's execute)."""
    job = prepare(scene, obj, settings, strip_name, filepath, file_frame)
    res = compute(job, progress)
    return write(scene, job, res)
