"""The ``vergence`` command line: demo, run, bench, doctor (and track, see vision)."""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from vergence.cli_util import fail
from vergence.config import RunConfig, config_from_dict, load_config
from vergence.errors import ConfigError, VergenceError

if TYPE_CHECKING:
    from vergence.experiments.studies import Job
    from vergence.taps import LoopTap

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Hand & eye-vergence stereo visual servoing (robot + pan/tilt stereo head).")
console = Console()


def _fresh_dir(base: Path, name: str) -> Path:
    if base.exists() and not base.is_dir():
        raise ConfigError(f"--out {base} is not a folder (a file of that name exists); give "
                          "the folder the run's output folder is made in")
    stamp = time.strftime("%Y%m%d-%H%M%S")
    d = base / f"{name}-{stamp}"
    i = 1
    while d.exists():
        d = base / f"{name}-{stamp}-{i}"
        i += 1
    d.mkdir(parents=True)
    return d


#: live-view options shared by demo and run (vergence.viz)
RerunOpt = Annotated[bool, typer.Option("--rerun", help="live view in the Rerun viewer (needs "
                                        "the viz extra and a display)")]
RerunSaveOpt = Annotated[Path | None, typer.Option(
    "--rerun-save", help="write the live view to a Rerun recording FILE.rrd (the viz extra)")]
MujocoViewerOpt = Annotated[bool, typer.Option("--mujoco-viewer",
                                               help="show the simulation in MuJoCo's viewer (display)")]


def _execute(cfg: RunConfig, outdir: Path, figures: bool = True, taps: Sequence[LoopTap] = ()) -> None:
    from vergence.analysis.figures import camera_overlay, time_profile
    from vergence.analysis.metrics import hand_error, pixel_offsets
    from vergence.record import RunFile
    from vergence.runner import RunStopped, run_config

    run_path = outdir / "run.h5"
    try:
        with Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                      TextColumn("{task.completed:.1f}/{task.total:.1f} s sim"),
                      TimeElapsedColumn(), TimeRemainingColumn(), console=console) as prog:
            task = prog.add_task(cfg.name, total=cfg.run.duration)
            res = run_config(cfg, run_path, progress=lambda t: prog.update(task, completed=t),
                             taps=taps)
            prog.update(task, completed=cfg.run.duration)
    except RunStopped as stop:
        console.print(f"{stop.reason}; run file kept (complete = false): {run_path}",
                      markup=False, highlight=False, soft_wrap=True)
        raise typer.Exit(stop.exit_code) from None
    rf = RunFile(run_path)
    tb = Table(title=f"{cfg.name} — {cfg.run.duration:.1f} s simulated", show_header=True)
    tb.add_column("quantity")
    tb.add_column("value", justify="right")
    e_p, e_a = hand_error(rf)
    off_l, off_r = pixel_offsets(rf)
    fr = rf.frame
    valid = fr["valid"] > 0.5
    import numpy as np

    err = np.linalg.norm(fr["est"][:, :3] - fr["true"][:, :3], axis=1)
    tb.add_row("system", cfg.system)
    tb.add_row("tracker", cfg.tracker.kind)
    tb.add_row("frames / valid", f"{len(valid)} / {int(valid.sum())}")
    if valid.any():
        tb.add_row("estimate error RMS (valid frames)", f"{np.sqrt(np.mean(err[valid] ** 2)) * 1000:.1f} mm")
    if cfg.system != "patient":  # the patient's body servos a gaze, not a relation (below)
        tb.add_row("final hand error vs desired relation", f"{e_p * 1000:.1f} mm, {np.degrees(e_a):.2f} deg")
    tb.add_row("final target offset from image centre",
               f"L {np.linalg.norm(off_l):.1f} px, R {np.linalg.norm(off_r):.1f} px")
    tb.add_row("target in both views", f"{100 * rf.tick['in_view'].mean():.1f} % of the time")
    tb.add_row("safety clamps (speed/position/torque)",
               f"{int(np.sum(res.clamps['speed']))}/{int(np.sum(res.clamps['position']))}/"  # type: ignore[call-overload]
               f"{int(np.sum(res.clamps['torque']))}")  # type: ignore[call-overload]
    tb.add_row("real-time factor", f"{res.timing.realtime_factor:.2f}x")
    console.print(tb)
    if figures:
        p1 = time_profile(rf, outdir / "time_profile.png")
        p2 = camera_overlay(rf, outdir / "cameras.png")
        console.print(f"figures: {p1}\n         " + (str(p2) if p2 is not None else
                      "no cameras.png: this run rendered no images (run.render = false)"))
    console.print(f"[green]run file:[/green] {run_path}")


