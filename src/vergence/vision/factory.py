"""Build the image-based tracker a run config asks for (``tracker.kind = "rmga" | "blobs"``)."""

from __future__ import annotations

from vergence.config import RunConfig
from vergence.errors import ConfigError
from vergence.vision.tracker import PoseTracker


def make_tracker(cfg: RunConfig) -> PoseTracker:
    tc = cfg.tracker
    if tc.kind == "rmga":
        from vergence.vision.rmga import RMGAConfig, RMGATracker

        try:
            rc = RMGAConfig(
                population=tc.population,
                generations_per_frame=tc.generations_per_frame,
                time_budget_s=None if tc.time_budget_ms is None else tc.time_budget_ms / 1000.0,
                unknown=tuple(tc.unknown),
                fixed=tuple(cfg.control.desired_relation),
                seed=cfg.run.seed,
            )
        except ValueError as exc:
            raise ConfigError(f"tracker: {exc}") from None
        return RMGATracker(rc)
    if tc.kind == "blobs":
        from vergence.vision.blobs import BlobTriangulationTracker

        return BlobTriangulationTracker()
    raise ConfigError(f"tracker.kind {tc.kind!r} has no image-based tracker here")
