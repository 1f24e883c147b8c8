import importlib.util
import os
import shutil
import subprocess

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# What the README test command (scripts/test.sh -> scripts/setup.sh) installs. A missing one is an
# error, not a silently skipped module (set VISEMENET_ALLOW_MISSING_TEST_DEPS=1 to let a partial
# set-up run, its tests then skip or fail on their own).
TEST_MODULES = ("torch", "python_speech_features", "pocketsphinx", "scipy", "soundfile", "soxr", "bpy")
TEST_PROGRAMS = ("flite", "festival", "espeak-ng", "sox")
TEST_FILES = ("/usr/share/asterisk/sounds/en/pbx-invalidpark.wav",)


def missing_test_dependencies():
    return ([f"python module {m}" for m in TEST_MODULES if importlib.util.find_spec(m) is None]
            + [f"program {p}" for p in TEST_PROGRAMS if shutil.which(p) is None]
            + [f"file {f}" for f in TEST_FILES if not os.path.exists(f)])


def pytest_configure(config):
    if os.environ.get("VISEMENET_ALLOW_MISSING_TEST_DEPS") == "1":
        return
    missing = missing_test_dependencies()
    if missing:
        raise pytest.UsageError("test dependencies missing (run `bash scripts/setup.sh`, or set "
                                "VISEMENET_ALLOW_MISSING_TEST_DEPS=1): " + ", ".join(missing))


@pytest.fixture(scope="session")
def flite_sentence(tmp_path_factory):
    """A real TTS sentence (flite slt, 16 kHz) with flite's exact phone timings."""
    from visemenet_core.training.tts import Voice, synthesize
    return synthesize(Voice("flite", "slt"), "Bob made a map of the moon, and we saw it.")


def tone(freq_hz, rate, seconds=0.5, amp=0.5):
    t = np.arange(int(rate * seconds)) / rate
    return (amp * np.sin(2 * np.pi * freq_hz * t)).astype(np.float32)
