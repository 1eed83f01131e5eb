"""Sensitivity of the seeds' two effects to what the seeds do not print (issue 10 item 4).

1. ``thresholds``: the lateral loss-of-sight ω (seed 002 Sect. V.B; target ``200 sin ωt`` mm
   sideways, pose given, lost = a ball leaves an image within two periods, at least 6 s)
   by bisection to 5 %, for the fixed head against the hand gain ``K_Pp`` and for the
   eye-vergence head against the eye gain ``K_P`` and the eye speed limit.
2. ``bias``: the RM-GA's depth bias through a barrel lens unknown to the tracker (pinhole
   rig, as in the seeds; the seeds' F >= 0.1 rule), static target, 4 s closed loop, the last
   2 s averaged, both heads, against the lens's ``k1`` (marker at the desired relation) and
   against the marker's offset from the image centre (``E x`` of the desired relation, so the
   hand holds the marker sideways; the eye-vergence head re-centres it, the fixed one cannot).

Writes ``docs/figures/sensitivity.json`` and ``docs/figures/sensitivity.png``.

    python benchmarks/sensitivity.py [--part thresholds|bias|all] [--workers 2]   # ~10-15 min
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from vergence.config import config_from_dict
from vergence.record import RunFile
from vergence.runner import run_config

DEPTH = np.array([-1.0, 0.0, 0.0])
HAND_GAINS = (1.0, 2.0, 4.0)
EYE_GAINS = (4.0, 8.0, 16.0)
EYE_LIMITS = (1.5, 3.0, 6.0)
K1S = (0.0, -0.1, -0.2, -0.3)
OFFSETS_MM = (0.0, 50.0, 100.0)


def keeps_in_view(head: str, omega: float, control: dict[str, float]) -> bool:
    dur = max(6.0, 2 * 2 * np.pi / omega)
    cfg = config_from_dict({
        "name": f"sens {head} {omega:.3f}", "run": {"duration": round(dur, 3), "render": False},
        "robot": {"head": head}, "control": control,
        "target": {"trajectory": "lateral", "amplitude": 0.2, "omega": omega},
        "record": {"every": 10, "save_frames": False},
    })
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "r.h5"
        run_config(cfg, p)
        return bool(RunFile(p).tick["in_view"].min() == 1.0)


def threshold(args: tuple[str, dict[str, float], float]) -> tuple[float, float]:
    """(largest ω kept, smallest ω lost) within 5 %, from a first guess ``w0``."""
    head, control, w0 = args
    lo, hi = w0 / 1.6, w0 * 1.6
    while not keeps_in_view(head, lo, control):
        hi, lo = lo, lo / 2
        if lo < 0.02:
            return 0.0, hi
    while keeps_in_view(head, hi, control):
        lo, hi = hi, hi * 2
        if hi > 40:
            return hi, math.inf
    while hi - lo > 0.05 * lo:
        mid = math.sqrt(lo * hi)
        if keeps_in_view(head, mid, control):
            lo = mid
        else:
            hi = mid
    return lo, hi


def bias(args: tuple[str, float, float]) -> dict[str, float]:
    """Depth bias / sd (mm) and the marker's largest image offset (px) over the last 2 s."""
    head, k1, x_off = args
    cfg = config_from_dict({
        "name": f"bias {head} k1={k1} x={x_off}", "run": {"duration": 4.0, "seed": 1},
        "robot": {"head": head},
        "target": {"trajectory": "static"},
        "tracker": {"kind": "rmga", "validity": "fitness"},
        "control": {"desired_relation": [x_off / 1e3, -0.1, 0.545, 0.0, 0.0, 0.0]},
        "camera": {"dist": [k1] if k1 else []},
        "record": {"every": 10, "save_frames": False},
    })
    from vergence.analysis.report import max_offset_px

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "r.h5"
        run_config(cfg, p)
        rf = RunFile(p)
        tk = rf.tick
        sel = np.asarray(tk["t"]) >= 2.0
        e = (np.asarray(tk["target_est"])[sel, :3] - np.asarray(tk["target_true"])[sel, :3]) @ DEPTH
        e = e[np.isfinite(e)]
        return {"bias_mm": float(np.mean(e)) * 1e3 if len(e) else math.nan,
                "sd_mm": float(np.std(e)) * 1e3 if len(e) else math.nan,
                "offset_px": max_offset_px(rf, 2.0), "valid": float(len(e) / sel.sum())}


