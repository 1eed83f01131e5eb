"""Loss-of-sight thresholds of the lateral frequency response (seed 002 Sect. V).

Target ``200 sin(ωt)`` mm sideways, pose given directly (oracle, which goes invalid when a ball
leaves an image, so a lost marker also loses its feedback). For each head the lowest ω at
which the marker leaves a camera's view within three periods (at least 6 s) is found by
bisection. The paper reports 0.44 rad/s (fixed) and 2.64 rad/s (eye-vergence).

    python benchmarks/lateral_thresholds.py          # ~1-2 min on 2 cores
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from vergence.config import config_from_dict
from vergence.record import RunFile
from vergence.runner import run_config


def keeps_in_view(head: str, omega: float) -> bool:
    dur = max(6.0, 3 * 2 * np.pi / omega)
    cfg = config_from_dict({
        "name": f"lat_{head}_{omega:.3f}", "run": {"duration": dur, "render": False},
        "robot": {"head": head},
        "target": {"trajectory": "lateral", "amplitude": 0.2, "omega": omega},
        "record": {"every": 10},
    })
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "r.h5"
        run_config(cfg, p)
        return bool(RunFile(p).tick["in_view"].min() == 1.0)


def threshold(head: str, lo: float, hi: float, tol: float = 0.05) -> tuple[float, float]:
    """(largest ω kept, smallest ω lost) bracketing the threshold."""
    if not keeps_in_view(head, lo):
        return 0.0, lo
    while keeps_in_view(head, hi):
        lo, hi = hi, hi * 2
        if hi > 40:
            return hi, float("inf")
    while hi - lo > tol * lo:
        mid = 0.5 * (lo + hi)
        if keeps_in_view(head, mid):
            lo = mid
        else:
            hi = mid
    return lo, hi


def main() -> None:
    t0 = time.perf_counter()
    rows = []
    for head, lo, hi, paper in (("fixed", 0.2, 1.6, 0.44), ("eye_vergence", 2.0, 8.0, 2.64)):
        kept, lost = threshold(head, lo, hi)
        rows.append((head, kept, lost, paper))
    print(f"{'head':<14}{'kept up to':>12}{'lost at':>10}{'paper':>8}  [rad/s]")
    for head, kept, lost, paper in rows:
        print(f"{head:<14}{kept:>12.2f}{lost:>10.2f}{paper:>8.2f}")
    ratio = rows[1][1] / rows[0][2]
    print(f"eye-vergence / fixed threshold ratio: {ratio:.1f} (paper: {2.64 / 0.44:.1f})")
    print(f"({time.perf_counter() - t0:.0f} s wall)")


if __name__ == "__main__":
    main()
