"""`vergence reproduce --address` on a Ray cluster that this test starts on the loopback
interface: the run files hold the same arrays and the report the same tables and figures as
the local path, and the driver alone holds the runs folder (the tasks return the files).

Ray is the optional extra ``vergence[ray]``; without it these tests are skipped.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from vergence.cli import app

pytest.importorskip(
    "ray", reason="Ray is an optional extra: pip install -e '.[ray]' (.ci/run installs it)"
)

#: wall-clock values, different in every run however it is executed
WALL_CLOCK = {"frame/track_s", "@created", "@wall_s"}
#: Ray on Linux rewrites 127.0.0.1 to the machine's network address unless told this is a
#: one-machine cluster; with it every Ray process listens on 127.0.0.1 only. A token of this
#: test's own (Ray >= 2.5x checks it) keeps other local users out, and leaves ~/.ray alone.
LOOPBACK_ENV = {
    "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
    "RAY_USAGE_STATS_ENABLED": "0",
    "RAY_AUTH_MODE": "token",
    "RAY_AUTH_TOKEN": secrets.token_hex(32),
}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _session_members(sid: int) -> list[int]:
    out = []
    for name in os.listdir("/proc"):
        if name.isdigit():
            try:
                if os.getsid(int(name)) == sid:
                    out.append(int(name))
            except OSError:
                pass
    return out


@pytest.fixture(scope="module")
def ray_head() -> Iterator[tuple[str, dict[str, str]]]:
    """A one-node Ray head (2 CPUs, no dashboard) on 127.0.0.1, in its own session so that
    every process it starts is found and ended afterwards."""
    env = dict(os.environ, **LOOPBACK_ENV)
    tmp = tempfile.mkdtemp(prefix="vray-")  # short: Ray's socket paths live under it
    port = _free_port()
    ray_bin = Path(sys.executable).with_name("ray")
    if not ray_bin.exists():
        ray_bin = Path(shutil.which("ray") or "ray")
    log = open(Path(tmp) / "head.log", "w")  # noqa: SIM115 - closed in teardown
    head = subprocess.Popen(
        [str(ray_bin), "start", "--head", "--block", "--node-ip-address=127.0.0.1",
         f"--port={port}", "--num-cpus=2", "--include-dashboard=false",
         "--disable-usage-stats", f"--temp-dir={tmp}"],
        env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
                break
            except OSError:
                if head.poll() is not None or time.monotonic() > deadline:
                    pytest.fail("Ray head did not start:\n" + (Path(tmp) / "head.log").read_text())
                time.sleep(0.2)
        yield f"127.0.0.1:{port}", env
    finally:
        head.send_signal(signal.SIGTERM)  # `ray start --block` drains and stops its processes
        with contextlib.suppress(subprocess.TimeoutExpired):
            head.wait(timeout=40)
        deadline = time.monotonic() + 10
        while _session_members(head.pid) and time.monotonic() < deadline:
            time.sleep(0.2)
        for pid in _session_members(head.pid):  # whatever did not stop in time
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
        head.wait(timeout=10)
        log.close()
        shutil.rmtree(tmp, ignore_errors=True)


def _datasets(f: h5py.File) -> dict[str, h5py.Dataset]:
    out: dict[str, h5py.Dataset] = {}
    f.visititems(lambda n, o: out.__setitem__(n, o) if isinstance(o, h5py.Dataset) else None)
    return out


def _same(a: object, b: object) -> bool:
    x, y = np.asarray(a), np.asarray(b)
    if x.dtype.kind == "f" and y.dtype.kind == "f":
        return x.shape == y.shape and bool(np.array_equal(x, y, equal_nan=True))
    return x.shape == y.shape and bool(np.all(x == y))


def _differences(a: Path, b: Path) -> list[str]:
    """Datasets and attributes that differ between two run files, wall-clock fields aside."""
    bad = []
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        da, db = _datasets(fa), _datasets(fb)
        if set(da) != set(db):
            return [f"datasets {sorted(set(da) ^ set(db))}"]
        for name, ds in da.items():
            if name not in WALL_CLOCK and not _same(ds[()], db[name][()]):
                bad.append(name)
            for k, v in ds.attrs.items():
                if not _same(v, db[name].attrs.get(k)):
                    bad.append(f"{name}@{k}")
        for k, v in fa.attrs.items():
            if f"@{k}" not in WALL_CLOCK and not _same(v, fb.attrs.get(k)):
                bad.append(f"@{k}")
    return bad


def _without_timestamp(md: str) -> list[str]:
    # the header's "Generated <time> ... <wall> s wall" line is the only one allowed to differ
    return [ln for ln in md.splitlines() if not ln.startswith("Generated ")]


def test_ray_reproduction_gives_the_local_run_files_and_tables(ray_head, tmp_path):
    address, env = ray_head
    local, remote = tmp_path / "local", tmp_path / "ray"
    # the PA-10 studies: Ray only carries jobs, whichever system they run
    only = "longitudinal,fullsearch,lateral,lateral_rmga"
    res = CliRunner().invoke(app, ["reproduce", "--quick", "--only", only, "--runs", str(local / "runs"),
                                   "--report", str(local / "report"), "--workers", "2"])
    assert res.exit_code == 0, res.output
    # the driver in its own process, as a user runs it; it works from another folder, so the
    # run files can only reach tmp_path/ray through the driver
    cmd = [sys.executable, "-m", "vergence.cli", "reproduce", "--quick", "--only", only, "--address", address,
           "--runs", str(remote / "runs"), "--report", str(remote / "report")]
    p = subprocess.run(cmd, env=env, cwd=tempfile.gettempdir(), capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]

    files = sorted(f.relative_to(local / "runs") for f in (local / "runs").rglob("*.h5"))
    from vergence.experiments.studies import plan

    assert len(files) == len(plan(quick=True, only=only))
    assert sorted(f.relative_to(remote / "runs") for f in (remote / "runs").rglob("*")
                  if f.is_file()) == files  # no temporary or partial files left behind
    for rel in files:
        assert _differences(local / "runs" / rel, remote / "runs" / rel) == [], rel

    md_local = (local / "report" / "README.md").read_text()
    md_ray = (remote / "report" / "README.md").read_text()
    tables = [ln for ln in md_local.splitlines() if ln.startswith("|")]
    assert len(tables) > 20
    assert [ln for ln in md_ray.splitlines() if ln.startswith("|")] == tables
    assert _without_timestamp(md_ray) == _without_timestamp(md_local)
    pngs = sorted(f.name for f in (local / "report").glob("*.png"))
    assert pngs and sorted(f.name for f in (remote / "report").glob("*.png")) == pngs
    for name in pngs:
        assert (remote / "report" / name).read_bytes() == (local / "report" / name).read_bytes()

    # resuming needs no cluster: every run is found finished before Ray is contacted
    dead = f"127.0.0.1:{_free_port()}"
    res = CliRunner().invoke(app, ["reproduce", "--quick", "--only", "lateral", "--address", dead,
                                   "--runs", str(remote / "runs"), "--report", str(tmp_path / "r2")])
    assert res.exit_code == 0, res.output
    assert "reused 4 finished run(s)" in res.output


def test_unreachable_cluster_is_one_clear_error_before_any_work(tmp_path):
    t0 = time.monotonic()
    runs = tmp_path / "runs"
    res = CliRunner().invoke(app, ["reproduce", "--quick", "--only", "lateral", "--runs", str(runs),
                                   "--address", f"127.0.0.1:{_free_port()}"])
    assert res.exit_code == 2
    assert "no Ray cluster answers at 127.0.0.1:" in res.output and "ray start --head" in res.output
    assert "Traceback" not in res.output
    assert not runs.exists()
    assert time.monotonic() - t0 < 20  # Ray alone would retry for minutes
