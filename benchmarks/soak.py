"""Soak: one long closed-loop run with the RM-GA in the loop; memory and per-frame time sampled.

    python benchmarks/soak.py [--minutes 20] [--json soak.json] [--out DIR] [--size 640x480]

The PA-10 with the eye-vergence head follows the longitudinal target (seed 001 eq. 23) with
the RM-GA tracking 30 Hz stereo frames, the run recorded to a run file as `vergence run` does.
The run is stopped after ``--minutes`` of wall clock by a SIGINT the script sends itself (the
loop's own clean stop: the file closed with ``complete = False``), so the soak also exercises
that path. Sampled: the process's resident memory (RSS, /proc/self/statm) once per wall-clock
second, and per vision frame the wall time of the whole loop period (physics, render, track,
control, record of one frame's 33 control ticks) and of the tracker alone.

Printed: RSS at the end of warm-up and at the end, the RSS slope (least squares over the
samples after warm-up, MiB per hour), frame-time percentiles overall and per quarter of the
run (a slow-down shows as a later quarter slower than the first), the tracker's validity per
quarter (the loop still tracks at the end), and the run file's size. Numbers on a shared
machine are noisy: the load average is printed beside them.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from vergence.config import config_from_dict
from vergence.record import RunFile
from vergence.runner import RunStopped, run_config
from vergence.taps import FrameEvent

PAGE = os.sysconf("SC_PAGE_SIZE")
WARMUP_S = 60.0


def rss_mib() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * PAGE / 2**20


class SoakTap:
    """Samples per frame and per wall second; asks the loop to stop after ``wall_s``."""

    def __init__(self, wall_s: float) -> None:
        self.wall_s = wall_s
        self.t0 = time.perf_counter()
        self.last = self.t0
        self.last_cpu = time.process_time()
        self.next_rss = 0.0
        self.frame_s: list[float] = []
        self.cpu_s: list[float] = []
        self.track_s: list[float] = []
        self.frame_wall: list[float] = []
        self.valid: list[bool] = []
        self.rss: list[tuple[float, float]] = []
        self.stop_sent = False

    def start(self, system: Any) -> None:
        self.t0 = self.last = time.perf_counter()
        self.last_cpu = time.process_time()

    def frame(self, ev: FrameEvent) -> None:
        now, cpu = time.perf_counter(), time.process_time()
        w = now - self.t0
        if ev.index > 0:
            self.frame_s.append(now - self.last)
            self.cpu_s.append(cpu - self.last_cpu)
            self.track_s.append(ev.track_s)
            self.frame_wall.append(w)
            self.valid.append(bool(ev.estimate.valid))
        self.last, self.last_cpu = now, cpu
        if w >= self.next_rss:
            self.rss.append((w, rss_mib()))
            self.next_rss += 1.0
        if w >= self.wall_s and not self.stop_sent:
            self.stop_sent = True
            signal.raise_signal(signal.SIGINT)  # the loop ends after this tick, file closed

    def close(self, reason: str) -> None:
        self.rss.append((time.perf_counter() - self.t0, rss_mib()))


def pct(a: np.ndarray, q: float) -> float:
    return float(np.percentile(a, q)) * 1e3 if len(a) else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--minutes", type=float, default=20.0, help="wall-clock length of the soak")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures as JSON")
    ap.add_argument("--out", type=Path, default=None, help="folder for the run file (default tmp)")
    ap.add_argument("--size", default="640x480", help="image size WxH")
    a = ap.parse_args()
    w, h = (int(x) for x in a.size.lower().split("x"))
    cfg = config_from_dict(
        {
            "name": "soak",
            "run": {"duration": 3600.0, "seed": 1},
            "scene": {"width": w, "height": h},
            "target": {"trajectory": "longitudinal", "omega": 0.628, "amplitude": 0.150},
            "robot": {"head": "eye_vergence"},
            "tracker": {"kind": "rmga"},
        },
        "soak",
    )
    out = a.out or Path(tempfile.mkdtemp(prefix="vergence-soak-"))
    out.mkdir(parents=True, exist_ok=True)
    path = out / "soak.h5"
    tap = SoakTap(a.minutes * 60.0)
    load0 = os.getloadavg()
    reason = "finished"
    try:
        run_config(cfg, path, taps=[tap])
    except RunStopped as stop:
        reason = stop.reason
    load1 = os.getloadavg()
    rf = RunFile(path)
    r = np.asarray(tap.rss)
    warm = r[r[:, 0] >= WARMUP_S]
    slope = float(np.polyfit(warm[:, 0], warm[:, 1], 1)[0]) * 3600 if len(warm) > 10 else float("nan")
    fs, ts, fw = np.asarray(tap.frame_s), np.asarray(tap.track_s), np.asarray(tap.frame_wall)
    cs = np.asarray(tap.cpu_s)
    wall = float(rf.attrs["wall_s"])
    sim = float(rf.attrs["sim_s"])
    res: dict[str, Any] = {
        "wall_s": wall,
        "sim_s": sim,
        "frames": len(fs) + 1,
        "stop_reason": reason,
        "image_size": a.size,
        "load_avg_start": load0[0],
        "load_avg_end": load1[0],
        "rss_after_warmup_mib": float(warm[0, 1]) if len(warm) else float("nan"),
        "rss_end_mib": float(r[-1, 1]),
        "rss_max_mib": float(r[:, 1].max()),
        "rss_slope_mib_per_h": slope,
        "frame_ms_p50": pct(fs, 50),
        "frame_ms_p90": pct(fs, 90),
        "frame_ms_p99": pct(fs, 99),
        "frame_ms_max": float(fs.max()) * 1e3 if len(fs) else float("nan"),
        "track_ms_p50": pct(ts, 50),
        "track_ms_p99": pct(ts, 99),
        "cpu_ms_p50": pct(cs, 50),
        "cpu_ms_p90": pct(cs, 90),
        "cpu_ms_p99": pct(cs, 99),
        "run_file_mib": path.stat().st_size / 2**20,
        "run_file_ticks": len(rf.tick["t"]),
        "run_file_complete": rf.complete,
        "nonfinite_commands": int(rf.attrs["nonfinite_commands"]),
        "quarters": [],
    }
    for k in range(4):
        sel = (fw >= wall * k / 4) & (fw < wall * (k + 1) / 4)
        v = np.asarray(tap.valid)[sel]
        res["quarters"].append(
            {
                "frame_ms_p50": pct(fs[sel], 50),
                "frame_ms_p99": pct(fs[sel], 99),
                "track_ms_p50": pct(ts[sel], 50),
                "cpu_ms_p50": pct(cs[sel], 50),
                "cpu_ms_p99": pct(cs[sel], 99),
                "rss_mib_end": float(r[r[:, 0] <= wall * (k + 1) / 4 + 1.0][-1, 1]),
                "valid_fraction": float(v.mean()) if len(v) else float("nan"),
                "frames": int(sel.sum()),
            }
        )
    print(
        f"soak: {wall / 60:.1f} min wall, {sim:.0f} s simulated ({sim / wall:.2f}x real time), "
        f"{res['frames']} frames, {a.size}, RM-GA; load avg {load0[0]:.1f} -> {load1[0]:.1f}"
    )
    print(
        f"stop: {reason}; run file {res['run_file_mib']:.0f} MiB, {res['run_file_ticks']} tick "
        f"rows, complete={rf.complete}, non-finite commands {res['nonfinite_commands']}"
    )
    print(
        f"RSS: {res['rss_after_warmup_mib']:.1f} MiB after {WARMUP_S:.0f} s warm-up, "
        f"{res['rss_end_mib']:.1f} MiB at the end (max {res['rss_max_mib']:.1f}); "
        f"slope {slope:+.2f} MiB/h"
    )
    print(
        f"frame period (whole loop per frame): p50 {res['frame_ms_p50']:.1f} ms, p90 "
        f"{res['frame_ms_p90']:.1f}, p99 {res['frame_ms_p99']:.1f}, max {res['frame_ms_max']:.0f}; "
        f"tracker p50 {res['track_ms_p50']:.1f} ms, p99 {res['track_ms_p99']:.1f}"
    )
    print(
        f"process CPU per frame (less sensitive to other jobs): p50 {res['cpu_ms_p50']:.1f} ms, "
        f"p90 {res['cpu_ms_p90']:.1f}, p99 {res['cpu_ms_p99']:.1f}"
    )
    for k, qd in enumerate(res["quarters"]):
        print(
            f"  quarter {k + 1}: frame p50 {qd['frame_ms_p50']:.1f} ms, p99 {qd['frame_ms_p99']:.1f}, "
            f"CPU p50 {qd['cpu_ms_p50']:.1f} ms, p99 {qd['cpu_ms_p99']:.1f}, "
            f"RSS {qd['rss_mib_end']:.0f} MiB, "
            f"tracker p50 {qd['track_ms_p50']:.1f} ms, valid {100 * qd['valid_fraction']:.1f} % "
            f"({qd['frames']} frames)"
        )
    if a.json is not None:
        res["rss_samples"] = r.tolist()  # [wall s, MiB], one per second
        a.json.write_text(json.dumps(res, indent=1) + "\n", encoding="utf-8")
        print(f"figures: {a.json}")


if __name__ == "__main__":
    main()
