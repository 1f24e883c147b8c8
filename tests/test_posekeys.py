"""Pose keys (keys.reduce, poses=True): onset, apex/hold and release of every mouth shape."""
import numpy as np
import pytest

from visemenet_core.keys import bezier, frames as key_frames
from visemenet_core.keys import poses as posekeys
from visemenet_core.keys import reduce as kr
from visemenet_core.result import Animation

FPS = 24


def smooth(u):
    u = np.clip(u, 0, 1)
    return u * u * (3 - 2 * u)


def shape(t, start, ramp, hold, amp=1.0):
    """A rise of `ramp` s from `start`, a hold of `hold` s and a fall of `ramp` s (100 fps t)."""
    return amp * (smooth((t - start) / ramp) - smooth((t - start - ramp - hold) / ramp))


T = np.arange(300) / 100.0          # 3 s at 100 fps


def grid_of(v):
    gt = key_frames.scene_grid(T[-1], FPS, 1.0, 0.0)
    return gt, np.interp(gt, T, v)


@pytest.mark.parametrize("phase", np.linspace(0, 1 / FPS, 5, endpoint=False))
def test_isolated_shape_is_onset_apex_release(phase):
    v = shape(T, 0.8 + phase, 0.1, 0.08, 0.9)
    keys = kr.reduce_curve(v, 100, kr.POSE_TOLERANCE, scene_fps=FPS, poses=True)
    gt, gv = grid_of(v)
    idx = posekeys.pose_indices(gv, 1 / FPS)
    assert len(idx) == 3                               # the poses ...
    onset, apex, release = np.stack([gt[idx], gv[idx]], 1)
    assert onset[1] <= posekeys.REST and release[1] <= posekeys.REST
    assert apex[1] == pytest.approx(gv.max())
    # ... are keys, plus at most one where Blender's ease misses the curve by over 0.25
    assert all(np.any(np.isclose(keys[:, 0], p[0])) for p in (onset, apex, release))
    assert len(keys) <= 4
    # the onset is the last rest frame before the rise, the release the first one after the fall
    assert np.all(gv[(gt > onset[0] + 1e-9) & (gt < release[0] - 1e-9)] > posekeys.REST)
    assert kr.max_deviation(keys, v, 100, scene_fps=FPS) <= kr.POSE_TOLERANCE + 1e-9


def test_tolerance_keys_need_far_more():
    v = shape(T, 0.81, 0.1, 0.08, 0.9)
    pose = kr.reduce_curve(v, 100, kr.POSE_TOLERANCE, scene_fps=FPS, poses=True)
    exact = kr.reduce_curve(v, 100, 0.03, scene_fps=FPS)
    assert len(exact) >= 2 * len(pose)


def test_long_hold_is_keyed_at_both_ends():
    v = shape(T, 0.8, 0.08, 0.4)                       # a 400 ms lip closure
    keys = kr.reduce_curve(v, 100, kr.POSE_TOLERANCE, scene_fps=FPS, poses=True)
    top = keys[keys[:, 1] > 0.98]
    assert len(keys) == 4 and len(top) == 2
    assert top[1, 0] - top[0, 0] >= posekeys.MIN_HOLD_S


def test_close_shapes_share_a_dip_key():
    touching = np.array([0, 0, 0.5, 1, 0.5, 0, 0.6, 0.9, 0.4, 0, 0])
    assert posekeys.pose_indices(touching, 1 / FPS).tolist() == [1, 3, 5, 7, 9]
    close = np.array([0, 0, 0.5, 1, 0.5, 0, 0, 0, 0.6, 0.9, 0.4, 0, 0])     # 3 rest frames
    assert posekeys.pose_indices(close, 1 / FPS).tolist() == [1, 3, 6, 9, 11]
    apart = np.r_[0, 0, 0.5, 1, 0.5, np.zeros(6), 0.6, 0.9, 0.4, 0, 0]       # 6 rest frames
    assert posekeys.pose_indices(apart, 1 / FPS).tolist() == [1, 3, 5, 10, 12, 14]


def test_curve_that_never_rests_is_keyed_at_its_turns():
    v = 0.5 + 0.2 * np.sin(2 * np.pi * 1.0 * T)        # the JA/LI style field: 3 periods
    keys = kr.reduce_curve(v, 100, kr.POSE_TOLERANCE, scene_fps=FPS, poses=True)
    gt, gv = grid_of(v)
    inner = keys[1:-1]
    assert len(inner) == 6                             # 3 maxima, 3 minima
    assert np.all((inner[:, 1] > 0.68) | (inner[:, 1] < 0.32))


