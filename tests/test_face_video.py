"""`vergence track --model face` on a monocular image sequence made from a real face photo."""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np
from typer.testing import CliRunner

from vergence.cli import app
from vergence.vision.offline import read_rows

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from face_video import MODEL_HALF_W_PX, make_video


def test_track_model_face_on_a_photo_sequence(tmp_path) -> None:
    frames, centre, scale, _ = make_video(16, seed=1)
    d = tmp_path / "frames"
    d.mkdir()
    for k, f in enumerate(frames):
        cv2.imwrite(str(d / f"{k:03d}.png"), cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    out = tmp_path / "face.csv"
    res = CliRunner().invoke(
        app,
        ["track", str(d), "--model", "face", "--hfov", "60", "--out", str(out), "--seed", "2"],
        env={"COLUMNS": "200"},
    )
    assert res.exit_code == 0, res.output
    assert "one camera" in res.output
    rows = read_rows(out)
    assert len(rows) == 16
    valid = np.array([r["valid"] for r in rows]) > 0.5
    assert valid[4:].mean() >= 0.8
    uv = np.array([[r["u"], r["v"]] for r in rows])
    err = np.linalg.norm(uv - centre, axis=1) / (2 * MODEL_HALF_W_PX * scale)
    # on the face, not on the flag or the shuttle: the centre within a third of the face
    # width (measured 0.27 here: the model also fits the face with the forehead at a larger
    # size; benchmarks/face_video.py gives the figures against the 10 % target)
    assert np.median(err[4:]) < 0.35
    # a stereo pair, or an unknown model, is a clear error
    bad = CliRunner().invoke(app, ["track", str(d), str(d), "--model", "face"])
    assert bad.exit_code == 2 and "one source" in bad.output
    bad = CliRunner().invoke(app, ["track", str(d), "--model", "nose"])
    assert bad.exit_code == 2 and "marker or face" in bad.output
    bad = CliRunner().invoke(app, ["track", str(d)])
    assert bad.exit_code == 2 and "--rig" in bad.output
