"""Run files: one HDF5 file per run, written incrementally so that every stop leaves a
readable file.

Schema (version 2). Poses are 7-vectors ``[x, y, z, qw, qx, qy, qz]`` in the world frame Σ_W
(metres). Joint arrays have one column per joint in the order of the root attribute
``joints`` (the system's joint groups one after the other: the PA-10's are q1..q7 then
q8 tilt, q9 right pan, q10 left pan); read a group with :meth:`RunFile.joint_columns`.
``N`` control ticks (1 kHz, or one in ``record.every``), ``F`` vision frames, ``J`` joints.

=============================  =========  ===================================================
dataset                        shape      meaning
=============================  =========  ===================================================
``tick/t``                     (N,)       simulated time, s
``tick/q``, ``tick/qd``        (N, J)     measured joint angles (rad) and velocities (rad/s)
``tick/tau``                   (N, J)     applied joint torques after the safety layer, N m
``tick/qd_cmd``                (N, J)     commanded joint velocities after the safety layer
``tick/hand``                  (N, 7)     end-effector pose W T_E (measured, forward kinematics)
``tick/hand_desired``          (N, 7)     desired end-effector pose W T_Ed (NaN before the
                                          first usable estimate)
``tick/target_true``           (N, 7)     true target pose W T_M (truth: never fed back; NaN
                                          where the scene knows none, e.g. a real scene)
``tick/target_est``            (N, 7)     estimate in use by the controllers (NaN if invalid)
``tick/fitness``, ``valid``    (N,)       fitness and validity of the estimate in use
``tick/gaze_right``/``left``   (N, 3)     gaze points of the cameras: where each optical axis
                                          meets the plane through the target normal to the
                                          rig reference's z axis (seed 002 eq. 50-52)
``tick/target_in_right``/...   (N, 3)     true target origin in each camera frame (OpenCV)
``tick/in_view``               (N,)       target model points inside both images (truth;
                                          NaN without truth)
``tick/clamps``                (N,)       joint commands the safety layer clamped since the
                                          previous recorded row
``frame/t``                    (F,)       exposure time of each vision frame
``frame/est``                  (F, 7)     tracker output for that frame (world; NaN invalid)
``frame/est_ref``              (F, 7)     same in the rig's reference frame at exposure (what
                                          the tracker returned)
``frame/true``                 (F, 7)     true target pose at exposure
``frame/fitness``, ``valid``   (F,)       tracker fitness and validity
``frame/reason``               (F,)       UTF-8 string: the tracker's reason for an invalid
                                          estimate (``PoseEstimate.reason``; "" if none)
``frame/track_s``              (F,)       wall-clock seconds the tracker took
``frames/left``, ``right``     (F,H,W,3)  every stereo pair (only with ``record.all_frames``),
                                          with ``frames/t``, ``frames/K`` and the camera poses
                                          ``frames/T_world_left``/``right`` (F, 4, 4)
``images/*``                   (H, W, 3)  first/last stereo images (``first_left`` ...) and
                                          snapshots (``snap<k>_left``/``_right``, one per time
                                          in ``record.snapshots``); attrs: ``K`` (3x3),
                                          ``T_world_cam`` and ``T_world_ref`` (4x4; the rig's
                                          reference frame at exposure), ``t``, ``est``/``true``
                                          (7, world), ``est_ref`` (7, reference frame),
                                          ``fitness``, ``valid`` of that frame's tracker output
=============================  =========  ===================================================

Root attributes: ``schema_version`` (2), ``system`` (the config's system name),
``joints`` (J joint names, the column order of every joint array), ``joint_groups`` (JSON
object: group name → its joint names, in order), ``joint_labels`` (JSON object: joint name →
human-readable label, for the joints that have one), ``config_toml``, ``seed``, ``versions``
(JSON), ``created``, ``complete`` (False until the run ends normally), ``stop_reason``
(``running`` while written; ``finished``; ``stopped by SIGINT|SIGTERM at t = … s``;
``interrupted (Ctrl-C)``; ``error: …``), ``sim_s`` (simulated seconds reached) and ``wall_s``
(wall-clock seconds since the file was opened), and the safety-layer totals ``clamps_speed``,
``clamps_position``, ``clamps_torque`` (J, per joint) and ``nonfinite_commands``.

Durability: rows are buffered and written at least every ``flush_interval`` seconds of wall
clock (0.5 s by default; ``sim_s``/``wall_s`` are updated with each write), so a run killed
without warning (SIGKILL, power cut) keeps everything but the last ≤ 1 s; SIGINT and SIGTERM
end a run cleanly (everything written, ``complete = False``, the signal in ``stop_reason``).
Such a file reads as usual; ``sim_s`` says how far it got.
"""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import h5py
import numpy as np
from h5py import h5s
from numpy.typing import NDArray

