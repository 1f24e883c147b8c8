"""Settings saved with the scene (Scene.lipsync), each face's shape-key mapping table (saved with
the face object: Object.lipsync_mapping, so every character keeps its own) and transient job
state (WindowManager.lipsync_state)."""
import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty, IntProperty,
                       PointerProperty, StringProperty)

from visemenet_core.keys.reduce import DEFAULT_DENSITY, DENSITIES

from . import rigs
from .settings import LipSyncError, Settings

_items_cache = []


def _template_items(self, context):
    # EnumProperty items callbacks must keep their strings alive (Blender holds raw pointers)
    global _items_cache
    items = [("AUTO", "Auto-detect", "Pick the template from the target's shape-key names")]
    try:
        for name, t in rigs.templates().items():
            items.append((name, t.label, t.source[:200]))
    except Exception as ex:                   # a broken template file: show it, don't crash the UI
        items.append(("ERROR", "Templates unreadable", str(ex)[:200]))
    _items_cache = items
    return _items_cache


_DENSITY_ITEMS = [(name, d.label, d.help) for name, d in DENSITIES.items()]

# True while fill_table writes rows: its own writes are not the animator's edits
_filling = [False]


def _row_edited(self, context):
    if not _filling[0]:
        self.id_data.lipsync_mapping.edited = True      # id_data: the face object


class LipSyncMapRow(bpy.types.PropertyGroup):
    """One row of the mapping table: a template control -> one of the mesh's shape keys."""
    control: StringProperty(name="Control", description="The lip-sync control (of the rig template)")
    shape_key: StringProperty(name="Shape Key", update=_row_edited,
                              description="The mesh's shape key that plays this control")
    weight: FloatProperty(name="Weight", default=1.0, min=0.0, max=rigs.MAX_WEIGHT, soft_max=1.0,
                          update=_row_edited,
                          description="Scales this control (0.5: half way; above 1 it reaches full sooner)")
    enabled: BoolProperty(name="Enabled", default=True, update=_row_edited,
                          description="Key this control")


class LipSyncMapping(bpy.types.PropertyGroup):
    """A face's mapping table (Object.lipsync_mapping), filled by LipSyncSettings.fill_table."""
    rows: CollectionProperty(type=LipSyncMapRow)
    index: IntProperty(default=0)
    choice: StringProperty(default="")       # the template choice it was filled for
    template: StringProperty(default="")     # the template its rows are controls of
    keys: StringProperty(default="")         # the face's shape-key names at fill time
    unmatched: BoolProperty(default=False)   # no template matched: the default rows
    edited: BoolProperty(default=False)      # the animator changed a row since the fill
    note: StringProperty(default="")         # why the table could not be filled


def _refill(self, context):
    # picking another target or template refills the table from auto-detection (setting the
    # same one again keeps the animator's rows)
    if not self.table_is_current():
        self.fill_table()


def _is_mesh(self, ob):
    return ob.type == 'MESH'


