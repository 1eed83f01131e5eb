"""CLI commands for offline tracking: ``vergence track`` and ``vergence export``.

Registered on the main Typer app by :func:`register` (see the end of :mod:`vergence.cli`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from vergence.cli_util import fail
from vergence.errors import ConfigError, VergenceError

console = Console()


def _floats(text: str | None, n: int, what: str) -> list[float] | None:
    if text is None:
        return None
    try:
        v = [float(s) for s in text.split(",")]
    except ValueError:
        raise ConfigError(f"{what} must be {n} comma-separated numbers, got {text!r}") from None
    if len(v) != n:
        raise ConfigError(f"{what} must be {n} comma-separated numbers, got {text!r}")
    if not all(math.isfinite(x) for x in v):
        raise ConfigError(f"{what} must be finite numbers, got {text!r}")
    return v


def _check_options(out: Path, tracker: str, unknown: list[str] | None, generations: int,
                   population: int, window: list[float] | None,
                   orientation: list[float] | None) -> None:
    """Everything ``vergence track`` can check before it reads a frame (a bad option found
    after tracking a long sequence would waste the whole run)."""
    from vergence.vision.ga.genome import DOF_NAMES

    if out.suffix.lower() not in (".csv", ".json") or out.is_dir():
        raise ConfigError(f"--out {out}: use a .csv or .json file name, e.g. --out poses.csv")
    if tracker not in ("rmga", "blobs"):
        raise ConfigError(f"--tracker must be rmga or blobs, got {tracker!r}")
    if unknown is not None:
        bad = [u for u in unknown if u not in DOF_NAMES]
        if bad or not unknown or len(set(unknown)) != len(unknown):
            raise ConfigError(f"--unknown must be distinct names from {','.join(DOF_NAMES)}, "
                              f"got {','.join(unknown) or 'nothing'}")
    if generations < 1:
        raise ConfigError(f"--generations must be >= 1, got {generations}")
    if population < 4:
        raise ConfigError(f"--population must be >= 4, got {population}")
    if window is not None and min(window) <= 0:
        raise ConfigError(f"--window must be > 0 (half-width in m), got {window}")
    if orientation is not None and math.sqrt(sum(x * x for x in orientation)) < 1e-9:
        raise ConfigError("--orientation must be a quaternion qw,qx,qy,qz, not zero (e.g. "
                          "1,0,0,0 for the rig's own axes)")


def track(
    left: Annotated[str, typer.Argument(help="left images: folder, glob (quoted) or video file")],
    right: Annotated[str | None, typer.Argument(
        help="right images: folder, glob (quoted) or video file (not with --model face: one "
             "camera)")] = None,
    rig: Annotated[Path | None, typer.Option(
        help="rig file (JSON, see docs/offline_tracking.md); the marker needs one")] = None,
    out: Annotated[Path, typer.Option(help="output poses, .csv or .json")] = Path("poses.csv"),
    tracker: Annotated[str, typer.Option(help="rmga | blobs")] = "rmga",
    unknown: Annotated[str | None, typer.Option(
        help="RM-GA unknowns, from x,y,z,e1,e2,e3 (default: rig file's search, else all six)",
    )] = None,
    generations: Annotated[int, typer.Option(help="RM-GA generations per frame")] = 15,
    population: Annotated[int, typer.Option(help="RM-GA population")] = 60,
    seed: Annotated[int, typer.Option(help="random seed")] = 0,
    fps: Annotated[float | None, typer.Option(help="frame rate for t (default: rig file)")] = None,
    center: Annotated[str | None, typer.Option(
        help="search-window centre x,y,z in the rig's frame, m (default: rig file's search, "
             "else the cameras' vergence point)")] = None,
    window: Annotated[str | None, typer.Option(
        help="search-window half-width, m: w or wx,wy,wz (default: rig file's search, else "
             "0.15); the window follows the target")] = None,
    orientation: Annotated[str | None, typer.Option(
        help="marker orientation qw,qx,qy,qz to search around (default: rig file's search, "
             "else facing the camera pair)")] = None,
    pure_ga: Annotated[bool, typer.Option(
        help="the seeds' pure RM-GA: no refinement, fixed window, valid when F >= 0.1")] = False,
    rerun: Annotated[bool, typer.Option("--rerun", help="live view in the Rerun viewer (the viz "
                                        "extra, a display)")] = False,
    rerun_save: Annotated[Path | None, typer.Option(
        "--rerun-save", help="write the live view to a Rerun recording FILE.rrd")] = None,
    model: Annotated[str, typer.Option(
        help="marker: the 3-ball marker in a stereo sequence (rig file); face: a face in a "
             "monocular video or image sequence (seed 003's brightness model, see "
             "docs/patient.md)")] = "marker",
    hfov: Annotated[float, typer.Option(
        help="--model face: the camera's horizontal field of view, degrees")] = 60.0,
    face_model: Annotated[str, typer.Option(
        help="--model face: seed (the patient scene's skin ellipse) | learned (the learned "
             "surface/stripe layout, better on real footage; docs/patient.md)")] = "seed",
    depth: Annotated[str, typer.Option(
        help="--model face: near,far distance of the face from the camera, m (the search "
             "window's depth and, for learned, its scale prior)")] = "0.4,1.6",
    face_scan: Annotated[bool, typer.Option(
        help="--face-model learned: first lock, periodic look and re-search by the "
             "deterministic whole-image scan, the GA tracking locally (--no-face-scan: the "
             "earlier random search; docs/patient.md)")] = True,
) -> None:
    """Track the marker through a recorded stereo sequence with a rig file, or a face through
    a monocular video (``--model face``)."""
    from vergence.vision.offline import track_sequence, write_rows

    if model == "face":
        _track_face(left, right, out, hfov, fps, population, generations, seed, face_model, depth,
                    face_scan)
        return
    if model != "marker":
        fail(console, ConfigError(f"--model must be marker or face, got {model!r}"))
    if right is None or rig is None:
        console.print("[red]error:[/red] the marker is tracked in stereo: give LEFT RIGHT and "
                      "--rig (or --model face for a face in one camera's video)")
        raise typer.Exit(2)

    view = None
    try:
        if rerun or rerun_save is not None:
            from vergence.viz.rerun_view import RerunView, open_recording

            view = RerunView(open_recording("track", spawn=rerun, save=rerun_save))
        unk = None if unknown is None else [s.strip() for s in unknown.split(",") if s.strip()]
        win: list[float] | None = None
        if window is not None:
            win = _floats(window, 1, "--window") if "," not in window else _floats(window, 3,
                                                                                   "--window")
        ctr = _floats(center, 3, "--center")
        ori = _floats(orientation, 4, "--orientation")
        _check_options(out, tracker, unk, generations, population, win, ori)
        # the bar appears with the first tracked frame: a bad rig file or source is reported
        # alone, before any output
        prog = Progress(TextColumn("[bold]tracking"), BarColumn(), MofNCompleteColumn(),
                        TimeElapsedColumn(), console=console)
        task = prog.add_task("track", total=None)

        def progress(done: int, total: int | None) -> None:
            if done == 1:
                prog.start()
            prog.update(task, completed=done, total=total)

        try:
            rows = track_sequence(
                left, right, rig, tracker_kind=tracker, unknown=unk, generations=generations,
                seed=seed, fps=fps, population=population, center=ctr,
                window=win, orientation=ori, progress=progress, pure_ga=pure_ga,
                on_frame=None if view is None else
                (lambda fr, est: view.sequence_frame(fr.index, fr, est)),
            )
        finally:
            prog.stop()
        path = write_rows(rows, out)
    except (VergenceError, OSError) as exc:
        fail(console, exc)
    finally:
        if view is not None:
            view.close()
    valid = [r for r in rows if r["valid"]]
    fit = [r["fitness"] for r in rows if math.isfinite(r["fitness"])]
    tb = Table(title=f"vergence track ({tracker})")
    tb.add_column("quantity")
    tb.add_column("value", justify="right")
    tb.add_row("frames", str(len(rows)))
    tb.add_row("valid", f"{len(valid)} ({100 * len(valid) / len(rows):.0f} %)")
    tb.add_row("mean fitness", f"{sum(fit) / len(fit):.3f}" if fit else "-")
    reasons: dict[str, int] = {}
    for r in rows:
        if not r["valid"]:
            key = str(r.get("reason", "")).split(" (")[0] or "invalid"
            reasons[key] = reasons.get(key, 0) + 1
    for why, k in sorted(reasons.items(), key=lambda kv: -kv[1])[:3]:
        tb.add_row(f"invalid: {why}", str(k))
    console.print(tb)
    console.print(f"[green]poses:[/green] {path}")
    if rerun_save is not None:
        console.print(f"[green]Rerun recording:[/green] {rerun_save} (open with: rerun {rerun_save})")


def _track_face(left: str, right: str | None, out: Path, hfov: float, fps: float | None,
                population: int, generations: int, seed: int, face_model: str = "seed",
                depth: str = "0.4,1.6", face_scan: bool = True) -> None:
    """``vergence track VIDEO --model face``: :mod:`vergence.vision.face.video`."""
    from vergence.vision.face.video import track_face_frames
    from vergence.vision.offline import _Source, write_rows

    try:
        if right is not None:
            raise ConfigError("--model face tracks one camera's video: give one source, not two")
        if not 5.0 < hfov < 170.0:
            raise ConfigError(f"--hfov must be between 5 and 170 degrees, got {hfov}")
        if face_model not in ("seed", "learned"):
            raise ConfigError(f"--face-model must be seed or learned, got {face_model!r}")
        try:
            near, far = (float(v) for v in depth.split(","))
        except ValueError:
            raise ConfigError(f"--depth must be near,far in m, got {depth!r}") from None
        src = _Source(left, "video")
        with Progress(TextColumn("[bold]tracking the face"), BarColumn(), MofNCompleteColumn(),
                      TimeElapsedColumn(), console=console) as prog:
            task = prog.add_task("track", total=src.count())

            def frames():  # type: ignore[no-untyped-def]
                for k, (_, img) in enumerate(src):
                    prog.update(task, completed=k + 1)
                    yield img

            rows = track_face_frames(frames(), hfov, fps or 30.0, population=population,
                                     generations=generations, seed=seed, model=face_model,
                                     depth=(near, far),
                                     scan=face_scan if face_model == "learned" else None)
        path = write_rows(rows, out)
    except (VergenceError, OSError) as exc:
        fail(console, exc)
    valid = [r for r in rows if r["valid"]]
    tb = Table(title="vergence track --model face (one camera)")
    tb.add_column("quantity")
    tb.add_column("value", justify="right")
    tb.add_row("frames", str(len(rows)))
    tb.add_row("face found (valid)", f"{len(valid)} ({100 * len(valid) / len(rows):.0f} %)")
    if valid:
        tb.add_row("mean fitness (valid)", f"{sum(r['fitness'] for r in valid) / len(valid):.3f}")
        tb.add_row("mean face width", f"{sum(r['width_px'] for r in valid) / len(valid):.0f} px")
    tb.add_row("ms per frame (median)", f"{sorted(r['ms'] for r in rows)[len(rows) // 2]:.1f}")
    console.print(tb)
    console.print("depth z is from the face's size against the model's (one camera: no "
                  "disparity); u, v and width_px are measured", highlight=False)
    console.print(f"[green]poses:[/green] {path}")


def export(
    run_file: Annotated[Path, typer.Argument(help="run file (.h5) made with record.all_frames")],
    outdir: Annotated[Path, typer.Argument(help="output folder")],
    images: Annotated[bool, typer.Option(help="also write left/ and right/ PNG images")] = False,
    force: Annotated[bool, typer.Option(help="write into an existing, non-empty folder")] = False,
) -> None:
    """Export a run for offline tracking: rig.json, truth.csv (ground truth), images."""
    from vergence.vision.offline import export_run

    try:
        paths = export_run(run_file, outdir, images=images, overwrite=force)
    except (VergenceError, OSError) as exc:
        fail(console, exc)
    for k, p in paths.items():
        console.print(f"{k:>6}: {p}")


def register(app: typer.Typer) -> None:
    """Add ``track`` and ``export`` to the ``vergence`` app."""
    app.command("track")(track)
    app.command("export")(export)
