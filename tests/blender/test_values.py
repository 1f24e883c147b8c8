"""Shape-key values Blender evaluates after Generate, against an expectation built without the
add-on: the Animation file (Animation.load) through the rig template (rigmap), read at the
sound time each scene frame plays (strip start, trim, the panel's frame offset, fps / fps_base).
Windowing, trimming, template and key-writing bugs all show here."""
import numpy as np
import pytest

bpy = pytest.importorskip("bpy")     # the conftest makes a missing bpy an error, not a skip

from visemenet_core import rigmap  # noqa: E402
from visemenet_core.keys import reduce as keyreduce  # noqa: E402
from visemenet_core.result import Animation  # noqa: E402


def expected(anim_path, template, strip_frame_start, frame_offset, frames, fps, fps_base):
    """Template values of the Animation file at the sound time of each scene frame: sound time 0
    plays at strip.frame_start (a trim only hides the start), shifted by the panel's offset."""
    anim = Animation.load(anim_path)
    vals = rigmap.get(template).apply(np.asarray(anim.dense, np.float64))
    t = (np.asarray(frames, float) - strip_frame_start - frame_offset) * fps_base / fps
    grid = np.arange(len(vals)) / float(anim.fps)
    return np.stack([np.interp(t, grid, vals[:, j]) for j in range(vals.shape[1])], 1)


def blender_values(scene, key, names, frames):
    out = np.zeros((len(frames), len(names)))
    for i, f in enumerate(frames):
        scene.frame_set(int(f))
        out[i] = [key.key_blocks[n].value for n in names]
    return out


def generate(scene, addon, speech, naming, frame, fps=24, fps_base=1.0, density="NORMAL",
             trim=0, offset=0):
    scene.render.fps, scene.render.fps_base = fps, fps_base
    ob = addon.demo_face.build(scene, naming=naming, controller=False)
    strip = addon.compat.strips_top(scene).new_sound(name="ada", filepath=speech["wav"], channel=1,
                                                     frame_start=frame)
    strip.frame_offset_start = trim
    s = scene.lipsync
    s.target, s.source, s.strip_name = ob, "STRIP", strip.name
    s.animation_path = speech["anim_path"]
    s.template, s.density, s.frame_offset = "AUTO", density, offset
    assert bpy.ops.lipsync.generate() == {'FINISHED'}
    return ob, strip


@pytest.mark.parametrize("naming,fps,fps_base", [("jali", 24, 1.0), ("jali", 30, 1.001),
                                                 ("arkit52", 24, 1.0)])
def test_values_follow_the_animation_file(scene, addon, speech, naming, fps, fps_base):
    ob, strip = generate(scene, addon, speech, naming, frame=11, fps=fps, fps_base=fps_base)
    t = rigmap.get(naming)
    names = [c.target for c in t.controls]
    frames = np.arange(int(strip.frame_final_start), int(strip.frame_final_end))
    exp = expected(speech["anim_path"], naming, strip.frame_start, 0, frames, fps, fps_base)
    got = blender_values(scene, ob.data.shape_keys, names, frames)
    tol = keyreduce.DENSITIES["NORMAL"].tolerance
    err = np.abs(got - exp).max(0)
    assert err.max() <= tol + 1e-4, (names[int(err.argmax())], float(err.max()))
    assert exp.max() > 0.5                            # the comparison is not between rest poses
    # lip closures: on every frame near the animation's closure apex (not one frame), Blender's
    # closure shape is there too
    for c in rigmap.closure_targets(t):
        j = names.index(c)
        assert exp[:, j].max() > 0.3, c
        apex = exp[:, j] >= 0.95 * exp[:, j].max()
        assert apex.sum() >= 3, c
        assert np.all(got[apex, j] >= exp[apex, j] - tol), c


@pytest.mark.parametrize("fps,fps_base", [(24, 1.0), (30, 1.001)])
def test_trimmed_strip_values(scene, addon, speech, fps, fps_base):
    """A strip trimmed by 12 frames (0.5 s at 24 fps, 0.4004 s at 29.97) and the panel's frame
    offset -2: each frame shows the animation at the sound time it plays, keyed from the trim on."""
    ob, strip = generate(scene, addon, speech, "jali", frame=101, fps=fps, fps_base=fps_base,
                         trim=12, offset=-2)
    assert strip.frame_final_start == 113
    names = [c.target for c in rigmap.get("jali").controls]
    frames = np.arange(111, int(strip.frame_final_end) - 2)     # from trim start + offset
    exp = expected(speech["anim_path"], "jali", strip.frame_start, -2, frames, fps, fps_base)
    got = blender_values(scene, ob.data.shape_keys, names, frames)
    # + 0.002: at 29.97 fps the played part starts between two 100 fps samples and is resampled
    tol = keyreduce.DENSITIES["NORMAL"].tolerance + (1e-4 if fps_base == 1.0 else 0.002)
    err = np.abs(got - exp).max(0)
    assert err.max() <= tol, (names[int(err.argmax())], float(err.max()))
    # the same frames read as if the trim were ignored (sound time 0 at the trim) differ clearly
    wrong = expected(speech["anim_path"], "jali", 111, 0, frames, fps, fps_base)
    assert np.abs(wrong - got).max() > 5 * tol
