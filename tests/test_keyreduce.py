"""Key reduction: deviation of the auto-clamped Bezier result, feature keys, frame grids, density.

The deviation checks measure with their own grids (the 100 fps samples, or scene frames listed
here) and bezier.evaluate_keys, which test_evaluator_matches_blender_fcurve_fixture checks against
Blender's own F-Curve values (tests/fixtures/bezier_fcurves.json, made with the bpy module)."""
import json
import os

import numpy as np
import pytest

from visemenet_core.keys import bezier, frames as key_frames
from visemenet_core.keys import reduce as kr
from visemenet_core.schema import CHANNELS


def bump(n, centre, width, height=1.0):
    t = np.arange(n)
    x = np.clip(1 - np.abs(t - centre) / width, 0, 1)
    return height * (3 * x ** 2 - 2 * x ** 3)


def synthetic_dense(seconds=6.0, seed=0):
    """Speech-like curves: smooth bumps of random height on every channel, JA/LI wandering."""
    rng = np.random.default_rng(seed)
    n = int(seconds * 100)
    d = np.zeros((n, len(CHANNELS)))
    for j in range(len(CHANNELS) - 2):
        for c in rng.uniform(0, n, rng.integers(0, 5)):
            d[:, j] = np.maximum(d[:, j], bump(n, c, rng.uniform(6, 20), rng.uniform(0.3, 1)))
    t = np.arange(n) / 100
    d[:, -2] = 0.5 + 0.3 * np.sin(2 * np.pi * 0.7 * t)
    d[:, -1] = 0.4 + 0.2 * np.sin(2 * np.pi * 0.4 * t + 1)
    return d


FIXTURE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "fixtures", "bezier_fcurves.json")


def deviation(keys, dense, times_s, interpolation="BEZIER"):
    """max |curve through keys - dense curve| at times_s (seconds), the dense curve (100 fps)
    linear between its samples."""
    want = np.interp(times_s, np.arange(len(dense)) / 100.0, dense)
    return float(np.abs(bezier.evaluate_keys(keys, times_s, interpolation) - want).max())


def scene_frame_times(n, fps, base, start):
    """Seconds of every whole scene frame a sound of n 100-fps samples plays on (its first
    sample at frame `start`, its last sample (n-1)/100 s later), worked from the frame numbers."""
    rate = fps / base
    first = int(np.ceil(start - 1e-9))
    last = int(np.floor(start + (n - 1) / 100 * rate + 1e-9))
    return (np.arange(first, last + 1) - start) / rate


def test_flat_curve_is_one_key():
    k = kr.reduce_curve(np.zeros(300))
    assert k.shape == (1, 2) and k[0, 1] == 0


@pytest.mark.parametrize("tol", [0.01, 0.03, 0.1])
def test_deviation_within_tolerance(tol):
    d = synthetic_dense()
    for j in range(d.shape[1]):
        keys = kr.reduce_curve(d[:, j], 100, tol)
        assert deviation(keys, d[:, j], np.arange(len(d)) / 100.0) <= tol + 1e-9
        assert kr.max_deviation(keys, d[:, j], 100) <= tol + 1e-9


def test_keeps_apex_onset_release():
    v = bump(200, 100, 15, 0.8)
    keys = kr.reduce_curve(v, 100, 0.03)
    times = set(np.round(keys[:, 0] * 100).astype(int))
    assert 100 in times                       # apex
    assert 85 in times and 115 in times       # onset (last rest sample) and release
    assert len(keys) <= 6


def test_closure_hold_is_kept():
    v = np.zeros(200)
    v[80:110] = 1.0                           # a lip closure held 300 ms
    v[70:80] = np.linspace(0, 1, 11)[:-1]
    keys = kr.reduce_curve(v, 100, 0.03)
    times = set(np.round(keys[:, 0] * 100).astype(int))
    assert {80, 109} <= times
    assert deviation(keys, v, np.arange(len(v)) / 100.0) <= 0.03 + 1e-9


def test_sparse_keys_on_speech_like_curves():
    d = synthetic_dense(10.0, seed=3)
    keys = kr.reduce_animation(d, CHANNELS, 100, 0.03)
    per_s = kr.key_count(keys) / 10.0
    assert per_s < 0.15 * 100 * len(CHANNELS) / 10  # far fewer than the 3100 dense values/s
    # ~6 bumps/s over all channels: at most ~6 keys per bump plus one key per flat channel and
    # the two slowly wandering style curves (the real-speech figure is measured in bench/)
    n_bumps = sum(len(np.flatnonzero(np.diff((d[:, j] > 0).astype(int)) == 1)) for j in range(29))
    assert kr.key_count(keys) <= 6 * n_bumps + len(CHANNELS) + 2 * 20


