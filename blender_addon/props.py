"""Settings saved with the scene (Scene.lipsync) and transient job state (WindowManager.lipsync_state)."""
import bpy
from bpy.props import (BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty,
                       StringProperty)

from visemenet_core.keys.reduce import DEFAULT_DENSITY, DENSITIES

from . import rigs
from .settings import Settings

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


class LipSyncSettings(bpy.types.PropertyGroup):
    # no poll= on the pointer: the bpy 4.2 wheel crashes at exit once such a poll was registered
    target: PointerProperty(type=bpy.types.Object, name="Target",
                            description="Face mesh whose shape keys get the lip-sync keys")
    source: EnumProperty(name="Sound", items=[
        ("STRIP", "Sound Strip", "A sound strip of the Sequencer"),
        ("FILE", "Sound File", "A file; Generate adds it as a sound strip at the chosen frame")],
        default="STRIP")
    strip_name: StringProperty(name="Strip", description="Sound strip with the dialogue")
    filepath: StringProperty(name="File", subtype='FILE_PATH', description="Dialogue recording")
    file_frame: IntProperty(name="Start Frame", default=1, description="Frame where the added strip starts")
    template: EnumProperty(name="Rig Template", items=_template_items,
                           description="How JALI curves map onto the rig's controls")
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

    def to_settings(self) -> Settings:
        return Settings.for_density(
            self.density, template=self.template, strength=self.strength, ja_gain=self.ja_gain,
            li_gain=self.li_gain, frame_offset=self.frame_offset, use_drivers=self.use_drivers,
            animation_path=self.animation_path, extend_range=self.extend_range,
            channel={'MIX': None, 'LEFT': 0, 'RIGHT': 1}[self.channel],
            model=bpy.path.abspath(self.model_path) if self.model_path else None)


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

    def record(self, summary) -> None:
        """Keep a writing.Summary of the last generate."""
        self.last_keys, self.last_curves = summary.keys, summary.curves
        self.last_template, self.last_strip = summary.template, summary.strip or ""
        self.last_action, self.last_kept = summary.action, summary.kept or ""
        self.last_warnings = "\n".join(summary.warnings)


classes = (LipSyncSettings, LipSyncState)


def register():
    for c in classes:
        bpy.utils.register_class(c)
    bpy.types.Scene.lipsync = PointerProperty(type=LipSyncSettings)
    bpy.types.WindowManager.lipsync_state = PointerProperty(type=LipSyncState)


def unregister():
    del bpy.types.WindowManager.lipsync_state
    del bpy.types.Scene.lipsync
    for c in reversed(classes):
        bpy.utils.unregister_class(c)
