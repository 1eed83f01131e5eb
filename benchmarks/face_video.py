"""Face tracker on a (package-shipped) real face photo made into a video, against OpenCV's
bundled Haar cascade on the same frames (issue 8, "real video").

No network: the video is scikit-image's ``astronaut`` photo (a real portrait) moved, scaled
and rotated over the frames with ``cv2.warpAffine`` on a canvas of the photo's own border,
with brightness drift and sensor-like noise, written to an MJPG ``.avi`` and read back
through ``vergence track``'s video reader. The truth is known (the warp of the photo's face
centre), so each method's error is measured too.

Per method: frames where it finds the face; ms per frame. Agreement: in the frames where
the Haar detector finds the face, the share where the GA face tracker also finds it with its
centre within 10 % of the detector's face width of the detector's centre. The two define
"centre" differently (the cascade's box sits higher: eyes and brows; the brightness model's
skin ellipse includes the chin): on the unwarped photo the box centre is (+6.5, −10.5) px from
the model's centre for a 95 px box, 13 % of its width. So agreement is printed twice: raw,
and with that one offset (measured on the reference photo, then carried by the GA's own
scale and roll estimate to each frame). Run: ``python benchmarks/face_video.py [--frames N]``.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from skimage import data

from vergence.vision.face.video import track_face_frames
from vergence.vision.offline import _Source

FACE_PX = np.array([218.0, 124.0])  # the model's face centre in the photo (systems.patient)
MODEL_HALF_W_PX = 40.0  # the model's skin half-width in the photo, px
W, H = 640, 480


def make_video(n: int, seed: int = 0) -> tuple[list[np.ndarray], np.ndarray, np.ndarray, np.ndarray]:
    """Frames (RGB), true model-centre (n, 2) px, scale (n,), roll (n,) rad of each frame."""
    rng = np.random.default_rng(seed)
    photo = data.astronaut()
    k = np.arange(n)
    scale = 0.9 + 0.25 * np.sin(2 * np.pi * k / 120.0)
    roll = np.radians(12.0) * np.sin(2 * np.pi * k / 80.0)
    centre = np.column_stack(
        [W / 2 + 150 * np.sin(2 * np.pi * k / 100.0), H / 2 - 20 + 60 * np.sin(2 * np.pi * k / 70.0 + 1.0)]
    )
    gain = 1.0 + 0.15 * np.sin(2 * np.pi * k / 90.0)
    frames = []
    for i in range(n):
        c, s = math.cos(roll[i]) * scale[i], math.sin(roll[i]) * scale[i]
        A = np.array([[c, -s, 0.0], [s, c, 0.0]])
        A[:, 2] = centre[i] - A[:, :2] @ FACE_PX
        img = cv2.warpAffine(photo, A, (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        img = img.astype(np.float64) * gain[i] + rng.normal(0.0, 5.0, img.shape)
        frames.append(np.clip(img, 0, 255).astype(np.uint8))
    return frames, centre, scale, roll


def haar(frames: list[np.ndarray]) -> tuple[list[tuple[float, float, float] | None], float]:
    """(centre x, centre y, width) of the largest detection per frame; ms per frame."""
    casc = cv2.CascadeClassifier(cv2.data.haarcascades + "haarcascade_frontalface_default.xml")
    out: list[tuple[float, float, float] | None] = []
    t0 = time.perf_counter()
    for img in frames:
        g = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
        det = casc.detectMultiScale(g, scaleFactor=1.1, minNeighbors=5, minSize=(40, 40))
        if len(det) == 0:
            out.append(None)
            continue
        x, y, w, h = max(det, key=lambda d: d[2] * d[3])
        out.append((x + w / 2, y + h / 2, float(w)))
    return out, (time.perf_counter() - t0) * 1e3 / len(frames)


def reference_offset() -> tuple[np.ndarray, float]:
    """Haar box centre minus the model centre on the unwarped photo (px), and the box width."""
    photo = data.astronaut()
    ((hx, hy, hw),) = [d for d in haar([photo])[0] if d is not None]
    return np.array([hx, hy]) - FACE_PX, hw


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--plane", default="skin", help="skin | skin_surface | luma (the model's brightness)")
    ap.add_argument("--model", default="seed", help="seed (the patient scene's model) | layout | learned")
    ap.add_argument("--turn", type=float, nargs=3, default=(0.5, 0.5, 0.5), help="ε half-ranges (learned)")
    ap.add_argument("--no-scan", action="store_true",
                    help="learned: the earlier random search instead of the deterministic scan")
    a = ap.parse_args()
    frames, centre, scale, roll = make_video(a.frames, a.seed)
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "astronaut.avi"
        vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (W, H))
        for f in frames:
            vw.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
        vw.release()
        video = [img for _, img in _Source(path, "video")]  # what vergence track reads
    assert len(video) == len(frames), (len(video), len(frames))
    extra = {"turn": tuple(a.turn), "scan": not a.no_scan} if a.model == "learned" else {}
    rows = track_face_frames(video, hfov_deg=60.0, generations=15, seed=a.seed, plane=a.plane, model=a.model,
                             **extra)
    det, haar_ms = haar(video)
    off0, w0 = reference_offset()
    ga_ms = float(np.median([r["ms"] for r in rows]))
    ga_found = np.array([r["valid"] for r in rows])
    ga_c = np.array([[r["u"], r["v"]] for r in rows])
    haar_found = np.array([d is not None for d in det])
    print(
        f"video: {len(video)} frames {W}x{H} (astronaut photo: scale 0.65-1.15, roll ±12°, "
        f"±150/±60 px, gain ±15 %, noise σ 5 DN, MJPG)"
    )
    print(
        f"GA face tracker: found {ga_found.sum()}/{len(video)} frames, {ga_ms:.1f} ms/frame "
        f"(median, 60 x 15 generations)"
    )
    print(f"Haar cascade:    found {haar_found.sum()}/{len(video)} frames, {haar_ms:.1f} ms/frame")
    # errors against the truth (each method's own centre convention)
    rot = np.stack([[np.cos(roll), -np.sin(roll)], [np.sin(roll), np.cos(roll)]]).transpose(2, 0, 1)
    haar_truth = centre + scale[:, None] * np.einsum("nij,j->ni", rot, off0)
    seed_model = a.model == "seed"  # its centre: the skin ellipse's; the layout's: the face box's
    ga_err = np.linalg.norm(ga_c - (centre if seed_model else haar_truth), axis=1)[ga_found]
    true_w = 2 * MODEL_HALF_W_PX * scale
    print(
        f"GA centre vs truth (valid frames): median {np.median(ga_err):.1f} px, "
        f"95th pct {np.percentile(ga_err, 95):.1f} px; as share of the face width: median "
        f"{100 * np.median(ga_err / true_w[ga_found]):.1f} %"
    )
    hc = np.array([d[:2] if d is not None else (np.nan, np.nan) for d in det])
    hw = np.array([d[2] if d is not None else np.nan for d in det])
    h_err = np.linalg.norm(hc - haar_truth, axis=1)[haar_found]
    w_share = np.median(hw[haar_found] / (w0 * scale[haar_found]))
    print(
        f"Haar centre vs truth (found frames): median {np.median(h_err):.1f} px, 95th pct "
        f"{np.percentile(h_err, 95):.1f} px; width {100 * w_share:.0f} % of the true box "
        f"width (median)"
    )
    # agreement on the detector's frames
    idx = np.flatnonzero(haar_found)
    raw = ga_found[idx] & (np.linalg.norm(ga_c[idx] - hc[idx], axis=1) <= 0.1 * hw[idx])
    # the convention offset, carried by the GA's own scale and roll
    ga_w_ref = 2 * MODEL_HALF_W_PX if seed_model else w0  # the GA's width on the reference photo
    ga_scale = np.array([r["width_px"] for r in rows]) / ga_w_ref
    ga_roll = np.array([r["roll"] for r in rows])
    grot = np.stack([[np.cos(ga_roll), -np.sin(ga_roll)], [np.sin(ga_roll), np.cos(ga_roll)]]).transpose(
        2, 0, 1
    )
    ga_as_haar = ga_c + ga_scale[:, None] * np.einsum("nij,j->ni", grot, off0 if seed_model else 0 * off0)
    conv = ga_found[idx] & (np.linalg.norm(ga_as_haar[idx] - hc[idx], axis=1) <= 0.1 * hw[idx])
    print(
        f"agreement on the {len(idx)} Haar frames (GA found, centre within 10 % of the Haar "
        f"width): raw {100 * raw.mean():.1f} %; with the centre-convention offset "
        f"({off0[0]:+.1f}, {off0[1]:+.1f}) px of a {w0:.0f} px box: {100 * conv.mean():.1f} % "
        f"(target >= 90 %)"
    )
    # size: the GA's face width over the detector's, against the same ratio on the reference
    ga_w = np.array([r["width_px"] for r in rows])
    both = idx[ga_found[idx]]
    ratio = (ga_w[both] / hw[both]) / (ga_w_ref / w0)
    print(f"size agreement (GA width / Haar width, 1 = as on the reference photo): median "
          f"{np.median(ratio):.2f}, within ±10 % in {100 * np.mean(np.abs(ratio - 1) <= 0.1):.1f} % "
          f"of the frames both found")
    found_where_haar = ga_found[idx].mean()
    print(f"GA finds the face in {100 * found_where_haar:.1f} % of the Haar frames")


if __name__ == "__main__":
    main()
