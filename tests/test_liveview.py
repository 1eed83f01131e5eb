"""Live view and the first hour: loop taps, a Rerun recording of a 5 s demo read back with
Rerun's own API, ``demo --all-frames`` + ``export`` as the docs write them, the figures'
legends and titles, cameras.png of a run without images, and clear errors without a display."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from vergence.analysis.figures import camera_overlay, profile_figure
from vergence.cli import app
from vergence.config import config_from_dict
from vergence.record import RunFile
from vergence.runner import run_config
from vergence.systems.base import System
from vergence.taps import FrameEvent, LoopTap

runner = CliRunner()


class CountingTap:
    def __init__(self) -> None:
        self.system: System | None = None
        self.events: list[FrameEvent] = []
        self.reason = ""

    def start(self, system: System) -> None:
        self.system = system

    def frame(self, event: FrameEvent) -> None:
        self.events.append(event)

    def close(self, reason: str) -> None:
        self.reason = reason


def _cfg(**sections: Any) -> Any:
    d: dict[str, Any] = {"name": "t", "run": {"duration": 0.5, "render": False},
                         "target": {"trajectory": "static"}, "tracker": {"kind": "oracle"}}
    d.update(sections)
    return config_from_dict(d, "t")


def test_taps_see_every_frame_and_the_end(tmp_path: Path) -> None:
    tap = CountingTap()
    assert isinstance(tap, LoopTap)
    res = run_config(_cfg(), tmp_path / "r.h5", taps=[tap])
    ev = tap.events
    assert tap.system is not None and tap.reason == "finished"
    assert len(ev) == res.frames == 15
    assert [e.index for e in ev] == list(range(15))
    assert ev[0].in_use is None and ev[1].in_use is not None  # one frame of latency
    assert ev[1].in_use.t == pytest.approx(ev[0].t)  # type: ignore[union-attr]
    assert all(e.usable for e in ev[1:]) and np.isfinite(ev[3].truth).all()
    assert ev[3].state.t == pytest.approx(ev[3].t)
    rf = RunFile(tmp_path / "r.h5")
    assert np.allclose(rf.frame["fitness"], [e.estimate.fitness for e in ev])


def test_static_run_figure_and_missing_images(tmp_path: Path) -> None:
    run_config(_cfg(), tmp_path / "s.h5")
    rf = RunFile(tmp_path / "s.h5")
    fig = profile_figure(rf)
    a0, a1 = fig.axes[0], fig.axes[1]
    assert "ω" not in a0.get_title() and "static target" in a0.get_title()
    assert "fitness" in a1.get_ylabel() and "M0" not in a0.get_ylabel()
    labels = [t.get_text() for t in a1.get_legend().get_texts()]
    assert "feedback cut" not in labels
    for ax in fig.axes:  # legends sit outside the plotting area
        assert ax.get_legend().get_window_extent().x0 >= ax.get_window_extent().x1
    assert camera_overlay(rf, tmp_path / "cameras.png") is None
    assert not (tmp_path / "cameras.png").exists()
    # a run that loses the target shows the cut
    run_config(_cfg(target={"trajectory": "static", "hide": [0.2, 0.3]},
                    run={"duration": 0.5, "render": False}), tmp_path / "h.h5")
    fig = profile_figure(RunFile(tmp_path / "h.h5"))
    assert "feedback cut" in [t.get_text() for t in fig.axes[1].get_legend().get_texts()]


def test_no_display_is_one_clear_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    for opt in ("--rerun", "--mujoco-viewer"):
        r = runner.invoke(app, ["demo", "--duration", "0.1", "--out", str(tmp_path), opt])
        assert r.exit_code == 2, r.output
        if opt == "--rerun" and importlib.util.find_spec("rerun") is None:
            # without the optional extra that is what stops it, as clearly
            assert "optional extra" in r.output and "[viz]" in r.output, r.output
            continue
        assert "needs a display" in r.output and "--rerun-save" in r.output
    assert not list(tmp_path.iterdir())  # stopped before the run


# --- Rerun (optional extra) -------------------------------------------------------------
def _read_rrd(path: Path) -> tuple[set[str], dict[str, set[int]], float]:
    """Entities, the ``frame`` indices logged per entity, and the last ``sim_time`` (s), read
    with Rerun's own reader."""
    from rerun.chunk import RrdReader

    frames: dict[str, set[int]] = {}
    ents: set[str] = set()
    t_last = 0.0
    for c in RrdReader(path).stream().to_chunks():
        ents.add(c.entity_path)
        if "frame" in c.timeline_names:
            rb = c.to_record_batch()
            frames.setdefault(c.entity_path, set()).update(rb.column("frame").to_pylist())
            ns = rb.column("sim_time").cast("int64").to_pylist()  # a duration timeline, ns
            t_last = max([t_last, *(v * 1e-9 for v in ns)])
    return ents, frames, t_last


