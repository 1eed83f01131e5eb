"""Offline tracking of recorded stereo sequences, and export of simulated runs as such.

:func:`track_sequence` runs a tracker over two image sequences — folders or globs of image
files (sorted by name) or two video files — with a rig file (:mod:`vergence.vision.rigfile`)
and returns one row per frame: ``index, t, x, y, z, qw, qx, qy, qz, fitness, valid``, the
marker pose in the rig's reference frame Σ_ref (position NaN where the estimate is invalid).
:func:`write_rows` saves them as CSV or JSON.

:func:`export_run` turns a run file made with ``record.all_frames = true`` into exactly that
kind of input (PNG images + rig file, Σ_ref = world) plus ``truth.csv``, the true marker
pose per frame, so a tracker can be scored on simulated data.

The RM-GA searches a box in Σ_ref, ``window`` metres either side of a centre. By default the
centre is the point the two optical axes verge on in the first frame (vergence cameras look
at the marker); for parallel cameras it is 0.545 m (the depth of the seeds' desired relation)
in front of the cameras' midpoint. Give ``center`` when neither fits.
Pose parameters that are not searched take ``orientation`` (default identity) and the
window centre.
"""

from __future__ import annotations

import csv
import glob
import json
import math
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import cv2
import h5py
import numpy as np
from numpy.typing import NDArray

from vergence.errors import ConfigError, ImageError, RunFileError
from vergence.spatial import quat_canonical
from vergence.vision.camera import StereoRig
from vergence.vision.frame import StereoFrame
from vergence.vision.genome import DESIRED_RELATION, DOF_NAMES
from vergence.vision.rigfile import RigFile, load_rig, write_rig
from vergence.vision.tracker import PoseTracker

F64 = NDArray[np.float64]
U8 = NDArray[np.uint8]

IMAGE_EXTS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".ppm", ".pgm", ".webp")
VIDEO_EXTS = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg")
COLUMNS = ("index", "t", "x", "y", "z", "qw", "qx", "qy", "qz", "fitness", "valid")
DEFAULT_FPS = 30.0
#: Marker depth assumed in front of parallel cameras: the seeds' desired relation, 0.545 m.
DEFAULT_DEPTH = float(DESIRED_RELATION[2])


# -- sources -------------------------------------------------------------------------------
class _Source:
    """A sequence of RGB images from image files or a video file."""

    def __init__(self, spec: str | Path, side: str) -> None:
        self.spec = str(spec)
        self.side = side
        p = Path(spec)
        self.files: list[Path] | None = None
        self.video: Path | None = None
        if p.is_dir():
            self.files = sorted(f for f in p.iterdir() if f.suffix.lower() in IMAGE_EXTS)
            if not self.files:
                raise ConfigError(f"{side} source {p}: folder holds no image files "
                                  f"({', '.join(IMAGE_EXTS)})")
        elif p.is_file() and p.suffix.lower() in VIDEO_EXTS:
            self.video = p
        elif p.is_file() and p.suffix.lower() in IMAGE_EXTS:
            self.files = [p]
        elif any(c in self.spec for c in "*?["):
            self.files = sorted(Path(f) for f in glob.glob(self.spec)
                                if Path(f).suffix.lower() in IMAGE_EXTS)
            if not self.files:
                raise ConfigError(f"{side} source: pattern {self.spec!r} matches no image files")
        elif p.is_file():
            raise ConfigError(f"{side} source {p}: unknown file type {p.suffix!r}; give a folder "
                              f"or glob of images or a video ({', '.join(VIDEO_EXTS)})")
        else:
            raise ConfigError(f"{side} source {p} not found")

    def count(self) -> int | None:
        """Number of frames (None for a video: not known reliably before reading it)."""
        return None if self.files is None else len(self.files)

    def __iter__(self) -> Iterator[tuple[str, U8]]:
        if self.files is not None:
            for f in self.files:
                img = cv2.imread(str(f), cv2.IMREAD_COLOR)
                if img is None:
                    raise ImageError(f"{self.side} image {f} could not be read")
                yield str(f), np.asarray(cv2.cvtColor(img, cv2.COLOR_BGR2RGB), dtype=np.uint8)
            return
        assert self.video is not None
        cap = cv2.VideoCapture(str(self.video))
        if not cap.isOpened():
            raise ConfigError(f"{self.side} video {self.video} could not be opened")
        try:
            k = 0
            while True:
                ok, img = cap.read()
                if not ok:
                    break
                rgb = np.asarray(cv2.cvtColor(img, cv2.COLOR_BGR2RGB), dtype=np.uint8)
                yield f"{self.video} frame {k}", rgb
                k += 1
        finally:
            cap.release()


