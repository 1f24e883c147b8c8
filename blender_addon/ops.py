"""Operators: Generate Lip-Sync (sync in background/batch, worker thread + modal timer in the UI)
and Add Demo Face."""
import threading

import bpy

from . import writing
from .job import compute, prepare
from .settings import LipSyncError


def _sources(s):
    if s.source == "STRIP":
        return {"strip_name": s.strip_name or None}
    return {"filepath": s.filepath or None, "file_frame": s.file_frame}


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
        return prepare(context.scene, s.target, s.to_settings(), **_sources(s))

    def _done(self, context, job, res):
        info = writing.write(context.scene, job, res)
        context.window_manager.lipsync_state.record(info)     # for the batch CLI
        if info.warning:
            self.report({'WARNING'}, info.warning)
        self.report({'INFO'}, f"Lip-sync: {info.keys} keys on {info.curves} curves in "
                              f"'{info.action}' ({info.template})")
        return {'FINISHED'}

    def execute(self, context):
        wm = context.window_manager
        try:
            job = self._prepare(context)
            wm.progress_begin(0, 100)
            try:
                res = compute(job, progress=lambda f: wm.progress_update(int(100 * f)))
            finally:
                wm.progress_end()
            return self._done(context, job, res)
        except LipSyncError as ex:
            self.report({'ERROR'}, str(ex))
            return {'CANCELLED'}

    def invoke(self, context, event):
        if bpy.app.background:                 # no event loop: timers would never fire
            return self.execute(context)
        try:
            self._job = self._prepare(context)
        except LipSyncError as ex:
            self.report({'ERROR'}, str(ex))
            return {'CANCELLED'}
        self._frac, self._cancel, self._res, self._err = 0.0, False, None, None
        job = self._job

        def work():                            # numpy only: no bpy in this thread
            try:
                self._res = compute(job, progress=self._set, cancel=lambda: self._cancel)
            except InterruptedError:
                self._err = None
            except LipSyncError as ex:
                self._err = str(ex)
            except Exception as ex:            # surface engine bugs instead of hanging the modal
                self._err = f"Lip-sync failed: {type(ex).__name__}: {ex}"
        st = context.window_manager.lipsync_state
        st.running, st.progress, st.status = True, 0.0, "Analysing speech... (Esc to cancel)"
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
        if event.type == 'ESC':
            self._cancel = True
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        context.window_manager.lipsync_state.progress = self._frac
        for area in context.screen.areas if context.screen else ():
            if area.type in {'VIEW_3D', 'SEQUENCE_EDITOR'}:
                area.tag_redraw()
        if self._thread.is_alive():
            return {'RUNNING_MODAL'}
        self._finish(context)
        if self._cancel and self._res is None:
            self.report({'WARNING'}, "Lip-sync cancelled: nothing was changed")
            return {'CANCELLED'}
        if self._err:
            self.report({'ERROR'}, self._err)
            return {'CANCELLED'}
        try:
            return self._done(context, self._job, self._res)
        except LipSyncError as ex:
            self.report({'ERROR'}, str(ex))
            return {'CANCELLED'}

    def cancel(self, context):
        self._cancel = True
        self._finish(context)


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
        context.scene.lipsync.target = ob
        return {'FINISHED'}


classes = (LIPSYNC_OT_generate, LIPSYNC_OT_demo_face)


register, unregister = bpy.utils.register_classes_factory(classes)
