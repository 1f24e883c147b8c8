"""Blender version shims (4.2 LTS .. 5.0): actions with/without slots and channelbags, sequencer
strip collections, enum values for foreach_set, bulk key writing."""
from __future__ import annotations

import bpy
import numpy as np

V = bpy.app.version


# --- actions / F-Curves -----------------------------------------------------------------------
def assign_action(id_data, action):
    """Make `action` the active action of id_data (creating/choosing a slot on 4.4+)."""
    ad = id_data.animation_data or id_data.animation_data_create()
    ad.action = action
    if hasattr(ad, "action_slot") and ad.action_slot is None:
        slot = next((s for s in action.slots if s.target_id_type in ("UNSPECIFIED", id_data.id_type)), None)
        ad.action_slot = slot or action.slots.new(id_type=id_data.id_type, name=id_data.name)
    return action


def channelbag(action, slot, create=False):
    """The channelbag of `slot` in a layered action (None without one, unless create)."""
    if slot is None:
        return None
    for layer in action.layers:
        for strip in layer.strips:
            cb = strip.channelbag(slot)
            if cb is not None:
                return cb
    if not create:
        return None
    try:
        from bpy_extras import anim_utils
        if hasattr(anim_utils, "action_ensure_channelbag_for_slot"):
            return anim_utils.action_ensure_channelbag_for_slot(action, slot)
    except ImportError:
        pass
    layer = action.layers[0] if action.layers else action.layers.new("Layer")
    strip = layer.strips[0] if layer.strips else layer.strips.new(type='KEYFRAME')
    return strip.channelbag(slot, ensure=True)


def is_layered(action):
    """Whether the action keeps its F-Curves in layers/channelbags (4.4+ slotted actions)."""
    return V >= (5, 0) or (hasattr(action, "is_action_layered") and action.is_action_layered) or \
        (hasattr(action, "slots") and V >= (4, 4))


def action_fcurves(action, id_data=None):
    """All F-Curves of an action (of id_data's slot on 4.4+)."""
    if action is None:
        return []
    if hasattr(action, "slots") and is_layered(action):
        slots = [id_data.animation_data.action_slot] if id_data is not None and id_data.animation_data \
            and id_data.animation_data.action == action else list(action.slots)
        out = []
        for s in slots:
            cb = channelbag(action, s)
            if cb is not None:
                out.extend(cb.fcurves)
        return out
    return list(action.fcurves)


def fcurve_new(id_data, path, index=0, group=None):
    """Create an F-Curve in id_data's active action (which must be assigned), in `group`."""
    act = id_data.animation_data.action
    if hasattr(act, "slots") and is_layered(act):
        cb = channelbag(act, id_data.animation_data.action_slot, create=True)
        fc = cb.fcurves.find(path, index=index)
        if fc is None:
            fc = cb.fcurves.new(path, index=index)
        if group:
            g = cb.groups.get(group) or cb.groups.new(group)
            fc.group = g
        return fc
    fc = act.fcurves.find(path, index=index)
    return fc or act.fcurves.new(path, index=index, action_group=group or "")


def fcurve_in(action, id_data, path, group=None):
    """The F-Curve `path` (index 0) of id_data in `action`, created in `group` if missing; also when
    `action` is not id_data's active action (it plays from an NLA strip)."""
    ad = id_data.animation_data
    if ad is not None and ad.action is action:
        return fcurve_new(id_data, path, 0, group)
    if hasattr(action, "slots") and is_layered(action):
        slot = next(sl for sl in action.slots if sl.target_id_type in ("UNSPECIFIED", id_data.id_type))
        cb = channelbag(action, slot, create=True)
        fc = cb.fcurves.find(path, index=0) or cb.fcurves.new(path, index=0)
        if group:
            fc.group = cb.groups.get(group) or cb.groups.new(group)
        return fc
    fc = action.fcurves.find(path, index=0)
    return fc or action.fcurves.new(path, index=0, action_group=group or "")


def ensure_slot_for(action, id_data):
    """A slot for id_data's type in `action` (4.4+; before that actions have no slots)."""
    if hasattr(action, "slots"):
        if not any(sl.target_id_type in ("UNSPECIFIED", id_data.id_type) for sl in action.slots):
            action.slots.new(id_type=id_data.id_type, name=id_data.name)


def clear_fcurves(action, id_data=None):
    """Remove every F-Curve (and empty group) of our own action, to refill it."""
    if hasattr(action, "slots") and is_layered(action):
        for s in action.slots:
            cb = channelbag(action, s)
            if cb is not None:
                for fc in list(cb.fcurves):
                    cb.fcurves.remove(fc)
                for g in list(cb.groups):
                    cb.groups.remove(g)
        return
    for fc in list(action.fcurves):
        action.fcurves.remove(fc)
    for g in list(action.groups):
        action.groups.remove(g)


def nla_push(id_data, action, track_name):
    """Our action as a strip on its own NLA track, leaving the animator's active action alone."""
    ad = id_data.animation_data or id_data.animation_data_create()
    track = ad.nla_tracks.get(track_name)
    if track is None:
        track = ad.nla_tracks.new()
        track.name = track_name
    for s in list(track.strips):
        track.strips.remove(s)
    start = int(np.floor(action.frame_range[0]))
    strip = track.strips.new(action.name, start, action)
    if hasattr(strip, "action_slot") and strip.action_slot is None and len(action.slots):
        strip.action_slot = action.slots[0]
    strip.blend_type = 'REPLACE'
    return strip


# --- keys ---------------------------------------------------------------------------------------
_E = None


def enum_value(prop, item):
    global _E
    if _E is None:
        _E = bpy.types.Keyframe.bl_rna.properties
    return _E[prop].enum_items[item].value


def write_keys(fc, frames, values, interpolation='BEZIER'):
    """Replace all keys of fc by (frames, values) in one go: keyframe_points.add + foreach_set +
    update() (per-key keyframe_insert is quadratic). BEZIER keys get AUTO_CLAMPED handles."""
    n = len(frames)
    kp = fc.keyframe_points
    kp.clear()
    if n == 0:
        return
    kp.add(n)
    co = np.empty(2 * n, np.float32)
    co[0::2] = frames
    co[1::2] = values
    kp.foreach_set("co", co)
    kp.foreach_set("interpolation", np.full(n, enum_value("interpolation", interpolation), np.int32))
    ht = "AUTO_CLAMPED" if interpolation == 'BEZIER' else "VECTOR"
    for h in ("handle_left_type", "handle_right_type"):
        kp.foreach_set(h, np.full(n, enum_value(h, ht), np.int32))
    fc.auto_smoothing = 'NONE'      # the reducer models Blender's default (no continuous smoothing)
    fc.extrapolation = 'CONSTANT'
    fc.update()                     # sorts and computes the handles


# --- sequencer ----------------------------------------------------------------------------------
def strips(scene):
    se = scene.sequence_editor
    if se is None:
        return []
    return se.strips_all if hasattr(se, "strips_all") else se.sequences_all


def strips_top(scene):
    se = scene.sequence_editor or scene.sequence_editor_create()
    return se.strips if hasattr(se, "strips") else se.sequences


def strips_all_attr(se):
    return "strips_all" if hasattr(se, "strips_all") else "sequences_all"


def has_progress_widget():
    return hasattr(bpy.types.UILayout, "progress")