# -- search window -------------------------------------------------------------------------
def vergence_point(rig: StereoRig, max_range: float = 5.0) -> F64 | None:
    """Midpoint of the closest approach of the two optical axes in Σ_ref, or None when the
    axes are (nearly) parallel or meet behind a camera or beyond ``max_range`` metres."""
    p1, d1 = rig.T_ref_left[:3, 3], rig.T_ref_left[:3, 2]
    p2, d2 = rig.T_ref_right[:3, 3], rig.T_ref_right[:3, 2]
    w = p1 - p2
    b = float(d1 @ d2)
    den = 1.0 - b * b
    if den < 1e-6:
        return None
    s = (b * float(d2 @ w) - float(d1 @ w)) / den
    u = (float(d2 @ w) - b * float(d1 @ w)) / den
    if not (0.05 < s < max_range and 0.05 < u < max_range):
        return None
    out: F64 = 0.5 * ((p1 + s * d1) + (p2 + u * d2))
    return out


def search_centre(rig: StereoRig) -> F64:
    """Default centre of the RM-GA search box: the vergence point of the optical axes, or,
    for (nearly) parallel cameras, the point :data:`DEFAULT_DEPTH` metres in front of the
    midpoint between the cameras along their mean optical axis."""
    v = vergence_point(rig)
    if v is not None:
        return v
    mid = 0.5 * (rig.T_ref_left[:3, 3] + rig.T_ref_right[:3, 3])
    axis = rig.T_ref_left[:3, 2] + rig.T_ref_right[:3, 2]
    out: F64 = mid + DEFAULT_DEPTH * axis / np.linalg.norm(axis)
    return out


def make_offline_tracker(
    kind: str, rig0: StereoRig, unknown: Sequence[str] = ("x", "y", "z"),
    generations: int = 15, population: int = 60, seed: int = 0,
    center: Sequence[float] | None = None, window: float = 0.15,
    orientation: Sequence[float] | None = None,
) -> PoseTracker:
    """The tracker :func:`track_sequence` uses (see the module docstring for the window)."""
    if kind == "blobs":
        from vergence.vision.blobs import BlobTriangulationTracker

        return BlobTriangulationTracker()
    if kind != "rmga":
        raise ConfigError(f"tracker kind must be 'rmga' or 'blobs', got {kind!r}")
    from vergence.vision.rmga import RMGAConfig, RMGATracker

    q = quat_canonical(np.asarray(orientation if orientation is not None else (1, 0, 0, 0),
                                  dtype=np.float64))
    eps = q[1:]
    c = np.asarray(center, dtype=np.float64) if center is not None else search_centre(rig0)
    if c.shape != (3,) or not np.isfinite(c).all():
        raise ConfigError(f"search centre must be 3 finite numbers x, y, z, got {center!r}")
    if not window > 0:
        raise ConfigError(f"search window half-width must be > 0, got {window}")
    pos_ranges = [(float(v - window), float(v + window)) for v in c]
    ori_ranges = [(max(-1.0, float(e) - 0.3), min(1.0, float(e) + 0.3)) for e in eps]
    try:
        cfg = RMGAConfig(population=population, generations_per_frame=generations,
                         unknown=tuple(unknown), ranges=tuple(pos_ranges + ori_ranges),
                         fixed=(*(float(v) for v in c), *(float(e) for e in eps)), seed=seed)
    except ValueError as exc:
        raise ConfigError(f"rmga tracker: {exc} (valid unknowns: {', '.join(DOF_NAMES)})") from None
    return RMGATracker(cfg)


