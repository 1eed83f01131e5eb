"""Execute study jobs: resumable, in parallel on the local cores or on a Ray cluster.

A finished job leaves ``<runs>/<study>/<key>.h5`` marked complete, with its config inside; it
is reused when the same job is asked for again (unless ``force``), so an interrupted
reproduction resumes where it stopped. A run is written to a temporary name and renamed when
complete, so a half-written file is never taken for a result. Every run is seeded, so the
results are the same whichever way they were executed.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from vergence.config import config_from_dict, config_to_toml
from vergence.errors import RunFileError
from vergence.experiments.studies import Job
from vergence.record import RunFile


def job_path(runs: Path, job: Job) -> Path:
    return runs / job.study / f"{job.key}.h5"


def is_done(runs: Path, job: Job) -> bool:
    p = job_path(runs, job)
    if not p.is_file():
        return False
    try:
        rf = RunFile(p)
    except RunFileError:
        return False
    want = config_to_toml(config_from_dict(job.config, job.key))
    return rf.complete and rf.config_toml == want


def run_job(job: Job, runs: Path) -> str:
    """Run one job into its file (atomically); returns the path."""
    from vergence.runner import run_config

    final = job_path(runs, job)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = final.with_suffix(f".part{os.getpid()}.h5")
    if tmp.exists():
        tmp.unlink()
    cfg = config_from_dict(job.config, job.key)
    try:
        run_config(cfg, tmp)
        os.replace(tmp, final)
    finally:
        if tmp.exists():
            tmp.unlink()
    return str(final)


def execute(
    jobs: list[Job],
    runs: Path,
    workers: int | None = None,
    force: bool = False,
    address: str | None = None,
    progress: Callable[[Job, bool], None] | None = None,
) -> list[Path]:
    """Run every job that is not done yet. ``progress(job, reused)`` after each."""
    todo = []
    for j in jobs:
        if not force and is_done(runs, j):
            if progress:
                progress(j, True)
        else:
            todo.append(j)
    if address is not None:
        _execute_ray(todo, runs, address, progress)
    elif (workers or os.cpu_count() or 1) <= 1 or len(todo) <= 1:
        for j in todo:
            run_job(j, runs)
            if progress:
                progress(j, False)
    else:
        ctx = mp.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers or os.cpu_count(), mp_context=ctx) as ex:
            futs = {ex.submit(run_job, j, runs): j for j in todo}
            for f in as_completed(futs):
                f.result()
                if progress:
                    progress(futs[f], False)
    return [job_path(runs, j) for j in jobs]


def _execute_ray(
    todo: list[Job], runs: Path, address: str, progress: Callable[[Job, bool], None] | None
) -> None:
    try:
        import ray
    except ImportError:
        from vergence.errors import ConfigError

        raise ConfigError("--address needs Ray: pip install 'vergence[ray]'") from None
    ray.init(address=address, ignore_reinit_error=True)
    remote = ray.remote(run_job)
    refs = {remote.remote(j, runs): j for j in todo}
    pending = list(refs)
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        ray.get(done[0])
        if progress:
            progress(refs[done[0]], False)