@app.command()
def run(
    config: Annotated[Path, typer.Argument(help="TOML run config (see configs/)")],
    out: Annotated[Path, typer.Option(help="parent folder of the run's output folder")] = Path("runs"),
    figures: Annotated[bool, typer.Option(help="write the figures")] = True,
    rerun: RerunOpt = False,
    rerun_save: RerunSaveOpt = None,
    mujoco_viewer: MujocoViewerOpt = False,
) -> None:
    """Run one closed-loop experiment from a TOML config."""
    from vergence.runner import preflight
    from vergence.viz import live_taps

    try:
        cfg = load_config(config)
        preflight(cfg)
        taps = live_taps(cfg.name, rerun, rerun_save, mujoco_viewer)
        if (rerun or rerun_save) and not cfg.run.render:  # the live view shows the images
            cfg = cfg.model_copy(update={"run": cfg.run.model_copy(update={"render": True})})
        _execute(cfg, _fresh_dir(out, cfg.name), figures, taps)
    except (VergenceError, OSError) as exc:
        fail(console, exc)


DEMO: dict[str, Any] = {
    "name": "demo",
    "run": {"duration": 10.0, "seed": 1},
    "target": {"trajectory": "longitudinal", "omega": 0.628, "amplitude": 0.150},
    "robot": {"head": "eye_vergence"},
}
PATIENT_DEMO: dict[str, Any] = {
    "name": "demo-patient",
    "system": "patient",
    "run": {"duration": 7.5, "seed": 5},
    "scene": {"width": 320, "height": 240},
    "patient": {"motion": "side_to_side"},
}


@app.command()
def demo(
    out: Annotated[Path, typer.Option(help="parent folder of the demo's output folder")] = Path("runs"),
    duration: Annotated[float | None, typer.Option(
        help="simulated seconds (default 10 for pa10, 7.5 for patient)")] = None,
    tracker: Annotated[str | None, typer.Option(
        help="rmga | blobs | oracle (pa10; default rmga), face | oracle (patient; default face)")] = None,
    all_frames: Annotated[bool, typer.Option(
        "--all-frames", help="keep every stereo frame in run.h5 (for vergence export)")] = False,
    rerun: RerunOpt = False,
    rerun_save: RerunSaveOpt = None,
    mujoco_viewer: MujocoViewerOpt = False,
    system: Annotated[str, typer.Option(
        help="pa10: longitudinal eye-vergence run (seed 001); patient: side-to-side person "
        "(seed 003 Sect. 6.2); humanoid: stacking with a mis-calibrated model (seed 004)")] = "pa10",
) -> None:
    """A short closed-loop run with figures, in a fresh folder: the PA-10 following a marker
    in depth (seed 001 Sect. 4), or the patient robot gazing at a person moving side to side
    (``--system patient``, seed 003 Sect. 6.2; default 7.5 s), or the humanoid stacking blocks
    (``--system humanoid``, seed 004 Sect. 4; at most 60 s, it ends when the task does)."""
    from vergence.runner import preflight

    if system == "humanoid":
        _demo_humanoid(out, duration if duration is not None else 60.0)
        return
    from vergence.viz import live_taps

    patient = system == "patient"
    base = PATIENT_DEMO if patient else DEMO
    data: dict[str, object] = dict(base)
    data["run"] = {**base["run"], "duration": duration if duration is not None else
                   (7.5 if patient else 10.0)}
    data["tracker"] = {"kind": tracker or ("face" if patient else "rmga")}
    if system not in ("pa10", "patient"):
        data["system"] = system  # the config names the known systems in its error
    if all_frames:
        data["record"] = {"all_frames": True}
    try:
        cfg = config_from_dict(data, "demo")
        preflight(cfg)
        taps = live_taps("demo", rerun, rerun_save, mujoco_viewer)
        outdir = _fresh_dir(out, "demo")
        _execute(cfg, outdir, figures=not patient, taps=taps)
        if patient:
            from vergence.analysis.patient_report import demo_figures

            for line in demo_figures(outdir / "run.h5", outdir):
                console.print(line, markup=False, highlight=False)
    except (VergenceError, OSError) as exc:
        fail(console, exc)


