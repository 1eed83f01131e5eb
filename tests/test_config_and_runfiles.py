import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from vergence.cli import app
from vergence.config import config_from_dict, config_to_toml, load_config
from vergence.errors import ConfigError, RunFileError
from vergence.record import RunFile
from vergence.runner import run_config


def test_every_bad_field_named_in_one_error():
    with pytest.raises(ConfigError) as ei:
        config_from_dict({"run": {"duration": -1, "sped": 3}, "robot": {"head": "wobbly"},
                          "tracker": {"kind": "magic"}})
    msg = str(ei.value)
    for field in ("run.duration", "run.sped", "robot.head", "tracker.kind"):
        assert field in msg
    assert "4 invalid field(s)" in msg


def test_missing_and_broken_files(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[run\nduration = 3")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)
    with pytest.raises(RunFileError):
        RunFile(tmp_path / "missing.h5")


def test_shipped_configs_validate_and_round_trip():
    from pathlib import Path

    configs = sorted(Path(__file__).parents[1].joinpath("configs").glob("*.toml"))
    assert configs, "no example configs shipped"
    for p in configs:
        cfg = load_config(p)
        import tomllib

        assert config_from_dict(tomllib.loads(config_to_toml(cfg))) == cfg


def test_cli_reports_bad_config_cleanly(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[robot]\nhead = "wobbly"\n')
    res = CliRunner().invoke(app, ["run", str(bad), "--out", str(tmp_path)])
    assert res.exit_code == 2
    assert "robot.head" in res.output


def test_interrupted_run_leaves_readable_file(tmp_path):
    cfg = config_from_dict({"run": {"duration": 2.0, "render": False}})
    path = tmp_path / "int.h5"
    calls = []

    def stop(t):
        calls.append(t)
        if t > 0.5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_config(cfg, path, progress=stop)
    rf = RunFile(path)
    assert not rf.complete
    assert "interrupted" in rf.attrs["stop_reason"]
    n = len(rf.tick["t"])
    assert n > 50 and np.all(np.diff(rf.tick["t"]) > 0)
    assert rf.tick["q"].shape == (n, 10)
    assert "run" in rf.config_toml


def test_run_file_schema(tmp_path):
    cfg = config_from_dict({"run": {"duration": 0.3, "seed": 7}})
    path = tmp_path / "r.h5"
    run_config(cfg, path)
    with h5py.File(path) as f:
        assert f.attrs["complete"]
        assert f.attrs["seed"] == 7
        assert "mujoco" in f.attrs["versions"]
        assert f["tick/q"].shape[1] == 10
        assert f["frame/t"].shape[0] == 9  # 0.3 s at 30 Hz
        assert f["images/first_left"].shape == (480, 640, 3)


def test_runs_are_deterministic(tmp_path):
    cfg = config_from_dict({"run": {"duration": 0.5, "seed": 2, "render": False},
                            "tracker": {"oracle_pos_noise": 0.002}})
    run_config(cfg, tmp_path / "a.h5")
    run_config(cfg, tmp_path / "b.h5")
    a, b = RunFile(tmp_path / "a.h5"), RunFile(tmp_path / "b.h5")
    assert np.array_equal(a.tick["q"], b.tick["q"])
