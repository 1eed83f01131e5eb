"""Offline tracking of recorded stereo sequences, and export of simulated runs as such.

:func:`track_sequence` runs a tracker over two image sequences — folders or globs of image
files (sorted by name) or two video files — with a rig file (:mod:`vergence.vision.rigfile`)
and returns one row per frame: ``index, t, x, y, z, qw, qx, qy, qz, fitness, valid, reason``:
the marker pose (its frame Σ_M, :mod:`vergence.marker`) in the rig's reference frame Σ_ref,
position and orientation NaN where the estimate is invalid, and ``reason`` saying why.
:func:`write_rows` saves them as CSV or JSON.

:func:`export_run` turns a run file made with ``record.all_frames = true`` into exactly that
kind of input (PNG images + rig file, Σ_ref = world, with the run's own search window in its
``search`` section) plus ``truth.csv``, the true marker pose per frame, so a tracker can be
scored on simulated data: ``vergence track left right --rig rig.json`` in the exported folder
needs no other flag.

Where the RM-GA looks (each from the command line, else the rig file's ``search``, else):

* ``unknown``: all six pose parameters (position and orientation are searched);
* ``center``: the point the two optical axes verge on in the first frame (vergence cameras
  look at the marker); for parallel cameras, :data:`DEFAULT_DEPTH` metres in front of the
  cameras' midpoint along their mean optical axis;
* ``window``: ±0.15 m around the centre; the window then follows the target
  (:mod:`vergence.vision.ga.window`), so a target that travels further is still tracked;
* ``orientation``: the marker facing the camera pair (:func:`facing_orientation`): its x
  axis along the baseline from the left to the right camera, its z axis along the cameras'
  mean viewing direction, y completing the frame (down as seen from the cameras). The ε
  genes search ±0.3 (±35°) around it, so Σ_ref can be any frame: the hand, a camera, or the
  world.

The RM-GA runs refined, with evidence-based validity and a following window (the defaults of
:class:`~vergence.vision.rmga.RMGAConfig`); ``pure_ga=True`` (``--pure-ga``) runs the seeds'
GA instead.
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
from vergence.spatial import R_to_quat, quat_canonical, quat_to_R
from vergence.vision.camera import StereoRig
from vergence.vision.frame import StereoFrame
from vergence.vision.ga.genome import DESIRED_RELATION, DOF_NAMES
from vergence.vision.rigfile import RigFile, SearchHints, load_rig, write_rig
from vergence.vision.tracker import PoseEstimate, PoseTracker

F64 = NDArray[np.float64]
U8 = NDArray[np.uint8]

IMAGE_EXTS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".ppm", ".pgm", ".webp")
VIDEO_EXTS = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg")
COLUMNS = ("index", "t", "x", "y", "z", "qw", "qx", "qy", "qz", "fitness", "valid", "reason")
#: Default half-width of the search window (m).
DEFAULT_WINDOW = 0.15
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


def facing_orientation(rig: StereoRig) -> F64:
    """Orientation (w, x, y, z) in Σ_ref of a marker facing the camera pair: x along the
    baseline (left → right camera), z along the cameras' mean optical axis made orthogonal to
    x, y = z × x (the marker frame of :mod:`vergence.marker`: z along the viewing direction)."""
    x = rig.T_ref_right[:3, 3] - rig.T_ref_left[:3, 3]
    if np.linalg.norm(x) < 1e-9:
        x = rig.T_ref_left[:3, 0].copy()
    x = x / np.linalg.norm(x)
    z = rig.T_ref_left[:3, 2] + rig.T_ref_right[:3, 2]
    z = z - (z @ x) * x
    if np.linalg.norm(z) < 1e-9:  # optical axes along the baseline: no sensible default
        z = rig.T_ref_left[:3, 2] - (rig.T_ref_left[:3, 2] @ x) * x
    z = z / np.linalg.norm(z)
    return R_to_quat(np.column_stack([x, np.cross(z, x), z]))


def make_offline_tracker(
    kind: str, rig0: StereoRig, unknown: Sequence[str] | None = None,
    generations: int = 15, population: int = 60, seed: int = 0,
    center: Sequence[float] | None = None, window: float | Sequence[float] | None = None,
    orientation: Sequence[float] | None = None, hints: SearchHints | None = None,
    pure_ga: bool = False,
) -> PoseTracker:
    """The tracker :func:`track_sequence` uses (see the module docstring for the window).
    Arguments that are None come from ``hints`` (the rig file's ``search``), else defaults."""
    if kind == "blobs":
        from vergence.vision.blobs import BlobTriangulationTracker

        return BlobTriangulationTracker()
    if kind != "rmga":
        raise ConfigError(f"tracker kind must be 'rmga' or 'blobs', got {kind!r}")
    from vergence.vision.rmga import RMGAConfig

    h = hints or SearchHints()
    unk = tuple(unknown if unknown is not None else h.unknown or DOF_NAMES)
    q_src = orientation if orientation is not None else h.orientation
    try:
        q = quat_canonical(np.asarray(q_src if q_src is not None else facing_orientation(rig0),
                                      dtype=np.float64))
    except ValueError:
        raise ConfigError(f"orientation must be a quaternion qw,qx,qy,qz, got {q_src!r}") from None
    c_src = center if center is not None else h.center
    c = np.asarray(c_src, dtype=np.float64) if c_src is not None else search_centre(rig0)
    if c.shape != (3,) or not np.isfinite(c).all():
        raise ConfigError(f"search centre must be 3 finite numbers x, y, z, got {c_src!r}")
    w_src = window if window is not None else h.window
    w = np.atleast_1d(np.asarray(w_src if w_src is not None else DEFAULT_WINDOW, dtype=np.float64))
    if w.shape == (1,):
        w = np.repeat(w, 3)
    if w.shape != (3,) or not (np.isfinite(w).all() and (w > 0).all()):
        raise ConfigError(f"search window half-width must be > 0 m (one number or three), "
                          f"got {w_src!r}")
    pos_ranges = [(float(v - d), float(v + d)) for v, d in zip(c, w, strict=True)]
    ori_ranges = [(-0.3, 0.3)] * 3
    kw = dict(population=population, generations_per_frame=generations, unknown=unk,
              ranges=tuple(pos_ranges + ori_ranges), fixed=(*(float(v) for v in c), 0.0, 0.0, 0.0),
              orientation=tuple(float(v) for v in q), seed=seed)
    try:
        cfg = RMGAConfig.seed_faithful(**kw) if pure_ga else RMGAConfig(**kw)  # type: ignore[arg-type]
    except ValueError as exc:
        raise ConfigError(f"rmga tracker: {exc} (valid unknowns: {', '.join(DOF_NAMES)})") from None
    from vergence.vision.rmga import RMGATracker

    return RMGATracker(cfg)


# -- tracking ------------------------------------------------------------------------------
def track_sequence(
    left_source: str | Path,
    right_source: str | Path,
    rig_file: str | Path | RigFile,
    tracker_kind: str = "rmga",
    unknown: Sequence[str] | None = None,
    generations: int = 15,
    seed: int = 0,
    fps: float | None = None,
    population: int = 60,
    center: Sequence[float] | None = None,
    window: float | Sequence[float] | None = None,
    orientation: Sequence[float] | None = None,
    progress: Callable[[int, int | None], None] | None = None,
    pure_ga: bool = False,
    on_frame: Callable[[StereoFrame, PoseEstimate], None] | None = None,
) -> list[dict[str, Any]]:
    """Track the marker through a recorded stereo sequence; one row per frame.

    ``unknown``, ``center``, ``window``, ``orientation``: where the RM-GA searches (None: the
    rig file's ``search`` section, else the defaults of the module docstring).

    ``t`` is ``index / fps`` when ``fps`` is given, else the rig file's ``t`` / ``fps``, else
    ``index / 30``. ``progress(done, total)`` is called after each frame (total None for
    videos); ``on_frame(frame, estimate)`` after each frame is tracked (a live view). Raises
    :class:`ConfigError` / :class:`ImageError` for mismatched frame counts,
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
                                   center, window, orientation, rig.search, pure_ga)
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
        frame = StereoFrame(t, a[1], b[1], rig(i), i)
        est = tracker.update(frame)
        if on_frame is not None:
            on_frame(frame, est)
        p = est.position if est.valid else np.full(3, np.nan)
        q = est.quat if est.valid else np.full(4, np.nan)
        rows.append({"index": i, "t": float(t), "x": float(p[0]), "y": float(p[1]),
                     "z": float(p[2]), "qw": float(q[0]), "qx": float(q[1]), "qy": float(q[2]),
                     "qz": float(q[3]), "fitness": float(est.fitness), "valid": bool(est.valid),
                     "reason": est.reason})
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


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """Read a CSV written by :func:`write_rows` or :func:`export_run` (values as float, the
    ``reason`` column as text)."""
    with Path(path).open(newline="", encoding="utf-8") as fh:
        return [{k: (v if k == "reason" else float(v)) for k, v in r.items()}
                for r in csv.DictReader(fh)]


# -- export --------------------------------------------------------------------------------
def export_run(run_h5: str | Path, out_dir: str | Path, images: bool = False,
               overwrite: bool = False) -> dict[str, Path]:
    """Export a run file for offline tracking: ``rig.json`` (per-frame camera poses,
    Σ_ref = world), ``truth.csv`` (the *ground-truth* marker pose per frame, world frame, for
    scoring a tracker — no tracker ever sees it), a ``README.txt``, and with ``images`` the
    stereo pairs as ``left/000000.png``, ``right/000000.png``, ...

    Needs a run made with ``record.all_frames = true``; raises :class:`RunFileError` otherwise.
    ``out_dir`` must not exist, or be an empty folder; an existing one with files in it is
    refused (:class:`ConfigError`) unless ``overwrite`` (its files of the same names are then
    replaced, others left).
    """
    src = Path(run_h5)
    if not src.is_file():
        raise RunFileError(f"run file {src} not found")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"export folder {out} is not a folder (a file of that name exists); "
                          "give a new folder name")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise ConfigError(f"export folder {out} exists and is not empty; give a new folder, or "
                          "--force to write into it (files of the same names are replaced)")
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
        cfg = _run_config(f)
        T_we0 = _hand_at(f, float(t[0])) if n else None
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
    rig = RigFile(cam, cam, frames={i: (T_l[i], T_r[i]) for i in range(n)},
                  times={i: float(t[i]) for i in range(n)}, fps=_frame_rate(cfg, t),
                  source=str(out / "rig.json"), search=_run_search(cfg, T_we0),
                  comment=f"exported from {src.name} by vergence export; reference frame = world")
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
        "rig.json   camera intrinsics and per-frame camera poses (reference frame = world),\n"
        "           and the run's own search window (\"search\": where the tracker starts)\n"
        "truth.csv  GROUND TRUTH: true marker pose per frame in the world frame (simulation);\n"
        "           for scoring a tracker's output, never an input to it\n"
        + ("left/, right/  the stereo images, one PNG per frame (000000.png, ...)\n"
           "Track with (in this folder): vergence track left right --rig rig.json --out poses.csv\n"
           if images else
           "No images: export again with --images to track this run offline.\n"),
        encoding="utf-8")
    paths["readme"] = readme
    return paths


def _run_config(f: h5py.File) -> Any:
    """The run's config (a :class:`~vergence.config.RunConfig`), or None if not readable."""
    import tomllib

    from vergence.config import config_from_dict

    try:
        return config_from_dict(tomllib.loads(str(f.attrs["config_toml"])))
    except (KeyError, ValueError, ConfigError):
        return None


def _hand_at(f: h5py.File, t0: float) -> F64 | None:
    """W T_E at exposure of the first stored frame (the run's reference frame): the first
    image's ``T_world_ref`` attribute, else the recorded hand pose nearest in time."""
    img = f.get("images/first_left")
    if img is not None and "T_world_ref" in img.attrs and abs(float(img.attrs.get("t", t0)) - t0) < 1e-6:
        return np.asarray(img.attrs["T_world_ref"], dtype=np.float64).reshape(4, 4)
    if "tick" in f and "hand" in f["tick"] and len(f["tick/t"]):
        tt = f["tick/t"][()]
        p = f["tick/hand"][int(np.argmin(np.abs(tt - t0)))]
        if np.isfinite(p).all():
            T = np.eye(4)
            T[:3, :3] = quat_to_R(p[3:7])
            T[:3, 3] = p[:3]
            return T
    return None


def _frame_rate(cfg: Any, t: F64) -> float | None:
    """The run's configured frame rate (exposure times fall on 1 ms control ticks, so
    1 / median spacing of a 30 fps run reads 30.30303), else the mean rate of ``t``."""
    if cfg is not None:
        return float(cfg.run.frame_rate)
    if t.size > 1 and t[-1] > t[0]:
        return float(round((t.size - 1) / (t[-1] - t[0]), 3))
    return None


def _run_search(cfg: Any, T_we: F64 | None) -> SearchHints | None:
    """The run's RM-GA search window at the first frame, in the world: the window (ranges of
    ``tracker``, centred on the desired relation by default) and the desired orientation,
    carried from the hand frame Σ_E to the world with W T_E of that frame. It is the prior the
    closed loop's own tracker searched with, not the truth."""
    if cfg is None or T_we is None:
        return None
    from vergence.spatial import eps_to_quat
    from vergence.vision.ga.genome import DEFAULT_RANGES

    r = {**DEFAULT_RANGES, **cfg.tracker.ranges}
    lo = np.array([r[k][0] for k in ("x", "y", "z")])
    hi = np.array([r[k][1] for k in ("x", "y", "z")])
    R = T_we[:3, :3]
    centre = R @ (0.5 * (lo + hi)) + T_we[:3, 3]
    half = np.abs(R) @ (0.5 * (hi - lo))
    q = R_to_quat(R @ quat_to_R(eps_to_quat(cfg.control.desired_relation[3:6])))
    return SearchHints(tuple(float(v) for v in centre), tuple(float(v) for v in half),  # type: ignore[arg-type]
                       tuple(float(v) for v in q), None)  # type: ignore[arg-type]


__all__ = ["COLUMNS", "export_run", "facing_orientation", "make_offline_tracker", "read_rows",
           "search_centre", "track_sequence", "vergence_point", "write_rows"]
