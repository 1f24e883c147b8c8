"""Panels: 3D View sidebar (tab "Lip Sync") and Sequencer sidebar. They show what will be keyed
before the click."""
import textwrap

import bpy

from . import compat, rigs
from .drivers import controller_of


# Characters of label text that fit one line at the default sidebar width (about 220 px at UI
# scale 1, less the panel's and a box's margins and an icon): longer lines are wrapped, not cut.
WRAP = 30
WRAP_BOX = 27


def text_lines(text: str, width: int = WRAP):
    """`text` wrapped into lines of at most `width` characters (a longer word stays whole)."""
    return textwrap.wrap(text, width=width, break_long_words=False, break_on_hyphens=False) or [""]


def wrapped(layout, text: str, icon: str = 'NONE', width: int = WRAP):
    """Labels for `text`, wrapped; the first line has the icon, the others are indented under it
    and set closer together (one paragraph, not a list of rows)."""
    lines = text_lines(text, width)
    if len(lines) > 1:
        layout = layout.column(align=True)
        layout.scale_y = 0.8
    for i, line in enumerate(lines):
        layout.label(text=line, icon=icon if i == 0 else ('BLANK1' if icon != 'NONE' else 'NONE'))


def row_text(control: str, shape_key: str, weight: float) -> str:
    """A table row as one label: 'MouthOpen > Jaw_Drop', the name once when the rig uses the
    control's own name, '(none)' when unmapped, '×0.5' for a weight other than 1."""
    text = control if shape_key == control else f"{control} > {shape_key or '(none)'}"
    return text if weight == 1.0 else f"{text} ×{weight:.2g}"


