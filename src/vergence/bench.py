"""Closed-loop benchmark: real-time factor with 640x480 stereo rendering and the oracle."""

from __future__ import annotations

from vergence.config import config_from_dict
from vergence.runner import run_config


def closed_loop_bench(duration: float = 5.0) -> dict[str, float]:
    """Run a lateral oracle loop (rendering on, recording on) and split its wall time."""
    import tempfile
    from pathlib import Path

    cfg = config_from_dict({
        "name": "bench",
        "run": {"duration": duration, "render": True},
        "target": {"trajectory": "lateral", "amplitude": 0.2, "omega": 1.0},
        "tracker": {"kind": "oracle"},
    })
    with tempfile.TemporaryDirectory() as d:
        res = run_config(cfg, Path(d) / "bench.h5")
    tm = res.timing
    parts = {"physics": tm.physics, "render": tm.render, "tracker": tm.tracker,
             "control": tm.control, "record": tm.record}
    out = dict(parts)
    out["other"] = max(0.0, tm.wall - sum(parts.values()))
    out["wall"] = tm.wall
    out["sim"] = tm.sim
    out["realtime_factor"] = tm.realtime_factor
    return out
