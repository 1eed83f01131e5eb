"""The bad-input corpus (issue 11 item 2): every bad config, path file, rig file, image, video,
run file and command-line option a user can hand vergence is answered by exit code 2 and one
clear message naming the problem (and how to fix it), never a traceback; and it is caught
before any work starts or any output folder or file is made.

The text inputs live in ``tests/bad_inputs/`` (configs/, paths/, rigs/) so they can be read
as examples; binary ones (images, videos, run files) are made per test session. Every case
runs the command line in-process (typer's CliRunner), a few run it as a real subprocess.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from vergence.cli import app

DATA = Path(__file__).parent / "bad_inputs"


@dataclass(frozen=True)
class Env:
    """Good and bad inputs made once: image sequences, videos, run files (see ``env``)."""

    root: Path
    left: Path
    right: Path
    poison_left: Path
    """Three frames, the second unreadable: a command that validates its options first fails
    on the option, one that started tracking fails on the image."""
    rig: Path
    run_plain: Path
    run_frames: Path


@pytest.fixture(scope="module")
def env(tmp_path_factory: pytest.TempPathFactory) -> Env:
    from vergence.config import config_from_dict
    from vergence.runner import run_config

    root = tmp_path_factory.mktemp("bad")
    img = np.zeros((48, 64, 3), np.uint8)
    for side in ("left", "right", "poison_left"):
        (root / side).mkdir()
        for i in range(3):
            cv2.imwrite(str(root / side / f"{i:03d}.png"), img)
    (root / "poison_left" / "001.png").write_bytes(b"not a png")
    run_plain = root / "plain.h5"
    run_config(config_from_dict({"run": {"duration": 0.1, "render": False}}), run_plain)
    run_frames = root / "frames.h5"
    run_config(
        config_from_dict(
            {"run": {"duration": 0.1}, "scene": {"width": 64, "height": 48}, "record": {"all_frames": True}}
        ),
        run_frames,
    )
    return Env(
        root,
        root / "left",
        root / "right",
        root / "poison_left",
        DATA / "rigs" / "good.json",
        run_plain,
        run_frames,
    )


@dataclass(frozen=True)
class Case:
    """``args(env, tmp)``: the command line; ``expect``: words the message must contain."""

    id: str
    args: Callable[[Env, Path], list[str]]
    expect: tuple[str, ...]


def _cfg(name: str) -> Callable[[Env, Path], list[str]]:
    return lambda e, tmp: ["run", str(DATA / "configs" / name), "--out", str(tmp / "runs")]


def _path_cfg(name: str) -> Callable[[Env, Path], list[str]]:
    def make(e: Env, tmp: Path) -> list[str]:
        cfg = tmp / f"path_{Path(name).stem}.toml"
        cfg.write_text(
            f'[target]\ntrajectory = "path"\npath_file = "{DATA / "paths" / name}"\n', encoding="utf-8"
        )
        return ["run", str(cfg), "--out", str(tmp / "runs")]

    return make


def _rig(name: str) -> Callable[[Env, Path], list[str]]:
    return lambda e, tmp: [
        "track",
        str(e.left),
        str(e.right),
        "--rig",
        str(DATA / "rigs" / name),
        "--tracker",
        "blobs",
        "--out",
        str(tmp / "poses.csv"),
    ]


def _track(
    *opts: str,
    left: str | None = None,
    right: str | None = None,
    make: Callable[[Env, Path], None] | None = None,
) -> Callable[[Env, Path], list[str]]:
    """``vergence track`` on the poisoned sequence (tracking it would fail on frame 1)."""

    def args(e: Env, tmp: Path) -> list[str]:
        if make is not None:
            make(e, tmp)
        lt = (left or "{poison}").format(poison=e.poison_left, left=e.left, tmp=tmp)
        rt = (right or "{right}").format(right=e.right, tmp=tmp)
        out = [] if "--out" in opts else ["--out", str(tmp / "poses.csv")]
        tr = [] if "--tracker" in opts else ["--tracker", "rmga"]
        return ["track", lt, rt, "--rig", str(e.rig), *tr, *out, *(o.format(tmp=tmp) for o in opts)]

    return args


def _write(rel: str, data: bytes) -> Callable[[Env, Path], None]:
    def make(e: Env, tmp: Path) -> None:
        p = tmp / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)

    return make


def _video(rel: str, size: tuple[int, int], n: int = 3) -> Callable[[Env, Path], None]:
    def make(e: Env, tmp: Path) -> None:
        p = tmp / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        vw = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, size)
        for _ in range(n):
            vw.write(np.zeros((size[1], size[0], 3), np.uint8))
        vw.release()

    return make


def _export(
    run: Callable[[Env, Path], Path],
    out: Callable[[Env, Path], Path] | None = None,
) -> Callable[[Env, Path], list[str]]:
    return lambda e, tmp: ["export", str(run(e, tmp)), str(out(e, tmp) if out is not None else tmp / "ex")]


def _file(rel: str, data: bytes) -> Callable[[Env, Path], Path]:
    def make(e: Env, tmp: Path) -> Path:
        _write(rel, data)(e, tmp)
        return tmp / rel

    return make


def _foreign_h5(e: Env, tmp: Path) -> Path:
    p = tmp / "foreign.h5"
    with h5py.File(p, "w") as f:
        f["x"] = np.arange(3)
    return p


def _truncated(e: Env, tmp: Path) -> Path:
    p = tmp / "truncated.h5"
    b = e.run_frames.read_bytes()
    p.write_bytes(b[: len(b) // 2])
    return p


def _existing_folder(e: Env, tmp: Path) -> Path:
    d = tmp / "ex"
    d.mkdir()
    (d / "notes.txt").write_text("mine\n")
    return d


def _existing_file(e: Env, tmp: Path) -> Path:
    p = tmp / "ex"
    p.write_text("mine\n")
    return p


def _out_file(cmd: list[str]) -> Callable[[Env, Path], list[str]]:
    def args(e: Env, tmp: Path) -> list[str]:
        (tmp / "afile").write_text("x")
        return [*cmd, "--out", str(tmp / "afile")]

    return args


CONFIGS = [
    Case("config-non-utf8", _cfg("non_utf8.toml"), ("non_utf8.toml", "UTF-8")),
    Case("config-empty", _cfg("empty.toml"), ("empty.toml", "empty", "configs/")),
    Case("config-comments-only", _cfg("comments_only.toml"), ("comments_only.toml", "empty")),
    Case("config-not-toml", _cfg("not_toml.toml"), ("not_toml.toml", "not valid TOML")),
    Case("config-unknown-field", _cfg("unknown_field.toml"), ("run.durration", "unknown field")),
    Case("config-unknown-section", _cfg("unknown_section.toml"), ("camera", "unknown field")),
    Case("config-wrong-type", _cfg("wrong_type.toml"), ("run.duration", "ten")),
    Case("config-negative-duration", _cfg("negative_duration.toml"), ("run.duration", "greater")),
    Case("config-nan-duration", _cfg("nan_duration.toml"), ("run.duration",)),
    Case("config-inf-amplitude", _cfg("inf_amplitude.toml"), ("target.amplitude",)),
    Case("config-nan-position", _cfg("nan_initial_position.toml"), ("target.initial_position", "finite")),
    Case(
        "config-short-hand-pose", _cfg("short_hand_pose.toml"), ("robot.initial_hand_pose", "three numbers")
    ),
    Case("config-inf-relation", _cfg("inf_desired_relation.toml"), ("control.desired_relation", "finite")),
    Case("config-unknown-tracker", _cfg("unknown_tracker.toml"), ("tracker.kind", "rmga")),
    Case("config-unknown-system", _cfg("unknown_system.toml"), ("system", "ur5")),
    Case("config-section-not-table", _cfg("section_not_table.toml"), ("run", "dictionary")),
    Case("config-hide-reversed", _cfg("hide_reversed.toml"), ("target.hide", "t0 < t1")),
    Case("config-hide-inf", _cfg("hide_inf.toml"), ("target.hide", "finite")),
    Case("config-range-reversed", _cfg("range_reversed.toml"), ("tracker.ranges", "lo < hi")),
    Case("config-duration-too-short", _cfg("duration_too_short.toml"), ("run.duration", "one camera frame")),
    Case("config-frame-rate-zero", _cfg("frame_rate_zero.toml"), ("run.frame_rate",)),
    Case("config-path-without-file", _cfg("path_without_file.toml"), ("target.path_file",)),
    Case("config-path-file-missing", _cfg("path_file_missing.toml"), ("no/such/path.csv", "not found")),
    Case("config-short-distractor", _cfg("short_distractor.toml"), ("scene.distractors",)),
    Case("config-tiny-image", _cfg("tiny_image.toml"), ("scene.width", "32")),
    Case("config-duplicate-key", _cfg("duplicate_key.toml"), ("duplicate_key.toml", "TOML")),
    Case("config-negative-latency", _cfg("negative_latency.toml"), ("tracker.latency_frames",)),
    Case("config-unknown-head", _cfg("unknown_head.toml"), ("robot.head", "eye_vergence")),
    Case("config-unknown-dof", _cfg("unknown_dof.toml"), ("tracker.unknown",)),
    Case("config-record-every-zero", _cfg("record_every_zero.toml"), ("record.every",)),
    Case("config-float-seed", _cfg("float_seed.toml"), ("run.seed", "integer")),
    Case("config-missing", _cfg("no_such.toml"), ("no_such.toml", "not found")),
    Case(
        "config-is-folder",
        lambda e, tmp: ["run", str(DATA), "--out", str(tmp / "runs")],
        ("bad_inputs", "folder"),
    ),
]

PATHS = [
    Case("path-nan", _path_cfg("nan.csv"), ("nan.csv", "finite")),
    Case("path-inf", _path_cfg("inf.csv"), ("inf.csv", "finite")),
    Case("path-repeated-time", _path_cfg("repeated_time.csv"), ("repeated_time.csv", "increase")),
    Case("path-three-columns", _path_cfg("three_columns.csv"), ("three_columns.csv", "4 columns")),
    Case("path-text", _path_cfg("text.csv"), ("text.csv", "t,x,y,z")),
    Case("path-empty", _path_cfg("empty.csv"), ("empty.csv", "no rows")),
    Case("path-one-row", _path_cfg("one_row.csv"), ("one_row.csv", "at least 2")),
    Case("path-non-utf8", _path_cfg("non_utf8.csv"), ("non_utf8.csv", "UTF-8")),
    Case("path-is-folder", lambda e, tmp: _path_cfg(str(DATA / "paths"))(e, tmp), ("paths", "not found")),
]

RIGS = [
    Case("rig-not-json", _rig("not_json.json"), ("not_json.json", "not valid JSON")),
    Case("rig-non-utf8", _rig("non_utf8.json"), ("non_utf8.json", "JSON")),
    Case("rig-array", _rig("array.json"), ("array.json", "JSON object")),
    Case("rig-missing-image-size", _rig("missing_image_size.json"), ("image_size",)),
    Case("rig-negative-focal", _rig("negative_focal.json"), ("cameras.left",)),
    Case("rig-nan-matrix", _rig("nan_matrix.json"), ("T_ref_right", "non-finite")),
    Case("rig-not-rotation", _rig("not_rotation.json"), ("T_ref_right", "rotation")),
    Case("rig-both", _rig("both_extrinsics_and_frames.json"), ("exactly one", "extrinsics")),
    Case("rig-unknown-field", _rig("unknown_field.json"), ("baseline", "unknown field")),
    Case("rig-frame-gap", _rig("frame_gap.json"), ("frames", "missing")),
    Case("rig-wrong-size", _rig("wrong_size.json"), ("64x48", "image_size")),
    Case("rig-negative-fps", _rig("negative_fps.json"), ("fps", "> 0")),
    Case("rig-too-few-frames", _rig("too_few_frames.json"), ("1 frames", "3")),
    Case("rig-string-fx", _rig("string_fx.json"), ("cameras.right.fx", "finite number")),
    Case("rig-missing-camera", _rig("missing_right_camera.json"), ("cameras.right",)),
    Case("rig-zero-orientation", _rig("zero_search_orientation.json"), ("search.orientation", "not zero")),
    Case("rig-missing", _rig("no_such.json"), ("no_such.json", "not found")),
]

IMAGES = [
    Case(
        "images-empty-folder",
        _track(left="{tmp}/nothing", make=lambda e, t: (t / "nothing").mkdir()),
        ("left", "no image files"),
    ),
    Case("images-corrupt", _track(), ("001.png", "could not be read")),
    Case("images-missing-folder", _track(left="{tmp}/gone"), ("gone", "not found")),
    Case("images-glob-no-match", _track(left="{tmp}/*.png"), ("pattern", "matches no image")),
    Case(
        "images-unknown-type",
        _track(left="{tmp}/notes.txt", make=_write("notes.txt", b"hi\n")),
        ("notes.txt", "unknown file type"),
    ),
    Case(
        "images-count-mismatch",
        _track(
            left="{tmp}/two",
            make=lambda e, t: [
                (t / "two").mkdir(),
                *(
                    cv2.imwrite(str(t / "two" / f"{i}.png"), np.zeros((48, 64, 3), np.uint8))
                    for i in range(2)
                ),
            ],
        ),
        ("differ in length", "2", "3"),
    ),
    Case(
        "images-wrong-size",
        _track(
            left="{tmp}/small",
            make=lambda e, t: [
                (t / "small").mkdir(),
                *(
                    cv2.imwrite(str(t / "small" / f"{i}.png"), np.zeros((24, 32, 3), np.uint8))
                    for i in range(3)
                ),
            ],
        ),
        ("32x24", "image_size [64, 48]"),
    ),
]

VIDEOS = [
    Case(
        "video-garbage",
        _track(left="{tmp}/v.mp4", right="{tmp}/v.mp4", make=_write("v.mp4", os.urandom(2000))),
        ("v.mp4",),
    ),
    Case(
        "video-empty-file",
        _track(left="{tmp}/e.avi", right="{tmp}/e.avi", make=_write("e.avi", b"")),
        ("e.avi",),
    ),
    Case(
        "video-wrong-size",
        _track(left="{tmp}/s.avi", right="{tmp}/s.avi", make=_video("s.avi", (32, 24))),
        ("32x24", "image_size"),
    ),
]

RUNFILES = [
    Case("run-missing", _export(lambda e, t: t / "gone.h5"), ("gone.h5", "not found")),
    Case("run-text", _export(_file("text.h5", b"hello\n")), ("text.h5", "HDF5")),
    Case("run-foreign-hdf5", _export(_foreign_h5), ("foreign.h5", "all_frames")),
    Case("run-no-frames", _export(lambda e, t: e.run_plain), ("plain.h5", "[record] all_frames")),
    Case("run-truncated", _export(_truncated), ("truncated.h5", "HDF5")),
    Case("run-folder", _export(lambda e, t: e.root), ("not found",)),
    Case(
        "export-onto-folder",
        _export(lambda e, t: e.run_frames, _existing_folder),
        ("ex", "exists", "--force"),
    ),
    Case("export-onto-file", _export(lambda e, t: e.run_frames, _existing_file), ("ex", "not a folder")),
]

OPTIONS = [
    Case("track-orientation-zero", _track("--orientation", "0,0,0,0"), ("--orientation", "zero")),
    Case("track-orientation-three", _track("--orientation", "1,0,0"), ("--orientation", "4")),
    Case("track-orientation-nan", _track("--orientation", "nan,0,0,1"), ("--orientation", "finite")),
    Case("track-center-two", _track("--center", "0,0"), ("--center", "3")),
    Case("track-center-inf", _track("--center", "inf,0,0"), ("--center", "finite")),
    Case("track-center-text", _track("--center", "a,b,c"), ("--center", "'a,b,c'")),
    Case("track-window-negative", _track("--window", "-0.1"), ("--window", "> 0")),
    Case("track-window-two", _track("--window", "0.1,0.1"), ("--window", "3")),
    Case("track-out-txt", _track("--out", "{tmp}/p.txt"), ("p.txt", ".csv or .json")),
    Case("track-out-folder", _track("--out", "{tmp}"), (".csv or .json",)),
    Case("track-tracker-unknown", _track("--tracker", "deep"), ("deep", "rmga")),
    Case("track-unknown-dof", _track("--unknown", "x,w"), ("--unknown", "w")),
    Case("track-generations-zero", _track("--generations", "0"), ("--generations",)),
    Case("track-population-one", _track("--population", "1"), ("--population",)),
    Case("track-fps-zero", _track("--fps", "0"), ("fps", "> 0")),
    Case(
        "demo-duration-tiny",
        lambda e, t: ["demo", "--duration", "0.0005", "--out", str(t / "runs")],
        ("run.duration", "one camera frame"),
    ),
    Case(
        "demo-duration-negative",
        lambda e, t: ["demo", "--duration", "-1", "--out", str(t / "runs")],
        ("run.duration",),
    ),
    Case("demo-duration-text", lambda e, t: ["demo", "--duration", "abc"], ("--duration", "valid number")),
    Case(
        "demo-tracker-unknown",
        lambda e, t: ["demo", "--tracker", "deep", "--out", str(t / "runs")],
        ("tracker.kind", "deep"),
    ),
    Case("demo-out-is-file", _out_file(["demo"]), ("afile", "not a folder")),
    Case(
        "run-out-is-file",
        _out_file(["run", str(Path(__file__).parents[1] / "configs" / "static_oracle.toml")]),
        ("afile", "not a folder"),
    ),
    Case(
        "reproduce-only-unknown",
        lambda e, t: ["reproduce", "--only", "sideways", "--runs", str(t / "r")],
        ("sideways", "longitudinal"),
    ),
    Case(
        "reproduce-workers-zero",
        lambda e, t: ["reproduce", "--quick", "--workers", "0", "--runs", str(t / "r")],
        ("--workers", ">= 1"),
    ),
]

CAMERA = [
    Case(
        "calibrate-missing-folder",
        lambda e, t: [
            "calibrate",
            "--left",
            str(t / "no"),
            "--right",
            str(t / "no"),
            "--square",
            "0.025",
            "--board",
            "9x6",
            "--out",
            str(t / "r.json"),
        ],
        ("no", "not found"),
    ),
    Case(
        "calibrate-board-text",
        lambda e, t: [
            "calibrate",
            "--left",
            str(e.left),
            "--right",
            str(e.right),
            "--square",
            "0.025",
            "--board",
            "9by6",
            "--out",
            str(t / "r.json"),
        ],
        ("board", "9x6", "9by6"),
    ),
    Case(
        "calibrate-square-negative",
        lambda e, t: [
            "calibrate",
            "--left",
            str(e.left),
            "--right",
            str(e.right),
            "--square",
            "-1",
            "--board",
            "9x6",
            "--out",
            str(t / "r.json"),
        ],
        ("square", "> 0"),
    ),
    Case(
        "capture-clock-unknown",
        lambda e, t: ["capture", "0", "1", "--out", str(t / "c"), "--clock", "sundial"],
        ("--clock", "sundial"),
    ),
    Case(
        "capture-track-without-rig",
        lambda e, t: ["capture", "0", "1", "--out", str(t / "c"), "--track"],
        ("--track", "--rig"),
    ),
    Case(
        "capture-missing-video",
        lambda e, t: ["capture", str(t / "a.mp4"), str(t / "b.mp4"), "--out", str(t / "c")],
        ("a.mp4", "video file"),
    ),
    Case(
        "capture-format-gif",
        lambda e, t: ["capture", "0", "1", "--out", str(t / "c"), "--format", "gif"],
        ("gif", ".png"),
    ),
    Case(
        "capture-frames-zero",
        lambda e, t: ["capture", "0", "1", "--out", str(t / "c"), "--frames", "0"],
        ("--frames", ">= 1"),
    ),
    Case(
        "capture-duration-zero",
        lambda e, t: ["capture", "0", "1", "--out", str(t / "c"), "--duration", "0"],
        ("--duration", "> 0"),
    ),
]

ALL = CONFIGS + PATHS + RIGS + IMAGES + VIDEOS + RUNFILES + OPTIONS + CAMERA


def test_corpus_is_large_and_ids_unique() -> None:
    assert len(ALL) >= 40
    assert len({c.id for c in ALL}) == len(ALL)


def _flat(text: str) -> str:
    return " ".join(text.split())


@pytest.mark.parametrize("case", ALL, ids=[c.id for c in ALL])
def test_bad_input(case: Case, env: Env, tmp_path: Path) -> None:
    before = set(tmp_path.rglob("*"))
    args = case.args(env, tmp_path)
    made_by_case = set(tmp_path.rglob("*")) - before
    res = CliRunner().invoke(app, args)
    out = res.output
    assert res.exit_code == 2, out
    assert isinstance(res.exception, SystemExit), repr(res.exception)
    assert "Traceback" not in out
    flat = _flat(out)
    for word in case.expect:
        assert word.lower() in flat.lower(), f"{word!r} not in: {flat}"
    # nothing made: no run folder, no poses file, no export folder
    left = set(tmp_path.rglob("*")) - before - made_by_case
    assert not left, sorted(str(p) for p in left)


def test_rich_markup_does_not_eat_brackets(env: Env, tmp_path: Path) -> None:
    """An error message holding ``[record]`` prints it (rich would take it for a style)."""
    res = CliRunner().invoke(app, ["export", str(env.run_plain), str(tmp_path / "ex")])
    assert res.exit_code == 2 and "[record] all_frames = true" in _flat(res.output)


SUBPROCESS = [
    ["run", str(DATA / "configs" / "non_utf8.toml")],
    ["demo", "--duration", "0.0005"],
    ["track", "a", "b", "--rig", str(DATA / "rigs" / "good.json"), "--orientation", "0,0,0,0"],
]


@pytest.mark.parametrize("args", SUBPROCESS, ids=["non-utf8-config", "demo-tiny", "orientation0"])
def test_bad_input_real_process(args: list[str], tmp_path: Path) -> None:
    """As a user's shell sees it: exit 2, one error line on the terminal, no traceback, no
    folder made in the working directory."""
    p = subprocess.run(
        [sys.executable, "-c", "from vergence.cli import app; app()", *args],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "COLUMNS": "200"},
    )
    text = p.stdout + p.stderr
    assert p.returncode == 2, text
    assert "Traceback" not in text and text.strip().startswith("error:"), text
    assert list(tmp_path.iterdir()) == []


def test_short_but_valid_demo_runs(tmp_path: Path) -> None:
    """The shortest valid run (one camera frame) is not an error: it runs and reports."""
    res = CliRunner().invoke(
        app, ["demo", "--duration", "0.034", "--tracker", "oracle", "--out", str(tmp_path)]
    )
    assert res.exit_code == 0, res.output
    assert len(list(tmp_path.glob("demo-*/run.h5"))) == 1
