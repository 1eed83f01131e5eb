"""Fitness landscape of a face search model over image centre and size, against OpenCV's Haar
box (issue 8 diagnosis): why the GA's face centre and size drift.

For a few frames of a face video (the recorded ``carphone`` sequence, or the astronaut photo
video of ``face_video.py``) the model is evaluated on a grid of face centres (u, v) and widths
(upright, the model facing the camera): per width the best F over (u, v) (does the peak sit at
the right size?) and the F map over (u, v) at the best width. Writes
``docs/figures/face_landscape.png`` and prints the numbers. Run:
``python benchmarks/face_landscape.py [--model seed|layout] [--video carphone|astronaut]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from vergence.vision.face.video import mono_rig, video_model
from vergence.vision.frame import StereoFrame

HFOV = {"carphone": 40.0, "astronaut": 60.0, "photo": 60.0}
#: Haar box width over the model's width: the seed model's skin ellipse is 80 px wide where
#: the cascade's box is 95 px on the astronaut photo; the layout's width is the box width.
BOX_PER_WIDTH = {"seed": 95.0 / 80.0, "layout": 1.0, "meanface": 1.0, "learned": 1.0}


def frames_of(video: str, idx: list[int]) -> list[np.ndarray]:
    if video == "photo":
        from skimage import data

        return [data.astronaut()]
    if video == "carphone":
        from vergence.vision.face.video import read_video, recorded_face_video

        allf = read_video(recorded_face_video())
    else:
        from face_video import make_video

        allf = make_video(max(idx) + 1)[0]
    return [allf[i] for i in idx]


def haar_box(img: np.ndarray) -> tuple[float, float, float] | None:
    casc = cv2.CascadeClassifier(cv2.data.haarcascades + "haarcascade_frontalface_default.xml")
    g = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    det = casc.detectMultiScale(g, scaleFactor=1.1, minNeighbors=5, minSize=(20, 20))
    if len(det) == 0:
        return None
    x, y, w, h = max(det, key=lambda d: d[2] * d[3])
    return (x + w / 2, y + h / 2, float(w))


def landscape(model, kind: str, img: np.ndarray, hfov: float, us, vs, widths) -> np.ndarray:
    """F over (width, v, u): the model at that image centre and face width (its own width
    convention: :meth:`video_model`'s ``width_m``), upright, facing the camera."""
    h, w = img.shape[:2]
    rig = mono_rig(w, h, hfov)
    cam = rig.left
    ctx = model.prepare(StereoFrame(0.0, img, img, rig, index=0))
    W, V, U = np.meshgrid(widths, vs, us, indexing="ij")
    z = model.width_m * cam.fx / W
    P = np.zeros((W.size, 7))
    P[:, 0] = ((U - cam.cx) * z / cam.fx).ravel()
    P[:, 1] = ((V - cam.cy) * z / cam.fy).ravel()
    P[:, 2] = z.ravel()
    P[:, 3] = 1.0
    out = np.empty(len(P))
    model.evaluate(ctx, np.ascontiguousarray(P), out)
    return out.reshape(W.shape)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--video", default="carphone", choices=("carphone", "astronaut", "photo"))
    ap.add_argument("--model", default="both", choices=("seed", "layout", "meanface", "learned", "both"))
    ap.add_argument("--frames", default="0,40,80")
    ap.add_argument("--wmin", type=float, default=0.4, help="smallest width / Haar width")
    ap.add_argument("--wmax", type=float, default=1.8)
    ap.add_argument("--out", default="docs/figures/face_landscape.png")
    a = ap.parse_args()
    idx = [int(s) for s in a.frames.split(",")]
    imgs = frames_of(a.video, idx)
    kinds = ["seed", "layout"] if a.model == "both" else [a.model]
    hf = HFOV[a.video]
    fig, axes = plt.subplots(len(kinds) * 2, len(imgs), figsize=(4 * len(imgs), 6.4 * len(kinds)),
                             squeeze=False)
    for ki, kind in enumerate(kinds):
        model = video_model(kind)
        for j, (i, img) in enumerate(zip(idx, imgs, strict=True)):
            h, w = img.shape[:2]
            box = haar_box(img)
            step = max(1.0, w / 160)
            us = np.arange(0.1 * w, 0.9 * w, step)
            vs = np.arange(0.1 * h, 0.9 * h, step)
            ref_w = box[2] if box else w / 4
            widths = ref_w * np.linspace(a.wmin, a.wmax, 29) / BOX_PER_WIDTH[kind]
            F = landscape(model, kind, img, hf, us, vs, widths)
            best_w = F.reshape(len(widths), -1).max(1)
            kw = int(np.argmax(best_w))
            kv, ku = np.unravel_index(int(np.argmax(F[kw])), F[kw].shape)
            bu, bv, bw = us[ku], vs[kv], widths[kw] * BOX_PER_WIDTH[kind]
            msg = (f"{a.video} frame {i} {kind}: peak F {best_w[kw]:.3f} at ({bu:.0f}, {bv:.0f}) box "
                   f"width {bw:.0f} px")
            if box:
                err = np.hypot(bu - box[0], bv - box[1]) / box[2]
                msg += (f"; Haar ({box[0]:.0f}, {box[1]:.0f}) width {box[2]:.0f}: centre off "
                        f"{100 * err:.0f} % of the width, size x{bw / box[2]:.2f}")
            print(msg)
            ax = axes[2 * ki, j]
            ax.imshow(img)
            ax.imshow(F[kw], extent=(us[0], us[-1] + step, vs[-1] + step, vs[0]), alpha=0.45, cmap="magma")
            if box:
                ax.add_patch(plt.Rectangle((box[0] - box[2] / 2, box[1] - box[2] / 2), box[2], box[2],
                                           fill=False, ec="lime", lw=1.5))
                ax.plot(box[0], box[1], "g+", ms=10)
            ax.add_patch(plt.Rectangle((bu - bw / 2, bv - bw / 2), bw, bw, fill=False, ec="cyan", lw=1.2,
                                       ls="--"))
            ax.plot(bu, bv, "c x", ms=8)
            ax.set_title(f"{kind}: F at best width, frame {i}", fontsize=9)
            ax.axis("off")
            ax = axes[2 * ki + 1, j]
            ax.plot(widths * BOX_PER_WIDTH[kind] / ref_w, best_w, "-o", ms=3)
            ax.axvline(1.0, color="g", ls=":", label="Haar width")
            ax.set_xlabel("model box width / Haar box width")
            ax.set_ylabel("best F over (u, v)")
            ax.set_title(f"{kind}: F vs size", fontsize=9)
            ax.legend(fontsize=8)
    fig.tight_layout()
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=80)
    print("wrote", a.out)


if __name__ == "__main__":
    main()