from vergence import __version__
from vergence.errors import RunFileError

SCHEMA_VERSION = 2
#: tick datasets: name -> trailing shape; "J" stands for the number of joints
TICK_FIELDS: dict[str, tuple[int | str, ...]] = {
    "t": (), "q": ("J",), "qd": ("J",), "tau": ("J",), "qd_cmd": ("J",), "hand": (7,),
    "hand_desired": (7,), "target_true": (7,), "target_est": (7,), "fitness": (),
    "valid": (), "gaze_right": (3,), "gaze_left": (3,), "target_in_right": (3,),
    "target_in_left": (3,), "in_view": (), "clamps": (),
}
FRAME_FIELDS: dict[str, tuple[int | str, ...]] = {
    "t": (), "est": (7,), "est_ref": (7,), "true": (7,), "fitness": (), "valid": (),
    "track_s": (), "reason": (),
}
#: HDF5 chunk cache of a file being written, per dataset (HDF5 gives every dataset its own):
#: 256 KiB holds a table's open 1024-row chunk (at most 80 KiB), and RDCC_W0 = 1 evicts the
#: chunks already filled first, so a writer's caches stay under ~8 MiB. 16 MiB per dataset
#: kept every chunk written until each table's cache held 16 MiB: a 20-minute soak grew by
#: 135 MiB (benchmarks/soak.py); writing 200 000 tick rows: +139 MiB then, +7 MiB now, at
#: the same speed.
RDCC_NBYTES = 256 * 1024
RDCC_W0 = 1.0
#: frame datasets holding UTF-8 strings
STRING_FIELDS = frozenset({"reason"})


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
    """Buffered, appendable group of equal-length datasets (float64, or UTF-8 strings)."""

    def __init__(self, group: h5py.Group, fields: dict[str, tuple[int, ...]],
                 strings: frozenset[str] = frozenset()):
        self.fields = fields
        self.strings = strings
        self.buf: dict[str, list[Any]] = {k: [] for k in fields}
        self.ds: dict[str, h5py.Dataset] = {}
        for k, shape in fields.items():
            dt = h5py.string_dtype() if k in strings else "f8"
            self.ds[k] = group.create_dataset(k, shape=(0, *shape), maxshape=(None, *shape),
                                              dtype=dt, chunks=(1024, *shape) if shape else (1024,))
        self.rows = 0

    def __len__(self) -> int:
        return len(self.buf["t"])

    def append(self, row: dict[str, Any]) -> None:
        for k, b in self.buf.items():
            b.append(row[k])

    def flush(self) -> None:
        n = len(self.buf["t"])
        if n == 0:
            return
        old, self.rows = self.rows, self.rows + n
        for k, shape in self.fields.items():
            ds = self.ds[k]
            if k in self.strings:
                ds.resize(old + n, axis=0)
                ds[old:] = np.array([str(v) for v in self.buf[k]], dtype=object)
            else:  # h5py's low-level calls: a third of the high-level ones' cost per flush
                a = np.asarray(self.buf[k], dtype=np.float64).reshape(n, *shape)
                ds.id.set_extent((old + n, *shape))
                space = ds.id.get_space()
                space.select_hyperslab((old, *(0 for _ in shape)), a.shape)
                ds.id.write(h5s.create_simple(a.shape), space, a)
            self.buf[k] = []


