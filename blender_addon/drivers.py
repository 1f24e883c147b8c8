"""The controller and its drivers: an Empty beside the face holds one custom property per
template control (the keyed base values), JA/LI and the style gains; drivers on the shape keys,
properties and bones compute clamp(base * strength [* gain * field / neutral]) from it."""
from __future__ import annotations

from typing import Optional

import bpy
from mathutils import Vector

from visemenet_core import schema

from .rigs import RigMatch, rig_armature
from .settings import Settings

MARK = "visemenet_lipsync"          # custom property on our Actions and controllers
CTRL_SUFFIX = "_LipSync"
STYLE_PROPS = ("strength", "ja_gain", "li_gain")


def controller_of(obj):
    """The face's controller Empty (made by ensure_controller), or None."""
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


def prop_path(name: str) -> str:
    """The data path of custom property `name`, quotes and backslashes escaped."""
    return f'["{bpy.utils.escape_identifier(name)}"]'


def key_path(name: str) -> str:
    """The data path of shape key `name`'s value on its Key, escaped."""
    return f'key_blocks["{bpy.utils.escape_identifier(name)}"].value'


def _foreign_driver(idd, path, index, ctrl):
    """The driver on (path, index) of idd that is not ours (the animator's), or None."""
    ad = idd.animation_data
    fc = ad.drivers.find(path, index=index) if ad is not None else None
    return fc if fc is not None and not _driven_by(fc, ctrl) else None


def ensure_drivers(obj, ctrl, m: RigMatch):
    """Shape key value = clamp(base * strength [* gain * field / neutral]) as simple expressions.
    Only our own drivers are replaced: a target the animator drives already keeps that driver and
    is named in the returned warnings (a list of strings)."""
    t = m.template
    key = obj.data.shape_keys
    arm = rig_armature(obj)
    kept = []
    for c in t.controls:
        if c.target not in m.name_map:
            continue
        if c.kind == "shape_key":
            owner, path, index = key, key_path(m.name_map[c.target]), 0
        elif c.kind == "custom_property":
            owner, path, index = obj, prop_path(c.target), 0
        else:                                   # bone transform channel
            owner = arm
            path = f'pose.bones["{bpy.utils.escape_identifier(c.bone)}"].{c.prop}'
            index = c.index
        if _foreign_driver(owner, path, index, ctrl) is not None:
            kept.append(m.name_map[c.target])
            continue
        arr = index if c.kind == "bone" else -1  # driver_add/remove take -1 for a single value
        owner.driver_remove(path, arr)          # ours: rebuilt below
        fc = owner.driver_add(path, arr)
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
            v.targets[0].data_path = prop_path(prop)
        prod = "c * s" + (f" * g * f / {t.style_neutral!r}" if c.style else "")
        lo, hi = c.clamp
        d.expression = f"min({hi!r}, max({lo!r}, {prod}))"
        if c.kind == "bone" and c.scale != 1.0:
            d.expression += f" * {c.scale!r}"      # control value -> radians / metres
    if kept:
        more = f" (+{len(kept) - 4} more)" if len(kept) > 4 else ""
        return [f"Kept your own drivers on {', '.join(kept[:4])}{more}: the lip-sync does not drive them"]
    return []