def test_rerun_recording_of_a_5s_demo_and_its_export(tmp_path: Path) -> None:
    pytest.importorskip("rerun", reason="rerun-sdk not installed (pip install -e '.[viz]')")
    rrd = tmp_path / "demo.rrd"
    r = runner.invoke(app, ["demo", "--tracker", "oracle", "--duration", "5", "--all-frames",
                            "--out", str(tmp_path), "--rerun-save", str(rrd)])
    assert r.exit_code == 0, r.output
    ents, frames, t_last = _read_rrd(rrd)
    for e in ("/world/cameras/left/image", "/world/cameras/right/image",
              "/world/cameras/left/image/estimate", "/world/cameras/right/image/truth",
              "/world/target/truth", "/world/target/estimate", "/world/frames/hand",
              "/world/robot/link4/geom4", "/plots/fitness", "/plots/joints/head/q9",
              "/plots/joints/arm/q1"):
        assert e in ents, (e, sorted(ents))
    assert len([e for e in ents if e.startswith("/world/robot/")]) >= 10
    assert frames["/world/cameras/left/image"] == set(range(150))  # 5 s at 30 frames/s
    assert frames["/plots/joints/arm/q1"] == set(range(150))
    assert t_last == pytest.approx(149 / 30, abs=2e-3)
    # the same demo run exports as docs/offline_tracking.md writes it
    run_dir = next(tmp_path.glob("demo-*"))
    r = runner.invoke(app, ["export", str(run_dir / "run.h5"), str(tmp_path / "exported"), "--images"])
    assert r.exit_code == 0, r.output
    assert len(list((tmp_path / "exported/left").glob("*.png"))) == 150
    assert json.loads((tmp_path / "exported/rig.json").read_text())["fps"] == 30.0


def test_rerun_on_track_and_capture(tmp_path: Path) -> None:
    pytest.importorskip("rerun", reason="rerun-sdk not installed (pip install -e '.[viz]')")
    from test_capture import _rig, _video

    from vergence.vision.rigfile import write_rig

    n = 6
    for side in ("l", "r"):
        _video(tmp_path / f"{side}.avi", 30.0, [40 * k % 250 for k in range(n)])
    rig = write_rig(_rig(), tmp_path / "rig.json")
    rrd = tmp_path / "cap.rrd"
    r = runner.invoke(app, ["capture", str(tmp_path / "l.avi"), str(tmp_path / "r.avi"), "--out",
                            str(tmp_path / "seq"), "--rig", str(rig), "--track", "--tracker", "blobs",
                            "--rerun-save", str(rrd)])
    assert r.exit_code == 0, r.output
    ents, frames, _ = _read_rrd(rrd)
    assert frames["/world/cameras/left/image"] == set(range(n))
    assert frames["/plots/fitness"] == set(range(n)) and "/world/cameras/right" in ents
    rrd2 = tmp_path / "track.rrd"
    r = runner.invoke(app, ["track", str(tmp_path / "seq/left"), str(tmp_path / "seq/right"),
                            "--rig", str(tmp_path / "seq/rig.json"), "--tracker", "blobs",
                            "--out", str(tmp_path / "p.csv"), "--rerun-save", str(rrd2)])
    assert r.exit_code == 0, r.output
    _, frames, _ = _read_rrd(rrd2)
    assert frames["/world/cameras/right/image"] == set(range(n))
    bad = runner.invoke(app, ["track", str(tmp_path / "seq/left"), str(tmp_path / "seq/right"),
                              "--rig", str(tmp_path / "seq/rig.json"), "--rerun-save",
                              str(tmp_path / "x.txt")])
    assert bad.exit_code == 2 and ".rrd" in bad.output