def _demo_humanoid(out: Path, duration: float) -> None:
    from vergence.experiments.humanoid_demo import run_demo

    d = _fresh_dir(out, "demo-humanoid")
    try:
        with console.status(f"humanoid stacking demo ({duration:.0f} s simulated at most)"):
            r = run_demo(d, duration)
    except (VergenceError, OSError) as exc:
        fail(console, exc)
    tb = Table(title=f"humanoid stacking demo — {r['sim_s']:.1f} s simulated")
    tb.add_column("quantity")
    tb.add_column("value", justify="right")
    tb.add_row("stacked (truth)", "yes" if r["stacked"] else f"no: {r['reason']}")
    tb.add_row("mis-calibration", str(r["outcome"].get("miscalibration", "")))
    tb.add_row("EKF gripper error RMS (truth)", f"{r['est_err_rms_mm']:.1f} mm")
    tb.add_row("frames", str(r["frames"]))
    tb.add_row("wall time", f"{r['wall_s']:.1f} s")
    console.print(tb)
    console.print(f"figures and run file in {d}", markup=False, highlight=False)


@app.command()
def bench(
    duration: Annotated[float, typer.Option(help="simulated seconds of the closed-loop bench")] = 5.0,
    vision: Annotated[bool, typer.Option(help="also run the vision benchmark")] = True,
    json_out: Annotated[bool, typer.Option("--json", help="print every figure as one JSON object")] = False,
    repeats: Annotated[int, typer.Option(help="timed runs per figure (best and median)")] = 3,
    quick: Annotated[bool, typer.Option(help="shorter vision runs")] = False,
) -> None:
    """Closed-loop real-time factors (640x480 stereo rendering; oracle, RM-GA, blobs), their
    time split, and the vision figures (RM-GA vs DEAP, frame time, full search)."""
    from vergence.bench import STAGES, TRACKERS, bench_all

    r = bench_all(duration, repeats, vision, quick)
    if json_out:
        import json

        typer.echo(json.dumps(r, indent=1, sort_keys=True))
        return
    tb = Table(title=f"closed loop, {duration:.1f} s simulated, 1 kHz control, 30 Hz stereo "
                     f"640x480 (median of {repeats}; load {r['load_avg']:.1f})")
    tb.add_column("stage, wall s per simulated s")
    for t in TRACKERS:
        tb.add_column(t, justify="right")
    for k in (*STAGES, "wait", "other"):
        tb.add_row(k, *(f"{r[f'{t}_{k}_s']:.3f}" if f"{t}_{k}_s" in r else "—" for t in TRACKERS))
    tb.add_row("[bold]real-time factor (best)",
               *(f"{r[f'rtf_{t}']:.2f}x ({r[f'rtf_{t}_best']:.2f}x)" for t in TRACKERS))
    console.print(tb)
    console.print(f"rmga and blobs: tracking on a second thread (run.pipeline), so their stages "
                  f"overlap; rmga_serial: the same loop on one thread; rmga_tracker_render: "
                  f"pipelined with the images rendered on the tracker's thread "
                  f"(run.pipeline_render = 'tracker'). Pipeline gain for the RM-GA: "
                  f"{r['rtf_rmga_pipeline_gain']:.2f}x", highlight=False)
    console.print(f"both 640x480 images of one exposure: {r['render_pair_ms']:.2f} ms wall, "
                  f"{r['render_pair_cpu_ms']:.2f} ms CPU (rasteriser threads included)",
                  highlight=False)
    if vision:
        from vergence.vision.bench import format_table

        console.print(format_table(r), highlight=False)


