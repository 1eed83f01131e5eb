"""The tracker thread's path (render both 640x480 images, then the RM-GA), before and after,
paired in ONE process.

The closed loop renders frame k and tracks it on a second thread while the main thread runs
the control ticks (``runner.py``, ``run.pipeline``); that thread is the loop's longest path.
This script swaps the earlier implementations of its steps back in beside this tree's and
times them, variant after variant, round after round:

Variants, cumulative: ``before`` (main at ac0e527), ``path`` (this tree's render path),
``rowskip`` (+ score-plane rows
no ball colour reaches written as zeros without look-ups), ``after`` (+ the tracker's own
score buffer: this tree).

* ``render`` — both images of one exposure (``StereoRenderer.develop``): before, through
  ``mujoco.Renderer`` (one ``make_current``, a flag copy, a flip into a temporary and our copy
  per image, the model's 1280x960 offscreen buffer); after, this tree's
  ``sim.render._GLTarget`` (one ``make_current`` per pair, one flip, a framebuffer of the
  images' size). Wall clock, this thread's CPU time (``time.thread_time``) and the
  process's (``time.process_time``: the rasteriser's own threads included), per pair;
* ``prepare`` — the hue score planes of both images as the tracker makes them: before,
  OpenCV's HSV conversion and the compiled plane pass per image into a new buffer
  (``MarkerHueModel.prepare``); after, this tree's (rows no ball's colour reaches written as
  zeros without look-ups, into the tracker's own buffer, where they are not written again:
  ``MarkerHueModel.prepare_reusing``; timed on the same frame again and again, as in the
  loop where one frame's unlit rows are mostly the next one's);
* ``loop`` — with ``--loop``: the 5 s lateral closed loop at 640x480 with the RM-GA
  (``vergence.bench.closed_loop_bench``), every variant in turn; real-time factor, the loop's
  wait for the tracker thread, and per frame the tracker thread's render and tracker time
  (wall and thread CPU).

Every variant's images and score planes are checked equal to this tree's (bytes). Run:
``python benchmarks/speed_render.py [--rounds 5] [--loop] [--loop-rounds 3]``; with
``--split N`` instead: this tree's loop pipelined with rendering on the tracker's thread (the
default), pipelined with rendering on the loop's thread (a source without ``expose`` /
``develop``), and all on one thread, N interleaved rounds.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import json
import os
import sys
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from vergence.gl import choose_backend

choose_backend()

import cv2  # noqa: E402
import mujoco  # noqa: E402
from numba import njit  # noqa: E402

from vergence.config import config_from_dict  # noqa: E402
from vergence.runner import ClosedLoop  # noqa: E402
from vergence.sim.render import Exposure, StereoRenderer  # noqa: E402
from vergence.vision.frame import StereoFrame  # noqa: E402
from vergence.vision.hue.color import HueScorer  # noqa: E402
from vergence.vision.hue.fitness import ScoreBuffer  # noqa: E402
from vergence.vision.hue.model import MarkerHueModel  # noqa: E402
from vergence.vision.rmga import RMGATracker  # noqa: E402

# --- the implementations before, kept here to pair against ------------------------------

_legacy_renderers: dict[tuple[int, int], tuple[mujoco.Renderer, mujoco.MjData]] = {}


def legacy_develop(self: StereoRenderer, e: Exposure) -> StereoFrame:
    """``StereoRenderer.develop`` as it was (main at ac0e527): ``mujoco.Renderer`` per thread."""
    key = (id(self), threading.get_ident())
    found = _legacy_renderers.get(key)
    if found is None:
        intr = self.world.spec.intrinsics
        found = (mujoco.Renderer(self.world.model, height=intr.height, width=intr.width),
                 mujoco.MjData(self.world.model))
        _legacy_renderers[key] = found
    r, d = found
    m = self.world.model
    d.qpos[:] = e.qpos
    d.mocap_pos[:] = e.mocap_pos
    d.mocap_quat[:] = e.mocap_quat
    mujoco.mj_fwdPosition(m, d)
    images = []
    for side in ("left", "right"):
        r.update_scene(d, camera=self.world.cam_ids[side])
        images.append(r.render().copy())
    return StereoFrame(e.t, images[0], images[1], e.rig, e.index)


@njit(cache=False, nogil=True)
def _legacy_score_planes(hsv: Any, hue_lut: Any, sat_lut: Any, val_lut: Any,
                         out: Any) -> None:  # pragma: no cover - compiled
    """``hue.color._score_planes`` as it was (main at ac0e527): every row looked up."""
    h, w = hsv.shape[0], hsv.shape[1]
    gate = np.empty(w, dtype=np.float32)
    for y in range(h):
        for x in range(w):
            gate[x] = sat_lut[hsv[y, x, 1]] * val_lut[hsv[y, x, 2]]
        for k in range(hue_lut.shape[0]):
            lut = hue_lut[k]
            row = out[k, y]
            for x in range(w):
                row[x] = lut[hsv[y, x, 0]] * gate[x]


def legacy_scores(self: HueScorer, rgb: Any, out: Any = None, written: Any = None) -> Any:
    """``HueScorer.scores`` as it was (``written``: not there; always None here)."""
    hsv = np.asarray(cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2HSV_FULL), np.uint8)
    if out is None:
        out = np.empty((self.n_balls, rgb.shape[0], rgb.shape[1]), dtype=np.float32)
    _legacy_score_planes(hsv, self._hue_lut, self._sat_lut, self._val_lut, out)
    return out


def close_legacy(every_thread: bool = False) -> None:
    """Close the legacy renderers of this thread (``every_thread``: also of ended threads)."""
    for key in [k for k in _legacy_renderers if every_thread or k[1] == threading.get_ident()]:
        with contextlib.suppress(Exception):
            _legacy_renderers.pop(key)[0].close()


#: cumulative, one change at a time ("after": this tree as it is)
VARIANTS: dict[str, dict[str, Any]] = {
    "before": {"develop": legacy_develop, "scores": legacy_scores, "prepare_reusing": None},
    "path": {"scores": legacy_scores, "prepare_reusing": None},
    "rowskip": {"prepare_reusing": None},
    "after": {},
}


@contextlib.contextmanager
def variant(name: str) -> Iterator[None]:
    """Patch the earlier implementations of ``name`` in (``after``: this tree as it is)."""
    patches = VARIANTS[name]
    saved = {}
    for key, cls in (("develop", StereoRenderer), ("scores", HueScorer),
                     ("prepare_reusing", MarkerHueModel)):
        if key in patches:
            saved[key] = (cls, getattr(cls, key))
            setattr(cls, key, patches[key])
    try:
        yield
    finally:
        for key, (cls, f) in saved.items():
            setattr(cls, key, f)


# --- isolation: one pair of images, one prepare ----------------------------------------


def _timed(f: Callable[[], Any], n: int) -> tuple[float, float, float]:
    """(wall, thread CPU, process CPU) ms per call, mean of n calls."""
    w0, c0, p0 = time.perf_counter(), time.thread_time(), time.process_time()
    for _ in range(n):
        f()
    return tuple(1e3 * (b - a) / n for a, b in (
        (w0, time.perf_counter()), (c0, time.thread_time()), (p0, time.process_time())))  # type: ignore[return-value]


def isolation(rounds: int, n: int) -> dict[str, Any]:
    cfg = config_from_dict({"name": "speed", "tracker": {"kind": "rmga"}, "run": {"duration": 0.1},
                            "target": {"trajectory": "lateral", "amplitude": 0.2, "omega": 1.0}})
    loop = ClosedLoop(cfg)
    out: dict[str, Any] = {}
    try:
        src = loop.system.source
        assert isinstance(src, StereoRenderer)
        e = src.expose()
        ref = src.develop(e)
        for name in VARIANTS:
            with variant(name):
                f = src.develop(e)
            assert np.array_equal(f.left, ref.left) and np.array_equal(f.right, ref.right), name
        model = loop.system.tracker.model  # type: ignore[attr-defined]
        buf = ScoreBuffer()

        def prepare() -> Any:  # as the tracker calls it
            reusing = getattr(model, "prepare_reusing", None)
            return reusing(ref, buf) if reusing is not None else model.prepare(ref)

        planes = model.prepare(ref).scores
        for name in VARIANTS:
            with variant(name):
                p = prepare().scores
            assert np.array_equal(p.view(np.uint32), planes.view(np.uint32)), name
        rows: dict[str, list[tuple[float, float, float]]] = collections.defaultdict(list)
        for _ in range(rounds):
            for name in VARIANTS:
                with variant(name):
                    src.develop(e)
                    rows[f"render_{name}"].append(_timed(lambda: src.develop(e), n))
                    rows[f"prepare_{name}"].append(_timed(prepare, n))
        for key, rs in rows.items():
            a = np.array(rs)
            out[key] = {"wall_ms": a[:, 0].min(), "thread_cpu_ms": a[:, 1].min(),
                        "process_cpu_ms": a[:, 2].min(),
                        "wall_ms_median": float(np.median(a[:, 0])),
                        "thread_cpu_ms_median": float(np.median(a[:, 1])),
                        "process_cpu_ms_median": float(np.median(a[:, 2]))}
        close_legacy()
    finally:
        loop.close()
    return out


# --- the closed loop -------------------------------------------------------------------


def loop_rounds(rounds: int, duration: float) -> dict[str, Any]:
    from vergence.bench import closed_loop_bench

    acc: dict[str, float] = collections.defaultdict(float)
    dev0, upd0 = StereoRenderer.develop, RMGATracker.update

    def timed(f: Callable[..., Any], key: str) -> Callable[..., Any]:
        def g(*a: Any, **k: Any) -> Any:
            w0, c0 = time.perf_counter(), time.thread_time()
            r = f(*a, **k)
            acc[key + "_wall"] += time.perf_counter() - w0
            acc[key + "_cpu"] += time.thread_time() - c0
            return r
        return g

    rows: dict[str, list[dict[str, float]]] = collections.defaultdict(list)
    closed_loop_bench(0.5, "rmga")  # compile and warm
    for _ in range(rounds):
        for name in VARIANTS:
            with variant(name):
                StereoRenderer.develop = timed(StereoRenderer.develop, "render")  # type: ignore[method-assign]
                RMGATracker.update = timed(RMGATracker.update, "tracker")  # type: ignore[method-assign]
                acc.clear()
                p0 = time.process_time()
                r = closed_loop_bench(duration, "rmga")
                cpu = time.process_time() - p0
                StereoRenderer.develop = dev0  # type: ignore[method-assign]
                RMGATracker.update = upd0  # type: ignore[method-assign]
            fr = r["frames"]
            row = {"rtf": r["realtime_factor"], "wait_s_per_s": r["wait"] / r["sim"],
                   "process_cpu_s_per_s": cpu / r["sim"], "load": os.getloadavg()[0]}
            row.update({f"{k}_ms": 1e3 * v / fr for k, v in acc.items()})
            rows[name].append(row)
            print(name, json.dumps({k: round(v, 3) for k, v in row.items()}), flush=True)
    close_legacy(every_thread=True)
    out: dict[str, Any] = {}
    for name, rs in rows.items():
        out[f"loop_{name}"] = {k: float(np.median([r[k] for r in rs])) for k in rs[0]}
        out[f"loop_{name}"]["rtf_best"] = max(r["rtf"] for r in rs)
    return out


def split_rounds(rounds: int, duration: float) -> dict[str, Any]:
    """This tree's loop three ways, interleaved: pipelined with rendering on the tracker's
    thread (``run.pipeline_render = "tracker"``), pipelined with rendering on the loop's
    thread (the default since these figures), one thread."""
    import tempfile
    from pathlib import Path

    def one(mode: str) -> tuple[float, float, float]:
        cfg = config_from_dict({
            "name": "split", "run": {"duration": duration, "render": True,
                                     "pipeline": mode != "serial",
                                     "pipeline_render": ("tracker" if mode == "tracker_renders"
                                                         else "loop")},
            "target": {"trajectory": "lateral", "amplitude": 0.2, "omega": 1.0},
            "tracker": {"kind": "rmga"}})
        loop = ClosedLoop(cfg)
        try:
            with tempfile.TemporaryDirectory() as d:
                p0 = time.process_time()
                tm = loop.run(Path(d) / "split.h5").timing
                cpu = time.process_time() - p0
        finally:
            loop.close()
        return tm.realtime_factor, tm.wait / tm.sim, cpu / tm.sim

    modes = ("tracker_renders", "loop_renders", "serial")
    for m in modes:
        one(m)  # compile and warm
    rows: dict[str, list[tuple[float, float, float]]] = collections.defaultdict(list)
    for _ in range(rounds):
        for m in modes:
            rows[m].append(one(m))
            rtf, wait, cpu = rows[m][-1]
            print(f"{m:16s} rtf {rtf:.2f} wait {wait:.3f} s/s CPU {cpu:.3f} s/s "
                  f"load {os.getloadavg()[0]:.1f}", flush=True)
    return {f"split_{m}": {"rtf": float(np.median([r[0] for r in rs])),
                           "rtf_min": min(r[0] for r in rs), "rtf_best": max(r[0] for r in rs),
                           "cpu_s_per_s": float(np.median([r[2] for r in rs]))}
            for m, rs in rows.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--calls", type=int, default=40, help="calls per timed round")
    ap.add_argument("--loop", action="store_true", help="also the closed loop, paired")
    ap.add_argument("--loop-rounds", type=int, default=3)
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--split", type=int, default=0, metavar="ROUNDS",
                    help="only this tree's loop with rendering on the tracker's thread, on "
                         "the loop's thread, and all on one thread, interleaved")
    args = ap.parse_args()
    if args.split:
        print(json.dumps(split_rounds(args.split, args.duration), indent=1))
        return
    res: dict[str, Any] = {"load_avg": os.getloadavg()[0]}
    res.update(isolation(args.rounds, args.calls))
    if args.loop:
        res.update(loop_rounds(args.loop_rounds, args.duration))
    res["load_avg_end"] = os.getloadavg()[0]
    print(json.dumps(res, indent=1, default=float))
    for name in VARIANTS:
        r, p = res[f"render_{name}"], res[f"prepare_{name}"]
        print(f"{name:8s} render pair wall {r['wall_ms']:.3f} ms, process CPU "
              f"{r['process_cpu_ms']:.3f}, thread CPU {r['thread_cpu_ms']:.3f} | prepare pair "
              f"thread CPU {p['thread_cpu_ms']:.3f} ms", file=sys.stderr)
        if args.loop:
            lp = res[f"loop_{name}"]
            print(f"{'':8s} loop rtf {lp['rtf']:.2f} (best {lp['rtf_best']:.2f}), process CPU "
                  f"{lp['process_cpu_s_per_s']:.3f} s/s, per frame render "
                  f"{lp['render_wall_ms']:.2f} ms wall, tracker {lp['tracker_wall_ms']:.2f} ms "
                  f"wall, wait {lp['wait_s_per_s']:.3f} s/s", file=sys.stderr)
    b, a = res["render_before"], res["render_after"]
    print(f"render pair: process CPU {b['process_cpu_ms']:.2f} -> {a['process_cpu_ms']:.2f} ms "
          f"({b['process_cpu_ms'] / a['process_cpu_ms']:.2f}x), wall {b['wall_ms']:.2f} -> "
          f"{a['wall_ms']:.2f} ms ({b['wall_ms'] / a['wall_ms']:.2f}x)", file=sys.stderr)
    b, a = res["prepare_before"], res["prepare_after"]
    print(f"prepare pair: thread CPU {b['thread_cpu_ms']:.3f} -> {a['thread_cpu_ms']:.3f} ms "
          f"({b['thread_cpu_ms'] / a['thread_cpu_ms']:.2f}x)", file=sys.stderr)
    if args.loop:
        lb, la = res["loop_before"], res["loop_after"]
        print(f"loop rtf {lb['rtf']:.2f} -> {la['rtf']:.2f} ({la['rtf'] / lb['rtf']:.2f}x)",
              file=sys.stderr)


if __name__ == "__main__":
    main()
