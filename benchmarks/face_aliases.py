"""Is the learned layout's best peak the face? Per sampled frame of a ``face_heldout.py``
input: the fitness of the face (the model polished from OpenCV's cascade box at 0.8-1.1
times its width) against the deterministic scan's best peaks, each marked ``FACE`` where its
centre is within 10 % of the cascade's width of the box centre (with its width over the
box's; the count at the end also asks for a width within 1.25 times the polished face's),
and, with ``--profile``, each peak's fitness over size (the depth cut lifted; centre and
roll re-polished at each size, the sizes 1.058^-4 .. 1.058^4 times the peak's).

Where the scan's best is not the face although the face is in view and scores, no search
rule can make the tracker right on that frame: the model prefers something else (the hair
and inner-face peaks at 0.55 times the face's size on the astronaut video, the whole head at
1.7 times on the compressed copy of carphone; docs/patient.md). The tracker never sees the
cascade's boxes; here they only say where the face is. Run: ``python benchmarks/face_aliases.py
[--input astronaut] [--every 10] [--interior] [--profile]``.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace

import numpy as np
from face_heldout import INPUTS, frames_of
from face_recorded import haar

from vergence.vision.face.scan import ScanSettings, image_poses, polish, scan
from vergence.vision.face.video import LEARNED_ROLL, mono_rig, video_model
from vergence.vision.frame import StereoFrame


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--input", default="astronaut", help=", ".join(INPUTS))
    ap.add_argument("--every", type=int, default=10, help="every this many frames")
    ap.add_argument("--peaks", type=int, default=3)
    ap.add_argument("--interior", action="store_true", help="the scan with ScanSettings(interior=True)")
    ap.add_argument("--profile", action="store_true", help="each peak's fitness over size")
    a = ap.parse_args()
    video, hfov, depth, scale = frames_of(a.input)
    det, _ = haar(video, max(12, round(20 * scale)) if a.input != "astronaut" else 40)
    h, w = video[0].shape[:2]
    rig = mono_rig(w, h, hfov)
    cam = rig.left
    model = video_model("learned", z_range=depth)
    free = replace(model, z_range=None)
    roll_max = 2 * math.asin(LEARNED_ROLL)
    settings = ScanSettings(interior=a.interior)
    width_m = float(model.width_m)

    def uvw(p: np.ndarray) -> tuple[float, float, float]:
        return cam.fx * p[0] / p[2] + cam.cx, cam.fy * p[1] / p[2] + cam.cy, width_m * cam.fx / p[2]

    wins = seen = 0
    print(f"{a.input}: {len(video)} frames {w}x{h}, depth window {depth} m; every {a.every}th frame")
    for k in range(0, len(video), a.every):
        ctx = model.prepare(StereoFrame(0.0, video[k], video[k], rig, index=k))
        d = det[k]
        face, fw = "no cascade box", math.nan
        if d is not None:
            starts = np.array([[d[0], d[1], d[2] * s, 0.0] for s in (0.8, 0.9, 1.0, 1.1)])
            f, p = polish(model, ctx, image_poses(cam, width_m, starts), step=0.05, ratio=1.06,
                          roll_step=math.radians(6), levels=4, z_range=depth, roll_max=roll_max)
            i = int(np.argmax(f))
            fu, fv, fw = uvw(p[i])
            face = f"face F {f[i]:.3f} at ({fu:.0f}, {fv:.0f}) w {fw:.0f}"
        cands = scan(model, ctx, cam, z_range=depth, roll_max=roll_max, settings=settings)
        parts = []
        for j, (fc, pc) in enumerate(cands[: a.peaks]):
            u, v, wc = uvw(pc)
            roll = math.degrees(2 * math.atan2(pc[6], pc[3]))
            on = d is not None and math.hypot(u - d[0], v - d[1]) <= 0.1 * d[2]
            tag = f" FACE x{wc / d[2]:.2f}" if on and d is not None else ""
            if j == 0 and d is not None:
                seen += 1
                wins += bool(on and abs(math.log(wc / fw)) < math.log(1.25))
            parts.append(f"{fc:.3f} ({u:.0f}, {v:.0f}) w {wc:.0f} roll {roll:+.0f}{tag}")
            if a.profile:
                ks = math.sqrt(settings.ratio) ** np.arange(-4, 5)
                Q = np.repeat(pc[None], len(ks), axis=0)
                Q[:, :3] *= ks[::-1, None]  # smaller sizes first
                fp, _ = polish(free, ctx, Q, step=0.05, ratio=1.0, roll_step=math.radians(6), levels=2,
                               z_range=(1e-3, 1e3), roll_max=0.5 * math.pi)
                parts[-1] += " [" + " ".join(f"{x:.3f}" for x in fp) + "]"
        print(f"{k:4d} {face} | scan: " + "; ".join(parts))
    print(f"the scan's best is the face at its size (centre within 10 % of the box's width of its centre, "
          f"width within 1.25 times the polished face's) on {wins} of the {seen} sampled frames with a "
          f"cascade box")


if __name__ == "__main__":
    main()
