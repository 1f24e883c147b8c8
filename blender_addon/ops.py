"""Operators: Generate Lip-Sync (sync in background/batch, worker thread + modal timer in the UI)
and Add Demo Face.

Every way a generate can end reports one line (self.report) and records it in
WindowManager.lipsync_state.last_report: done (keys, curves, template, frames, time), a
LipSyncError's message, a cancel, or an unexpected error (its type and message, never a
traceback in the status bar; the traceback goes to the console for a bug report)."""
import threading
import time
import traceback

import bpy

from . import rigs, writing
from .drivers import controller_of
from .job import compute, prepare
from .settings import LipSyncError

CANCELLED = "Lip-sync cancelled: nothing was changed"


def _sources(s):
    if s.source == "STRIP":
        return {"strip_name": s.strip_name or None}
    return {"filepath": s.filepath or None, "file_frame": s.file_frame}


def _unexpected(ex) -> str:
    traceback.print_exception(type(ex), ex, ex.__traceback__)       # console: for a bug report
    return f"Lip-sync failed ({type(ex).__name__}: {ex}); details in the system console"


class LIPSYNC_OT_generate(bpy.types.Operator):
    """Generate lip-sync keys on the target's shape keys from the dialogue sound"""
    bl_idname = "lipsync.generate"
    bl_label = "Generate Lip-Sync"
    bl_options = {'REGISTER', 'UNDO'}

    def __init__(self, *args, **kwargs):       # 4.4+/5.0 pass arguments to the constructor
        super().__init__(*args, **kwargs)
        self._thread = None
        self._timer = None

    @classmethod
    def poll(cls, context):
        wm = context.window_manager
        return context.scene is not None and not (hasattr(wm, "lipsync_state") and wm.lipsync_state.running)

    def _prepare(self, context):
        s = context.scene.lipsync
        ob = getattr(context, "active_object", None)
        if s.target is None and ob is not None and ob.type == 'MESH':
            s.target = ob                      # no target picked: the selected face mesh
        s.ensure_table()                       # the keys follow the panel's mapping table
        return prepare(context.scene, s.target, s.to_settings(), **_sources(s))

    def _say(self, context, level, msg):
        context.window_manager.lipsync_state.last_report = msg
        self.report({level}, msg)

    def _done(self, context, job, res, seconds):
        info = writing.write(context.scene, job, res)
        context.window_manager.lipsync_state.record(info)     # for the batch CLI
        _show_keys(context, job.obj_name)
        for w in info.warnings:
            self.report({'WARNING'}, w)
        self._say(context, 'INFO', f"Lip-sync: {info.keys} keys on {info.curves} curves in "
                                   f"'{info.action}' ({info.template}), frames {info.frame_range[0]}-"
                                   f"{info.frame_range[1]}, {seconds:.1f} s")
        return {'FINISHED'}

    def execute(self, context):
        wm = context.window_manager
        t0 = time.perf_counter()
        try:
            job = self._prepare(context)
            wm.progress_begin(0, 100)
            try:
                res = compute(job, progress=lambda f: wm.progress_update(int(100 * f)))
            finally:
                wm.progress_end()
            return self._done(context, job, res, time.perf_counter() - t0)
        except LipSyncError as ex:
            self._say(context, 'ERROR', str(ex))
        except Exception as ex:                # a bug: one line, not a traceback in the UI
            self._say(context, 'ERROR', _unexpected(ex))
        return {'CANCELLED'}

    def invoke(self, context, event):
        if bpy.app.background:                 # no event loop: timers would never fire
            return self.execute(context)
        self._t0 = time.perf_counter()
        try:
            self._job = self._prepare(context)
        except LipSyncError as ex:
            self._say(context, 'ERROR', str(ex))
            return {'CANCELLED'}
        except Exception as ex:
            self._say(context, 'ERROR', _unexpected(ex))
            return {'CANCELLED'}
        # one flag object per run: a cancelled worker that is still finishing its chunk can
        # never hand its result to a later run
        self._frac, self._flag, self._res, self._err = 0.0, {"cancel": False}, None, None
        job, flag = self._job, self._flag

        def work():                            # numpy only: no bpy in this thread
            try:
                res = compute(job, progress=self._set, cancel=lambda: flag["cancel"])
                if not flag["cancel"]:
                    self._res = res
            except InterruptedError:
                pass
            except LipSyncError as ex:
                self._err = str(ex)
            except Exception as ex:            # surface engine bugs instead of hanging the modal
                self._err = _unexpected(ex)
        st = context.window_manager.lipsync_state
        st.running, st.progress, st.status = True, 0.0, "Analysing (Esc cancels)"
        self._thread = threading.Thread(target=work, daemon=True)
        self._thread.start()
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.modal_handler_add(self)
        return {'RUNNING_MODAL'}

    def _set(self, f):
        self._frac = f

    def _finish(self, context):
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.lipsync_state.running = False
        wm.lipsync_state.status = ""
        for area in context.screen.areas if context.screen else ():
            area.tag_redraw()

    def modal(self, context, event):
        if event.type == 'ESC' and event.value == 'PRESS':
            # end at once: the worker stops at its next check and its result is dropped
            self._flag["cancel"] = True
            self._finish(context)
            self._say(context, 'WARNING', CANCELLED)
            return {'CANCELLED'}
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        context.window_manager.lipsync_state.progress = self._frac
        for area in context.screen.areas if context.screen else ():
            if area.type in {'VIEW_3D', 'SEQUENCE_EDITOR'}:
                area.tag_redraw()
        if self._thread.is_alive():
            return {'RUNNING_MODAL'}
        self._finish(context)
        if self._err:
            self._say(context, 'ERROR', self._err)
            return {'CANCELLED'}
        try:
            return self._done(context, self._job, self._res, time.perf_counter() - self._t0)
        except LipSyncError as ex:
            self._say(context, 'ERROR', str(ex))
        except Exception as ex:
            self._say(context, 'ERROR', _unexpected(ex))
        return {'CANCELLED'}

    def cancel(self, context):
        self._flag["cancel"] = True
        self._finish(context)