# -- tracking ------------------------------------------------------------------------------
def track_sequence(
    left_source: str | Path,
    right_source: str | Path,
    rig_file: str | Path | RigFile,
    tracker_kind: str = "rmga",
    unknown: Sequence[str] = ("x", "y", "z"),
    generations: int = 15,
    seed: int = 0,
    fps: float | None = None,
    population: int = 60,
    center: Sequence[float] | None = None,
    window: float = 0.15,
    orientation: Sequence[float] | None = None,
    progress: Callable[[int, int | None], None] | None = None,
) -> list[dict[str, Any]]:
    """Track the marker through a recorded stereo sequence; one row per frame.

    ``t`` is ``index / fps`` when ``fps`` is given, else the rig file's ``t`` / ``fps``, else
    ``index / 30``. ``progress(done, total)`` is called after each frame (total None for
    videos). Raises :class:`ConfigError` / :class:`ImageError` for mismatched frame counts,
    image sizes that differ from the rig, or unreadable inputs.
    """
    rig = rig_file if isinstance(rig_file, RigFile) else load_rig(rig_file)
    if fps is not None and not fps > 0:
        raise ConfigError(f"fps must be > 0, got {fps}")
    left, right = _Source(left_source, "left"), _Source(right_source, "right")
    nl, nr = left.count(), right.count()
    if nl is not None and nr is not None and nl != nr:
        raise ConfigError(f"left and right sequences differ in length: {nl} images in "
                          f"{left.spec}, {nr} in {right.spec}")
    n = nl if nl is not None else nr
    if n is not None and rig.n_frames is not None and n != rig.n_frames:
        raise ConfigError(f"{rig.source} has camera poses for {rig.n_frames} frames but the "
                          f"sequence has {n}")
    tracker = make_offline_tracker(tracker_kind, rig(0), unknown, generations, population, seed,
                                   center, window, orientation)
    tracker.reset(seed)
    rows: list[dict[str, Any]] = []
    w, h = rig.size
    it_l, it_r = iter(left), iter(right)
    i = 0
    while True:
        a = next(it_l, None)
        b = next(it_r, None)
        if a is None or b is None:
            if a is not None or b is not None:
                longer = "left" if a is not None else "right"
                raise ConfigError(f"left and right sequences differ in length: the {longer} one "
                                  f"has more than {i} frames ({left.spec}, {right.spec})")
            break
        for (name, img), side in ((a, "left"), (b, "right")):
            if img.shape[:2] != (h, w):
                raise ImageError(f"{side} image {name} is {img.shape[1]}x{img.shape[0]} but "
                                 f"{rig.source} says image_size [{w}, {h}]")
        if rig.n_frames is not None and i >= rig.n_frames:
            raise ConfigError(f"{rig.source} has camera poses for {rig.n_frames} frames but the "
                              f"sequence is longer")
        if fps is not None:
            t = i / fps
        else:
            tr = rig.time(i)
            t = tr if tr is not None else i / DEFAULT_FPS
        est = tracker.update(StereoFrame(t, a[1], b[1], rig(i), i))
        p = est.position if est.valid else np.full(3, np.nan)
        q = est.quat if est.valid else np.full(4, np.nan)
        rows.append({"index": i, "t": float(t), "x": float(p[0]), "y": float(p[1]),
                     "z": float(p[2]), "qw": float(q[0]), "qx": float(q[1]), "qy": float(q[2]),
                     "qz": float(q[3]), "fitness": float(est.fitness), "valid": bool(est.valid)})
        i += 1
        if progress is not None:
            progress(i, n)
    if i == 0:
        raise ConfigError(f"no frames read from {left.spec} and {right.spec}")
    if rig.n_frames is not None and i != rig.n_frames:
        raise ConfigError(f"{rig.source} has camera poses for {rig.n_frames} frames but the "
                          f"sequence has {i}")
    return rows


def write_rows(rows: Sequence[dict[str, Any]], path: str | Path) -> Path:
    """Save rows as CSV (``.csv``, header line, ``nan`` for invalid) or JSON (``.json``, a list
    of objects, ``null`` for invalid)."""
    p = Path(path)
    ext = p.suffix.lower()
    if ext not in (".csv", ".json"):
        raise ConfigError(f"output {p}: use a .csv or .json file name")
    p.parent.mkdir(parents=True, exist_ok=True)
    if ext == ".json":
        clean = [{k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                  for k, v in r.items()} for r in rows]
        p.write_text(json.dumps(clean, indent=1) + "\n", encoding="utf-8")
    else:
        cols = list(rows[0].keys()) if rows else list(COLUMNS)
        with p.open("w", newline="", encoding="utf-8") as fh:
            wr = csv.DictWriter(fh, fieldnames=cols)
            wr.writeheader()
            for r in rows:
                wr.writerow({k: (int(v) if isinstance(v, bool) else v) for k, v in r.items()})
    return p


def read_rows(path: str | Path) -> list[dict[str, float]]:
    """Read a CSV written by :func:`write_rows` or :func:`export_run` (all values as float)."""
    with Path(path).open(newline="", encoding="utf-8") as fh:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(fh)]


