"""The RM-GA's fitness kernel of this tree against a git ref's, paired in ONE process.

``benchmarks/speed_compare.py`` pairs two trees in fresh processes by wall clock, which on a
shared 2-core machine mostly measures the other jobs. This script compiles the kernel of
``--base`` (default ``main``: its ``src/vergence/vision/hue/fitness.py`` executed as a
module, numba caching off) next to this tree's, and times both, round after round, from the
same GA state and the same frame (the vision bench's synthetic 640x480 frame, 6-DoF, locked
on) by *thread CPU time* (``time.thread_time``: what the core gave this thread) and by wall
clock:

* ``ga`` — the whole GA, 60 x 10 a frame (breed, decode, evaluate, sort), ns per evaluation;
* ``kernel`` — the kernel alone on 50 recorded generations of that GA, ns per pose;

and checks that the two kernels agree (max |ΔF| on 20 000 random poses of the window) and
that the GA's populations after the timed frames are the same. Run:
``python benchmarks/speed_kernel.py [--base main] [--rounds 15]``; ``--scaling``: instead, a GA
frame (thread CPU µs, both kernels) for populations 30-240, 5-40 generations per frame and
320x240 / 1280x960 images.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import time
import types
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from vergence.spatial import eps_to_quat
from vergence.vision.bench import draw_marker, vergence_rig
from vergence.vision.ga.engine import begin_generation, end_generation
from vergence.vision.ga.genome import DESIRED_RELATION
from vergence.vision.hue import fitness as this_fitness
from vergence.vision.rmga import RMGAConfig, RMGATracker

ROOT = Path(__file__).resolve().parents[1]


def base_kernel(ref: str) -> Any:
    """``_kernel`` of ``ref``'s fitness module, compiled here (no cache)."""
    src = subprocess.run(["git", "-C", str(ROOT), "show", f"{ref}:src/vergence/vision/hue/fitness.py"],
                         capture_output=True, text=True, check=True).stdout
    mod = types.ModuleType("base_fitness")
    mod.__file__ = "<base fitness>"
    sys.modules[mod.__name__] = mod  # dataclasses look their module up
    try:
        exec(compile(src.replace("cache=True", "cache=False"), "<base fitness>", "exec"),
             mod.__dict__)
    finally:
        del sys.modules[mod.__name__]
    return mod._kernel


def make_evolve(kernel: Any) -> Any:
    @njit(nogil=True)
    def evolve(ga: Any, n_gen: int, scores: Any, flat: Any, rot: Any, tt: Any, k: Any, d: Any,
               hd: Any, centres: Any, radii: Any, offsets: Any, n_in: int, norm: float) -> None:
        for _ in range(n_gen):
            poses, fit = begin_generation(ga)
            kernel(poses, 0, poses.shape[0], scores, flat, rot, tt, k, d, hd, centres, radii,
                   offsets, n_in, norm, fit)
            end_generation(ga)

    return evolve


def ga_frame_pair(frame: Any, kernels: dict[str, Any], rounds: int, frames: int,
                  **kw: Any) -> dict[str, float]:
    """Min thread CPU µs per GA frame (RMGAConfig(**kw), locked on) of each kernel, paired."""
    cfg = RMGAConfig(**kw)
    tr = RMGATracker(cfg)
    ctx = tr.model.prepare(frame)
    for _ in range(20):
        tr.update(frame)
    cm = ctx.cams
    args = (ctx.scores, ctx.flat, cm.rot, cm.t, cm.k, cm.dist, cm.has_dist, ctx.centres,
            ctx.radii, ctx.offsets, ctx.n_inner_samples, ctx.norm)
    snap = [x.copy() for x in tr.ga.arrays]
    evolves = {n: make_evolve(k) for n, k in kernels.items()}
    best = {n: math.inf for n in kernels}
    gens = cfg.generations_per_frame
    for r in range(rounds + 1):
        for n, ev in evolves.items():
            for x, sn in zip(tr.ga.arrays, snap, strict=True):
                x[...] = sn
            c0 = time.thread_time()
            for _ in range(frames):
                ev(tr.ga.arrays, gens, *args)
            if r > 0:  # round 0 compiles
                best[n] = min(best[n], 1e6 * (time.thread_time() - c0) / frames)
    return best