@pytest.mark.parametrize("fps,base,start", [(24, 1.0, 1), (24, 1.001, 1), (30, 1.001, 101), (25, 1, 0.5), (60, 1, 1)])
def test_scene_frame_grid(fps, base, start):
    d = synthetic_dense(4.0, seed=1)
    for j in (0, 5, 17, 29):
        keys = kr.reduce_curve(d[:, j], 100, 0.03, scene_fps=fps, fps_base=base, frame_start=start)
        frames = key_frames.to_scene_frames(keys[:, 0], fps, base, start)
        assert np.allclose(frames, np.round(frames), atol=1e-6)      # keys on whole frames
        t = scene_frame_times(len(d), fps, base, start)
        assert deviation(keys, d[:, j], t) <= 0.03 + 1e-9


@pytest.mark.parametrize("fps,base,start,frames", [
    (24, 1.0, 1, list(range(1, 26))),          # 1 s at 24 fps from frame 1: frames 1 .. 25
    (24, 1.001, 1, list(range(1, 25))),        # 23.976 fps: 1 + 23.976 -> the last whole frame is 24
    (25, 1.0, 0.5, list(range(1, 26))),        # a strip starting mid-frame: 1 .. 25 (25.5 is past)
    (30, 1.0, 101, list(range(101, 132))),     # 101 .. 131
])
def test_scene_grid_frames_typed_in(fps, base, start, frames):
    t = key_frames.scene_grid(1.0, fps, base, start)
    assert np.allclose(key_frames.to_scene_frames(t, fps, base, start), frames)


def test_curve_still_rising_at_the_clip_end_is_met_on_the_last_frame():
    """A curve rising 2/s into the clip's last sample: the last scene frame (t = 2.0 s, frame 49
    at 24 fps from frame 1) must be keyed too; held from frame 48 it would miss by 0.083."""
    v = np.clip((np.arange(201) / 100.0 - 1.5) * 2.0, 0, 1)
    keys = kr.reduce_curve(v, 100, 0.03, scene_fps=24, frame_start=1)
    t = (np.arange(1, 50) - 1) / 24.0                   # frames 1 .. 49
    assert deviation(keys, v, t) <= 0.03 + 1e-9
    assert key_frames.to_scene_frames(keys[-1, 0], 24, 1, 1) == pytest.approx(49)
    assert bezier.evaluate_keys(keys, [2.0])[0] == pytest.approx(1.0, abs=0.03)


def test_to_scene_frames_23976():
    # 23.976 fps: one second of audio is 23.976 frames
    f = key_frames.to_scene_frames(np.array([0.0, 1.0, 10.0]), 24, 1.001, 1)
    assert np.allclose(f, [1, 1 + 24 / 1.001, 1 + 240 / 1.001])


def test_constant_holds_exact():
    v = np.zeros(100)
    v[20:40] = 1
    v[60:70] = 1
    keys = kr.reduce_curve(v, 100, 0.0, constant=True)
    assert np.allclose(keys[:, 0] * 100, [0, 20, 40, 60, 70])
    assert kr.max_deviation(keys, v, interpolation="CONSTANT") == 0


def test_evaluator_matches_blender_fcurve_fixture():
    """Blender's own fcurve.evaluate() of AUTO_CLAMPED keys (bpy 5.0.1, stored by
    tests/fixtures/make_bezier_fcurves.py): extrema, clamping, the 5x handle limit, sub-frame keys,
    constant extrapolation. fp32 keys in Blender: agreement to 1e-5."""
    with open(FIXTURE) as f:
        doc = json.load(f)
    assert len(doc["curves"]) >= 20
    for c in doc["curves"]:
        keys = np.array(c["keys"], float)
        got = bezier.evaluate_keys(keys, np.array(c["frames"]))
        err = np.abs(got - np.array(c["values"])).max()
        assert err < 1e-5, (c["name"], err)


