"""Vision benchmark: fitness kernel, RM-GA vs a DEAP GA, full frame, full-search map
(``vergence bench``, ``benchmarks/bench_vision.py``).

Everything but the full-search map runs on one core, on one synthetic frame: the default
marker drawn as flat discs (OpenCV, no renderer needed) at 20 mm / 15 mm / −40 mm off the
desired relation, seen by a 240 mm vergence rig (640x480, 46° hfov). Each rate is the best
and the median of at least three timed runs in the same process (the machine is shared:
compare figures of one run, and mind the load average it reports). Numbers measured:

* fitness evaluations/s of :func:`fitness_numba` on 20k-100k random poses of the window and
  on the GA's own population of 60, and of :func:`fitness_numpy`;
* the whole RM-GA (breed, decode, evaluate, sort: one compiled call per frame, the marker
  model's ``fast_evolve``) and the same GA with a model that only implements the
  search-model interface (one ``evaluate`` call per generation), evaluations/s;
  ``rmga_evals_per_s_cpu`` the whole RM-GA's rate by thread CPU time (what one core gave the
  thread; the wall-clock rate also counts other jobs' turns on a shared machine), with
  ``deap_evals_per_s_cpu`` and ``rmga_vs_deap_cpu`` likewise;
* a DEAP GA (deap installed) with the same genome (6 x 12 Gray-coded bits, 60 individuals,
  two-point crossover, bit-flip mutation, tournament selection) and the same fitness,
  evaluating individuals one by one through the kernel as a DEAP user would; and the
  ratio of the RM-GA's evaluations/s to DEAP's;
* the image preparation of a stereo pair (HSV and hue score planes), and how many
  generations of 60 fit in one 33 ms frame after it;
* a full tracker frame (image preparation + GA + sub-pixel refinement + validity), median
  and minimum of repeated frames with OpenCV held to one thread, for the closed loop's
  default (3-DoF position, 60 x 10) and the offline default (6-DoF, 60 x 15);
* a 301 x 301 full-search map (seed 000 Fig. 9) on numba's threads and on one.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, replace
from typing import Any

import cv2
import numba
import numpy as np
from numpy.typing import ArrayLike

from vergence.marker import DEFAULT_MARKER, Marker3D
from vergence.spatial import eps_to_quat, look_at, make_T, quat_to_R, transform_points
from vergence.vision.camera import CameraIntrinsics, StereoRig
from vergence.vision.frame import StereoFrame
from vergence.vision.fullsearch import full_search
from vergence.vision.ga.genome import DESIRED_RELATION
from vergence.vision.hue.fitness import FitnessContext, fitness_numba, fitness_numpy
from vergence.vision.rmga import RMGAConfig, RMGATracker

FRAME_PERIOD_S = 0.033


def vergence_rig(target: ArrayLike = DESIRED_RELATION[:3], baseline: float = 0.24) -> StereoRig:
    """Two 640x480 cameras at x = ∓b/2 of Σ_ref, both verged on ``target``."""
    intr = CameraIntrinsics.from_fov(640, 480, 46.0)
    h = baseline / 2.0
    return StereoRig(intr, intr, look_at([-h, 0, 0], target), look_at([h, 0, 0], target))


def draw_marker(
    rig: StereoRig,
    position: ArrayLike,
    quat: ArrayLike = (1.0, 0.0, 0.0, 0.0),
    marker: Marker3D = DEFAULT_MARKER,
    background: int = 128,
) -> StereoFrame:
    """A flat-shaded synthetic stereo frame: each ball a filled disc of radius f·R/z."""
    T = make_T(quat_to_R(quat), np.asarray(position, dtype=np.float64))
    centres = transform_points(T, marker.centers())
    imgs = []
    for cam, T_c in ((rig.left, rig.T_left_ref), (rig.right, rig.T_right_ref)):
        img = np.full((cam.height, cam.width, 3), background, dtype=np.uint8)
        pc = transform_points(T_c, centres)
        uv = cam.project(pc)
        for k in np.argsort(-pc[:, 2]):  # far balls first
            if not np.isfinite(uv[k]).all():
                continue
            r = cam.fx * marker.balls[k].radius / pc[k, 2]
            color = tuple(int(255 * c) for c in marker.balls[k].rgb)
            shift = 4  # 1/16 px sub-pixel drawing
            cv2.circle(
                img,
                (round(float(uv[k, 0]) * 16), round(float(uv[k, 1]) * 16)),
                round(float(r) * 16),
                color,
                -1,
                cv2.LINE_AA,
                shift,
            )
        imgs.append(img)
    return StereoFrame(0.0, imgs[0], imgs[1], rig)


def _rates(fn: Any, n_items: int, repeats: int = 3, min_time: float = 0.2,
           cpu: list[float] | None = None) -> tuple[float, float]:
    """(best, median) items/s of ``fn`` over ``repeats`` timed runs of ≥ ``min_time`` s each
    (wall clock). ``cpu``: a list that gets the items per second of *thread CPU time* of each
    run appended (what the core gave this thread: on a shared machine the wall clock also
    counts the other jobs' turns)."""
    fn()  # warm up / compile
    rates = []
    for _ in range(max(3, repeats)):
        reps, t0, c0 = 0, time.perf_counter(), time.thread_time()
        while True:
            fn()
            reps += 1
            dt = time.perf_counter() - t0
            if dt >= min_time:
                rates.append(n_items * reps / dt)
                if cpu is not None:
                    cpu.append(n_items * reps / max(time.thread_time() - c0, 1e-9))
                break
    return max(rates), float(np.median(rates))


@dataclass(frozen=True)
class ProtocolOnly:
    """A search model seen through :class:`~vergence.vision.ga.model.SearchModel` only (no
    ``fast_evolve``): the GA then evaluates it one ``evaluate`` call per generation."""

    inner: Any

    @property
    def name(self) -> str:
        return f"{self.inner.name} (interface only)"

    def prepare(self, frame: StereoFrame) -> Any:
        return self.inner.prepare(frame)

    def evaluate(self, ctx: Any, poses: Any, out: Any) -> None:
        self.inner.evaluate(ctx, poses, out)

    def evidence(self, ctx: Any, pose: Any) -> Any:
        return self.inner.evidence(ctx, pose)

    def propose(self, ctx: Any, pose: Any) -> Any:
        return self.inner.propose(ctx, pose)

    def refine(self, ctx: Any, values: Any, to_poses: Any) -> Any:
        return self.inner.refine(ctx, values, to_poses)


def _deap_rate(ctx: FitnessContext, cfg: RMGAConfig, generations: int) -> dict[str, float]:
    import random

    from deap import base, creator, tools

    genome = cfg.genome
    if not hasattr(creator, "VergenceFitnessMax"):
        creator.create("VergenceFitnessMax", base.Fitness, weights=(1.0,))
        creator.create("VergenceIndividual", list, fitness=creator.VergenceFitnessMax)
    random.seed(cfg.seed)
    tb = base.Toolbox()
    tb.register("bit", random.randint, 0, 1)
    tb.register("individual", tools.initRepeat, creator.VergenceIndividual, tb.bit, genome.length)
    tb.register("population", tools.initRepeat, list, tb.individual)

    def evaluate(ind: list[int]) -> tuple[float]:
        pose = genome.to_poses(np.asarray(ind, dtype=np.uint8)[None, :])
        return (float(fitness_numba(pose, ctx)[0]),)

    tb.register("evaluate", evaluate)
    tb.register("mate", tools.cxTwoPoint)
    tb.register("mutate", tools.mutFlipBit, indpb=cfg.mutation_rate)
    tb.register("select", tools.selTournament, tournsize=3)
    pop = tb.population(n=cfg.population)
    t0, c0 = time.perf_counter(), time.thread_time()
    n_eval = 0
    for ind in pop:
        ind.fitness.values = tb.evaluate(ind)
        n_eval += 1
    for _ in range(generations):
        off = [tb.clone(i) for i in tb.select(pop, len(pop))]
        for a, b in zip(off[::2], off[1::2], strict=False):
            if random.random() < 0.9:
                tb.mate(a, b)
                del a.fitness.values, b.fitness.values
        for m in off:
            if random.random() < 0.5:
                tb.mutate(m)
                del m.fitness.values
        for ind in off:
            if not ind.fitness.valid:
                ind.fitness.values = tb.evaluate(ind)
                n_eval += 1
        pop = off
    dt = time.perf_counter() - t0
    dc = max(time.thread_time() - c0, 1e-9)
    best = max(ind.fitness.values[0] for ind in pop)
    return {"evals_per_s": n_eval / dt, "evals_per_cpu_s": n_eval / dc,
            "gens_per_s": generations / dt, "best": best}


def run_vision_bench(quick: bool = False, repeats: int = 3) -> dict[str, float]:
    """Run the vision benchmark; returns a flat dict of numbers (see module docstring). Rates
    are the best of ``repeats`` (≥ 3) timed runs, ``*_median`` the median; times the
    minimum, ``*_median`` likewise."""
    res: dict[str, float] = {"load_avg_start": os.getloadavg()[0]}
    rig = vergence_rig()
    true = np.array(DESIRED_RELATION[:3]) + np.array([0.02, 0.015, -0.04])
    frame = draw_marker(rig, true, eps_to_quat([0.05, -0.04, 0.08]))
    cfg = RMGAConfig()
    tracker = RMGATracker(cfg)
    n_threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        ctx: FitnessContext = tracker.model.prepare(frame)
        t_prep = _times(lambda: tracker.model.prepare(frame), 10 if quick else 30)
    finally:
        cv2.setNumThreads(n_threads)
    res["prepare_ms"], res["prepare_ms_median"] = 1e3 * t_prep[0], 1e3 * t_prep[1]
    rng = np.random.default_rng(0)
    P = cfg.genome.to_poses(cfg.genome.random(rng, 20_000 if quick else 100_000))
    P_np = P[:2000]
    res["kernel_evals_per_s"], res["kernel_evals_per_s_median"] = _rates(
        lambda: fitness_numba(P, ctx, parallel=False), P.shape[0], repeats)
    res["numpy_evals_per_s"], _ = _rates(lambda: fitness_numpy(P_np, ctx), P_np.shape[0], 3, 0.1)

    # the whole GA on one frame: breed, decode, evaluate, sort, frame after frame
    for _ in range(20):  # lock on, compile
        tracker.update(frame)
    gens = cfg.generations_per_frame
    per_frame = cfg.population * gens
    cpu: list[float] = []
    res["rmga_evals_per_s"], res["rmga_evals_per_s_median"] = _rates(
        lambda: tracker.evolve(ctx), per_frame, repeats, cpu=cpu)
    res["rmga_evals_per_s_cpu"], res["rmga_evals_per_s_cpu_median"] = (
        max(cpu), float(np.median(cpu)))
    res["rmga_gens_per_s"] = res["rmga_evals_per_s"] / cfg.population
    generic = RMGATracker(replace(cfg, model=ProtocolOnly(cfg.model)))
    for _ in range(20):
        generic.update(frame)
    res["rmga_generic_evals_per_s"], res["rmga_generic_evals_per_s_median"] = _rates(
        lambda: generic.evolve(ctx), per_frame, repeats)
    pop60 = np.ascontiguousarray(tracker.genome.poses_fast(tracker.ga.population))
    out60 = np.empty(cfg.population)
    res["kernel_evals_per_s_pop60"], _ = _rates(
        lambda: fitness_numba(pop60, ctx, out=out60), cfg.population, repeats)
    res["rmga_gens_per_frame_33ms"] = float(
        int((FRAME_PERIOD_S - t_prep[0]) * res["rmga_gens_per_s"]))

    deaps = [_deap_rate(ctx, cfg, 50 if quick else 200) for _ in range(max(3, repeats))]
    de = sorted(d["evals_per_s"] for d in deaps)
    res["deap_evals_per_s"], res["deap_evals_per_s_median"] = de[-1], float(np.median(de))
    res["deap_gens_per_s"] = max(d["gens_per_s"] for d in deaps)
    res["rmga_vs_deap"] = res["rmga_evals_per_s"] / res["deap_evals_per_s"]
    res["rmga_vs_deap_median"] = res["rmga_evals_per_s_median"] / res["deap_evals_per_s_median"]
    dc = sorted(d["evals_per_cpu_s"] for d in deaps)
    res["deap_evals_per_s_cpu"] = dc[-1]
    res["rmga_vs_deap_cpu"] = res["rmga_evals_per_s_cpu"] / res["deap_evals_per_s_cpu"]

    for key, unknown, g in (("", ("x", "y", "z"), 10), ("_6dof", None, 15)):
        ms = full_frame_ms(frame, unknown, g, 20 if quick else 60)
        res[f"frame_ms_rmga{key}"] = ms["total"]
        res[f"frame_ms_rmga{key}_min"] = ms["total_min"]
        for part in ("prepare", "ga", "refine", "judge"):
            res[f"frame_ms_rmga{key}_{part}"] = ms[part]

    full_search(ctx, n=21)  # warm up, compile
    base = [*true, 0.05, -0.04, 0.08]
    ts = _times(lambda: full_search(ctx, n=301, base_pose=base), max(3, repeats))
    res["fullsearch_301_s"], res["fullsearch_301_s_median"] = ts
    res["fullsearch_threads"] = float(numba.get_num_threads())
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        res["fullsearch_301_s_1thread"] = _times(
            lambda: full_search(ctx, n=301, base_pose=base), max(3, repeats))[0]
    finally:
        numba.set_num_threads(threads)
    m = full_search(ctx, n=301, base_pose=base)
    res["fullsearch_peak_err_mm"] = 1e3 * float(np.hypot(m.peak[0] - true[0], m.peak[1] - true[2]))
    res["load_avg_end"] = os.getloadavg()[0]
    return res


def _times(fn: Any, repeats: int) -> tuple[float, float]:
    """(min, median) seconds of ``repeats`` calls of ``fn`` (after one warm-up call)."""
    fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return min(ts), float(np.median(ts))


def full_frame_ms(
    frame: StereoFrame, unknown: tuple[str, ...] | None, generations: int, frames: int = 60,
    pure_ga: bool = False,
) -> dict[str, float]:
    """Median ms per tracker frame (``total``) and of its parts (``prepare`` = hue scoring,
    ``ga``, ``refine``, ``judge``) over ``frames`` frames after lock-on, on one core
    (``pure_ga``: the seeds' GA, :meth:`RMGAConfig.seed_faithful`)."""
    kw: dict[str, Any] = {"generations_per_frame": generations}
    if unknown is not None:
        kw["unknown"] = unknown
    tr = RMGATracker(RMGAConfig.seed_faithful(**kw) if pure_ga else RMGAConfig(**kw))
    n_threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        for _ in range(10):  # lock on, compile
            tr.update(frame)
        parts: dict[str, list[float]] = {"total": []}
        for _ in range(frames):
            t0 = time.perf_counter()
            tr.update(frame)
            parts["total"].append(time.perf_counter() - t0)
            for k, v in tr.last_timing.items():
                parts.setdefault(k, []).append(v)
    finally:
        cv2.setNumThreads(n_threads)
    out = {k: 1e3 * float(np.median(v)) for k, v in parts.items()}
    out["total_min"] = 1e3 * float(np.min(parts["total"]))
    return out


def format_table(res: dict[str, float]) -> str:
    """Plain-text table of :func:`run_vision_bench` results (best / median of the repeats)."""
    rows = [
        ("fitness kernel (1 core, 20k+ poses), evals/s",
         f"{res['kernel_evals_per_s']:,.0f} / {res['kernel_evals_per_s_median']:,.0f}"),
        ("  same, the GA's population of 60 per call", f"{res['kernel_evals_per_s_pop60']:,.0f}"),
        ("fitness reference (NumPy), evals/s", f"{res['numpy_evals_per_s']:,.0f}"),
        ("RM-GA, whole GA (one compiled call per frame), evals/s",
         f"{res['rmga_evals_per_s']:,.0f} / {res['rmga_evals_per_s_median']:,.0f}"),
        ("  same, by thread CPU time (best / median)",
         f"{res['rmga_evals_per_s_cpu']:,.0f} / {res['rmga_evals_per_s_cpu_median']:,.0f}"),
        ("RM-GA, interface-only model (a call per generation)",
         f"{res['rmga_generic_evals_per_s']:,.0f} / {res['rmga_generic_evals_per_s_median']:,.0f}"),
        ("RM-GA generations of 60 per s", f"{res['rmga_gens_per_s']:,.0f}"),
        ("DEAP GA (same genome + fitness), evals/s",
         f"{res['deap_evals_per_s']:,.0f} / {res['deap_evals_per_s_median']:,.0f}"),
        ("RM-GA / DEAP evals/s (best; median)",
         f"{res['rmga_vs_deap']:.1f}x; {res['rmga_vs_deap_median']:.1f}x"),
        ("RM-GA / DEAP by thread CPU time (best)", f"{res['rmga_vs_deap_cpu']:.1f}x"),
        ("image preparation of a 640x480 pair, ms",
         f"{res['prepare_ms']:.2f} / {res['prepare_ms_median']:.2f}"),
        ("RM-GA generations in one 33 ms frame", f"{res['rmga_gens_per_frame_33ms']:.0f}"),
        ("full frame, 3-DoF 60x10 + refinement + validity, ms (median; min)",
         f"{res['frame_ms_rmga']:.2f}; {res['frame_ms_rmga_min']:.2f}"),
        ("  of which prepare / GA / refine / judge, ms",
         "/".join(f"{res[f'frame_ms_rmga_{k}']:.2f}" for k in ("prepare", "ga", "refine", "judge"))),
        ("full frame, 6-DoF 60x15, ms (median; min)",
         f"{res['frame_ms_rmga_6dof']:.2f}; {res['frame_ms_rmga_6dof_min']:.2f}"),
        (f"full-search 301x301 map, s ({res['fullsearch_threads']:.0f} threads; 1 thread)",
         f"{res['fullsearch_301_s']:.3f}; {res['fullsearch_301_s_1thread']:.3f}"),
        ("full-search peak error, mm", f"{res['fullsearch_peak_err_mm']:.2f}"),
        ("load average (1 min) at start / end",
         f"{res['load_avg_start']:.1f} / {res['load_avg_end']:.1f}"),
    ]
    w = max(len(r[0]) for r in rows)
    return "\n".join(f"{a:<{w}}  {b:>24}" for a, b in rows)