def run_thresholds(ex: ProcessPoolExecutor) -> dict[str, Any]:
    jobs: list[tuple[str, str, float, tuple[str, dict[str, float], float]]] = []
    for k in HAND_GAINS:
        jobs.append(("hand_gain", "fixed", k, ("fixed", {"kp_pos": k}, 0.23 * k)))
    for k in EYE_GAINS:
        jobs.append(("eye_gain", "eye_vergence", k, ("eye_vergence", {"eye_kp": k}, 0.8 * k)))
    for v in EYE_LIMITS:
        jobs.append(("eye_speed_limit", "eye_vergence", v, ("eye_vergence", {"eye_qd_max": v}, 2.0 * v)))
    out: dict[str, Any] = {}
    for (what, head, val, _), (kept, lost) in zip(jobs, ex.map(threshold, [j[3] for j in jobs]),
                                                  strict=True):
        out.setdefault(what, []).append({"head": head, "value": val, "kept_rad_s": kept,
                                         "lost_rad_s": lost})
        print(f"  {what:<16} {head:<13} {val:6.3f}: kept up to {kept:.3f}, lost at {lost:.3f} rad/s",
              flush=True)
    return out


def run_bias(ex: ProcessPoolExecutor) -> dict[str, Any]:
    jobs = [("k1", h, k1, 0.0) for h in ("fixed", "eye_vergence") for k1 in K1S]
    jobs += [("offset", h, -0.25, x) for h in ("fixed", "eye_vergence") for x in OFFSETS_MM]
    out: dict[str, Any] = {}
    for (what, h, k1, x), r in zip(jobs, ex.map(bias, [(h, k1, x) for _, h, k1, x in jobs]), strict=True):
        out.setdefault(what, []).append({"head": h, "k1": k1, "x_offset_mm": x, **r})
        print(f"  {what:<7} {h:<13} k1 = {k1:+.2f}, E x = {x:5.0f} mm: bias {r['bias_mm']:+6.1f} mm "
              f"(sd {r['sd_mm']:.1f}), marker offset {r['offset_px']:.0f} px, valid {r['valid']:.2f}",
              flush=True)
    return out


def figure(res: dict[str, Any], path: Path) -> None:
    """The parts that were run, one panel each (the threshold panel only with its sweep)."""
    th = res.get("thresholds", {})
    n = 3 if th else 2
    fig, axs = plt.subplots(1, n, figsize=(4 * n, 3.2))
    ax = list(axs)
    if th:
        a0 = ax.pop(0)
        for what, c in (("hand_gain", "C3"), ("eye_gain", "C0"), ("eye_speed_limit", "C2")):
            rows = th.get(what, [])
            if rows:
                a0.loglog([r["value"] for r in rows], [r["lost_rad_s"] for r in rows], c + "o-",
                          label={"hand_gain": "fixed vs K_Pp [1/s]", "eye_gain": "eye-verg. vs K_P [1/s]",
                                 "eye_speed_limit": "eye-verg. vs limit [rad/s]"}[what])
        a0.axhline(0.4396, color="C3", ls=":", lw=0.8)
        a0.axhline(2.6376, color="C0", ls=":", lw=0.8)
        a0.set_title("loss-of-sight ω [rad/s] (dotted: paper)", fontsize=9)
        a0.set_xlabel("gain or limit")
        a0.legend(fontsize=6)
        a0.grid(alpha=0.3, which="both")
    b = res.get("bias", {})
    for h, c in (("fixed", "C3"), ("eye_vergence", "C0")):
        rows = [r for r in b.get("k1", []) if r["head"] == h]
        ax[0].plot([r["k1"] for r in rows], [r["bias_mm"] for r in rows], c + "o-", label=h)
        rows = [r for r in b.get("offset", []) if r["head"] == h]
        ax[1].plot([r["offset_px"] for r in rows], [r["bias_mm"] for r in rows], c + "o-", label=h)
    ax[0].set_title("GA depth bias [mm] vs lens k1 (pinhole tracker)", fontsize=9)
    ax[0].set_xlabel("k1")
    ax[1].set_title("GA depth bias [mm] vs marker offset, k1 = -0.25", fontsize=9)
    ax[1].set_xlabel("largest marker offset from the image centre [px]")
    for a in ax:
        a.grid(alpha=0.3, which="both")
        a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--part", choices=("thresholds", "bias", "all"), default="all")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="docs/figures")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jpath = out / "sensitivity.json"
    res: dict[str, Any] = json.loads(jpath.read_text()) if jpath.exists() else {}
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as ex:
        if args.part in ("bias", "all"):
            print("GA depth bias through a lens unknown to the tracker:")
            res["bias"] = run_bias(ex)
        if args.part in ("thresholds", "all"):
            print("Lateral loss-of-sight thresholds (bisection to 5 %):")
            res["thresholds"] = run_thresholds(ex)
    jpath.write_text(json.dumps(res, indent=1) + "\n")
    figure(res, out / "sensitivity.png")
    print(f"wrote {jpath} and {out / 'sensitivity.png'} ({time.perf_counter() - t0:.0f} s wall)")


if __name__ == "__main__":
    main()
