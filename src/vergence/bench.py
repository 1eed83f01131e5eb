"""``vergence bench``: closed-loop real-time factors and the vision figures, as one record.

:func:`closed_loop_bench` runs one lateral closed loop at 640x480 (rendering and recording
on) with a given tracker and splits its wall time by stage. :func:`bench_all` runs it for the
oracle, the RM-GA and the blob baseline (``repeats`` times each, interleaved, so the three
share the machine's load) and adds :func:`vergence.vision.bench.run_vision_bench` (DEAP in
the same process), returning one flat dict — what ``vergence bench --json`` prints. Keys:

* ``rtf_oracle``, ``rtf_rmga``, ``rtf_blobs`` — real-time factor (simulated / wall seconds),
  median of the repeats (``*_best``: the best), with the loop's defaults: the RM-GA and the
  blob tracker pipelined (rendering and tracking of frame k on a second thread during the
  ticks to frame k + 1, ``run.pipeline``; the images rendered on the loop's thread,
  ``run.pipeline_render = "loop"``); ``rtf_rmga_serial`` the RM-GA with everything on one
  thread, in the same rounds (``rtf_rmga_pipeline_gain`` = their ratio);
  ``rtf_rmga_tracker_render`` pipelined with the images rendered on the tracker's thread
  (``run.pipeline_render = "tracker"``);
* ``<tracker>_<stage>_s`` — seconds of physics, render, tracker, control, record and the
  rest, per simulated second, of the median run; ``<tracker>_wait_s`` the loop's wait for
  the tracker's thread. Pipelined, render and tracker run beside the other stages, so the
  stages add up to more than the wall time and ``other`` is not given;
* ``loop_frame_ms_rmga`` — the RM-GA's wall time per video frame inside the loop;
  ``loop_render_ms_rmga`` the same for rendering both images;
* ``render_pair_ms`` — both 640x480 images of one exposure (``StereoRenderer.develop``) on
  their own, min of the repeats: wall clock, ``render_pair_cpu_ms`` the process's CPU time
  (the rasteriser's threads included), ``render_pair_thread_cpu_ms`` the calling thread's
  (:func:`render_pair_bench`);
* the vision keys (``rmga_evals_per_s``, ``deap_evals_per_s``, ``rmga_vs_deap``,
  ``frame_ms_rmga``, ``fullsearch_301_s``, …: :mod:`vergence.vision.bench`), with
  ``rmga_evals_per_s_cpu`` / ``deap_evals_per_s_cpu`` / ``rmga_vs_deap_cpu`` the same rates
  by thread CPU time (on a shared machine the wall clock counts other jobs' turns);
* ``load_avg`` — the 1-minute load average when the closed-loop runs started.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from vergence.config import config_from_dict
from vergence.runner import run_config

STAGES = ("physics", "render", "tracker", "control", "record")
TRACKERS = ("oracle", "rmga", "blobs", "rmga_serial", "rmga_tracker_render")


def closed_loop_bench(duration: float = 5.0, tracker: str = "oracle",
                      pipeline: bool = True, pipeline_render: str = "loop") -> dict[str, float]:
    """Run a lateral loop (rendering on, recording on) with ``tracker`` and split its wall
    time (seconds per stage, ``wall``, ``sim``, ``realtime_factor``, ``frames``)."""
    import tempfile
    from pathlib import Path

    cfg = config_from_dict({
        "name": "bench",
        "run": {"duration": duration, "render": True, "pipeline": pipeline,
                "pipeline_render": pipeline_render},
        "target": {"trajectory": "lateral", "amplitude": 0.2, "omega": 1.0},
        "tracker": {"kind": tracker},
    })
    with tempfile.TemporaryDirectory() as d:
        res = run_config(cfg, Path(d) / "bench.h5")
    tm = res.timing
    parts = {k: float(getattr(tm, k)) for k in STAGES}
    out = dict(parts)
    out["wait"] = tm.wait
    out["other"] = max(0.0, tm.wall - sum(parts.values()) - tm.wait)
    out["wall"] = tm.wall
    out["sim"] = tm.sim
    out["realtime_factor"] = tm.realtime_factor
    out["frames"] = float(round(tm.sim * cfg.run.frame_rate))
    return out


def bench_all(
    duration: float = 5.0, repeats: int = 3, vision: bool = True, quick: bool = False,
    trackers: tuple[str, ...] = TRACKERS,
) -> dict[str, Any]:
    """Every figure of ``vergence bench`` in one flat dict (see the module docstring)."""
    res: dict[str, Any] = {"load_avg": os.getloadavg()[0], "duration_s": duration,
                           "repeats": repeats}
    runs: dict[str, list[dict[str, float]]] = {t: [] for t in trackers}
    for _ in range(max(1, repeats)):
        for t in trackers:
            serial, on_tracker = t.endswith("_serial"), t.endswith("_tracker_render")
            kind = t.removesuffix("_serial").removesuffix("_tracker_render")
            runs[t].append(closed_loop_bench(duration, kind, pipeline=not serial,
                                             pipeline_render="tracker" if on_tracker else "loop"))
    for t, rs in runs.items():
        rtf = [r["realtime_factor"] for r in rs]
        med = rs[int(np.argsort(rtf)[len(rtf) // 2])]
        res[f"rtf_{t}"] = float(np.median(rtf))
        res[f"rtf_{t}_best"] = float(max(rtf))
        overlapped = med["wait"] > 0 or t in ("rmga", "blobs", "rmga_tracker_render")
        for k in (*STAGES, "wait", *(() if overlapped else ("other",))):
            res[f"{t}_{k}_s"] = med[k] / med["sim"]
        if t == "rmga" and med["frames"] > 0:
            res["loop_frame_ms_rmga"] = 1e3 * med["tracker"] / med["frames"]
            res["loop_render_ms_rmga"] = 1e3 * med["render"] / med["frames"]
    if "rtf_rmga" in res and "rtf_rmga_serial" in res:
        res["rtf_rmga_pipeline_gain"] = res["rtf_rmga"] / res["rtf_rmga_serial"]
    res.update(render_pair_bench(repeats=repeats))
    if vision:
        from vergence.vision.bench import run_vision_bench

        res.update(run_vision_bench(quick=quick, repeats=repeats))
    return res


def render_pair_bench(calls: int = 40, repeats: int = 3) -> dict[str, float]:
    """Both 640x480 images of one exposure of the lateral scene (``StereoRenderer.develop``),
    ``repeats`` rounds of ``calls``: ms per pair, min over the rounds, by wall clock, by the
    process's CPU time (the rasteriser's own threads included) and by this thread's."""
    import time

    from vergence.runner import ClosedLoop

    cfg = config_from_dict({"name": "bench", "run": {"duration": 0.1, "render": True},
                            "target": {"trajectory": "lateral", "amplitude": 0.2, "omega": 1.0},
                            "tracker": {"kind": "rmga"}})
    loop = ClosedLoop(cfg)
    try:
        src: Any = loop.system.source
        e = src.expose()
        src.develop(e)
        rows = []
        for _ in range(max(1, repeats)):
            w0, p0, c0 = time.perf_counter(), time.process_time(), time.thread_time()
            for _ in range(calls):
                src.develop(e)
            rows.append((time.perf_counter() - w0, time.process_time() - p0,
                         time.thread_time() - c0))
    finally:
        loop.close()
    a = 1e3 * np.array(rows) / calls
    return {"render_pair_ms": float(a[:, 0].min()), "render_pair_cpu_ms": float(a[:, 1].min()),
            "render_pair_thread_cpu_ms": float(a[:, 2].min())}
