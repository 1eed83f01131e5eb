"""CLI commands for real cameras: ``vergence calibrate`` and ``vergence capture``.

Registered on the main Typer app by :func:`register` (see the end of :mod:`vergence.cli`).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console
from rich.table import Table

from vergence.cli_util import fail
from vergence.errors import ConfigError, VergenceError

if TYPE_CHECKING:
    from vergence.vision.capture import U8, LiveTracker, PairCallback
    from vergence.vision.rigfile import RigFile
    from vergence.viz.rerun_view import RerunView

console = Console()


def calibrate(
    left: Annotated[str, typer.Option(help="left images: folder or quoted glob, e.g. 'DIR/left*.jpg'")],
    right: Annotated[str, typer.Option(help="right images, paired with the left in sorted order")],
    square: Annotated[float, typer.Option(help="chessboard square side in metres (sets the unit "
                                               "of the baseline)")],
    board: Annotated[str, typer.Option(help="inner corners COLSxROWS (a 10x7-square board is 9x6)")]
    = "9x6",
    out: Annotated[Path, typer.Option(help="rig file to write (JSON)")] = Path("rig.json"),
    figure: Annotated[Path | None, typer.Option(
        help="figure of corners and residuals (default: OUT with _calibration.png)")] = None,
    fps: Annotated[float | None, typer.Option(help="camera frame rate to store in the rig")] = None,
    k3: Annotated[bool, typer.Option(help="also fit the k3 radial distortion term")] = False,
    min_pairs: Annotated[int, typer.Option(help="fewest pairs with the board in both images")] = 5,
) -> None:
    """Stereo chessboard calibration: two image sets -> rig file, errors and a figure."""
    from vergence.vision.calibrate import Board, calibrate_stereo, calibration_figure
    from vergence.vision.rigfile import write_rig

    try:
        cal = calibrate_stereo(left, right, Board.parse(board, square), fps=fps, k3=k3,
                               min_pairs=min_pairs)
        rig_path = write_rig(cal.rig, out)
        fig_path = calibration_figure(
            cal, figure if figure is not None else out.with_name(out.stem + "_calibration.png"))
    except (VergenceError, OSError) as exc:
        fail(console, exc)
    tb = Table(title=f"cameras ({len(cal.views)} pairs used)")
    for c in ("camera", "fx px", "fy px", "cx px", "cy px", "k1", "k2", "RMS px (alone)"):
        tb.add_column(c, justify="right")
    for side, cam, rms in (("left", cal.rig.left, cal.rms_left),
                           ("right", cal.rig.right, cal.rms_right)):
        d = (*cam.dist, 0.0, 0.0)
        tb.add_row(side, f"{cam.fx:.2f}", f"{cam.fy:.2f}", f"{cam.cx:.2f}", f"{cam.cy:.2f}",
                   f"{d[0]:.4f}", f"{d[1]:.4f}", f"{rms:.3f}")
    console.print(tb)
    st = Table(title="stereo")
    st.add_column("quantity")
    st.add_column("value", justify="right")
    st.add_row("reprojection RMS (both cameras)", f"{cal.rms_stereo:.3f} px")
    st.add_row("baseline", f"{cal.baseline:.5f} m")
    st.add_row("epipolar error after rectification, RMS / max",
               f"{cal.epipolar_rms:.3f} / {cal.epipolar_max:.3f} px")
    console.print(st)
    vt = Table(title="per view (px)")
    for c in ("pair", "left RMS", "right RMS", "epipolar RMS", ""):
        vt.add_column(c, justify="right" if c != "pair" else "left")
    for v in cal.views:
        vt.add_row(v.name, f"{v.rms_left:.3f}", f"{v.rms_right:.3f}", f"{v.epipolar_rms:.3f}",
                   "[red]outlier[/red]" if v.outlier else "")
    console.print(vt)
    for a, b, why in cal.skipped:
        console.print(f"[yellow]skipped[/yellow] {a.name}|{b.name}: {why}")
    for a, b, err in cal.rejected:
        console.print(f"[yellow]rejected[/yellow] {a.name}|{b.name}: its two images disagree about the "
                      f"board's pose by {err:.1f} px (not taken at the same time, or misnamed?); "
                      "left out of the stereo fit")
    if cal.outliers:
        console.print("[yellow]outlier views[/yellow] (error over twice the median; retake or remove "
                      "them and calibrate again): " + ", ".join(v.name for v in cal.outliers))
    console.print(f"[green]rig:[/green] {rig_path}\n[green]figure:[/green] {fig_path}")


def capture(
    left: Annotated[str, typer.Argument(help="left source: device index, video file or URL")],
    right: Annotated[str, typer.Argument(help="right source: device index, video file or URL")],
    out: Annotated[Path, typer.Option(help="output folder (left/, right/, timestamps.csv, rig.json)")],
    rig: Annotated[Path | None, typer.Option(help="rig file of the pair (from vergence calibrate)")]
    = None,
    fps: Annotated[float | None, typer.Option(
        help="nominal frame rate of both cameras (default: what each source reports)")] = None,
    frames: Annotated[int | None, typer.Option(help="stop after this many pairs")] = None,
    duration: Annotated[float | None, typer.Option(help="stop after this many seconds")] = None,
    clock: Annotated[str, typer.Option(help="frame stamps: auto | source | host")] = "auto",
    tolerance: Annotated[float | None, typer.Option(
        help="largest left/right stamp difference of a pair, s (default: half a period)")] = None,
    image_format: Annotated[str, typer.Option("--format", help="png | jpg | bmp")] = "png",
    track: Annotated[bool, typer.Option(help="run the tracker live on every pair (needs --rig)")]
    = False,
    poses: Annotated[Path | None, typer.Option(help="with --track: poses file (default OUT/poses.csv)")]
    = None,
    tracker: Annotated[str, typer.Option(help="rmga | blobs")] = "rmga",
    unknown: Annotated[str | None, typer.Option(
        help="RM-GA unknowns, from x,y,z,e1,e2,e3 (default: as vergence track)")] = None,
    generations: Annotated[int, typer.Option(help="RM-GA generations per frame")] = 15,
    population: Annotated[int, typer.Option(help="RM-GA population")] = 60,
    seed: Annotated[int, typer.Option(help="random seed")] = 0,
    center: Annotated[str | None, typer.Option(
        help="search-box centre x,y,z in the left camera's frame, m (default: vergence point)")]
    = None,
    window: Annotated[float | None, typer.Option(
        help="search-box half-width, m (default: as vergence track)")] = None,
    orientation: Annotated[str | None, typer.Option(
        help="marker orientation qw,qx,qy,qz for pose parameters not searched")] = None,
    rerun: Annotated[bool, typer.Option("--rerun", help="live view in the Rerun viewer (the viz "
                                        "extra, a display)")] = False,
    rerun_save: Annotated[Path | None, typer.Option(
        "--rerun-save", help="write the live view to a Rerun recording FILE.rrd")] = None,
) -> None:
    """Synchronised stereo capture into sequence folders + rig for vergence track (Ctrl-C stops)."""
    from vergence.cli_track import _floats
    from vergence.vision.capture import LiveTracker, capture_stereo
    from vergence.vision.offline import write_rows
    from vergence.vision.rigfile import load_rig

    view = None
    try:
        if clock not in ("auto", "source", "host"):
            raise ConfigError(f"--clock must be auto, source or host, got {clock!r}")
        if frames is not None and frames < 1:
            raise ConfigError(f"--frames must be >= 1 (pairs to capture), got {frames}")
        if duration is not None and not duration > 0:
            raise ConfigError(f"--duration must be > 0 (seconds), got {duration}")
        r = load_rig(rig) if rig is not None else None
        live = None
        if track:
            if r is None:
                raise ConfigError("--track needs --rig (the pair's calibration)")
            unk = None if unknown is None else [s.strip() for s in unknown.split(",")
                                                if s.strip()]
            live = LiveTracker(r, tracker, unk, generations, population, seed,
                               _floats(center, 3, "--center"), window,
                               _floats(orientation, 4, "--orientation"))
        on_pair: PairCallback | None = live
        if rerun or rerun_save is not None:
            from vergence.viz.rerun_view import RerunView, open_recording

            view = RerunView(open_recording("capture", spawn=rerun, save=rerun_save))
            on_pair = _viewing(view, r, live)
        with console.status("capturing (Ctrl-C stops)"):
            st = capture_stereo(left, right, out, rig=r, fps=fps, clock=clock,  # type: ignore[arg-type]
                                tolerance=tolerance, max_pairs=frames, duration=duration,
                                on_pair=on_pair, image_ext="." + image_format.lower().lstrip("."))
        pose_path = write_rows(live.rows, poses or out / "poses.csv") if live and live.rows else None
    except (VergenceError, OSError) as exc:
        fail(console, exc)
    finally:
        if view is not None:
            view.close()
    tb = Table(title=f"vergence capture: {st.pairs} pairs ({st.stopped_by})")
    tb.add_column("")
    tb.add_column("left", justify="right")
    tb.add_column("right", justify="right")
    tb.add_row("source", f"{st.left.source} ({st.left.kind})", f"{st.right.source} ({st.right.kind})")
    tb.add_row("nominal fps", f"{st.left.fps:g}", f"{st.right.fps:g}")
    tb.add_row("frames read", str(st.left.frames), str(st.right.frames))
    tb.add_row("dropped (gaps in stamps)", str(st.left.dropped), str(st.right.dropped))
    tb.add_row("out of sync (discarded)", str(st.left.out_of_sync), str(st.right.out_of_sync))
    console.print(tb)
    console.print(f"clock {st.clock}; pair skew mean {st.skew_mean_s * 1000:.2f} ms, max "
                  f"{st.skew_max_s * 1000:.2f} ms (tolerance {st.tolerance_s * 1000:.1f} ms); "
                  f"{st.duration_s:.2f} s of capture in {st.wall_s:.2f} s wall: "
                  f"{st.rate:.1f} pairs/s")
    if live is not None and live.rows:
        n_valid = sum(1 for row in live.rows if row["valid"])
        console.print(f"tracker {tracker}: {live.rate:.1f} frames/s ({1000 / live.rate:.1f} ms a "
                      f"pair), {n_valid}/{len(live.rows)} valid; poses: {pose_path}")
    console.print(f"[green]sequence:[/green] {out}/left, {out}/right"
                  + (f", {out}/rig.json" if r is not None and st.pairs else
                     " (no --rig: give one to vergence track)")
                  + f"\ntrack it: vergence track {out}/left {out}/right --rig "
                  + (f"{out}/rig.json" if r is not None else "RIG.json"))


def _viewing(view: RerunView, rig: RigFile | None, live: LiveTracker | None) -> PairCallback:
    """An ``on_pair`` callback: track the pair (with ``live``), then show it in ``view`` (with
    the rig's cameras and the estimate when there are any)."""
    stereo = rig(0) if rig is not None else None

    def on_pair(index: int, t: float, left: U8, right: U8) -> None:
        if live is not None:
            live(index, t, left, right)
        view.at(index, t)
        view.stereo(left, right, stereo)
        if stereo is not None:
            view.estimate(stereo, live.last if live is not None else None)

    return on_pair


def register(app: typer.Typer) -> None:
    """Add ``calibrate`` and ``capture`` to the ``vergence`` app."""
    app.command("calibrate")(calibrate)
    app.command("capture")(capture)
