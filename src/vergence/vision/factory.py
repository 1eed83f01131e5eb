"""Build the image-based tracker a run config asks for (``tracker.kind = "rmga" | "blobs"``).

``[tracker]`` fields of the RM-GA: ``unknown``, ``population``, ``generations_per_frame``,
``time_budget_ms``, ``refine`` / ``validity`` / ``follow`` (defaults: refined, evidence,
following window; ``false`` / ``"fitness"`` / ``false`` is the seeds' pure GA, for the
reproduction studies), ``ranges`` (the search window in the hand frame). The fixed values of
the pose parameters that are not searched are ``control.desired_relation``.
"""

from __future__ import annotations

from vergence.config import RunConfig
from vergence.errors import ConfigError
from vergence.vision.tracker import PoseTracker


def make_tracker(cfg: RunConfig) -> PoseTracker:
    tc = cfg.tracker
    if tc.kind == "rmga":
        from vergence.vision.ga.genome import DEFAULT_RANGES, DOF_NAMES
        from vergence.vision.rmga import RMGAConfig, RMGATracker

        given: dict[str, tuple[float, float]] = {str(k): v for k, v in tc.ranges.items()}
        ranges = {n: given.get(n, DEFAULT_RANGES[n]) for n in DOF_NAMES}
        try:
            rc = RMGAConfig(
                population=tc.population,
                generations_per_frame=tc.generations_per_frame,
                time_budget_s=None if tc.time_budget_ms is None else tc.time_budget_ms / 1000.0,
                unknown=tuple(tc.unknown),
                fixed=tuple(cfg.control.desired_relation),
                ranges=tuple((float(ranges[n][0]), float(ranges[n][1])) for n in DOF_NAMES),
                seed=cfg.run.seed,
                refine=tc.refine,
                validity=tc.validity,
                follow=tc.follow,
            )
            if tc.seed_faithful:  # the seeds' pure GA, whatever refine/validity/follow say
                rc = RMGAConfig.seed_faithful(**{k: getattr(rc, k) for k in (
                    "population", "generations_per_frame", "time_budget_s", "unknown", "fixed",
                    "ranges", "seed")})
        except ValueError as exc:
            raise ConfigError(f"tracker: {exc}") from None
        return RMGATracker(rc)
    if tc.kind == "blobs":
        from vergence.vision.blobs import BlobTriangulationTracker

        return BlobTriangulationTracker()
    if tc.kind == "face":
        raise ConfigError(f"tracker.kind = 'face' tracks a trainee's face (seed 003): use it with "
                          f"system = 'patient', not {cfg.system!r}")
    raise ConfigError(f"tracker.kind {tc.kind!r} has no image-based tracker here")