def test_evaluator_is_blender_like():
    # auto-clamped: an interior extremum has a flat tangent and the curve never overshoots the keys
    keys = np.array([[0, 0], [1, 1], [2, 0.2], [3, 0.25], [4, 0]], float)
    t = np.linspace(0, 4, 401)
    y = bezier.evaluate_keys(keys, t)
    assert y.max() <= 1 + 1e-9 and y.min() >= -1e-9
    assert np.allclose(bezier.evaluate_keys(keys, keys[:, 0]), keys[:, 1])
    eps = 1e-4
    assert abs(bezier.evaluate_keys(keys, [1 - eps])[0] - bezier.evaluate_keys(keys, [1 + eps])[0]) < 1e-6


def test_curves_laid_end_to_end_evaluate_as_separate_curves():
    """The joint reducer evaluates all channels as one array with breaks: each curve's values
    must equal evaluating it alone (handles never see the neighbouring curve)."""
    rng = np.random.default_rng(4)
    parts, kt, kv, kc, times, tc = [], [], [], [], [], []
    for c in range(3):
        k = np.c_[np.sort(rng.uniform(0, 2, 6)) + 10 * c, rng.uniform(0, 1, 6)]
        t = np.linspace(-0.5, 2.5, 301) + 10 * c
        parts.append(bezier.evaluate_keys(k, t))
        kt += list(k[:, 0]); kv += list(k[:, 1]); kc += [c] * 6
        times += list(t); tc += [c] * len(t)
    joint = bezier.evaluate_joined(np.array(kt), np.array(kv), np.array(times), np.array(kc), np.array(tc))
    assert np.abs(joint - np.concatenate(parts)).max() < 1e-12


def test_reduce_curves_together_keeps_every_curves_tolerance():
    d = synthetic_dense(5.0, seed=2)
    const = np.zeros(d.shape[1], bool)
    const[3] = True
    d[:, 3] = (d[:, 3] > 0.5).astype(float)             # a one-hot style column, keyed as holds
    keys = kr.reduce_curves(d, 100, 0.03, scene_fps=24, constant=const)
    alone = [kr.reduce_curve(d[:, j], 100, 0.03, scene_fps=24, constant=bool(const[j]))
             for j in range(d.shape[1])]
    for j, k in enumerate(keys):
        interp = "CONSTANT" if const[j] else "BEZIER"
        t = scene_frame_times(len(d), 24, 1.0, 0.0)
        if const[j]:       # a one-shape-at-a-time hold: the shape covering most of each frame
            want = key_frames.hold_frames(d[:, [j]], 100, t, 1 / 24)[:, 0]
            assert np.abs(bezier.evaluate_keys(k, t, interp) - want).max() <= 0.03 + 1e-9
        else:
            assert deviation(k, d[:, j], t) <= 0.03 + 1e-9
        assert abs(len(k) - len(alone[j])) <= max(2, 0.1 * len(alone[j]))


def test_hold_frames_gives_a_short_closure_a_frame():
    """A 10 ms closure inside a 24 fps frame that the next shape covers most still takes that
    frame, from a run that keeps others; elsewhere each frame shows the shape covering most of it."""
    lab = [3] * 39 + [8] * 3 + [0] * 1 + [2] * 30      # D, X 0.39-0.42 s, A 0.42-0.43 s, C
    v = np.eye(9)[lab]
    g = key_frames.scene_grid(0.72, 24, 1.0, 1.0)
    shown = np.argmax(key_frames.hold_frames(v, 100, g, 1 / 24), axis=1).tolist()
    assert shown[9:12] == [8, 0, 2]                     # X, then A on frame 10, C from frame 11
    assert shown[:9] == [3] * 9 and set(shown[11:]) == {2}
    # the sample in effect at each frame's start never reads the closure
    assert 0 not in [lab[min(int(np.floor(t * 100 + 1e-6)), len(lab) - 1)] for t in g]


def test_hold_frames_never_takes_a_runs_only_frame():
    """Two short shapes in one frame: one shows, and the run around them keeps its frames."""
    lab = [3] * 42 + [0] * 1 + [1] * 1 + [3] * 40      # A and B, 10 ms each, inside frame 10
    v = np.eye(9)[lab]
    g = key_frames.scene_grid(0.83, 24, 1.0, 1.0)
    shown = np.argmax(key_frames.hold_frames(v, 100, g, 1 / 24), axis=1).tolist()
    assert shown.count(3) == len(shown) - 1 and sum(s in (0, 1) for s in shown) == 1


