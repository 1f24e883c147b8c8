"""voicewarp: the feature-space voice variation used in training."""
import numpy as np
import pytest

from visemenet_core import features as F
from visemenet_core.training import voicewarp as W

T = np.arange(16000) / 16000.0


def _voice(formant_scale: float) -> np.ndarray:
    """1 s of a 120 Hz harmonic source through three formants (500, 1500, 2500 Hz) scaled by
    formant_scale: the same vowel from a longer or shorter vocal tract."""
    x = np.zeros_like(T)
    for h in range(1, 66):
        f = 120.0 * h
        amp = sum(np.exp(-0.5 * ((f - fm * formant_scale) / (80 * formant_scale)) ** 2)
                  for fm in (500, 1500, 2500)) + 0.01
        x += amp * np.sin(2 * np.pi * f * T)
    return 0.1 * x


def test_alpha_one_is_identity():
    a = F.compute(_voice(1.0))
    assert np.abs(W.warp(a, 1.0) - a).max() < 1e-4


@pytest.mark.parametrize("alpha", [0.88, 1.12])
def test_warp_moves_features_towards_the_shifted_voice(alpha):
    a, b = F.compute(_voice(1.0)), F.compute(_voice(alpha))
    w = W.warp(a, alpha)
    for s in (slice(1, 13), slice(13, 39), slice(39, 65)):      # MFCC, log mel, centroids
        assert np.abs(w[:, s] - b[:, s]).mean() < 0.6 * np.abs(a[:, s] - b[:, s]).mean()


def test_tilt_and_gain():
    a = F.compute(_voice(1.0))
    w = W.warp(a, 1.0, tilt=1.0, gain=0.5)
    d = (w - a)[:, 13:39].mean(0)
    assert d[-1] - d[0] == pytest.approx(1.0, abs=1e-3)        # low -> high band slope
    assert d.mean() == pytest.approx(0.5, abs=1e-3)
    assert np.allclose(w[:, 0], a[:, 0] + 0.5, atol=1e-4)      # c0 is the log energy


def test_sampler_warps_features_only():
    from visemenet_core.training.corpus.dataset import Utterance
    from visemenet_core.training.train import Sampler, stack_utterances
    rng = np.random.default_rng(0)
    n = 600
    feats = F.compute(_voice(1.0))[:100]
    feats = np.tile(feats, (6, 1))[:n]
    utt = Utterance(feats, rng.integers(0, 21, n), rng.random((n, 31)), rng.random((n, 29)) > 0.5,
                    rng.random((n, 76)), "u0")
    data = stack_utterances([utt])
    with pytest.raises(ValueError, match="normalisation"):
        Sampler(data, 50, 4, 0, warp=0.1)
    mean, std = data.feats.mean(0), data.feats.std(0) + 1e-3
    data.feats = (data.feats - mean) / std
    data.norm_mean, data.norm_std = mean, std
    plain = Sampler(data, 50, 4, 0)()
    warped = Sampler(data, 50, 4, 0, warp=0.1, tilt=0.5)()
    assert not np.allclose(plain[0].numpy(), warped[0].numpy())
    for name in ("groups", "rig", "act", "lmk", "silver", "distil_factor"):   # same crops, same targets
        assert np.array_equal(getattr(plain, name).numpy(), getattr(warped, name).numpy())
