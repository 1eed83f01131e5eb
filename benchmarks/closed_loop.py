"""Closed-loop real-time factor with 640x480 stereo rendering and the oracle source.

    python benchmarks/closed_loop.py [SIM_SECONDS]      # same as `vergence bench --no-vision`
"""

import sys

from vergence.bench import closed_loop_bench

if __name__ == "__main__":
    dur = float(sys.argv[1]) if len(sys.argv) > 1 else 5.0
    r = closed_loop_bench(dur)
    for k in ("physics", "render", "tracker", "control", "record", "other", "wall"):
        print(f"{k:<8} {r[k]:7.3f} s wall  {r[k] / dur:6.3f} s per sim s")
    print(f"real-time factor {r['realtime_factor']:.2f}x (target >= 2x)")