class RunWriter:
    """Writes one run file. Use as a context manager; on an exception the file is closed with
    ``complete = False`` and the reason in ``stop_reason``.

    ``joints``: the column order of every joint array; ``groups``: group name → joint names
    (together exactly ``joints``, in order). Buffered rows are written when ``flush_every``
    ticks have piled up or ``flush_interval`` wall-clock seconds have passed, whichever comes
    first.
    """

    def __init__(self, path: str | Path, config_toml: str, seed: int, *, system: str,
                 joints: Sequence[str], groups: Mapping[str, Sequence[str]],
                 labels: Mapping[str, str] | None = None, flush_every: int = 2000,
                 flush_interval: float = 0.5):
        order = [j for js in groups.values() for j in js]
        if order != list(joints) or not joints:
            raise RunFileError(f"joint groups {dict(groups)} do not list the joints {list(joints)} "
                               "in order")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.path.exists():
            raise RunFileError(f"{self.path} exists; choose another output or delete it")
        self.f = h5py.File(self.path, "w", rdcc_nbytes=RDCC_NBYTES, rdcc_w0=RDCC_W0)
        a = self.f.attrs
        a["schema_version"] = SCHEMA_VERSION
        a["system"] = system
        a["joints"] = list(joints)
        a["joint_groups"] = json.dumps({g: list(js) for g, js in groups.items()})
        a["joint_labels"] = json.dumps(dict(labels or {}))
        a["config_toml"] = config_toml
        a["seed"] = seed
        a["versions"] = json.dumps(versions())
        a["created"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        a["complete"] = False
        a["stop_reason"] = "running"
        a["sim_s"] = 0.0
        a["wall_s"] = 0.0
        nj = len(joints)
        self.ticks = _Table(self.f.create_group("tick"), _shapes(TICK_FIELDS, nj))
        self.frames = _Table(self.f.create_group("frame"), _shapes(FRAME_FIELDS, nj), STRING_FIELDS)
        self.flush_every = flush_every
        self.flush_interval = flush_interval
        self._t0 = self._last_flush = time.monotonic()
        self._sim_s = 0.0
        self.f.flush()

    def tick(self, **row: Any) -> None:
        self.ticks.append(row)
        self._sim_s = float(row["t"])
        if len(self.ticks) >= self.flush_every or time.monotonic() - self._last_flush >= self.flush_interval:
            self.flush()

    def frame(self, **row: Any) -> None:
        self.frames.append(row)
        if time.monotonic() - self._last_flush >= self.flush_interval:
            self.flush()

    def flush(self) -> None:
        """Write the buffered rows and the progress attributes, and flush the file to disk."""
        self.ticks.flush()
        self.frames.flush()
        now = time.monotonic()
        self.f.attrs["sim_s"] = self._sim_s
        self.f.attrs["wall_s"] = now - self._t0
        self.f.flush()
        self._last_flush = now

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


def _shapes(fields: dict[str, tuple[int | str, ...]], n_joints: int) -> dict[str, tuple[int, ...]]:
    return {k: tuple(n_joints if d == "J" else int(d) for d in shape) for k, shape in fields.items()}


class RunFile:
    """Read access to a run file as NumPy arrays (``rf.tick['q']``, ``rf.frame['est']``).

    ``rf.joints`` names the joint columns, ``rf.groups`` maps group → joint names,
    ``rf.joint_columns('q', 'head')`` is one group's columns.
    """

    def __init__(self, path: str | Path) -> None:
        p = Path(path)
        if not p.is_file():
            raise RunFileError(f"run file {p} not found")
        try:
            with h5py.File(p, "r") as f:
                version = int(f.attrs.get("schema_version", -1))
                if version != SCHEMA_VERSION:
                    hint = ("made by an older vergence: rerun it" if 0 < version < SCHEMA_VERSION
                            else "not a vergence run file")
                    raise RunFileError(f"{p}: schema version {version}, this vergence reads "
                                       f"{SCHEMA_VERSION} ({hint})")
                self.attrs = {k: (v.item() if hasattr(v, "item") and np.ndim(v) == 0 else v)
                              for k, v in f.attrs.items()}
                self.tick = {k: f["tick"][k][()] for k in f["tick"]}
                self.frame = {k: (f["frame"][k].asstr()[()] if k in STRING_FIELDS else f["frame"][k][()])
                              for k in f["frame"]}
                self.images = {k: f["images"][k][()] for k in f.get("images", {})}
                self.image_attrs = {k: dict(f["images"][k].attrs) for k in f.get("images", {})}
        except OSError as exc:
            raise RunFileError(f"{p}: unreadable HDF5 ({exc})") from exc
        self.path = p
        self.joints: tuple[str, ...] = tuple(str(j) for j in self.attrs["joints"])
        self.groups: dict[str, tuple[str, ...]] = {
            g: tuple(js) for g, js in json.loads(str(self.attrs["joint_groups"])).items()}
        self.joint_labels: dict[str, str] = json.loads(str(self.attrs.get("joint_labels", "{}")))

    @property
    def complete(self) -> bool:
        return bool(self.attrs.get("complete", False))

    @property
    def system(self) -> str:
        return str(self.attrs["system"])

    @property
    def config_toml(self) -> str:
        return str(self.attrs["config_toml"])

    def joint_columns(self, field: str, group: str) -> NDArray[np.float64]:
        """The columns of ``tick/<field>`` (q, qd, tau, qd_cmd) that belong to ``group``."""
        if group not in self.groups:
            raise RunFileError(f"{self.path}: no joint group {group!r}; groups: {', '.join(self.groups)}")
        idx = [self.joints.index(j) for j in self.groups[group]]
        return np.asarray(self.tick[field][:, idx], dtype=np.float64)
