"""Exports: Rhubarb TSV/JSON mouth cues and Moho switch files, through the `visemenet export` CLI."""
import json

import numpy as np
import pytest

from visemenet_core import exporters, rigmap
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
    # at 24 fps the closure starts 0.8 into frame 5 (0-based 4): frame 6 is the first it covers most
    assert out.read_text().splitlines()[1:3] == ["1 rest", "6 MBP"]


def test_moho_keeps_a_closure_shorter_than_a_frame():
    """A 30 ms closure between two 24 fps frames' starts shows on a frame of its own (before
    round 29 the later of two cues in one frame showed, and the closure was lost)."""
    d = np.zeros((100, len(CHANNELS)), np.float32)
    d[10:40, CHANNELS.index("Ah")] = 0.9
    d[42:45, CHANNELS.index("MBP")] = 1.0             # 0.42-0.45 s: inside frame 10 (0.417-0.458),
    d[45:80, CHANNELS.index("Eh")] = 0.9              # and the next shape starts in it too
    a = Animation(dense=d)
    assert any(c[2] == "A" for c in exporters.mouth_cues(a))
    lines = exporters.to_moho(a, fps=24.0).splitlines()
    assert "11 A" in lines                            # 1-based frame 11 = 0-based 10
    frames = [int(ln.split()[0]) for ln in lines[1:]]
    assert frames == sorted(set(frames))               # one shape per frame, in order


def test_cli_errors(tmp_path, capsys):
    assert main(["export", str(tmp_path / "missing.json"), "--format", "moho", "-o", str(tmp_path / "x")]) == 2
    assert "file not found" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["export", "a.json", "--format", "nope", "-o", "x"])


def test_live_link_face_csv(tmp_path):
    """61 columns after Timecode and BlendShapeCount, one row per frame at 60 fps by default; the
    lips close (MouthClose or the presses) during the M/B/P run, the jaw opens on Ah, and nothing
    the lip sync does not drive (eyes, head) moves."""
    src, out = tmp_path / "a.json", tmp_path / "face.csv"
    a = anim()
    a.dense[:, CHANNELS.index("JA")] = a.dense[:, CHANNELS.index("LI")] = 0.5    # neutral style
    a.to_json(str(src))
    assert main(["export", str(src), "--format", "livelink-csv", "-o", str(out)]) == 0
    lines = out.read_text().splitlines()
    head = lines[0].split(",")
    assert head[:4] == ["Timecode", "BlendShapeCount", "EyeBlinkLeft", "EyeLookDownLeft"]
    assert len(head) == 2 + 61 and head[-1] == "RightEyeRoll"
    rows = [ln.split(",") for ln in lines[1:]]
    assert len(rows) == 2 * 60 + 1                       # frames 0 .. 120 of a 2 s sound
    assert rows[0][0] == "00:00:00:00.000" and rows[61][0] == "00:00:01:01.000"
    assert all(r[1] == "61" and len(r) == len(head) for r in rows)
    v = np.array([[float(x) for x in r[2:]] for r in rows])
    col = {n: i - 2 for i, n in enumerate(head)}
    closure = v[:, [col["MouthClose"], col["MouthPressLeft"], col["MouthRollLower"]]].max(1)
    assert closure[21] > 0.3 and closure[int(0.7 * 60)] < closure[21]    # in MBP (0.35 s), not in Ah
    assert v[int(0.7 * 60), col["JawOpen"]] > 0.3 and v[21, col["JawOpen"]] < v[int(0.7 * 60), col["JawOpen"]]
    assert np.all(v[:, col["EyeBlinkLeft"]] == 0) and np.all(v[:, col["HeadYaw"]] == 0)
    assert v.min() >= 0 and v.max() <= 1


def test_rig_json_per_frame_values(tmp_path):
    """The rig's own names (a template given by name or by file path), one row per frame at --fps;
    the values follow the curves: the closure shape peaks in the M/B/P run."""
    src, out = tmp_path / "a.json", tmp_path / "rig.json"
    anim().to_json(str(src))
    assert main(["export", str(src), "--format", "rig-json", "--template", "oculus15", "--fps", "30",
                 "-o", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["format"] == "visemenet.rig_frames/1" and d["template"] == "oculus15" and d["fps"] == 30
    assert "PP" in d["names"] and len(d["frames"]) == 61
    assert all(len(r) == len(d["names"]) for r in d["frames"])
    pp = np.array([r[d["names"].index("PP")] for r in d["frames"]])
    assert pp[10] > 0.5 and pp[int(0.7 * 30)] < 0.2
    # a template file path works the same, and matches the named template
    path = exporters.rigmap.get("oculus15").path
    out2 = tmp_path / "rig2.json"
    assert main(["export", str(src), "--format", "rig-json", "--template", path, "--fps", "30",
                 "-o", str(out2)]) == 0
    assert json.loads(out2.read_text())["frames"] == d["frames"]


def test_rig_json_bad_template_is_one_line(tmp_path, capsys):
    src = tmp_path / "a.json"
    anim().to_json(str(src))
    assert main(["export", str(src), "--format", "rig-json", "--template", "no_such_rig",
                 "-o", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert "no_such_rig" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "r.json").exists()


def _between_frames_closure():
    """1 s at 100 fps: Ah, then a lip closure at full contact 0.43-0.45 s (between the 24 fps
    frames at 0.417 and 0.458 s), then Eh."""
    d = np.zeros((100, len(CHANNELS)), np.float32)
    d[10:40, CHANNELS.index("Ah")] = 0.9
    d[41:48, CHANNELS.index("MBP")] = [0.4, 0.8, 1.0, 1.0, 1.0, 0.8, 0.4]
    d[48:80, CHANNELS.index("Eh")] = 0.9
    return Animation(dense=d)


def test_rig_json_frames_reach_a_closure_between_frames():
    """Per-frame values keep a closure's full contact on the nearer frame (jali: MBP), and a 2D
    chart's frames are one shape each (rhubarb: one-hot, the closure on a frame)."""
    a = _between_frames_closure()
    jali = rigmap.get("jali")
    v = exporters.frame_values(a, jali, 24.0)
    assert v[:, jali.targets.index("MBP")].max() == pytest.approx(1.0)
    rh = rigmap.get("rhubarb")
    h = exporters.frame_values(a, rh, 24.0)
    assert set(np.unique(h)) <= {0.0, 1.0} and np.all(h.sum(axis=1) == 1.0)
    assert h[:, rh.targets.index("A")].sum() >= 1
