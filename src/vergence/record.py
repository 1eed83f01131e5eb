"""Run files: one HDF5 file per run, written incrementally so an interrupted run stays readable.

Schema (version 1). Poses are 7-vectors ``[x, y, z, qw, qx, qy, qz]`` in the world frame Σ_W
(metres); joint arrays have the 10 joints in order q1..q7, q8 (tilt), q9 (right pan),
q10 (left pan). ``N`` control ticks (1 kHz, or one in ``record.every``), ``F`` vision frames.

=============================  =========  ===================================================
dataset                        shape      meaning
=============================  =========  ===================================================
``tick/t``                     (N,)       simulated time, s
``tick/q``, ``tick/qd``        (N, 10)    measured joint angles (rad) and velocities (rad/s)
``tick/tau``                   (N, 10)    applied joint torques after the safety layer, N m
``tick/qd_cmd``                (N, 10)    commanded joint velocities after the safety layer
``tick/hand``                  (N, 7)     hand pose W T_E (measured, forward kinematics)
``tick/hand_desired``          (N, 7)     desired hand pose W T_Ed (NaN before the 1st estimate)
``tick/target_true``           (N, 7)     true marker pose W T_M (truth: never fed back)
``tick/target_est``            (N, 7)     estimate in use by the controllers (NaN if invalid)
``tick/fitness``, ``valid``    (N,)       fitness and validity of the estimate in use
``tick/gaze_right``/``left``   (N, 3)     gaze points of the cameras (seed 002 eq. 50-52)
``tick/target_in_right``/...   (N, 3)     true marker origin in each camera frame (OpenCV)
``tick/in_view``               (N,)       marker's ball centres inside both images (truth)
``tick/clamps``                (N,)       joint commands the safety layer clamped since the
                                          previous recorded row
``frame/t``                    (F,)       exposure time of each vision frame
``frame/est``                  (F, 7)     tracker output for that frame (world; NaN invalid)
``frame/est_ref``              (F, 7)     same in the hand frame at exposure (what the
                                          tracker returned)
``frame/true``                 (F, 7)     true marker pose at exposure
``frame/fitness``, ``valid``   (F,)       tracker fitness and validity
``frame/track_s``              (F,)       wall-clock seconds the tracker took
``frames/left``, ``right``     (F,H,W,3)  every stereo pair (only with ``record.all_frames``),
                                          with ``frames/t``, ``frames/K`` and the camera poses
                                          ``frames/T_world_left``/``right`` (F, 4, 4)
``images/*``                   (H, W, 3)  first/last stereo images (``first_left`` ...) and
                                          snapshots (``snap<k>_left``/``_right``, one per time
                                          in ``record.snapshots``); attrs: ``K`` (3x3),
                                          ``T_world_cam`` and ``T_world_ref`` (4x4; the
                                          reference frame is the hand at exposure), ``t``,
                                          ``est``/``true`` (7, world), ``est_ref`` (7, hand
                                          frame), ``fitness``, ``valid`` of that frame's
                                          tracker output
=============================  =========  ===================================================

Root attributes: ``schema_version``, ``config_toml``, ``seed``, ``versions`` (JSON),
``created``, ``complete`` (False until the run ends normally), ``stop_reason``, and the
safety-layer totals ``clamps_speed``, ``clamps_position``, ``clamps_torque`` (per joint),
``nonfinite_commands``.
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path
from types import TracebackType
from typing import Any

import h5py
import numpy as np
from numpy.typing import NDArray

from vergence import __version__
from vergence.errors import RunFileError

SCHEMA_VERSION = 1
TICK_FIELDS = {
    "t": (), "q": (10,), "qd": (10,), "tau": (10,), "qd_cmd": (10,), "hand": (7,),
    "hand_desired": (7,), "target_true": (7,), "target_est": (7,), "fitness": (),
    "valid": (), "gaze_right": (3,), "gaze_left": (3,), "target_in_right": (3,),
    "target_in_left": (3,), "in_view": (), "clamps": (),
}
FRAME_FIELDS = {
    "t": (), "est": (7,), "est_ref": (7,), "true": (7,), "fitness": (), "valid": (),
    "track_s": (),
}


def versions() -> dict[str, str]:
    import mujoco

    out = {"vergence": __version__, "python": platform.python_version(),
           "mujoco": mujoco.__version__, "numpy": np.__version__, "h5py": h5py.__version__}
    try:
        import numba

        out["numba"] = numba.__version__
    except ImportError:  # pragma: no cover
        pass
    return out


class _Table:
    """Buffered, appendable group of equal-length datasets."""

    def __init__(self, group: h5py.Group, fields: dict[str, tuple[int, ...]], flush_every: int):
        self.group = group
        self.fields = fields
        self.flush_every = flush_every
        self.buf: dict[str, list[Any]] = {k: [] for k in fields}
        for k, shape in fields.items():
            group.create_dataset(k, shape=(0, *shape), maxshape=(None, *shape),
                                 dtype="f8", chunks=(1024, *shape) if shape else (1024,))

    def append(self, row: dict[str, Any]) -> None:
        for k in self.fields:
            self.buf[k].append(row[k])
        if len(self.buf["t"]) >= self.flush_every:
            self.flush()

    def flush(self) -> None:
        n = len(self.buf["t"])
        if n == 0:
            return
        for k, shape in self.fields.items():
            ds = self.group[k]
            old = ds.shape[0]
            ds.resize(old + n, axis=0)
            ds[old:] = np.asarray(self.buf[k], dtype=np.float64).reshape(n, *shape)
            self.buf[k] = []
        self.group.file.flush()


class RunWriter:
    """Writes one run file. Use as a context manager; on an exception the file is closed with
    ``complete = False`` and the reason in ``stop_reason``."""

    def __init__(self, path: str | Path, config_toml: str, seed: int, flush_every: int = 2000):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.path.exists():
            raise RunFileError(f"{self.path} exists; choose another output or delete it")
        self.f = h5py.File(self.path, "w")
        a = self.f.attrs
        a["schema_version"] = SCHEMA_VERSION
        a["config_toml"] = config_toml
        a["seed"] = seed
        a["versions"] = json.dumps(versions())
        a["created"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        a["complete"] = False
        a["stop_reason"] = "running"
        self.ticks = _Table(self.f.create_group("tick"), TICK_FIELDS, flush_every)
        self.frames = _Table(self.f.create_group("frame"), FRAME_FIELDS, max(1, flush_every // 30))
        self.f.flush()

    def tick(self, **row: Any) -> None:
        self.ticks.append(row)

    def frame(self, **row: Any) -> None:
        self.frames.append(row)

    def image(self, name: str, img: NDArray[np.uint8], **attrs: Any) -> None:
        """Store one camera image; ``attrs`` carry what is needed to overlay it (rig, poses)."""
        g = self.f.require_group("images")
        if name in g:
            del g[name]
        ds = g.create_dataset(name, data=img, compression="gzip", compression_opts=3)
        for k, v in attrs.items():
            ds.attrs[k] = v

    def stereo(self, left: NDArray[np.uint8], right: NDArray[np.uint8], rig_attrs: dict[str, Any]) -> None:
        """Append one stereo pair to ``frames/left`` and ``frames/right`` (uint8, gzip) and its
        rig (``frames/T_world_left``, ``frames/T_world_right``: (F, 4, 4); ``frames/K``)."""
        g = self.f.require_group("frames")
        if "left" not in g:
            h, w = left.shape[:2]
            for side in ("left", "right"):
                g.create_dataset(side, shape=(0, h, w, 3), maxshape=(None, h, w, 3), dtype="u1",
                                 chunks=(1, h, w, 3), compression="gzip", compression_opts=1)
                g.create_dataset(f"T_world_{side}", shape=(0, 4, 4), maxshape=(None, 4, 4), dtype="f8")
            g.create_dataset("t", shape=(0,), maxshape=(None,), dtype="f8")
            g["K"] = rig_attrs["K"]
        n = g["left"].shape[0]
        for key, val in (("left", left), ("right", right), ("T_world_left", rig_attrs["T_world_left"]),
                         ("T_world_right", rig_attrs["T_world_right"]), ("t", rig_attrs["t"])):
            g[key].resize(n + 1, axis=0)
            g[key][n] = val

    def set_attrs(self, **attrs: Any) -> None:
        for k, v in attrs.items():
            self.f.attrs[k] = v

    def close(self, complete: bool, reason: str) -> None:
        if not self.f.id.valid:
            return
        self.ticks.flush()
        self.frames.flush()
        self.f.attrs["complete"] = complete
        self.f.attrs["stop_reason"] = reason
        self.f.close()

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        if et is None:
            self.close(True, "finished")
        elif issubclass(et, KeyboardInterrupt):
            self.close(False, "interrupted (Ctrl-C)")
        else:
            self.close(False, f"error: {et.__name__}: {ev}")


class RunFile:
    """Read access to a run file as NumPy arrays (``rf.tick['q']``, ``rf.frame['est']``)."""

    def __init__(self, path: str | Path) -> None:
        p = Path(path)
        if not p.is_file():
            raise RunFileError(f"run file {p} not found")
        try:
            with h5py.File(p, "r") as f:
                if int(f.attrs.get("schema_version", -1)) != SCHEMA_VERSION:
                    raise RunFileError(f"{p}: not a vergence run file of schema {SCHEMA_VERSION}")
                self.attrs = {k: (v.item() if hasattr(v, "item") and np.ndim(v) == 0 else v)
                              for k, v in f.attrs.items()}
                self.tick = {k: f["tick"][k][()] for k in f["tick"]}
                self.frame = {k: f["frame"][k][()] for k in f["frame"]}
                self.images = {k: f["images"][k][()] for k in f.get("images", {})}
                self.image_attrs = {k: dict(f["images"][k].attrs) for k in f.get("images", {})}
        except OSError as exc:
            raise RunFileError(f"{p}: unreadable HDF5 ({exc})") from exc
        self.path = p

    @property
    def complete(self) -> bool:
        return bool(self.attrs.get("complete", False))

    @property
    def config_toml(self) -> str:
        return str(self.attrs["config_toml"])
