"""The humanoid's stacking task (seed 004 Sect. 4): blue on green, yellow on top, from a large
initial pose error, in random layouts with random mis-calibrations (hand-eye 10 mm / 5 deg,
camera baseline and focal length 5 %, arm link lengths 5 %, joint zeros up to 1 deg), by the
EKF loop and by the open-loop "look once, then move" baseline on the same seeds.

Prints one line per trial (success by the truth, or the reason it failed; for the EKF loop
the stereo scales it estimated beside the true ones; for a failure the truth's grasp and
release events: how far off-centre each block was grasped, where it was let go), then per loop the
successes, the deepest a held block was pushed into the table or a block, the lowest point
the gripper reached, and the safety layer's clamp count.

    python benchmarks/humanoid_stacking.py [--trials 20] [--jobs 2] [--loops ekf,open_loop] [--events]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--seed0", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--loops", default="ekf,open_loop")
    ap.add_argument("--calibrated", action="store_true", help="no mis-calibration")
    ap.add_argument("--events", action="store_true", help="every trial's grasps and releases")
    a = ap.parse_args()
    from vergence.experiments.humanoid import StackTrial, stack_trials, summarize

    def show(t: StackTrial) -> None:
        print(
            f"seed {t.seed:3d} {t.loop:9s} {'STACKED' if t.stacked else 'failed '} sim {t.sim_s:5.1f} s "
            f"wall {t.wall_s:5.1f} s  {t.reason}",
            flush=True,
        )
        if t.loop == "ekf":
            sc, tr = t.stereo_scale, t.stereo_scale_true
            print(
                f"    stereo scales (across, depth) {sc[0]:.3f}/{sc[1]:.3f}, true {tr[0]:.3f}/{tr[1]:.3f}",
                flush=True,
            )
        if a.events or not t.stacked:
            for e in t.events:  # the truth's grasps (off-centre) and releases (where the block went)
                print(f"    {e}", flush=True)
            if not t.stacked:
                for line in t.log[-4:]:
                    print(f"    controller: {line}", flush=True)

    t0 = time.perf_counter()
    trials = stack_trials(
        range(a.seed0, a.seed0 + a.trials), a.loops.split(","), not a.calibrated, a.jobs, show
    )
    for lp, s in summarize(trials).items():
        print(
            f"{lp}: {s['successes']}/{s['trials']} stacked; deepest held-block contact "
            f"{s['max_penetration_mm']:.2f} mm; lowest gripper point {s['min_gripper_z_mm']:.1f} mm above "
            f"the table top; safety clamps {s['clamps']}"
        )
        if lp == "ekf":
            print(
                f"   stacked runs: largest axis offset to the block below {s['max_offset_stacked_mm']:.1f} "
                f"mm (success: < 17.6 mm, resting within 4 mm, tilt < 10 deg); stereo scales off the truth "
                f"by {s['max_stereo_scale_err']:.4f} at most"
            )
        for seed, why in s["failures"].items():
            print(f"   seed {seed}: {why}")
    print(f"wall {time.perf_counter() - t0:.0f} s, {a.jobs} jobs")


if __name__ == "__main__":
    main()