def _show_keys(context, obj_name):
    """Keys on a controller Empty show in the Dope Sheet only while it is selected: select it
    beside the face (which stays active), so the face's selection shows the new keys."""
    ob = bpy.data.objects.get(obj_name)
    ctrl = controller_of(ob) if ob is not None else None
    vl = context.view_layer
    if ctrl is None or vl is None or vl.objects.get(ctrl.name) is None:
        return
    ctrl.select_set(True)
    if vl.objects.get(ob.name) is not None:
        ob.select_set(True)
        vl.objects.active = ob


class LIPSYNC_OT_mapping_detect(bpy.types.Operator):
    """Fill the shape-key mapping table from the target's shape-key names (auto-detection);
    replaces the rows' edits"""
    bl_idname = "lipsync.mapping_detect"
    bl_label = "Detect Mapping"
    bl_options = {'REGISTER', 'UNDO'}

    def execute(self, context):
        s = context.scene.lipsync
        if s.target is None:
            self.report({'ERROR'}, "No target: pick the face mesh in the Lip Sync panel (Target)")
            return {'CANCELLED'}
        s.fill_table()
        t = s.table()
        if t is None or t.note:
            self.report({'ERROR'}, t.note if t is not None else f"'{s.target.name}' is not a mesh")
            return {'CANCELLED'}
        self.report({'INFO'}, f"Mapping: {rigs.table_summary(s.table_rows())} ({t.template})")
        return {'FINISHED'}


class LIPSYNC_OT_mapping_set(bpy.types.Operator):
    """Set one row of the mapping table: which of the target's shape keys plays a control, its
    weight and whether it is keyed (what the panel's row does, for scripts)"""
    bl_idname = "lipsync.mapping_set"
    bl_label = "Set Mapping Row"
    bl_options = {'REGISTER', 'UNDO', 'INTERNAL'}

    control: bpy.props.StringProperty(name="Control", description="The template control (a row of the table)")
    shape_key: bpy.props.StringProperty(name="Shape Key", description="The target's shape key ('' = none)")
    weight: bpy.props.FloatProperty(name="Weight", default=1.0, min=0.0, max=rigs.MAX_WEIGHT)
    enabled: bpy.props.BoolProperty(name="Enabled", default=True)

    def execute(self, context):
        s = context.scene.lipsync
        try:
            if s.table() is None:
                raise LipSyncError("No target: pick the face mesh in the Lip Sync panel (Target)")
            s.ensure_table()
            t = s.table()
            row = next((r for r in t.rows if r.control == self.control), None)
            if row is None:
                raise LipSyncError(f"No row '{self.control}' in the mapping table ({t.template}): rows are "
                                   f"{', '.join(r.control for r in t.rows)[:200]}")
            if self.shape_key and self.shape_key not in rigs.shape_key_names(s.target):
                raise LipSyncError(f"'{self.shape_key}' is not a shape key of '{s.target.name}'")
            row.shape_key, row.weight, row.enabled = self.shape_key, self.weight, self.enabled
        except LipSyncError as ex:
            self.report({'ERROR'}, str(ex))
            return {'CANCELLED'}
        return {'FINISHED'}


