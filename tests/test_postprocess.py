"""Post-processing: thresholds gate, flicker goes, closures survive smoothing."""
import numpy as np
import pytest

from visemenet_core import postprocess as P
from visemenet_core.schema import CHANNEL_INDEX as C


def outputs(T=100):
    return {"a": np.zeros((T, 29)), "v": np.zeros((T, 29)), "j": np.full((T, 2), 0.4)}


def test_threshold_gates_values():
    o = outputs()
    o["v"][:, C["Ah"]] = 0.8
    o["a"][20:60, C["Ah"]] = 0.7
    thr = np.full(29, 0.5)
    d = P.to_dense(o, thr)
    assert d[40, C["Ah"]] > 0.75 and d[5, C["Ah"]] == 0 and d[90, C["Ah"]] == 0
    thr[C["Ah"]] = 0.8                      # a stricter threshold turns it off
    assert P.to_dense(o, thr)[:, C["Ah"]].max() == 0


def test_one_frame_flicker_is_removed():
    o = outputs()
    o["v"][:, C["S"]] = 0.9
    o["a"][30:33, C["S"]] = 0.9             # 3 frames: shorter than MIN_RUN
    assert P.to_dense(o, np.full(29, 0.5))[:, C["S"]].max() == 0


def _run_survives(channel, n):
    """Does an activation run of n frames on `channel` (value 0.9) reach the curves? (A clean run
    of 3 or more frames passes the 5-frame median unchanged, so only the minimum run decides.)"""
    o = outputs()
    o["v"][:, C[channel]] = 0.9
    o["a"][40:40 + n, C[channel]] = 0.9
    return P.to_dense(o, np.full(29, 0.5))[:, C[channel]].max() > 0


def test_minimum_run_boundary_on_ordinary_channels():
    # the constants are read from the module: they may be retuned, the boundary must hold
    assert P.MIN_RUN >= 3 and C["S"] not in P.CLOSURE_CHANNELS
    assert not _run_survives("S", P.MIN_RUN - 1)
    assert _run_survives("S", P.MIN_RUN)


def test_minimum_run_boundary_on_closure_channels():
    assert 3 <= P.MIN_RUN_CLOSURE < P.MIN_RUN
    for name in ("MBP", "FV", "lips_MMM", "lips_FFF"):
        assert C[name] in P.CLOSURE_CHANNELS
        assert not _run_survives(name, P.MIN_RUN_CLOSURE - 1), name
        assert _run_survives(name, P.MIN_RUN_CLOSURE), name
    # a closure-length run on an ordinary channel is flicker
    assert not _run_survives("Ah", P.MIN_RUN_CLOSURE) or P.MIN_RUN_CLOSURE >= P.MIN_RUN


def test_threshold_must_be_exceeded():
    o = outputs()
    o["v"][:, C["Ah"]] = 0.8
    o["a"][20:60, C["Ah"]] = 0.5                 # exactly the threshold: off
    assert P.to_dense(o, np.full(29, 0.5))[:, C["Ah"]].max() == 0
    o["a"][20:60, C["Ah"]] = 0.501
    assert P.to_dense(o, np.full(29, 0.5))[:, C["Ah"]].max() > 0.75


def _closure_peak(peak, channel="MBP"):
    o = outputs()
    o["v"][30:70, C[channel]] = peak              # a held closure of constant value `peak`
    o["a"][30:70, C[channel]] = 0.9
    return P.to_dense(o, np.full(29, 0.5))[:, C[channel]]


def test_closure_snap_limits():
    """A closure whose peak reaches SNAP_PEAK is raised to full contact; just below it keeps its
    own value (the unsmoothed gated value inside the run)."""
    below = _closure_peak(P.SNAP_PEAK - 0.02)
    assert below.max() == pytest.approx(P.SNAP_PEAK - 0.02, abs=1e-6)
    assert below[50] == pytest.approx(P.SNAP_PEAK - 0.02, abs=1e-6)
    at = _closure_peak(P.SNAP_PEAK)
    assert at.max() == 1.0 and np.all(at[30:70] == 1.0)
    # outside the active run the closure is open again (the softened mask fades it)
    half = P.MASK_SMOOTH // 2
    assert np.all(at[:30 - half] == 0) and np.all(at[70 + half:] == 0)
    for name in ("FV", "lips_MMM", "lips_FFF"):
        assert _closure_peak(P.SNAP_PEAK, name).max() == 1.0, name
    assert _closure_peak(P.SNAP_PEAK, "Ah").max() < P.SNAP_PEAK + 1e-6      # vowels never snap


