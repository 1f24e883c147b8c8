"""Tempo perturbation and time masks of the training crops (training/tempo.py, train.Sampler)."""
import numpy as np
import pytest

from visemenet_core.training.tempo import draw_positions, gather_features
from visemenet_core.training.train import Data, Sampler


def _ramp_stream(n=2000):
    """A stream whose feature 0 is the frame index and whose targets are the frame index too, so
    a crop shows exactly where it read."""
    rng = np.random.default_rng(0)
    feats = rng.normal(size=(n, 65)).astype(np.float32)
    feats[:, 0] = np.arange(n)
    idx = np.arange(n)
    return Data(feats, idx % 21, np.tile(idx[:, None], (1, 31)).astype(np.float32),
                np.tile((idx % 2)[:, None], (1, 29)).astype(np.float32),
                np.tile(idx[:, None], (1, 76)).astype(np.float32), np.array([0, n]), ["u"])


def test_crops_read_the_stream_at_their_rate():
    d = _ramp_stream()
    p = draw_positions(np.random.default_rng(1), d.n_frames, 100, 64, 0.25)
    assert p.rates.min() >= 1 / 1.25 - 1e-9 and p.rates.max() <= 1.25 + 1e-9
    assert p.rates.min() < 0.9 and p.rates.max() > 1.1           # both ways, not one
    f = gather_features(d.feats, p)
    # a linear ramp interpolates exactly: frame i of crop b is at start_b + i * rate_b
    pos = f[:, :, 0]
    assert np.allclose(np.diff(pos, axis=1), p.rates[:, None], atol=1e-3)
    assert np.abs(p.nearest - pos).max() <= 0.5 + 1e-3               # the nearest frame
    assert pos.max() <= d.n_frames - 1


def test_rate_one_is_whole_frames_and_the_old_crops():
    d = _ramp_stream()
    p = draw_positions(np.random.default_rng(3), d.n_frames, 200, 16, 0.0)
    assert np.all(p.rates == 1) and np.all(p.frac == 0)
    assert np.array_equal(p.lower, p.nearest)
    # the crops of an unperturbed sampler: random starts, consecutive frames
    starts = np.random.default_rng(3).integers(0, d.n_frames - 200, 16)
    assert np.array_equal(p.lower, starts[:, None] + np.arange(200)[None, :])


def test_sampler_targets_follow_the_tempo():
    d = _ramp_stream()
    b = Sampler(d, 120, 32, 0, tempo=0.3)()
    x, groups, rig, lmk = b.feats, b.groups, b.rig, b.lmk
    pos = x[:, :, 0].numpy()                                   # where each frame read the audio
    near = rig[:, :, 0].numpy()                                # where it read its targets
    assert np.abs(near - pos).max() <= 0.5 + 1e-3              # the nearest frame
    assert np.array_equal(groups.numpy(), near.astype(int) % 21)
    assert np.array_equal(lmk[:, :, 0].numpy(), near)
    spans = x[:, -1, 0].numpy() - x[:, 0, 0].numpy()
    assert spans.max() > 119 * 1.15 and spans.min() < 119 / 1.15    # faster and slower crops


def test_time_mask_hides_one_span_and_keeps_the_targets():
    d = _ramp_stream()
    plain = Sampler(d, 100, 32, 7)()
    masked = Sampler(d, 100, 32, 7, time_mask=12)()
    for name in ("groups", "rig", "act", "lmk", "silver", "distil_factor"):   # the targets
        assert np.array_equal(getattr(plain, name).numpy(), getattr(masked, name).numpy())
    assert plain.teacher_feats is None and masked.teacher_feats is None
    hidden = (masked[0].numpy() == 0).all(axis=2)
    assert np.array_equal(masked[0].numpy()[~hidden], plain[0].numpy()[~hidden])
    widths = hidden.sum(axis=1)
    assert widths.max() <= 12 and widths.max() >= 8            # up to 12, drawn per crop
    for row in hidden:                                         # one consecutive span
        on = np.flatnonzero(row)
        assert len(on) == 0 or on[-1] - on[0] + 1 == len(on)


def test_negative_tempo_is_refused():
    with pytest.raises(ValueError, match="tempo"):
        draw_positions(np.random.default_rng(0), 100, 10, 2, -0.1)
