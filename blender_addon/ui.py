"""Panels: 3D View sidebar (tab "Lip Sync") and Sequencer sidebar. They show what will be keyed
before the click."""
import bpy

from . import compat, rigs
from .drivers import controller_of


class LIPSYNC_UL_mapping(bpy.types.UIList):
    """One row per lip-sync control: enable, control, the mesh's shape key, weight."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0):
        ob = context.scene.lipsync.target
        key = ob.data.shape_keys if ob is not None and ob.type == 'MESH' else None
        row = layout.row(align=True)
        row.prop(item, "enabled", text="")
        split = row.split(factor=0.4, align=True)
        split.active = item.enabled
        split.label(text=item.control)
        right = split.row(align=True)
        if key is not None:
            right.prop_search(item, "shape_key", key, "key_blocks", text="")
        else:
            right.prop(item, "shape_key", text="")
        w = right.row(align=True)
        w.ui_units_x = 2.6                      # a short number field: the names get the width
        w.prop(item, "weight", text="")


def draw_mapping(col, s):
    """The mapping table: shown when opened, and always when no template matched the rig."""
    ob = s.target
    if ob is None or ob.type != 'MESH':
        return
    current = s.table_is_current()
    rows = s.table_rows() if current else ()
    box = col.box()
    head = box.row(align=True)
    open_ = s.show_mapping or (current and s.mapping_unmatched)
    head.prop(s, "show_mapping", text="Mapping", emboss=False,
              icon='TRIA_DOWN' if open_ else 'TRIA_RIGHT')
    if current:
        head.label(text=rigs.table_summary(rows))
    head.operator("lipsync.mapping_detect", text="", icon='FILE_REFRESH')
    if s.mapping_note:
        box.label(text=s.mapping_note[:70], icon='ERROR')
    if not current:
        box.label(text="Press the refresh button to fill it", icon='INFO')
        return
    if s.mapping_unmatched:
        box.label(text="No template matches: pick", icon='INFO')
        box.label(text="a shape key for each control")
    if not open_:
        return
    box.template_list("LIPSYNC_UL_mapping", "", s, "mapping", s, "mapping_index",
                      rows=min(max(len(rows), 3), 8))
    box.operator("lipsync.mapping_save", icon='FILE_TICK')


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
            col.label(text="No sound strips: add one, or use a sound file", icon='INFO')
    else:
        col.prop(s, "filepath")
        col.prop(s, "file_frame")
    col.separator()
    col.prop(s, "template")
    box = col.box()
    ob = s.target
    if ob is None:
        box.label(text="Pick the face mesh", icon='INFO')
    elif ob.type != 'MESH':
        box.label(text=f"{ob.name} is not a mesh", icon='ERROR')
    else:
        try:
            if s.table_is_current():            # what Generate will key: the table's mapping
                m = rigs.mapped_match(ob, rigs.template_of(
                    s.mapping_template, bpy.path.abspath(s.template_file) if s.template_file else ""),
                    s.table_rows())
            else:
                m = rigs.resolve(ob, s.template, bpy.path.abspath(s.template_file) if s.template_file else "")
            if s.template == "AUTO":
                # the check mark is earned: closure and open shapes both found
                icon = 'CHECKMARK' if m.match.covers_mouth else 'INFO' if m.matched else 'ERROR'
                box.label(text=m.template.label, icon=icon)
            for i, line in enumerate(rigs.describe(m)):
                box.label(text=line, icon='SHAPEKEY_DATA' if i == 0 else 'NONE')
            ctrl = controller_of(ob)
            if ctrl is not None and not m.template.constant:
                box.label(text=f"Keys go to {ctrl.name} (drives the shape keys)", icon='DRIVER')
        except Exception as ex:
            box.label(text=str(ex)[:80], icon='ERROR')
    draw_mapping(col, s)
    col.separator()
    col.prop(s, "strength")
    r = col.row(align=True)
    r.prop(s, "ja_gain")
    r.prop(s, "li_gain")
    col.prop(s, "density")
    col.prop(s, "frame_offset")
    col.prop(s, "use_drivers")
    col.prop(s, "extend_range")
    col.prop(s, "channel")
    col.prop(s, "animation_path")
    col.separator()
    if st.running:
        if compat.has_progress_widget():
            col.progress(factor=st.progress, type='BAR', text=st.status or "Working...")
        else:                                   # 3.x: no progress widget; a label, not a slider
            col.label(text=f"{int(100 * st.progress)}%  {st.status or 'Working...'}", icon='TIME')
    elif st.last_report:                        # the last Generate's one-line result
        col.label(text=st.last_report[:90], icon='INFO')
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
