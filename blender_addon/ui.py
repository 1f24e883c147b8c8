"""Panels: 3D View sidebar (tab "Lip Sync") and Sequencer sidebar. They show what will be keyed
before the click."""
import bpy

from . import compat, rigs
from .drivers import controller_of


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
            m = rigs.resolve(ob, s.template)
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


classes = (VIEW3D_PT_lipsync, SEQUENCER_PT_lipsync)


register, unregister = bpy.utils.register_classes_factory(classes)