# -- export --------------------------------------------------------------------------------
def export_run(run_h5: str | Path, out_dir: str | Path, images: bool = False) -> dict[str, Path]:
    """Export a run file for offline tracking: ``rig.json`` (per-frame camera poses,
    Σ_ref = world), ``truth.csv`` (the *ground-truth* marker pose per frame, world frame, for
    scoring a tracker — no tracker ever sees it), a ``README.txt``, and with ``images`` the
    stereo pairs as ``left/000000.png``, ``right/000000.png``, ...

    Needs a run made with ``record.all_frames = true``; raises :class:`RunFileError` otherwise.
    """
    src = Path(run_h5)
    if not src.is_file():
        raise RunFileError(f"run file {src} not found")
    out = Path(out_dir)
    try:
        f = h5py.File(src, "r")
    except OSError as exc:
        raise RunFileError(f"{src}: unreadable HDF5 ({exc})") from None
    with f:
        g = f.get("frames")
        if g is None or "T_world_left" not in g or "left" not in g:
            raise RunFileError(
                f"{src} has no stored stereo frames (frames/...); export needs a run made with "
                "record.all_frames = true in its config ([record] all_frames = true)")
        t = g["t"][()]
        K = g["K"][()]
        T_l, T_r = g["T_world_left"][()], g["T_world_right"][()]
        n, h, w = g["left"].shape[:3]
        if "frame" not in f or "true" not in f["frame"]:
            raise RunFileError(f"{src}: frame/true missing; not a complete vergence run file")
        ft, ftrue = f["frame/t"][()], f["frame/true"][()]
        out.mkdir(parents=True, exist_ok=True)
        paths: dict[str, Path] = {}
        if images:
            for side in ("left", "right"):
                d = out / side
                d.mkdir(exist_ok=True)
                ds = g[side]
                for i in range(n):
                    p = d / f"{i:06d}.png"
                    if not cv2.imwrite(str(p), cv2.cvtColor(ds[i], cv2.COLOR_RGB2BGR)):
                        raise RunFileError(f"could not write {p}")
                paths[side] = d
    from vergence.vision.camera import CameraIntrinsics

    cam = CameraIntrinsics(int(w), int(h), float(K[0, 0]), float(K[1, 1]),
                           float(K[0, 2]), float(K[1, 2]))
    dt = np.diff(t)
    fps = float(round(1.0 / np.median(dt), 6)) if dt.size and np.median(dt) > 0 else None
    rig = RigFile(cam, cam, frames={i: (T_l[i], T_r[i]) for i in range(n)},
                  times={i: float(t[i]) for i in range(n)}, fps=fps, source=str(out / "rig.json"))
    paths["rig"] = write_rig(rig, out / "rig.json")
    # truth per stored frame: the frame/ row with the same exposure time
    j = np.clip(np.searchsorted(ft, t - 1e-9), 0, len(ft) - 1) if len(ft) else np.zeros(0, int)
    tp = out / "truth.csv"
    with tp.open("w", newline="", encoding="utf-8") as fh:
        wr = csv.writer(fh)
        wr.writerow(COLUMNS[:9])
        for i in range(n):
            if len(ft) == 0 or abs(ft[j[i]] - t[i]) > 1e-6:
                raise RunFileError(f"{src}: no frame/true row at t = {t[i]:.4f} s")
            v = ftrue[j[i]]
            q = quat_canonical(v[3:7])
            wr.writerow([i, f"{t[i]:.6f}", *(f"{x:.9g}" for x in v[:3]), *(f"{x:.9g}" for x in q)])
    paths["truth"] = tp
    readme = out / "README.txt"
    readme.write_text(
        f"Exported from {src.name} by vergence export.\n"
        "rig.json   camera intrinsics and per-frame camera poses (reference frame = world)\n"
        "truth.csv  GROUND TRUTH: true marker pose per frame in the world frame (simulation);\n"
        "           for scoring a tracker's output, never an input to it\n"
        + ("left/, right/  the stereo images, one PNG per frame (000000.png, ...)\n"
           if images else "")
        + "Track with: vergence track left right --rig rig.json --out poses.csv\n",
        encoding="utf-8")
    paths["readme"] = readme
    return paths


__all__ = ["COLUMNS", "export_run", "make_offline_tracker", "read_rows", "search_centre",
           "track_sequence", "vergence_point", "write_rows"]
