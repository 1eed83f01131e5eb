"""Every stop leaves a complete-as-possible run file (issue 11 item 1): SIGINT and SIGTERM end
a `vergence run` cleanly (exit 130 / 143, one line naming the file, everything up to the stop
written); SIGKILL loses at most the last second of rows. Each test kills a real subprocess."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from vergence.record import RunFile

LONG = 'name = "long"\n[run]\nduration = 120.0\nrender = false\n'
CLI = [sys.executable, "-c", "from vergence.cli import app; app()"]


def wait_for(pred, timeout: float = 60.0) -> None:
    t0 = time.monotonic()
    while not pred():
        if time.monotonic() - t0 > timeout:
            raise AssertionError("timed out")
        time.sleep(0.02)


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_ends_cli_run_cleanly(tmp_path: Path, sig: signal.Signals, code: int) -> None:
    cfg = tmp_path / "long.toml"
    cfg.write_text(LONG)
    out = tmp_path / "runs"
    p = subprocess.Popen([*CLI, "run", str(cfg), "--out", str(out), "--no-figures"],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         env={**os.environ, "COLUMNS": "200"})
    try:
        wait_for(lambda: any(out.glob("*/run.h5")))
        # the first rows reach the file (0.5 s wall-clock flush) once the loop runs: on a
        # loaded machine that can be seconds after the file is made
        f = next(out.glob("*/run.h5"))
        size0 = f.stat().st_size
        wait_for(lambda: f.stat().st_size > size0)
        time.sleep(1.2)
        p.send_signal(sig)
        text, _ = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == code, text
    path = next(out.glob("*/run.h5"))
    last = text.strip().splitlines()[-1]
    assert f"stopped by {sig.name}" in last and str(path) in last, text
    assert "Traceback" not in text
    rf = RunFile(path)
    assert not rf.complete
    assert rf.attrs["stop_reason"].startswith(f"stopped by {sig.name} at t = ")
    sim_s = float(rf.attrs["sim_s"])
    t = rf.tick["t"]
    assert sim_s > 0 and len(t) > 0  # it got going (how far depends on the machine's load)
    # everything up to the stop is in the file: the last recorded tick (1 in 5) and frame
    assert sim_s - t[-1] <= 5e-3 + 1e-9
    assert sim_s - rf.frame["t"][-1] <= 1 / 30 + 1e-9
    assert float(rf.attrs["wall_s"]) > 0


CHILD = """
import sys, time
from vergence.config import config_from_dict
from vergence.runner import run_config
cfg = config_from_dict({"run": {"duration": 120.0, "render": False}, "record": {"every": 20}})
run_config(cfg, sys.argv[1], progress=lambda t: print(time.monotonic(), t, flush=True))
"""


def test_sigkill_loses_at_most_the_last_second(tmp_path: Path) -> None:
    path = tmp_path / "killed.h5"
    p = subprocess.Popen([sys.executable, "-c", CHILD, str(path)], stdout=subprocess.PIPE, text=True)
    seen: list[tuple[float, float]] = []  # (monotonic wall clock, simulated time) per frame

    def read() -> None:
        assert p.stdout is not None
        for line in p.stdout:
            parts = line.split()
            if len(parts) == 2:  # the kill can cut the last line short
                seen.append((float(parts[0]), float(parts[1])))

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        wait_for(lambda: bool(seen))
        time.sleep(2.5)
        killed_at = time.monotonic()
        p.kill()
        p.wait(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
    reader.join(timeout=5)
    rf = RunFile(path)
    assert not rf.complete and rf.attrs["stop_reason"] == "running"
    # simulated time the child had reached one second (wall clock) before it was killed
    before = [t for w, t in seen if w <= killed_at - 1.0]
    assert before, "the run did not get going"
    # (one tick in 20 is recorded: 2000 rows, the size-based flush, take 40 s to pile up)
    t = rf.tick["t"]
    assert len(t) > 0 and t[-1] >= before[-1] - 0.020, (t[-1] if len(t) else None, before[-1])
    assert rf.frame["t"][-1] >= before[-1] - 1e-9
    assert float(rf.attrs["sim_s"]) >= before[-1] - 1e-9
