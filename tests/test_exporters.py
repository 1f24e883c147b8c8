"""Exports: Rhubarb TSV/JSON mouth cues and Moho switch files, through the `visemenet export` CLI."""
import json

import numpy as np
import pytest

from visemenet_core import exporters
from visemenet_core.result import Animation
from visemenet_core.cli import main
from visemenet_core.schema import CHANNELS


def anim():
    d = np.zeros((200, len(CHANNELS)), np.float32)       # 2 s at 100 fps
    d[20:50, CHANNELS.index("MBP")] = 1.0                 # A  0.20-0.50
    d[50:90, CHANNELS.index("Ah")] = 0.9                  # D  0.50-0.90
    d[90:120, CHANNELS.index("FV")] = 1.0                 # G  0.90-1.20
    d[120:150, CHANNELS.index("U")] = 0.8                 # F  1.20-1.50
    return Animation(d, source="clip.wav")


def test_cues():
    assert exporters.mouth_cues(anim()) == [(0.0, 0.2, "X"), (0.2, 0.5, "A"), (0.5, 0.9, "D"),
                                            (0.9, 1.2, "G"), (1.2, 1.5, "F"), (1.5, 2.0, "X")]


def test_cli_formats(tmp_path):
    src = tmp_path / "a.json"
    anim().to_json(str(src))
    out = tmp_path / "o.tsv"
    assert main(["export", str(src), "--format", "rhubarb-tsv", "-o", str(out)]) == 0
    lines = out.read_text().splitlines()
    assert lines[:3] == ["0.00\tX", "0.20\tA", "0.50\tD"] and lines[-1] == "2.00\tX"
    out = tmp_path / "o.json"
    assert main(["export", str(src), "--format", "rhubarb-json", "-o", str(out)]) == 0
    j = json.loads(out.read_text())
    assert j["metadata"] == {"soundFile": "clip.wav", "duration": 2.0}
    assert j["mouthCues"][1] == {"start": 0.2, "end": 0.5, "value": "A"}
    out = tmp_path / "o.dat"
    assert main(["export", str(src), "--format", "moho", "-o", str(out), "--fps", "25"]) == 0
    assert out.read_text().splitlines()[:4] == ["MohoSwitch1", "1 X", "6 A", "13 D"]
    assert main(["export", str(src), "--format", "moho", "-o", str(out), "--preston-blair"]) == 0
    assert out.read_text().splitlines()[1:3] == ["1 rest", "5 MBP"]


def test_cli_errors(tmp_path, capsys):
    assert main(["export", str(tmp_path / "missing.json"), "--format", "moho", "-o", str(tmp_path / "x")]) == 2
    assert "file not found" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["export", "a.json", "--format", "nope", "-o", "x"])