@app.command()
def doctor() -> None:
    """Report the rendering backend, versions, and what to install if rendering fails."""
    from vergence.gl import backend_report
    from vergence.record import versions

    rep = backend_report()
    tb = Table(title="vergence doctor")
    tb.add_column("item")
    tb.add_column("value")
    tb.add_row("MUJOCO_GL", rep["MUJOCO_GL"])
    tb.add_row("GL libraries found", rep["found"])
    for k, v in versions().items():
        tb.add_row(k, v)
    ok = False
    try:
        from vergence.sim.render import StereoRenderer
        from vergence.sim.world import SimWorld

        t0 = time.perf_counter()
        with StereoRenderer(SimWorld()) as r:
            f = r.capture()
        tb.add_row("test render", f"ok: 2 x {f.left.shape[1]}x{f.left.shape[0]} in "
                                  f"{(time.perf_counter() - t0) * 1000:.0f} ms (first frame)")
        ok = True
    except Exception as exc:  # report every failure, that's the point of doctor
        tb.add_row("test render", f"[red]FAILED[/red]: {exc}")
    console.print(tb)
    if not ok:
        console.print(f"[yellow]fix:[/yellow] {rep['hint']}")
        raise typer.Exit(1)


def _runs_wall_s(runs_dir: Path, jobs: list[Job]) -> float:
    """Sum of the recorded wall-clock seconds (``wall_s``) of ``jobs``' run files: the run
    time behind a report whose runs were made by an earlier invocation (unreadable: 0).
    Reads the one attribute, not the whole file."""
    import contextlib

    import h5py

    from vergence.experiments.execute import job_path

    total = 0.0
    for j in jobs:
        with contextlib.suppress(OSError, KeyError, ValueError, TypeError), \
                h5py.File(job_path(runs_dir, j), "r") as f:
            total += float(f.attrs.get("wall_s", 0.0))
    return total


@app.command()
def reproduce(
    quick: Annotated[bool, typer.Option(help="reduced set (fewer ω, shorter), ~1 min")] = False,
    only: Annotated[
        str | None, typer.Option(help="only these studies, comma-separated (e.g. lateral,patient; an "
                                   "unknown name lists them all)")
    ] = None,
    force: Annotated[bool, typer.Option(help="rerun finished runs, do not reuse them")] = False,
    workers: Annotated[int | None, typer.Option(help="local processes (default: cores)")] = None,
    address: Annotated[
        str | None, typer.Option(help="Ray cluster: HOST:6379 or ray://HOST:10001 (needs vergence[ray])")
    ] = None,
    runs: Annotated[Path | None, typer.Option(help="run files (default runs/reproduce[-quick])")] = None,
    report: Annotated[Path | None, typer.Option(help="report folder (default <runs>/report)")] = None,
    list_jobs: Annotated[bool, typer.Option("--list", help="print the jobs' configs as TOML")] = False,
) -> None:
    """Run the seeds' studies and write a Markdown report with the paper's numbers beside ours."""
    import os

    from vergence.analysis.report import build_report
    from vergence.config import config_from_dict, config_to_toml
    from vergence.experiments.execute import execute
    from vergence.experiments.studies import plan

    try:
        if workers is not None and workers < 1:
            raise ConfigError(f"--workers must be >= 1 (local processes), got {workers}")
        jobs = plan(quick, only)
        if list_jobs:
            for j in jobs:
                console.print(f"# --- {j.study}/{j.key}")
                console.print(config_to_toml(config_from_dict(j.config, j.key)), markup=False)
            return
        runs_dir = runs or Path("runs/reproduce-quick" if quick else "runs/reproduce")
        report_dir = report or runs_dir / "report"
        t0 = time.perf_counter()
        with Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                      TextColumn("{task.completed}/{task.total} runs"), TimeElapsedColumn(),
                      console=console) as prog:
            task = prog.add_task("reproduce" + (" --quick" if quick else ""), total=len(jobs))
            reused: list[Job] = []

            def done(job: Job, was_reused: bool) -> None:
                if was_reused:
                    reused.append(job)
                prog.advance(task)

            execute(jobs, runs_dir, workers=workers, force=force, address=address, progress=done)
        wall = time.perf_counter() - t0
        if reused:
            console.print(f"reused {len(reused)} finished run(s) (use --force to rerun)")
        cmd = "vergence reproduce" + (" --quick" if quick else "") + (f" --only {only}" if only else "")
        wall_txt = f"{wall:.0f} s wall"
        if reused:
            wall_txt += (f" now; {len(reused)} of the runs reused from an earlier invocation, "
                         f"{_runs_wall_s(runs_dir, reused):.0f} s of run time between them")
        p = build_report(runs_dir, jobs, report_dir, {
            "command": cmd, "mode": "quick" if quick else "full", "wall": wall_txt,
            "workers": str(workers or os.cpu_count()) if address is None else "Ray cluster"})
        console.print(f"[green]report:[/green] {p}")
    except (VergenceError, OSError) as exc:
        fail(console, exc)