class LIPSYNC_UL_mapping(bpy.types.UIList):
    """One row per lip-sync control: its enable and 'control > shape key'. The selected row's
    shape key and weight are edited under the list, full width: at sidebar width a row has no
    room for two names and a number field."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0):
        row = layout.row(align=True)
        row.prop(item, "enabled", text="")
        sub = row.row()
        sub.active = item.enabled and bool(item.shape_key)
        sub.label(text=row_text(item.control, item.shape_key, item.weight),
                  icon='SHAPEKEY_DATA' if item.shape_key else 'DOT')


def draw_mapping(col, s):
    """The mapping table: shown when opened, and always when no template matched the rig."""
    ob = s.target
    if ob is None or ob.type != 'MESH':
        return
    t = s.table()
    current = s.table_is_current()
    rows = s.table_rows() if current else ()
    box = col.box()
    head = box.row(align=True)
    open_ = s.show_mapping or (current and t.unmatched)
    n = sum(1 for r in rows if r.enabled and r.shape_key and r.weight > 0)
    head.prop(s, "show_mapping", text=f"Mapping ({n}/{len(rows)})" if current else "Mapping",
              emboss=False, icon='TRIA_DOWN' if open_ else 'TRIA_RIGHT')
    head.operator("lipsync.mapping_detect", text="", icon='FILE_REFRESH')
    if t.note:
        wrapped(box, t.note, 'ERROR', WRAP_BOX)
    if not current:
        wrapped(box, "Press the refresh button to fill the table from the shape-key names", 'INFO', WRAP_BOX)
        return
    if not open_:
        return
    box.template_list("LIPSYNC_UL_mapping", "", t, "rows", t, "index",
                      rows=min(max(len(rows), 3), 8))
    if 0 <= t.index < len(t.rows):
        sel = t.rows[t.index]
        key = ob.data.shape_keys
        sub = box.column(align=True)
        sub.label(text=f"{sel.control} is played by:"[:WRAP_BOX + 4])
        if key is not None:
            sub.prop_search(sel, "shape_key", key, "key_blocks", text="")
        else:
            sub.prop(sel, "shape_key", text="")
        sub.prop(sel, "weight", slider=True)
    box.operator("lipsync.mapping_save", icon='FILE_TICK')


def _template_paths(s):
    return bpy.path.abspath(s.template_file) if s.template_file else ""


def draw_panel(layout, context):
    s = context.scene.lipsync
    st = context.window_manager.lipsync_state
    col = layout.column()
    col.prop(s, "target")
    row = col.row()
    row.prop(s, "source", expand=True)
    if s.source == "STRIP":
        se = context.scene.sequence_editor
        if se is not None:
            col.prop_search(s, "strip_name", se, compat.strips_all_attr(se), text="Strip")
        else:
            wrapped(col, "No sound strips: add one, or use a sound file", 'INFO')
    else:
        col.prop(s, "filepath", text="File")
        col.prop(s, "file_frame", text="Start")
    col.separator()
    col.prop(s, "template", text="Rig")           # short labels: no "Rig T..." at sidebar width
    if s.template_file:                           # a template file (batch --template PATH) wins
        col.prop(s, "template_file", text="File")
    box = col.box()
    ob = s.target
    if ob is None:
        box.label(text="Pick the face mesh", icon='INFO')
    elif ob.type != 'MESH':
        wrapped(box, f"{ob.name} is not a mesh", 'ERROR', WRAP_BOX)
    else:
        try:
            if s.table_is_current():            # what Generate will key: the table's mapping
                m = rigs.mapped_match(ob, rigs.template_of(s.table().template, _template_paths(s)),
                                      s.table_rows())
            else:
                m = rigs.resolve(ob, s.template, _template_paths(s))
            t = s.table()
            if s.table_is_current() and t.unmatched and not m.match.name_map:
                # not an error: the table below is where this rig gets its mapping
                wrapped(box, f"No rig template matches the shape keys of {ob.name}: map them in "
                             f"the table below", 'INFO', WRAP_BOX)
                lines = []
            elif s.template == "AUTO":
                # the check mark is earned: closure and open shapes both found
                icon = 'CHECKMARK' if m.match.covers_mouth else 'INFO' if m.matched else 'ERROR'
                wrapped(box, m.template.label, icon, WRAP_BOX)
                lines = rigs.describe(m)
            else:
                lines = rigs.describe(m)
            for i, line in enumerate(lines):
                wrapped(box, line, 'SHAPEKEY_DATA' if i == 0 else 'NONE', WRAP_BOX)
            ctrl = controller_of(ob)
            if ctrl is not None and not m.template.constant:
                wrapped(box, f"Keys go to {ctrl.name} (drives the shape keys)", 'DRIVER', WRAP_BOX)
        except Exception as ex:
            wrapped(box, str(ex), 'ERROR', WRAP_BOX)
    draw_mapping(col, s)
    col.separator()
    col.prop(s, "strength")
    r = col.row(align=True)
    r.prop(s, "ja_gain", text="Jaw")
    r.prop(s, "li_gain", text="Lip")
    col.prop(s, "density", text="Keys")
    col.prop(s, "frame_offset", text="Offset")
    col.prop(s, "use_drivers")
    col.prop(s, "extend_range", text="Extend Range")
    col.row().prop(s, "channel", expand=True)      # Mix | Left | Right: no cut "Chann..." label
    col.prop(s, "animation_path", text="Anim")
    col.separator()
    if st.running:
        if compat.has_progress_widget():
            col.progress(factor=st.progress, type='BAR', text=st.status or "Working...")
        else:                                   # 3.x: no progress widget; a label, not a slider
            wrapped(col, f"{int(100 * st.progress)}%  {st.status or 'Working...'}", 'TIME')
    elif st.last_report:                        # the last Generate's one-line result
        wrapped(col, st.last_report, 'INFO')
    row = col.row()
    row.scale_y = 1.4
    row.operator("lipsync.generate", text="Generate lip-sync", icon='SPEAKER')
    col.operator("lipsync.demo_face", icon='MONKEY')


class VIEW3D_PT_lipsync(bpy.types.Panel):
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "Lip Sync"
    bl_label = "Lip Sync"

    def draw(self, context):
        draw_panel(self.layout, context)


class SEQUENCER_PT_lipsync(bpy.types.Panel):
    bl_space_type = 'SEQUENCE_EDITOR'
    bl_region_type = 'UI'
    bl_category = "Lip Sync"
    bl_label = "Lip Sync"

    @classmethod
    def poll(cls, context):
        sd = context.space_data
        return sd is not None and sd.view_type in {'SEQUENCER', 'SEQUENCER_PREVIEW'}

    def draw(self, context):
        draw_panel(self.layout, context)


@bpy.app.handlers.persistent
def prefill_target(scene, depsgraph=None):
    """Pre-fill an empty Target with the mesh the animator makes active (one with shape keys: not
    the default cube). Only on a change of the active object, so a Target cleared on purpose
    stays empty."""
    try:
        vl = depsgraph.view_layer if depsgraph is not None else bpy.context.view_layer
        ob = vl.objects.active
        wm = bpy.context.window_manager
        st = getattr(wm, "lipsync_state", None) if wm is not None else None
        name = ob.name if ob is not None else ""
        if st is None or st.last_active == name:
            return
        st.last_active = name
        s = getattr(scene, "lipsync", None)
        if s is not None and s.target is None and ob is not None and ob.type == 'MESH' \
                and ob.data.shape_keys is not None:
            s.target = ob
    except (AttributeError, ReferenceError, RuntimeError):
        pass                                    # never let a handler break the depsgraph update


classes = (LIPSYNC_UL_mapping, VIEW3D_PT_lipsync, SEQUENCER_PT_lipsync)

_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


def register():
    _register_classes()
    bpy.app.handlers.depsgraph_update_post.append(prefill_target)


def unregister():
    if prefill_target in bpy.app.handlers.depsgraph_update_post:
        bpy.app.handlers.depsgraph_update_post.remove(prefill_target)
    _unregister_classes()
