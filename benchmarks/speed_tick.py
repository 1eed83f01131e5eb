"""Paired before/after timing of the 1 kHz control tick (the loop's main thread): this tree
against a git ref.

Runs the same measurements, in fresh processes, alternately against ``--base`` (a git ref of
this repository, default ``main``; its ``src`` is exported to a temporary folder) and this
working tree, ``--rounds`` times each (default 3), so both see the same machine load; prints
min / median per figure and the ratio. Times are thread CPU time (``time.thread_time``), so
other jobs on a shared machine count less than in wall-clock figures. Only APIs both trees
have are used.

Figures:

* ``<stage>_us`` — CPU µs per control tick of each stage, a PA-10 tracking a lateral target
  (oracle, after 1 s of servoing), each stage timed on its own over 3000 ticks:
  ``scene`` (target motion), ``state``, ``controller`` (hand PBVS + eye loop), ``safety``
  (the command's clamps), ``send`` (joint servo + torque clamps), ``recorder`` (one recorded
  tick; the loop records one in ``record.every`` = 5), ``step`` (``mj_step2`` + ``mj_step1``),
  and ``tick_us``: their sum with the recorder at its 1-in-5 share;
* ``loop_cpu_us_per_tick`` — the whole closed loop (oracle, ``run.render = false``,
  recording on), the loop thread's CPU per control tick, over 3 s simulated (the ticks and
  the 30 Hz frame steps: rig, oracle, controller update, frame rows);
* with ``--rtf`` (slow: 2 closed loops of ``--duration`` s per round): ``rtf_rmga`` — the
  real-time factor of the pipelined RM-GA loop at 640x480 (``vergence bench``'s loop), and
  ``rmga_main_cpu_s`` — its loop thread's CPU per simulated second.

Run: ``python benchmarks/speed_tick.py [--base main] [--rounds 3] [--rtf] [--duration 5]``.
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
from speed_compare import extract_src  # (benchmarks/ is on the path when run as a script)

ROOT = Path(__file__).resolve().parents[1]

CHILD = r'''
import json, os, sys, tempfile, threading, time
from pathlib import Path
import numpy as np
from vergence.config import config_from_dict, config_to_toml
from vergence.recorder import NAN7, Recorder
from vergence.runner import ClosedLoop
from vergence.vision.tracker import PoseEstimate

RTF, DURATION = sys.argv[1] == "1", float(sys.argv[2])
res = {"load": os.getloadavg()[0]}
lateral = {"trajectory": "lateral", "amplitude": 0.2, "omega": 1.0}

# --- stages, each on its own -------------------------------------------------------------
cfg = config_from_dict({"name": "s", "run": {"duration": 1.0}, "target": lateral})
loop = ClosedLoop(cfg)
loop.run(None)  # 1 s of servoing: the hand tracks, the estimate is valid
sy = loop.system
robot = sy.robot
tmp = tempfile.mkdtemp()
rec = Recorder(Path(tmp) / "s.h5", sy, cfg.record, config_to_toml(cfg), 0)
est = PoseEstimate.invalid(0.0)
acc = dict.fromkeys(("scene", "state", "controller", "safety", "send", "recorder", "step"), 0.0)
clock = time.thread_time


def run_ticks(n, count):
    for _ in range(n):
        t0 = clock(); T_M = sy.scene.update(robot.t)
        t1 = clock(); st = robot.state()
        t2 = clock(); c = sy.controller.command(st)
        t3 = clock(); cmd = sy.safety.command(c, st.q)
        t4 = clock(); tau = robot.send(cmd)
        t5 = clock(); rec.tick(st, cmd, tau, T_M, est, NAN7)
        t6 = clock(); robot.step()
        t7 = clock()
        if count:
            for k, a, b in (("scene", t0, t1), ("state", t1, t2), ("controller", t2, t3),
                            ("safety", t3, t4), ("send", t4, t5), ("recorder", t5, t6),
                            ("step", t6, t7)):
                acc[k] += b - a


run_ticks(300, False)  # warm (compiled kernels, caches)
N = 3000
run_ticks(N, True)
rec.close(True, "finished")
# the clock's own cost, per reading (subtracted: one reading per stage)
t0 = clock()
for _ in range(20000):
    clock()
per_read = (clock() - t0) / 20000
for k, v in acc.items():
    res[f"{k}_us"] = max(0.0, 1e6 * (v / N - per_read))
res["tick_us"] = sum(res[f"{k}_us"] for k in acc if k != "recorder") + res["recorder_us"] / 5
loop.close()

# --- the whole loop, oracle, no rendering --------------------------------------------------
cfg = config_from_dict({"name": "o", "run": {"duration": 3.0, "render": False},
                        "target": lateral})
loop = ClosedLoop(cfg)
t0 = clock()
r = loop.run(Path(tmp) / "o.h5")
res["loop_cpu_us_per_tick"] = 1e6 * (clock() - t0) / round(3.0 / robot.dt)
loop.close()

# --- the pipelined RM-GA loop at 640x480 (vergence bench's) --------------------------------
if RTF:
    from vergence.bench import closed_loop_bench
    import vergence.runner as runner

    cpu = {}
    orig = runner.ClosedLoop.run

    def timed_run(self, *a, **k):
        t0 = time.thread_time()
        try:
            return orig(self, *a, **k)
        finally:
            cpu["main"] = time.thread_time() - t0

    runner.ClosedLoop.run = timed_run
    b = closed_loop_bench(DURATION, "rmga")
    res["rtf_rmga"] = b["realtime_factor"]
    res["rmga_main_cpu_s"] = cpu["main"] / b["sim"]
    for k in ("control", "record", "physics"):
        res[f"rmga_{k}_s"] = b[k] / b["sim"]
res["load_end"] = os.getloadavg()[0]
print("RESULT " + json.dumps(res))
'''


WARM = r'''
import sys
from vergence.bench import closed_loop_bench
closed_loop_bench(0.3, "oracle")
if sys.argv[1] == "1":
    closed_loop_bench(0.3, "rmga")
'''


def measure(src: Path, rtf: bool, duration: float, off: bool = False) -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=str(src))
    env.pop("VERGENCE_NO_TICK_KERNELS", None)
    if off:
        env["VERGENCE_NO_TICK_KERNELS"] = "1"
    p = subprocess.run([sys.executable, "-c", CHILD, "1" if rtf else "0", str(duration)],
                       env=env, capture_output=True, text=True, check=False,
                       cwd=tempfile.gettempdir())
    for line in p.stdout.splitlines():
        if line.startswith("RESULT "):
            out: dict[str, float] = json.loads(line[7:])
            return out
    raise RuntimeError(f"measurement failed for {src}:\n{p.stdout}\n{p.stderr}")


def _ratio(before: float, after: float, higher: bool) -> str:
    """How many times better ``after`` is (higher is better for a real-time factor)."""
    if not min(before, after) > 0:
        return "—"
    return f"{(after / before if higher else before / after):.2f}x"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--base", default="main", help="git ref to compare against")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--rtf", action="store_true", help="also the RM-GA closed loop's rtf")
    ap.add_argument("--duration", type=float, default=5.0, help="s simulated per rtf run")
    ap.add_argument("--off", action="store_true",
                    help="a third arm: this tree with its compiled tick off "
                         "(VERGENCE_NO_TICK_KERNELS=1, the NumPy reference code)")
    ap.add_argument("--json", type=Path, help="write all rounds here")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        base_root = extract_src(a.base, Path(d) / "base")
        runs: dict[str, list[dict[str, float]]] = {"base": [], "new": [], "off": []}
        for src in (base_root / "src", ROOT / "src"):  # fill numba's caches first (JIT time)
            subprocess.run([sys.executable, "-c", WARM, "1" if a.rtf else "0"], check=True,
                           env=dict(os.environ, PYTHONPATH=str(src)), cwd=tempfile.gettempdir())
        for _ in range(a.rounds):
            runs["base"].append(measure(base_root / "src", a.rtf, a.duration))
            runs["new"].append(measure(ROOT / "src", a.rtf, a.duration))
            if a.off:
                runs["off"].append(measure(ROOT / "src", a.rtf, a.duration, off=True))
    if a.json:
        a.json.write_text(json.dumps(runs, indent=1))
    keys = [k for k in runs["new"][0] if not k.startswith("load")]
    print(f"{a.rounds} rounds each, alternating; load average {runs['base'][0]['load']:.1f} at "
          f"the start, {runs['new'][-1]['load_end']:.1f} at the end")
    off_cols = " | kernels off min / median | ratio (median) |" if a.off else " |"
    print(f"| figure | {a.base} min / median | this tree min / median | ratio (median)"
          + off_cols)
    print("|---|---|---|---|" + ("---|---|" if a.off else ""))

    def cell(rs: list[dict[str, float]], k: str, pick: object) -> tuple[str, float]:
        v = [r[k] for r in rs if k in r]
        if not v:
            return "—", float("nan")
        return f"{pick(v):.4g} / {np.median(v):.4g}", float(np.median(v))  # type: ignore[operator]

    for k in keys:
        higher = k.startswith("rtf")
        pick = max if higher else min
        cb, mb = cell(runs["base"], k, pick)
        cn, mn = cell(runs["new"], k, pick)
        line = f"| {k} | {cb} | {cn} | {_ratio(mb, mn, higher)} |"
        if a.off:
            co, mo = cell(runs["off"], k, pick)
            line += f" {co} | {_ratio(mo, mn, higher)} |"
        print(line)
    if a.rtf:
        pairs = [n["rtf_rmga"] / b["rtf_rmga"] for b, n in zip(runs["base"], runs["new"],
                                                                strict=True)]
        print("rtf_rmga ratio per round (this tree / base, back to back): "
              + ", ".join(f"{p:.2f}" for p in pairs))


if __name__ == "__main__":
    main()