@app.command()
def faults(
    out: Annotated[Path, typer.Option(help="folder for the run files and the report")] = Path(
        "runs/faults"),
    cases: Annotated[str | None, typer.Option(help="comma-separated fault cases (default: all)")] = None,
    severities: Annotated[str | None, typer.Option(help="low,mid,high (default: all)")] = None,
    heads: Annotated[str | None, typer.Option(help="eye_vergence,fixed (default: both)")] = None,
    quick: Annotated[bool, typer.Option(help="high severity, eye-vergence head only")] = False,
    force: Annotated[bool, typer.Option(help="replace the run files of an earlier matrix")] = False,
    list_cases: Annotated[bool, typer.Option("--list", help="print the fault cases and exit")] = False,
) -> None:
    """Fault-injection matrix on the closed loop (RM-GA, both heads): limit violations,
    non-finite commands, run files, error and re-lock time per fault and severity."""
    import os

    from vergence.experiments.faults import SPECS, plan_matrix, run_matrix, write_report

    def names(text: str | None) -> list[str] | None:
        return None if text is None else [v.strip() for v in text.split(",") if v.strip()]

    try:
        if list_cases:
            for c, sp in SPECS.items():
                console.print(f"{c:16s} {sp.what}; {sp.unit}: "
                              f"{', '.join(f'{v:g}' for v in sp.levels)}", markup=False)
            return
        cells = plan_matrix(names(cases), names(severities) or (["high"] if quick else None),
                            names(heads) or (["eye_vergence"] if quick else None))
        runs = out / "runs"
        if out.exists() and not out.is_dir():
            raise ConfigError(f"--out {out} is not a folder")
        old = sorted(runs.glob("*.h5")) if runs.is_dir() else []
        if old and not force:
            raise ConfigError(f"{runs} holds {len(old)} run file(s) of an earlier matrix; give "
                              "another --out, or --force to replace them")
        for p in old:
            p.unlink()
        t0 = time.perf_counter()
        with Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                      TextColumn("{task.completed}/{task.total} runs"), TimeElapsedColumn(),
                      console=console) as prog:
            task = prog.add_task("faults", total=len(cells))
            res = run_matrix(cells, runs, progress=lambda m: prog.advance(task))
        p = write_report(res, out, {
            "command": "vergence faults" + (" --quick" if quick else ""),
            "wall": f"{time.perf_counter() - t0:.0f} s", "load average": f"{os.getloadavg()[0]:.1f}"})
        bad = [m for m in res if not m["passed"]]
        console.print(f"{len(res)} runs, {sum(m['violations'] for m in res)} limit violations, "
                      f"{sum(m['nonfinite_sent'] for m in res)} non-finite commands sent, "
                      f"{len(bad)} not passed (see the report)", markup=False)
        console.print(f"[green]report:[/green] {p}")
    except (VergenceError, OSError) as exc:
        fail(console, exc)


from vergence.cli_track import register as _register_track  # noqa: E402, I001
_register_track(app)
from vergence.cli_camera import register as _register_camera  # noqa: E402, I001
_register_camera(app)
if __name__ == "__main__":  # pragma: no cover
    app()
