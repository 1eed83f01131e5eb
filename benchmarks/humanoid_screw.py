"""The humanoid's screw trajectory (seed 004 Sect. 4, Fig. 5): the EKF's gripper pose while the
gripper moves 45 mm/s along and 0.35 rad/s about its z axis for 7 s, with active vision.

Prints the pose error against the simulation's truth (RMS, the issue's target: <= 1 mm and
<= 0.02 rad) and the seed's own figure, the standard error of a least-squares line through the
ramping components (the seed: about 2 mm and 0.04 rad), for the estimate and for the truth.

    python benchmarks/humanoid_screw.py [--seed 0] [--miscalibrated]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--miscalibrated",
        action="store_true",
        help="also run with a drawn mis-calibration of cameras, hand-eye and arm",
    )
    a = ap.parse_args()
    from vergence.experiments.humanoid import screw

    # (mis-calibrated, stereo self-calibration): the seed's EKF, and ours with the stereo scales
    cases = [(False, False), (False, True)] + ([(True, False), (True, True)] if a.miscalibrated else [])
    print(
        f"{'cameras':14s} {'pos RMS mm':>10s} {'ori RMS rad':>11s} {'fit SE mm':>9s} {'fit SE rad':>10s}"
        f" {'truth SE mm':>11s} {'truth SE rad':>12s} {'valid/frames':>12s} {'wall s':>7s}"
    )
    for mis, sc in cases:
        t0 = time.perf_counter()
        r = screw(a.seed, miscalibrated=mis, self_calibrate=sc)
        name = ("mis-cal." if mis else "calibrated") + (" +sc" if sc else "")
        print(
            f"{name:14s} {r.pos_rms_mm:10.2f} {r.ori_rms_rad:11.4f} "
            f"{r.fit_se_pos_mm:9.2f} {r.fit_se_ang_rad:10.4f} {r.truth_fit_se_pos_mm:11.2f} "
            f"{r.truth_fit_se_ang_rad:12.4f} {r.valid_frames:5d}/{r.frames:<6d} "
            f"{time.perf_counter() - t0:7.1f}"
        )
    print("target: pos RMS <= 1 mm, ori RMS <= 0.02 rad (against truth); seed 004: fit SE ~2 mm, ~0.04 rad")
    print("+sc: the EKF also estimates the stereo scales (humanoid.self_calibrate, used for stacking)")


if __name__ == "__main__":
    main()