def test_rest_tails_settle_at_rest():
    """The network's tails hover just above 0 between shapes: the keyed channel rests at 0."""
    v = shape(T, 1.0, 0.1, 0.1) + 0.03 * (T > 1.5) + 0.01 * np.sin(7 * T) ** 2
    s = posekeys.settle_rest(v)
    assert np.all(s[T < 0.95] == v[T < 0.95].min())
    keys = kr.reduce_curve(v, 100, kr.POSE_TOLERANCE, scene_fps=FPS, poses=True)
    assert keys[0, 1] == pytest.approx(0, abs=1e-9)          # onset at true rest
    assert len(keys) <= 4
    assert kr.max_deviation(keys, v, 100, scene_fps=FPS) <= kr.POSE_TOLERANCE + 1e-9


def test_quiet_and_flat_curves():
    assert len(kr.reduce_curve(np.zeros(300), 100, 0.25, scene_fps=FPS, poses=True)) == 1
    # below rest all the way: one key, even though the pose tolerance is large
    assert len(kr.reduce_curve(0.04 * smooth(T - 1), 100, 0.25, scene_fps=FPS, poses=True)) == 1
    # a small shape above rest is still a shape (a tolerance reducer at 0.25 would drop it)
    k = kr.reduce_curve(shape(T, 1.0, 0.1, 0.1, 0.2), 100, 0.25, scene_fps=FPS, poses=True)
    assert len(k) == 3 and k[:, 1].max() == pytest.approx(0.2, abs=0.01)


def test_shape_at_the_clip_edges():
    v = shape(T, -0.2, 0.1, 0.3)                       # active when the clip starts
    keys = kr.reduce_curve(v, 100, kr.POSE_TOLERANCE, scene_fps=FPS, poses=True)
    assert keys[0, 0] == 0 and keys[0, 1] > 0.9        # the first frame holds the pose
    assert keys[-1, 1] <= posekeys.REST


def test_real_sentence_fewer_keys_same_activity(flite_sentence):
    """The procedural animator's curves for a real flite sentence: pose keys are at most 55% of
    the tolerance keys (50% before issue 13's targets, whose consonants show their own mouth: the
    vowels dip at each consonant), and the keyed curve is active (> rest) on the same frames as
    the dense one."""
    from visemenet_core.procedural import animator
    from visemenet_core.schema import N_RIG
    r = flite_sentence
    anim = animator.animate(r.phones, r.samples)
    d = anim.dense.astype(np.float64)
    pose = kr.reduce_curves(d, 100, kr.POSE_TOLERANCE, scene_fps=FPS, poses=True)
    exact = kr.reduce_curves(d, 100, 0.03, scene_fps=FPS)
    n_pose, n_exact = sum(map(len, pose)), sum(map(len, exact))
    assert n_pose <= 0.55 * n_exact, (n_pose, n_exact)
    gt = key_frames.scene_grid((len(d) - 1) / 100, FPS, 1.0, 0.0)
    truth = np.stack([np.interp(gt, np.arange(len(d)) / 100, d[:, j]) for j in range(N_RIG)], 1)
    keyed = np.stack([bezier.evaluate_keys(pose[j], gt) for j in range(N_RIG)], 1)
    a, b = truth > posekeys.REST, keyed > posekeys.REST
    f1 = 2 * (a & b).sum() / (a.sum() + b.sum())
    assert f1 > 0.9, f1
    for j, k in enumerate(pose):
        assert kr.max_deviation(k, d[:, j], 100, scene_fps=FPS) <= kr.POSE_TOLERANCE + 1e-9


def test_with_keys_density_presets():
    d = np.zeros((200, 31), np.float32)
    d[:, 0] = shape(np.arange(200) / 100, 0.5, 0.1, 0.1)
    a = Animation(dense=d).with_keys("POSES")
    assert 3 <= len(a.keys["Ah"]) <= 5 and a.meta["keys"] == {"density": "POSES",
                                                          "tolerance": kr.POSE_TOLERANCE}
    n_poses = len(a.keys["Ah"])
    a.with_keys("NORMAL", tolerance=0.05)
    assert len(a.keys["Ah"]) > n_poses and a.meta["keys"] == {"density": "NORMAL", "tolerance": 0.05}
    with pytest.raises(ValueError, match="unknown key density 'FAST'"):
        a.with_keys("FAST")
    with pytest.raises(ValueError, match="tolerance"):
        a.with_keys("NORMAL", tolerance=0)