def test_short_closure_survives_smoothing_at_full_contact():
    o = outputs()
    o["v"][40:47, C["MBP"]] = 0.8           # 70 ms closure, peak 0.8
    o["a"][40:47, C["MBP"]] = 0.9
    d = P.to_dense(o, np.full(29, 0.5))
    assert d[:, C["MBP"]].max() == 1.0 and d[43, C["MBP"]] == 1.0
    # the same shape on a vowel is smoothed (no snap)
    o2 = outputs()
    o2["v"][40:47, C["Ah"]] = 0.8
    o2["a"][40:47, C["Ah"]] = 0.9
    assert P.to_dense(o2, np.full(29, 0.5))[:, C["Ah"]].max() < 0.8


def _step_response(n_win):
    """Frames where a Hann-smoothed step (0.2 -> 0.8 at frame 100) is still exactly 0.2 / already 0.8:
    frame t averages frames t - n//2 .. t + n - 1 - n//2."""
    return 100 - (n_win - 1 - n_win // 2) - 1, 100 + n_win // 2


def test_jali_smoothing_window():
    o = outputs(200)
    o["j"][:100] = 0.2
    o["j"][100:] = 0.8
    d = P.to_dense(o, np.full(29, 0.5))[:, -2:]
    lo, hi = _step_response(P.JALI_SMOOTH)
    assert np.allclose(d[:lo + 1], 0.2) and np.allclose(d[hi:], 0.8)
    assert np.all(d[lo + 1] > 0.2 + 1e-4) and np.all(d[hi - 1] < 0.8 - 1e-4)
    assert np.all(np.diff(d[:, 0]) >= -1e-7)             # monotone: no ringing
    assert d[99, 0] == pytest.approx(0.5, abs=0.03)


def test_value_smoothing_window_inside_an_active_run():
    o = outputs(200)
    o["a"][:, C["Ah"]] = 0.9                             # active throughout: the mask stays 1
    o["v"][:100, C["Ah"]] = 0.2
    o["v"][100:, C["Ah"]] = 0.8
    d = P.to_dense(o, np.full(29, 0.5))[:, C["Ah"]]
    lo, hi = _step_response(P.VALUE_SMOOTH)
    assert np.allclose(d[:lo + 1], 0.2, atol=1e-6) and np.allclose(d[hi:], 0.8, atol=1e-6)
    assert d[lo + 1] > 0.2 + 1e-4 and d[hi - 1] < 0.8 - 1e-4


def test_output_range_and_jali_smooth():
    rng = np.random.default_rng(0)
    o = {"a": rng.random((300, 29)), "v": rng.normal(0.5, 1, (300, 29)), "j": rng.normal(0.5, 1, (300, 2))}
    d = P.to_dense(o, np.full(29, 0.5))
    assert d.min() >= 0 and d.max() <= 1 and d.shape == (300, 31)
    assert np.abs(np.diff(d[:, -2:], axis=0)).max() < 0.2


def _closure_case(act_peak, group_logit):
    """A 3-frame MBP activation bump of act_peak (under the 0.72 threshold a real voice leaves it
    at) with the phoneme-group stage's MBP logit at group_logit against 0 for the 20 others."""
    o = outputs()
    o["v"][:, C["MBP"]] = 0.95
    o["a"][49:52, C["MBP"]] = [act_peak * 0.9, act_peak, act_peak * 0.9]
    o["z"] = np.zeros((100, 21))
    o["z"][47:54, P.MBP_GROUP] = group_logit
    thr = np.full(29, 0.72)
    return P.to_dense(o, thr)


def test_weak_closure_both_stages_agree_closes_the_lips():
    d = _closure_case(0.65, 3.0)              # group posterior e^3 / (e^3 + 20) = 0.50
    assert d[50, C["MBP"]] == 1.0 and d[50, C["lips_MMM"]] == 1.0
    on = np.flatnonzero(d[:, C["MBP"]] >= 0.5)
    assert 3 <= len(on) <= 10 and on[0] >= 44 and on[-1] <= 56      # a short closure, not a hold
    assert d[30, C["MBP"]] == 0 and d[70, C["MBP"]] == 0


def _group_logit(posterior):
    """The MBP logit that gives this group posterior against 20 other groups at logit 0."""
    return float(np.log(20 * posterior / (1 - posterior)))


def test_closure_needs_both_stages():
    # the activation alone (a nasal the group stage calls N) and a too-weak activation stay open
    assert _closure_case(0.6, -1.0)[:, C["MBP"]].max() < 0.5           # posterior 0.018
    assert _closure_case(P.CLOSURE_EVENT_ACT - 0.05, 3.0)[:, C["MBP"]].max() < 0.5
    # the joint gate: activation x group posterior just under / over CLOSURE_EVENT_JOINT
    act = 0.4
    under = _group_logit(P.CLOSURE_EVENT_JOINT / act - 0.03)
    over = _group_logit(P.CLOSURE_EVENT_JOINT / act + 0.03)
    assert _closure_case(act, under)[:, C["MBP"]].max() < 0.5
    assert _closure_case(act, over)[:, C["MBP"]].max() == 1.0
    # without group outputs (e.g. a caller that skipped them) the step is skipped
    o = outputs()
    o["v"][:, C["MBP"]] = 0.95
    o["a"][49:52, C["MBP"]] = 0.6
    assert P.to_dense(o, np.full(29, 0.72))[:, C["MBP"]].max() < 0.5


def test_level_dips_are_quiet_frames_between_louder_ones():
    lev = np.full(100, -3.0)
    lev[48:53] = -3.0 - 2.0                 # 8.7 dB under the sound either side: a closure
    lev[80:] = -9.0                         # a pause to the clip's end: no louder frame after it
    dips = P.level_dips(lev, 6.5, 8)
    assert dips[48:53].all() and dips.sum() == 5
    assert not P.level_dips(lev, 9.0, 8).any()                 # deeper than the dip
    assert (P.level_dips(lev + 4.0, 6.5, 8) == dips).all()     # the clip's gain does not move it
    # the louder frame must lie within the window on both sides
    wide = np.full(100, -3.0)
    wide[30:70] = -6.0
    assert not P.level_dips(wide, 6.5, 8)[40:60].any()


def test_weak_closure_inside_a_level_dip_closes_the_lips():
    """Step 4b: evidence under the joint gate but over the dip gates closes the lips only where
    the audio dips (a closure's silence or murmur); without the level, or with dips off, or with
    the activation under dip_act, it stays open."""
    act = P.DIP_ACT + 0.05
    logit = _group_logit((P.DIP_JOINT + P.CLOSURE_EVENT_JOINT) / 2 / act)   # between the gates
    flat = np.full(100, -3.0)
    dipped = flat.copy()
    dipped[47:54] = -3.0 - 1.0 - P.DIP_DB * np.log(10.0) / 10.0

    def mbp(level, settings=P.DEFAULT_CLOSURES, a=act, lg=logit):
        o = outputs()
        o["v"][:, C["MBP"]] = 0.95
        o["a"][49:52, C["MBP"]] = a
        o["z"] = np.zeros((100, 21))
        o["z"][47:54, P.MBP_GROUP] = lg
        return P.to_dense(o, np.full(29, 0.72), settings, level=level)[:, C["MBP"]]

    assert mbp(dipped)[50] == 1.0
    assert mbp(dipped).max() == 1.0 and (mbp(dipped) >= 0.5).sum() <= 10
    assert mbp(flat).max() < 0.5
    assert mbp(None).max() < 0.5
    assert mbp(dipped, P.DEFAULT_CLOSURES._replace(dip_db=0.0)).max() < 0.5
    assert mbp(dipped, a=P.DIP_ACT - 0.05).max() < 0.5
    with pytest.raises(ValueError, match="features.level"):
        mbp(dipped[:-1])
    with pytest.raises(ValueError, match="finite"):
        mbp(np.where(np.arange(100) == 3, np.nan, dipped))
    # the joint gate inside the dip: just under dip_joint stays open
    assert mbp(dipped, lg=_group_logit((P.DIP_JOINT - 0.01) / act)).max() < 0.5
    # the settings' own depth and window are the ones used, not the module's constants
    assert mbp(dipped, P.DEFAULT_CLOSURES._replace(dip_db=P.DIP_DB + 6.0)).max() < 0.5


def test_weak_closure_at_the_clips_start_closes_the_lips():
    """Step 4c: a clip trimmed to a P's release starts with the end of the closure's evidence;
    there the dip gates hold without a dip (no level needed), in the first lead_frames frames
    only: the same evidence later in the clip, or under the dip gates, or with the step off,
    stays open."""
    act = P.DIP_ACT + 0.05
    logit = _group_logit((P.DIP_JOINT + P.CLOSURE_EVENT_JOINT) / 2 / act)   # between the gates

    def mbp(at, settings=P.DEFAULT_CLOSURES, a=act, level=None):
        o = outputs()
        o["v"][:, C["MBP"]] = 0.95
        o["a"][at:at + 2, C["MBP"]] = a
        o["z"] = np.zeros((100, 21))
        o["z"][at:at + 2, P.MBP_GROUP] = logit
        return P.to_dense(o, np.full(29, 0.72), settings, level=level)[:, C["MBP"]]

    got = mbp(0)
    assert got[:2].min() == 1.0 and (got >= 0.5).sum() <= 6, got[:10]
    assert mbp(0, level=np.full(100, -3.0))[0] == 1.0          # a flat level changes nothing
    assert mbp(P.LEAD_FRAMES - 2)[P.LEAD_FRAMES - 2] == 1.0     # its last frames still count
    assert mbp(P.LEAD_FRAMES).max() < 0.5                       # past them: step 4's gates
    assert mbp(40).max() < 0.5
    assert mbp(0, a=P.DIP_ACT - 0.05).max() < 0.5
    assert mbp(0, P.DEFAULT_CLOSURES._replace(lead_frames=0)).max() < 0.5
    assert mbp(0, P.DEFAULT_CLOSURES._replace(lead_frames=200))[0] == 1.0   # longer than the clip


def test_level_dip_window_boundary():
    """A louder frame exactly `window` frames away counts; one frame further it does not."""
    for w in (3, 8):
        lev = np.full(40, -8.0)             # frame 20 is the candidate dip
        lev[20 - w] = lev[20 + w] = -2.0    # louder frames w frames either side
        assert P.level_dips(lev, 6.5, w)[20]
        assert not P.level_dips(lev, 6.5, w - 1)[20]


def test_snapped_closure_leaves_the_neighbouring_vowel_its_frames():
    """A 60 ms bilabial inside a quiet vowel: the mouth shows MBP (argmax) on the closure's frames
    only, so the vowel around it stays visible; without the sharpening the snapped segment's
    shoulders (the softened mask) cover vowel frames too."""
    o = outputs(120)
    o["v"][:, C["Aa"]] = 0.4
    o["a"][10:110, C["Aa"]] = 0.9
    o["v"][:, C["MBP"]] = 0.95              # the network's MBP value stays high: its activation decides
    o["a"][50:56, C["MBP"]] = 0.9
    thr = np.full(29, 0.5)

    def mbp_frames(settings):
        d = P.to_dense(o, thr, settings)
        shown = np.flatnonzero(np.argmax(d[:, :20], axis=1) == C["MBP"])
        assert d[52, C["MBP"]] == 1.0                      # full contact on the closure
        return shown

    sharp = mbp_frames(P.DEFAULT_CLOSURES)
    assert sharp[0] == 50 and sharp[-1] == 55
    blunt = mbp_frames(P.DEFAULT_CLOSURES._replace(sharpen=1.0))
    assert len(blunt) > len(sharp)


def _silence_logits(T, runs):
    """(T, 21) group logits: silence at logit 6 (posterior 0.953) over each [a, b), else all 0."""
    z = np.zeros((T, 21))
    for a, b in runs:
        z[a:b, P.SILENCE] = 6.0
    return z


def _smoothed_run(a, b):
    """Where the moving mean of the posterior crosses PAUSE_SIL_P for a raw silent run [a, b):
    at least c of the PAUSE_SMOOTH frames around a frame must be silent."""
    on, off, n, k = 403.43 / 423.43, 1 / 21, P.PAUSE_SMOOTH, P.PAUSE_SMOOTH // 2
    c = int(np.ceil((P.PAUSE_SIL_P - off) * n / (on - off)))
    return a + c - 1 - k, b - c + 1 + k


def _expected_gate(T, lo, hi):
    """1 outside, 0 over [lo, hi), linear ramps of PAUSE_RAMP frames between."""
    t = np.arange(T)
    return np.clip(np.maximum(lo - t, t - (hi - 1)) / (P.PAUSE_RAMP + 1), 0, 1)


def test_pause_gate_frames():
    a, b = _smoothed_run(40, 90)
    assert (a, b) == (37, 93)                   # with today's constants: a worked check
    got = P.pause_gate(_silence_logits(120, [(40, 90)]))
    want = _expected_gate(120, a + P.PAUSE_LAG, b - P.PAUSE_LEAD)
    assert np.allclose(got, want, atol=1e-6)


def test_pause_gate_minimum_run():
    grow = _smoothed_run(40, 40)[1] - _smoothed_run(40, 40)[0]       # what smoothing adds
    n = P.PAUSE_MIN_RUN - grow                  # a smoothed run of exactly PAUSE_MIN_RUN
    assert P.pause_gate(_silence_logits(120, [(40, 40 + n)])).min() == 0
    assert P.pause_gate(_silence_logits(120, [(40, 40 + n - 1)])).min() == 1


def test_a_short_silence_is_a_pause_only_at_the_clip_edges():
    # a silence one frame short of PAUSE_MIN_RUN once smoothed (13 frames raw, 19 smoothed, with
    # today's constants): no pause mid-clip, a pause where it closes or opens the clip (a clip
    # cut 130 ms after its last phone)
    grow = _smoothed_run(40, 40)[1] - _smoothed_run(40, 40)[0]
    n = P.PAUSE_MIN_RUN - grow - 1
    assert n == 13 and n >= P.PAUSE_MIN_RUN_EDGE
    assert P.pause_gate(_silence_logits(120, [(40, 40 + n)])).min() == 1
    end = P.pause_gate(_silence_logits(120, [(120 - n, 120)]))
    assert end[-1] == 0 and end[:100].min() == 1
    assert P.pause_gate(_silence_logits(120, [(0, n)]))[0] == 0
    # shorter than PAUSE_MIN_RUN_EDGE even there once smoothed (it grows on its inner side only):
    # not a pause
    inner = 40 - _smoothed_run(40, 50)[0]
    m = P.PAUSE_MIN_RUN_EDGE - inner - 1
    assert P.pause_gate(_silence_logits(120, [(120 - m, 120)])).min() == 1
    assert P.pause_gate(_silence_logits(120, [(120 - m - 1, 120)])).min() == 0


def test_pause_at_the_clip_edges_rests_to_the_edge():
    T = 100
    got = P.pause_gate(_silence_logits(T, [(0, 30), (70, T)]))
    a0, b0 = _smoothed_run(0, 30)
    a1, b1 = _smoothed_run(70, T)
    want = np.minimum(_expected_gate(T, 0, b0 - P.PAUSE_LEAD), _expected_gate(T, a1 + P.PAUSE_LAG, T))
    assert np.allclose(got, want, atol=1e-6)
    assert got[0] == 0 and got[-1] == 0


def test_mouth_rests_in_a_pause_the_group_stage_hears():
    o = outputs(120)
    o["v"][:, C["Ah"]] = 0.8
    o["a"][:, C["Ah"]] = 0.9                    # the network's activation lingers
    o["z"] = _silence_logits(120, [(40, 90)])
    d = P.to_dense(o, np.full(29, 0.5))
    assert np.allclose(d[:, C["Ah"]], 0.8 * P.pause_gate(o["z"]), atol=1e-5)
    assert np.allclose(d[:, -2:], 0.4, atol=1e-6)                     # JA/LI are not gated


def test_pause_gate_on_an_empty_clip():
    assert P.pause_gate(np.zeros((0, 21))).shape == (0,)


def _tail_level(T, a, tail, floor=-10.0):
    """(T,) log energies (nats): speech at 0 until frame a + tail, then the pause's floor."""
    lv = np.full(T, floor)
    lv[:a + tail] = 0.0
    return lv


def test_pause_rest_waits_for_a_word_tail_the_level_still_hears():
    a, b = _smoothed_run(40, 90)
    z = _silence_logits(120, [(40, 90)])
    tail = P.PAUSE_LAG + 3                      # the word still sounds 3 frames past the lag
    assert tail < P.PAUSE_LAG_MAX
    got = P.pause_gate(z, _tail_level(120, a, tail))
    assert np.allclose(got, _expected_gate(120, a + tail, b - P.PAUSE_LEAD), atol=1e-6)
    # without the level, or with the tail already quiet, the rest starts after PAUSE_LAG
    plain = _expected_gate(120, a + P.PAUSE_LAG, b - P.PAUSE_LEAD)
    assert np.allclose(P.pause_gate(z), plain, atol=1e-6)
    assert np.allclose(P.pause_gate(z, _tail_level(120, a, 0)), plain, atol=1e-6)


def test_a_word_tail_is_held_at_most_pause_lag_max_frames():
    a, b = _smoothed_run(40, 90)
    z = _silence_logits(120, [(40, 90)])
    got = P.pause_gate(z, _tail_level(120, a, P.PAUSE_LAG_MAX + 10))
    assert np.allclose(got, _expected_gate(120, a + P.PAUSE_LAG_MAX, b - P.PAUSE_LEAD), atol=1e-6)


def test_the_tail_margin_is_in_decibels_over_the_pause_median():
    a, b = _smoothed_run(40, 90)
    z = _silence_logits(120, [(40, 90)])
    step = P.PAUSE_TAIL_DB * np.log(10) / 10             # the margin in nats
    for over, held in ((0.9 * step, False), (1.1 * step, True)):
        lv = _tail_level(120, a, 0)
        lv[a + P.PAUSE_LAG] = -10.0 + over              # one frame just under / over the margin
        gate = P.pause_gate(z, lv)[a + P.PAUSE_LAG]
        assert (gate > 0) == held


def test_the_pause_level_is_its_quiet_frames_not_a_click_in_it():
    # a click later in the pause (8 of its frames at -3) must not raise the pause's own level
    # (the median of its frames past the cap; a mean would be -8.2 and end the tail at once)
    a, b = _smoothed_run(40, 90)
    z = _silence_logits(120, [(40, 90)])
    lv = _tail_level(120, a, 0)
    tail = P.PAUSE_LAG + 3
    lv[a:a + tail] = -8.5                                # 6.5 dB over the floor: still sounding
    lv[a + 20:a + 28] = -3.0
    got = P.pause_gate(z, lv)
    assert np.allclose(got, _expected_gate(120, a + tail, b - P.PAUSE_LEAD), atol=1e-6)


def test_a_tail_before_the_clip_end_is_held_even_when_it_is_most_of_the_pause():
    T, n = 120, 12                                       # a clip cut 120 ms after its last word
    z = _silence_logits(T, [(T - n, T)])
    a = _smoothed_run(T - n, T)[0]
    tail = P.PAUSE_LAG_MAX + 1                           # sounding over most of the pause
    assert 2 * tail > T - a
    got = P.pause_gate(z, _tail_level(T, a, tail))
    assert np.allclose(got, _expected_gate(T, a + P.PAUSE_LAG_MAX, T), atol=1e-6)


def test_the_level_must_be_one_value_per_frame():
    z = _silence_logits(120, [(40, 90)])
    for bad in (np.zeros(119), np.zeros(121), np.zeros((120, 65))):
        with pytest.raises(ValueError, match="level must be"):
            P.pause_gate(z, bad)


def test_a_pause_that_opens_the_clip_ignores_the_level():
    z = _silence_logits(100, [(0, 30)])
    lv = np.zeros(100)
    lv[:40] = 5.0                  # louder over the opening pause than anywhere after it
    assert np.array_equal(P.pause_gate(z, lv), P.pause_gate(z))


def test_to_dense_keeps_the_word_tail_with_the_level():
    o = outputs(120)
    o["v"][:, C["Ah"]] = 0.8
    o["a"][:, C["Ah"]] = 0.9
    o["z"] = _silence_logits(120, [(40, 90)])
    a, _ = _smoothed_run(40, 90)
    lv = _tail_level(120, a, P.PAUSE_LAG + P.PAUSE_RAMP + 2)
    with_level = P.to_dense(o, np.full(29, 0.5), level=lv)
    assert np.allclose(with_level[:, C["Ah"]], 0.8 * P.pause_gate(o["z"], lv), atol=1e-5)
    without = P.to_dense(o, np.full(29, 0.5))
    t = a + P.PAUSE_LAG + 1                  # at rest without the level, the vowel's tail with it
    assert without[t, C["Ah"]] == 0 and with_level[t, C["Ah"]] > 0.79


def test_the_pipeline_gives_the_pause_gate_the_clips_level(flite_sentence):
    # "... the moon, and ...": the comma's pause starts while "moon"'s N still sounds, so the
    # curves with and without the level differ there; what the pipeline ships is the former
    from visemenet_core import features, pipeline
    x = flite_sentence.samples
    f = features.compute(x)
    eng = pipeline.get_engine()
    out = eng.run(f, outputs=("groups", "activations", "values", "jali"))
    with_level = P.to_dense(out, eng.model.thresholds, eng.model.closures, level=features.level(f))
    without = P.to_dense(out, eng.model.thresholds, eng.model.closures)
    assert np.abs(with_level - without).max() > 0.1
    shipped = pipeline.animate(x, 16000, keys=False).dense
    assert np.abs(shipped - with_level).max() < 1e-4