class LipSyncSettings(bpy.types.PropertyGroup):
    # poll: the picker lists meshes only (the bpy 4.2 *wheel* crashes at interpreter exit once a
    # poll was registered; every runner of ours ends with os._exit, and real Blender is fine)
    target: PointerProperty(type=bpy.types.Object, name="Target", poll=_is_mesh, update=_refill,
                            description="Face mesh whose shape keys get the lip-sync keys")
    source: EnumProperty(name="Sound", items=[
        ("STRIP", "Sound Strip", "A sound strip of the Sequencer"),
        ("FILE", "Sound File", "A file; Generate adds it as a sound strip at the chosen frame")],
        default="STRIP")
    strip_name: StringProperty(name="Strip", description="Sound strip with the dialogue")
    filepath: StringProperty(name="File", subtype='FILE_PATH', description="Dialogue recording")
    file_frame: IntProperty(name="Start Frame", default=1, description="Frame where the added strip starts")
    template: EnumProperty(name="Rig Template", items=_template_items, update=_refill,
                           description="How JALI curves map onto the rig's controls")
    template_file: StringProperty(name="Template File", subtype='FILE_PATH', update=_refill,
                                  description="Optional: a rig template .json file instead of the "
                                              "Rig Template menu")
    show_mapping: BoolProperty(name="Shape-Key Mapping", default=False,
                               description="Show the table: which shape key plays each lip-sync control")
    strength: FloatProperty(name="Strength", default=1.0, min=0.0, soft_max=2.0,
                            description="Scales every mouth control")
    ja_gain: FloatProperty(name="Jaw (JA)", default=1.0, min=0.0, soft_max=2.0,
                           description="Jaw style gain: more or less jaw opening")
    li_gain: FloatProperty(name="Lip (LI)", default=1.0, min=0.0, soft_max=2.0,
                           description="Lip style gain: more or less lip articulation")
    density: EnumProperty(name="Key Density", items=_DENSITY_ITEMS, default=DEFAULT_DENSITY)
    frame_offset: IntProperty(name="Frame Offset", default=0, soft_min=-12, soft_max=12,
                              description="Shift the keys (negative: mouth leads the sound)")
    use_drivers: BoolProperty(name="Style Drivers", default=False,
                              description="Key custom properties on a controller and drive the shape "
                                          "keys, so strength and JA/LI gains stay editable afterwards")
    animation_path: StringProperty(name="Animation", subtype='FILE_PATH',
                                   description="Optional: use a precomputed animation JSON "
                                               "(visemenet infer/align) instead of the neural engine")
    extend_range: BoolProperty(name="Extend Frame Range", default=True,
                               description="Move the scene's end frame to the last lip-sync key "
                                           "when the keys run past it")
    channel: EnumProperty(name="Channel", default='MIX', items=[
        ('MIX', "Mix", "All channels mixed (one channel instead when the mix cancels out)"),
        ('LEFT', "Left", "Only the first channel of a stereo sound"),
        ('RIGHT', "Right", "Only the second channel of a stereo sound")],
        description="Which channel of a stereo sound carries the dialogue")
    model_path: StringProperty(name="Model", subtype='FILE_PATH',
                               description="Optional: another trained model (.json) than the bundled one")

    def _choice(self) -> str:
        return ("file:" + bpy.path.abspath(self.template_file)) if self.template_file else self.template

    def table(self):
        """The target's mapping table (LipSyncMapping), or None without a mesh target."""
        ob = self.target
        return ob.lipsync_mapping if ob is not None and ob.type == 'MESH' else None

    def table_is_current(self) -> bool:
        """The target's table was filled for the current template choice (and it has rows)."""
        t = self.table()
        return t is not None and len(t.rows) > 0 and t.choice == self._choice()

    def fill_table(self) -> None:
        """Refill the target's table from auto-detection for the template choice (empty, with
        its note saying why, when there is nothing to fill it from)."""
        t = self.table()
        ob = self.target
        if t is None or ob.library is not None:
            return                      # a linked face cannot store a table (Generate refuses it)
        _filling[0] = True
        try:
            t.rows.clear()
            t.index, t.edited, t.note, t.template, t.unmatched = 0, False, "", "", False
            t.choice = self._choice()
            t.keys = "\n".join(rigs.shape_key_names(ob))
            try:
                path = bpy.path.abspath(self.template_file) if self.template_file else ""
                table = rigs.fill(ob, self.template, path)
            except LipSyncError as ex:
                t.note = str(ex)
                return
            t.template, t.unmatched = table.template, table.unmatched
            for r in table.rows:
                row = t.rows.add()
                row.control, row.shape_key, row.weight, row.enabled = r
        finally:
            _filling[0] = False

    def ensure_table(self) -> None:
        """Before a generate: refill a table made for another template choice, or one whose
        shape keys changed since while the animator left it alone (an edited table is kept)."""
        t = self.table()
        if t is None:
            return
        stale_keys = t.keys != "\n".join(rigs.shape_key_names(self.target))
        if not self.table_is_current() or (stale_keys and not t.edited):
            self.fill_table()

    def table_rows(self):
        t = self.table()
        return tuple(rigs.rows_of(t.rows)) if t is not None else ()

    def to_settings(self) -> Settings:
        current = self.table_is_current()
        return Settings.for_density(
            self.density, template=self.template, strength=self.strength, ja_gain=self.ja_gain,
            li_gain=self.li_gain, frame_offset=self.frame_offset, use_drivers=self.use_drivers,
            animation_path=self.animation_path, extend_range=self.extend_range,
            channel={'MIX': None, 'LEFT': 0, 'RIGHT': 1}[self.channel],
            model=bpy.path.abspath(self.model_path) if self.model_path else None,
            template_file=bpy.path.abspath(self.template_file) if self.template_file else "",
            mapping=self.table_rows() if current else None,
            mapping_template=self.table().template if current else "")


class LipSyncState(bpy.types.PropertyGroup):
    running: BoolProperty(default=False)
    progress: FloatProperty(name="Progress", default=0.0, min=0.0, max=1.0, subtype='FACTOR')
    status: StringProperty(default="")
    # the last generate's writing.Summary (the batch CLI reports it)
    last_keys: IntProperty(default=0)
    last_curves: IntProperty(default=0)
    last_template: StringProperty(default="")
    last_strip: StringProperty(default="")
    last_action: StringProperty(default="")
    last_kept: StringProperty(default="")           # the animator's edited Action kept, if any
    last_warnings: StringProperty(default="")       # the summary's warnings, one per line
    last_report: StringProperty(default="")         # the last generate's final one-line report
    last_template_file: StringProperty(default="")  # the last Save as Template's file
    last_active: StringProperty(default="")         # the active object the Target pre-fill last saw

    def record(self, summary) -> None:
        """Keep a writing.Summary of the last generate."""
        self.last_keys, self.last_curves = summary.keys, summary.curves
        self.last_template, self.last_strip = summary.template, summary.strip or ""
        self.last_action, self.last_kept = summary.action, summary.kept or ""
        self.last_warnings = "\n".join(summary.warnings)


classes = (LipSyncMapRow, LipSyncMapping, LipSyncSettings, LipSyncState)


def register():
    for c in classes:
        bpy.utils.register_class(c)
    bpy.types.Object.lipsync_mapping = PointerProperty(type=LipSyncMapping)
    bpy.types.Scene.lipsync = PointerProperty(type=LipSyncSettings)
    bpy.types.WindowManager.lipsync_state = PointerProperty(type=LipSyncState)


def unregister():
    del bpy.types.WindowManager.lipsync_state
    del bpy.types.Scene.lipsync
    del bpy.types.Object.lipsync_mapping
    for c in reversed(classes):
        bpy.utils.unregister_class(c)
