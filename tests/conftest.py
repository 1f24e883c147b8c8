import os
import subprocess

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="session")
def flite_sentence(tmp_path_factory):
    """A real TTS sentence (flite slt, 16 kHz) with flite's exact phone timings."""
    from visemenet_core.training.tts import Voice, synthesize
    return synthesize(Voice("flite", "slt"), "Bob made a map of the moon, and we saw it.")


def tone(freq_hz, rate, seconds=0.5, amp=0.5):
    t = np.arange(int(rate * seconds)) / rate
    return (amp * np.sin(2 * np.pi * freq_hz * t)).astype(np.float32)
