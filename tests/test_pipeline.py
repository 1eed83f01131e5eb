"""The pipelined loop (rendering and tracking on a second thread, ``run.pipeline``) gives the
same run as the loop on one thread; the two-stage capture gives the same bytes on any thread."""

from __future__ import annotations

import sys
import threading
from pathlib import Path

import h5py
import numpy as np
import pytest

from vergence.config import config_from_dict
from vergence.runner import ClosedLoop, run_config


def _datasets(path: Path) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    with h5py.File(path) as f:
        f.visititems(lambda n, o: out.__setitem__(n, o[()]) if isinstance(o, h5py.Dataset) else None)
    return out


@pytest.mark.parametrize("kind", ["rmga", "blobs"])
def test_pipelined_run_equals_serial_run(tmp_path: Path, kind: str) -> None:
    base = {"name": "pipe", "target": {"trajectory": "lateral", "amplitude": 0.1, "omega": 2.0},
            "tracker": {"kind": kind}, "record": {"save_frames": True}}
    runs = {}
    switch = sys.getswitchinterval()
    # one thread; pipelined with the images rendered on the loop's thread (default) and on the
    # tracker's thread (two-stage capture)
    for key, pipe, where in (("serial", False, "loop"), ("loop", True, "loop"),
                             ("tracker", True, "tracker")):
        cfg = config_from_dict({**base, "run": {"duration": 0.7, "pipeline": pipe,
                                                "pipeline_render": where}})
        res = run_config(cfg, tmp_path / f"{key}.h5")
        assert res.stop_reason == "finished"
        runs[key] = _datasets(tmp_path / f"{key}.h5")
        assert sys.getswitchinterval() == switch  # the loop's GIL setting is undone after a run
    serial = runs["serial"]
    assert len(serial["frame/t"]) == 21  # every frame has its row, the last ones included
    for key in ("loop", "tracker"):
        piped = runs[key]
        assert serial.keys() == piped.keys()
        for name, a in serial.items():
            if name.endswith("track_s"):
                continue  # wall-clock seconds
            b = piped[name]
            same = (np.array_equal(a, b, equal_nan=True) if a.dtype.kind in "fiub"
                    else bool((a == b).all()))
            assert same, f"{name} differs between the pipelined ({key} renders) and the one-thread loop"


def test_two_stage_capture_same_bytes_on_another_thread() -> None:
    cfg = config_from_dict({"name": "cap", "tracker": {"kind": "rmga"}, "run": {"duration": 0.1}})
    loop = ClosedLoop(cfg)
    try:
        src = loop.system.source
        exposure = src.expose()  # type: ignore[attr-defined]
        here = src.develop(exposure)  # type: ignore[attr-defined]
        assert loop.world is not None
        loop.world.data.qpos[:] += 0.05  # the world moves on; the exposure does not
        loop.world.forward()
        there: list = []
        th = threading.Thread(target=lambda: (there.append(src.develop(exposure)),
                                              src.close_thread()))  # type: ignore[attr-defined]
        th.start()
        th.join()
        assert np.array_equal(here.left, there[0].left)
        assert np.array_equal(here.right, there[0].right)
        assert here.left.std() > 1  # a real image, not a blank one
    finally:
        loop.close()
