"""Vision benchmark table: ``python benchmarks/bench_vision.py [--quick]``.

Single-threaded numbers of the fitness kernel, the RM-GA against a DEAP GA on the same
genome and fitness, generations per 33 ms frame and the 301 x 301 full-search map; see
:mod:`vergence.vision.bench`.
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from vergence.vision.bench import format_table, run_vision_bench

if __name__ == "__main__":
    print(format_table(run_vision_bench(quick="--quick" in sys.argv)))
