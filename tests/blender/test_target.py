"""The Target picker (issue 14): lists meshes only, is pre-filled from the mesh the animator makes
active, and after Generate the keys are where the Dope Sheet looks (the demo face's controller
Empty is selected beside the face)."""
import pytest

bpy = pytest.importorskip("bpy")

from test_rigs import named_mesh  # noqa: E402


def test_target_picker_lists_meshes_only(scene, addon):
    poll = type(scene.lipsync).__annotations__["target"].keywords["poll"]
    cam = bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam"))
    lamp = bpy.data.objects.new("Lamp", bpy.data.lights.new("Lamp", 'POINT'))
    empty = bpy.data.objects.new("Empty", None)
    ob = named_mesh(scene, "Face", ["A", "M"])
    assert [poll(scene.lipsync, o) for o in (cam, lamp, empty, ob)] == [False, False, False, True]


def test_target_prefilled_from_the_active_mesh(scene, addon):
    vl = bpy.context.view_layer
    s = scene.lipsync
    cube = bpy.data.objects.new("Cube", bpy.data.meshes.new("Cube"))   # a mesh without shape keys
    scene.collection.objects.link(cube)
    vl.objects.active = cube
    vl.update()
    assert s.target is None                                    # not the default cube
    face = named_mesh(scene, "Face", ["MouthOpen", "LipsTogether"])
    face.select_set(True)
    vl.objects.active = face
    vl.update()
    assert s.target == face                                    # the active face mesh
    assert s.table_is_current() and s.table().template == "hand_named"   # and its table filled
    s.target = None                                            # cleared on purpose: stays empty
    vl.update()
    scene.frame_set(2)
    assert s.target is None


def test_generate_selects_the_controller_that_holds_the_keys(scene, addon, speech):
    bpy.ops.lipsync.demo_face()
    s = scene.lipsync
    face = s.target
    s.source, s.filepath, s.animation_path = "FILE", speech["wav"], speech["anim_path"]
    ctrl = addon.drivers.controller_of(face)
    ctrl.select_set(False)
    assert bpy.ops.lipsync.generate() == {'FINISHED'}
    vl = bpy.context.view_layer
    # the keys are on the controller: it is selected with the face (still active), so the Dope
    # Sheet (Only Show Selected) shows them when the animator looks at the face
    assert ctrl.animation_data.action is not None and ctrl.select_get()
    assert face.select_get() and vl.objects.active == face
    assert face.data.shape_keys.animation_data.drivers            # the face is driven from it
