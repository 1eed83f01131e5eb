"""Paired before/after timing of the tracker's per-frame work: this tree against a git ref.

Runs the same measurement, in fresh processes, alternately against ``--base`` (a git ref of
this repository, default ``main``; its ``src`` is exported to a temporary folder) and this
working tree, ``--rounds`` times each (default 3), so both see the same machine load; prints
min / median per figure and the ratio, and the load average. Only APIs that both trees have
are used (the RM-GA tracker, its model's ``prepare``, ``fitness_numba``, ``full_search``,
the vision bench's synthetic frame and DEAP run).

Figures (one core unless said; synthetic 640x480 frame of ``vergence.vision.bench``):

* ``prepare_ms`` — image preparation of the stereo pair (HSV, hue score planes);
* ``ga_frame_ms`` — one frame of the whole GA, 60 x 10, 6-DoF, locked on; ``ga_evals_per_s``;
* ``kernel_pop_us`` — fitness of the GA's population of 60, per pose;
* ``kernel_window_us`` — fitness of 2000 random poses of the 6-DoF window, per pose;
* ``frame_3dof_ms`` / ``frame_6dof_ms`` — a full tracker frame (prepare + GA + refinement +
  validity), 60 x 10 3-DoF / 60 x 15 6-DoF, median of 40;
* ``fullsearch_301_s`` — a 301 x 301 map (numba's default threads) and ``…_1thread``;
* ``deap_evals_per_s`` — the DEAP GA on the same fitness (``rmga_vs_deap`` its ratio to
  ``ga_evals_per_s``);
* with ``--scaling``: ``ga_frame_ms`` for populations 30-240 and 5-40 generations per frame,
  and ``prepare_ms`` / ``ga_frame_ms`` / ``frame_3dof_ms`` at 320x240, 640x480, 1280x960.

Run: ``python benchmarks/speed_compare.py [--base main] [--rounds 3] [--scaling]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

CHILD = r'''
import json, os, sys, time
import cv2, numba, numpy as np
from dataclasses import replace
from vergence.vision.bench import vergence_rig, draw_marker, _deap_rate
from vergence.vision.camera import CameraIntrinsics, StereoRig
from vergence.vision.fullsearch import full_search
from vergence.vision.ga.genome import DESIRED_RELATION
from vergence.vision.hue.fitness import fitness_numba
from vergence.vision.rmga import RMGAConfig, RMGATracker
from vergence.spatial import eps_to_quat, look_at

cv2.setNumThreads(1)
SCALING = sys.argv[1] == "1"
TRUE = np.array(DESIRED_RELATION[:3]) + np.array([0.02, 0.015, -0.04])
EPS = [0.05, -0.04, 0.08]


def frame_of(w=640, h=480):
    intr = CameraIntrinsics.from_fov(w, h, 46.0)
    t = DESIRED_RELATION[:3]
    rig = StereoRig(intr, intr, look_at([-0.12, 0, 0], t), look_at([0.12, 0, 0], t))
    return draw_marker(rig, TRUE, eps_to_quat(EPS))


def best(fn, reps, inner=1):
    fn()
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        ts.append((time.perf_counter() - t0) / inner)
    return min(ts)


def ga_frame(frame, **kw):
    tr = RMGATracker(RMGAConfig(**kw))
    for _ in range(15):
        tr.update(frame)
    ctx = tr.model.prepare(frame)
    return best(lambda: tr.evolve(ctx), 15, 5), tr, ctx


def full_frame(frame, n=40, **kw):
    tr = RMGATracker(RMGAConfig(**kw))
    for _ in range(10):
        tr.update(frame)
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        tr.update(frame)
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


res = {"load": os.getloadavg()[0]}
frame = frame_of()
t, tr, ctx = ga_frame(frame)
res["ga_frame_ms"] = 1e3 * t
res["ga_evals_per_s"] = 600 / t
res["prepare_ms"] = 1e3 * best(lambda: tr.model.prepare(frame), 20)
pop = np.ascontiguousarray(tr.genome.poses_fast(tr.ga.population))
out = np.empty(pop.shape[0])
res["kernel_pop_us"] = 1e6 * best(lambda: fitness_numba(pop, ctx, out=out), 30, 20) / pop.shape[0]
g = tr.genome
P = g.to_poses(g.random(np.random.default_rng(0), 2000))
res["kernel_window_us"] = 1e6 * best(lambda: fitness_numba(P[:1000], ctx), 10) / 1000
res["frame_3dof_ms"] = 1e3 * full_frame(frame, unknown=("x", "y", "z"))
res["frame_6dof_ms"] = 1e3 * full_frame(frame, generations_per_frame=15)
base = [*TRUE, *EPS]
full_search(ctx, n=21)
res["fullsearch_301_s"] = best(lambda: full_search(ctx, n=301, base_pose=base), 3)
threads = numba.get_num_threads()
numba.set_num_threads(1)
res["fullsearch_301_s_1thread"] = best(lambda: full_search(ctx, n=301, base_pose=base), 3)
numba.set_num_threads(threads)
res["deap_evals_per_s"] = max(_deap_rate(ctx, RMGAConfig(), 100)["evals_per_s"] for _ in range(3))
res["rmga_vs_deap"] = res["ga_evals_per_s"] / res["deap_evals_per_s"]
if SCALING:
    for n in (30, 60, 120, 240):
        res[f"ga_frame_ms_pop{n}"] = 1e3 * ga_frame(frame, population=n)[0]
    for gen in (5, 10, 20, 40):
        res[f"ga_frame_ms_gen{gen}"] = 1e3 * ga_frame(frame, generations_per_frame=gen)[0]
    for w, h in ((320, 240), (640, 480), (1280, 960)):
        f = frame_of(w, h)
        t, tr2, _ = ga_frame(f)
        res[f"ga_frame_ms_{w}x{h}"] = 1e3 * t
        res[f"prepare_ms_{w}x{h}"] = 1e3 * best(lambda: tr2.model.prepare(f), 10)
        res[f"frame_3dof_ms_{w}x{h}"] = 1e3 * full_frame(f, 20, unknown=("x", "y", "z"))
res["load_end"] = os.getloadavg()[0]
print("RESULT " + json.dumps(res))
'''


def measure(src: Path, scaling: bool) -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=str(src))
    p = subprocess.run([sys.executable, "-c", CHILD, "1" if scaling else "0"], env=env,
                       capture_output=True, text=True, check=False, cwd=tempfile.gettempdir())
    for line in p.stdout.splitlines():
        if line.startswith("RESULT "):
            out: dict[str, float] = json.loads(line[7:])
            return out
    raise RuntimeError(f"measurement failed for {src}:\n{p.stdout}\n{p.stderr}")


def extract_src(ref: str, root: Path) -> Path:
    """``src/`` of git ``ref`` of this repository written under ``root`` (made here): run
    with ``PYTHONPATH=root/src`` for that tree's code. Returns ``root``."""
    root.mkdir()
    arch = subprocess.run(["git", "-C", str(ROOT), "archive", ref, "src"],
                          capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(root)], input=arch, check=True)
    return root


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--base", default="main", help="git ref to compare against")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--scaling", action="store_true", help="also population/generations/size")
    ap.add_argument("--json", type=Path, help="write all rounds here")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        base_root = extract_src(a.base, Path(d) / "base")
        runs: dict[str, list[dict[str, float]]] = {"base": [], "new": []}
        for _ in range(a.rounds):
            runs["base"].append(measure(base_root / "src", a.scaling))
            runs["new"].append(measure(ROOT / "src", a.scaling))
    if a.json:
        a.json.write_text(json.dumps(runs, indent=1))
    keys = [k for k in runs["new"][0] if not k.startswith("load")]
    print(f"{a.rounds} rounds each, alternating; load average {runs['base'][0]['load']:.1f} at "
          f"the start, {runs['new'][-1]['load_end']:.1f} at the end")
    print(f"| figure | {a.base} min / median | this tree min / median | ratio (min) |")
    print("|---|---|---|---|")
    for k in keys:
        b = [r[k] for r in runs["base"] if k in r]
        n = [r[k] for r in runs["new"]]
        higher = "per_s" in k or k.startswith("rmga_vs")
        pick = max if higher else min
        if not b:
            print(f"| {k} | — | {pick(n):.4g} / {np.median(n):.4g} | — |")
            continue
        ratio = pick(b) / pick(n) if not higher else pick(n) / pick(b)
        print(f"| {k} | {pick(b):.4g} / {np.median(b):.4g} | {pick(n):.4g} / "
              f"{np.median(n):.4g} | {ratio:.2f}x |")


if __name__ == "__main__":
    main()