def test_reduce_curves_puts_a_charts_shapes_on_frames_together():
    """The add-on's 2D path: one-hot held columns on a 24 fps grid show the closure."""
    lab = [3] * 39 + [8] * 3 + [0] * 1 + [2] * 30
    v = np.eye(9)[lab]
    keys = kr.reduce_curves(v, 100, 0.03, scene_fps=24, constant=True)
    t = key_frames.scene_grid(0.72, 24, 1.0, 0.0)
    vals = np.stack([bezier.evaluate_keys(k, t, "CONSTANT") for k in keys], 1)
    assert vals[10, 0] == 1.0 and vals.sum(axis=1).max() == 1.0


def _closure_curve():
    """100 fps: a lip closure ramping up over 20 ms, 30 ms at full contact (0.43-0.46 s, between
    the 24 fps frames at 0.417 and 0.458 + ...), ramping down over 20 ms."""
    v = np.zeros(100)
    v[41:43] = [0.33, 0.67]
    v[43:46] = 1.0
    v[46:48] = [0.67, 0.33]
    return v


def test_contacts_put_a_closure_between_frames_on_one():
    v = _closure_curve()
    t = key_frames.scene_grid(0.99, 24, 1.0, 0.0)
    plain = kr.reduce_curve(v, 100, 0.03, scene_fps=24, frame_start=0.0)
    assert bezier.evaluate_keys(plain, t).max() < 0.95          # no frame reaches full contact
    keys = kr.reduce_curves(v[:, None], 100, 0.03, scene_fps=24, frame_start=0.0, contacts=True)[0]
    at = bezier.evaluate_keys(keys, t)
    k = int(np.argmax(at))
    assert at[k] == pytest.approx(1.0, abs=1e-9)
    assert abs(t[k] - 0.445) <= 0.5 / 24 + 1e-9                 # the frame nearest its middle
    # the other frames keep the curve within the tolerance
    others = np.delete(np.arange(len(t)), k)
    assert np.abs(at[others] - np.interp(t[others], np.arange(100) / 100, v)).max() <= 0.03 + 1e-9


def test_contacts_leave_a_closure_a_frame_reads_alone():
    v = _closure_curve()
    v[43:48] = 1.0                                              # 0.43-0.48 s: the frame at 0.458 reads it
    t = key_frames.scene_grid(0.99, 24, 1.0, 0.0)
    gv = np.interp(t, np.arange(100) / 100, v)
    assert np.array_equal(kr.frames_on_contacts(v, 100, t, gv), gv)


def test_contacts_by_channel_name():
    """reduce_animation's contacts name the channels: only those get their contact on a frame."""
    v = _closure_curve()
    t = key_frames.scene_grid(0.99, 24, 1.0, 0.0)
    keys = kr.reduce_animation(np.stack([v, v], 1), ["MBP", "Ah"], 100, scene_fps=24,
                               frame_start=0.0, contacts=["MBP"])
    assert bezier.evaluate_keys(keys["MBP"], t).max() == pytest.approx(1.0, abs=1e-9)
    assert bezier.evaluate_keys(keys["Ah"], t).max() < 0.95


def test_hold_frames_gives_no_frame_to_a_shape_the_rig_lacks():
    """All-zero rows (the chosen shape is not on the rig) never take a frame from a shape that
    is there; a one-frame grid looks at the whole frame."""
    v = np.zeros((83, 2))
    v[:40, 0] = 1.0
    v[43:, 1] = 1.0                                          # 40-43: no shape
    g = key_frames.scene_grid(0.82, 24, 1.0, 1.0)
    h = key_frames.hold_frames(v, 100, g, 1 / 24)
    assert h.sum(axis=1).min() == 1.0
    one = key_frames.hold_frames(np.eye(3)[[2, 0, 0, 0]], 100, [0.0], 1 / 24)
    assert np.argmax(one[0]) == 0


def test_contacts_two_in_one_closure_run():
    """Two contacts inside one run above 0.5 are two: each reaches a frame."""
    v = np.zeros(100)
    v[40:49] = [0.6, 1, 1, 0.6, 0.6, 0.6, 1, 1, 0.6]         # contacts 0.41-0.42 and 0.46-0.47 s
    t = key_frames.scene_grid(0.99, 24, 1.0, 0.0)
    gv = kr.frames_on_contacts(v, 100, t, np.interp(t, np.arange(100) / 100, v))
    assert gv[10] == pytest.approx(1.0) and gv[11] == pytest.approx(1.0)    # 0.417 and 0.458 s