class LIPSYNC_OT_mapping_save(bpy.types.Operator):
    """Save the mapping table as a rig template (the rig's own shape-key names) in the user's
    template folder; Auto-detect then picks it for this rig"""
    bl_idname = "lipsync.mapping_save"
    bl_label = "Save as Template"
    bl_options = {'REGISTER', 'UNDO'}

    name: bpy.props.StringProperty(name="Name", description="Template name: lower-case letters, "
                                                              "digits and _ (the file is <name>.json)")
    label: bpy.props.StringProperty(name="Label", description="Shown in the Rig Template menu")

    def invoke(self, context, event):
        s = context.scene.lipsync
        if not self.name and s.target is not None:
            self.name = rigs.template_name(s.target.name)
        if not self.label and s.target is not None:
            self.label = s.target.name
        if bpy.app.background:
            return self.execute(context)
        return context.window_manager.invoke_props_dialog(self)

    def execute(self, context):
        s = context.scene.lipsync
        ob = s.target
        try:
            if ob is None:
                raise LipSyncError("No target: pick the face mesh in the Lip Sync panel (Target)")
            s.ensure_table()
            name = self.name or rigs.template_name(ob.name)
            if s.table() is None:
                raise LipSyncError(f"Target '{ob.name}' is not a mesh: pick the face mesh")
            t = rigs.template_of(s.table().template, bpy.path.abspath(s.template_file)
                                 if s.template_file else "")
            path = rigs.save_table(ob, t, s.table_rows(), name, self.label or ob.name)
        except LipSyncError as ex:
            self.report({'ERROR'}, str(ex))
            return {'CANCELLED'}
        except Exception as ex:                # a bug: one line, not a traceback in the UI
            self.report({'ERROR'}, _unexpected(ex))
            return {'CANCELLED'}
        # the saved template is what this rig uses from now on (the table shows its rows)
        s.template_file = ""
        s.template = name
        context.window_manager.lipsync_state.last_template_file = path
        self.report({'INFO'}, f"Saved rig template '{name}' to {path}")
        return {'FINISHED'}


class LIPSYNC_OT_demo_face(bpy.types.Operator):
    """Add the demo face (lips, jaw, teeth; a shape key per JALI viseme and co-articulation control)"""
    bl_idname = "lipsync.demo_face"
    bl_label = "Add Demo Face"
    bl_options = {'REGISTER', 'UNDO'}

    naming: bpy.props.EnumProperty(name="Shape-key names", items=[
        ("jali", "JALI", ""), ("arkit52", "ARKit", ""), ("oculus15", "Oculus", "")])

    def execute(self, context):
        from . import demo_face
        ob = demo_face.build(context.scene, naming=self.naming)
        # at the 3D cursor, beside anything already at the origin (the default cube), selected
        # and active so the Dope Sheet and the N panel show it at once
        from .drivers import controller_of
        loc = context.scene.cursor.location.copy()
        if any(o is not ob and o.type == 'MESH' and (o.location - loc).length < 1.5
               for o in context.scene.objects):
            loc.x += 2.5
        ctrl = controller_of(ob)
        if ctrl is not None:                   # the controller stays beside the face
            ctrl.location += loc - ob.location
        ob.location = loc
        vl = context.view_layer
        for o in vl.objects:
            o.select_set(False)
        ob.select_set(True)
        vl.objects.active = ob
        context.scene.lipsync.target = ob
        return {'FINISHED'}


classes = (LIPSYNC_OT_generate, LIPSYNC_OT_mapping_detect, LIPSYNC_OT_mapping_set, LIPSYNC_OT_mapping_save,
           LIPSYNC_OT_demo_face)


register, unregister = bpy.utils.register_classes_factory(classes)