def scaling(kernels: dict[str, Any], rounds: int) -> None:
    """How a GA frame's cost grows with population, generations and image size."""
    from vergence.spatial import look_at
    from vergence.vision.camera import CameraIntrinsics, StereoRig

    def frame_of(w: int, h: int) -> Any:
        intr = CameraIntrinsics.from_fov(w, h, 46.0)
        t = DESIRED_RELATION[:3]
        rig = StereoRig(intr, intr, look_at([-0.12, 0, 0], t), look_at([0.12, 0, 0], t))
        return draw_marker(rig, np.array(t) + np.array([0.02, 0.015, -0.04]),
                           eps_to_quat([0.05, -0.04, 0.08]))

    f640 = frame_of(640, 480)
    rows = [(f"population {n} (10 generations)", f640, {"population": n}) for n in (30, 60, 120, 240)]
    rows += [(f"{g} generations (population 60)", f640, {"generations_per_frame": g})
             for g in (5, 10, 20, 40)]
    rows += [(f"{w}x{h} (60 x 10)", frame_of(w, h), {}) for w, h in ((320, 240), (1280, 960))]
    b, t = list(kernels)
    print(f"load average {os.getloadavg()[0]:.1f}; GA frame, µs (thread CPU time, min of {rounds})")
    print(f"| GA frame | {b} | this tree | ratio |")
    print("|---|---|---|---|")
    for label, fr, kw in rows:
        r = ga_frame_pair(fr, kernels, rounds, 5, **kw)
        print(f"| {label} | {r[b]:.0f} | {r[t]:.0f} | {r[b] / r[t]:.2f}x |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--base", default="main")
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--scaling", action="store_true",
                    help="only: GA frame cost against population, generations, image size")
    a = ap.parse_args()
    if a.scaling:
        scaling({a.base: base_kernel(a.base), "this tree": this_fitness._kernel}, a.rounds)
        return
    rig = vergence_rig()
    true = np.array(DESIRED_RELATION[:3]) + np.array([0.02, 0.015, -0.04])
    frame = draw_marker(rig, true, eps_to_quat([0.05, -0.04, 0.08]))
    cfg = RMGAConfig()
    tr = RMGATracker(cfg)
    ctx = tr.model.prepare(frame)
    for _ in range(20):  # lock on
        tr.update(frame)
    cm = ctx.cams
    args = (ctx.scores, ctx.flat, cm.rot, cm.t, cm.k, cm.dist, cm.has_dist, ctx.centres,
            ctx.radii, ctx.offsets, ctx.n_inner_samples, ctx.norm)
    kernels = {a.base: base_kernel(a.base), "this tree": this_fitness._kernel}
    evolves = {n: make_evolve(k) for n, k in kernels.items()}
    P = cfg.genome.to_poses(cfg.genome.random(np.random.default_rng(0), 20_000))
    vals = {}
    for n, k in kernels.items():
        vals[n] = np.empty(P.shape[0])
        k(P, 0, P.shape[0], *args, vals[n])
    snap = [x.copy() for x in tr.ga.arrays]
    gens: list[np.ndarray] = []

    def record(poses: np.ndarray, out: np.ndarray) -> None:
        gens.append(poses.copy())
        this_fitness.fitness_numba(poses, ctx, out=out)

    for _ in range(50):
        tr.ga.step(record)
    G = np.ascontiguousarray(np.concatenate(gens))
    outG = np.empty(G.shape[0])
    for x, s in zip(tr.ga.arrays, snap, strict=True):
        x[...] = s
    res: dict[str, dict[str, list[float]]] = {n: {"ga_cpu": [], "ga_wall": [], "kernel_cpu": [],
                                                  "kernel_wall": []} for n in kernels}
    pops = {}
    n_ev = a.frames * 10 * cfg.population
    for n in kernels:  # compile
        evolves[n](tr.ga.arrays, 1, *args)
    for r in range(a.rounds):
        for n, ev in evolves.items():
            for x, s in zip(tr.ga.arrays, snap, strict=True):
                x[...] = s
            c0, w0 = time.thread_time(), time.perf_counter()
            for _ in range(a.frames):
                ev(tr.ga.arrays, 10, *args)
            res[n]["ga_cpu"].append((time.thread_time() - c0) / n_ev)
            res[n]["ga_wall"].append((time.perf_counter() - w0) / n_ev)
            if r == 0:
                pops[n] = tr.ga.arrays[0].copy()
            k = kernels[n]
            c0, w0 = time.thread_time(), time.perf_counter()
            for g in range(50):
                k(G, g * 60, (g + 1) * 60, *args, outG)
            res[n]["kernel_cpu"].append((time.thread_time() - c0) / G.shape[0])
            res[n]["kernel_wall"].append((time.perf_counter() - w0) / G.shape[0])
    b, t = list(kernels)
    print(f"load average {os.getloadavg()[0]:.1f}; {a.rounds} rounds; min (median), ns")
    print(f"| figure | {b} | this tree | ratio (min) |")
    print("|---|---|---|---|")
    for key, label in (("ga_cpu", "whole GA, per evaluation, thread CPU time"),
                       ("ga_wall", "whole GA, per evaluation, wall clock"),
                       ("kernel_cpu", "kernel alone, per pose, thread CPU time"),
                       ("kernel_wall", "kernel alone, per pose, wall clock")):
        xb, xt = res[b][key], res[t][key]
        print(f"| {label} | {1e9 * min(xb):.0f} ({1e9 * np.median(xb):.0f}) | "
              f"{1e9 * min(xt):.0f} ({1e9 * np.median(xt):.0f}) | {min(xb) / min(xt):.2f}x |")
    print(f"whole GA evaluations/s (thread CPU time, best): {b} {1 / min(res[b]['ga_cpu']):,.0f}, "
          f"this tree {1 / min(res[t]['ga_cpu']):,.0f}")
    print(f"max |ΔF| over 20000 random poses: {np.max(np.abs(vals[b] - vals[t])):.2e}; "
          f"GA populations after {a.frames} frames the same: {np.array_equal(pops[b], pops[t])}")


if __name__ == "__main__":
    main()
